"""Tests of flightjax.surface against an independent plain-numpy reading of docs/model.md
section 3."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import flightjax._physics.surface as surface_mod
from flightjax._physics.surface import (
    YASIM_TERMS,
    Surface,
    stall_factor,
    surface_force,
    surface_loads,
)
from flightjax._validation import InputError

RTOL_REF = 1e-12  # library vs numpy reference, float64
DEG = np.pi / 180


# ---------------------------------------------------------------------------------------
# Plain-numpy reference, written from docs/model.md (vectorised over N draws, no JAX).
# ---------------------------------------------------------------------------------------

REGION_NAMES = ["no stall"] + [f"case {c} {r}" for c in range(4)
                               for r in ("before", "inside", "after")] + ["edgewise"]


def ref_stall(u_hat, stall_alpha, stall_width, stall_peak):
    """f_s and region label, per docs/model.md: u_hat (N, 3), stall_* (N, 4) / (N, 2)."""
    ux, uz = u_hat[:, 0], u_hat[:, 2]
    n = len(ux)
    case = np.where(ux < 0, np.where(uz >= 0, 0, 1), np.where(uz >= 0, 2, 3))
    rows = np.arange(n)
    a_s = stall_alpha[rows, case]
    w_s = stall_width[rows, case]
    c_s = stall_peak[rows, np.where(case < 2, 0, 1)]
    a_pos = stall_alpha[rows, np.where(case < 2, 0, 2)]
    a_p = np.where(a_pos != 0, a_pos, a_s)
    f = np.ones(n)
    region = np.zeros(n, dtype=int)
    for k in range(n):
        if ux[k] == 0:
            region[k] = 13
            continue
        if a_s[k] == 0:
            continue
        alpha = abs(uz[k] / ux[k])
        boost = c_s[k] / (2 * a_p[k])
        if alpha <= a_s[k]:
            f[k], r = boost, 0
        elif alpha >= a_s[k] + w_s[k]:
            f[k], r = 1.0, 2
        else:
            t = (alpha - a_s[k]) / w_s[k]
            phi = 3 * t**2 - 2 * t**3
            f[k], r = boost * (1 - phi) + phi, 1
        region[k] = 1 + 3 * case[k] + r
    return f, region


def ref_axes(axes, gain, inputs):
    """Deflected R_s (N, 3, 3): x' = cos d x + sin d z, z' = -sin d x + cos d z."""
    d = np.einsum("nk,nk->n", gain, inputs)[:, None]
    x, y, z = axes[:, :, 0], axes[:, :, 1], axes[:, :, 2]
    return np.stack([np.cos(d) * x + np.sin(d) * z, y, -np.sin(d) * x + np.cos(d) * z], axis=2)


def ref_force(p, v_b, rho, inputs):
    """Body force (N, 3), force scale (N,) and region (N,) for parameter dict p."""
    R = ref_axes(p["axes_b"], p["control_gain"], inputs)
    u = np.einsum("nji,nj->ni", R, v_b)  # R^T v
    speed = np.linalg.norm(u, axis=1)
    u_hat = u / speed[:, None]
    f, region = ref_stall(u_hat, p["stall_alpha"], p["stall_width"], p["stall_peak"])
    Q = 0.5 * rho * speed**2
    F_s = (Q * p["c0"])[:, None] * (
        np.stack([u_hat[:, 0], u_hat[:, 1], p["cz"] * f * u_hat[:, 2]], axis=1)
        + np.stack([0 * Q, 0 * Q, p["cz0"]], axis=1)
    )
    scale = Q * p["c0"] * (1 + p["cz"] * f + np.abs(p["cz0"]))
    return np.einsum("nij,nj->ni", R, F_s), scale, region


def random_rotations(rng, n):
    q, r = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    q = q * np.sign(np.einsum("nii->ni", r))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    return q


def random_draws(rng, n):
    """Random surfaces, controls and winds; half of the winds are aimed at a chosen region."""
    alpha = rng.uniform(0.05, 0.5, (n, 4)) * (rng.uniform(size=(n, 4)) < 0.85)
    p = {
        "position_b": rng.normal(size=(n, 3)),
        "axes_b": random_rotations(rng, n),
        "c0": rng.uniform(0.0, 3.0, n),
        "cz": rng.uniform(0.0, 20.0, n),
        "cz0": rng.uniform(-1.0, 1.0, n),
        "stall_alpha": alpha,
        "stall_width": rng.uniform(0.01, 0.2, (n, 4)),
        "stall_peak": rng.uniform(0.3, 2.5, (n, 2)),
        "control_gain": rng.uniform(-0.3, 0.3, (n, 4)),
    }
    inputs = rng.uniform(-1, 1, (n, 4))
    R = ref_axes(p["axes_b"], p["control_gain"], inputs)
    u = rng.normal(size=(n, 3))  # isotropic directions
    aimed = rng.uniform(size=n) < 0.5
    case = rng.integers(0, 4, n)
    region = rng.integers(0, 3, n)
    a_s = np.maximum(p["stall_alpha"][np.arange(n), case], 0.05)
    w_s = p["stall_width"][np.arange(n), case]
    lo = np.select([region == 0, region == 1], [0 * a_s, a_s], a_s + w_s)
    hi = np.select([region == 0, region == 1], [a_s, a_s + w_s], a_s + w_s + 3)
    a = rng.uniform(lo, hi)
    sx = np.where(case < 2, -1.0, 1.0)
    sz = np.where(case % 2 == 0, 1.0, -1.0)
    u_aim = np.stack([sx, rng.uniform(-1, 1, n), sz * a], axis=1)
    u = np.where(aimed[:, None], u_aim, u)
    speed = np.exp(rng.uniform(np.log(0.1), np.log(300.0), n))
    u = u / np.linalg.norm(u, axis=1, keepdims=True) * speed[:, None]
    v_b = np.einsum("nij,nj->ni", R, u)
    rho = rng.uniform(0.3, 1.3, n)
    return p, v_b, rho, inputs


def as_surface(p):
    """A batched Surface from the reference's parameter dict (bypassing __init__)."""
    one = Surface(np.zeros(3), np.eye(3), c0=1.0)
    fields = [p[k] for k in p]
    s = eqx.tree_at(lambda s: [getattr(s, k) for k in p], one, [jnp.asarray(x) for x in fields])
    n = len(np.asarray(p["c0"]))
    # YASim's terms, the slipstream coefficients and the rate factor (not in the
    # reference's dict) at their neutral values, one per surface
    neutral = {**YASIM_TERMS, "slipstream": 0.0, "control_slipstream": 0.0, "rate_factor": 1.0}
    return eqx.tree_at(lambda s: [getattr(s, k) for k in neutral], s,
                       [jnp.full(n, v) for v in neutral.values()])


_force_batch = jax.jit(jax.vmap(surface_force))
_force_jit = jax.jit(surface_force)


def identity_surface(**kw):
    """Surface frame = body frame (u_s = v_b), stalls at exact binary fractions."""
    kw.setdefault("c0", 1.5)
    kw.setdefault("cz", 8.0)
    kw.setdefault("cz0", 0.3)
    kw.setdefault("stall_alpha", (0.25, 0.125, 0.25, 0.25))
    kw.setdefault("stall_width", (0.25, 0.125, 0.0625, 0.0625))
    kw.setdefault("stall_peak", (1.5, 1.0))
    kw.setdefault("control_gain", (0.1, 0.0, 0.0, 0.2))
    return Surface((1.0, 2.0, -0.5), np.eye(3), **kw)


# ---------------------------------------------------------------------------------------
# Force and stall function vs the reference
# ---------------------------------------------------------------------------------------


def test_force_matches_reference_in_every_region():
    rng = np.random.default_rng(0)
    p, v_b, rho, inputs = random_draws(rng, 12_000)
    F = np.asarray(_force_batch(as_surface(p), jnp.asarray(v_b), jnp.asarray(rho),
                                jnp.asarray(inputs)))
    F_ref, scale, region = ref_force(p, v_b, rho, inputs)
    counts = np.bincount(region, minlength=14)
    for k in range(13):  # the nine-plus regions: no stall and 4 cases x before/inside/after
        assert counts[k] >= 200, f"{REGION_NAMES[k]}: only {counts[k]} draws"
    err = np.linalg.norm(F - F_ref, axis=1) / scale
    assert np.max(err) < RTOL_REF, f"max relative error {np.max(err):.3g}"
    # a_p rule exercised: forward-positive stall angle 0 with a nonzero negative one
    ap_rule = (p["stall_alpha"][:, 0] == 0) & (p["stall_alpha"][:, 1] > 0) & (region == 4)
    assert ap_rule.sum() >= 20


def test_stall_factor_matches_reference_and_edgewise_is_one():
    rng = np.random.default_rng(1)
    p, v_b, _, _ = random_draws(rng, 4000)
    u_hat = rng.normal(size=(4000, 3))
    u_hat[:200, 0] = 0.0  # edgewise
    u_hat[200:400, 2] = 0.0  # u_z = 0 (positive cases by table 3.1's >= 0)
    f = jax.vmap(stall_factor)(as_surface(p), jnp.asarray(u_hat))
    f_ref, region = ref_stall(u_hat, p["stall_alpha"], p["stall_width"], p["stall_peak"])
    np.testing.assert_allclose(np.asarray(f), f_ref, rtol=1e-14, atol=0)
    assert np.all(np.asarray(f)[:200] == 1.0) and np.all(region[:200] == 13)


def test_stall_factor_exact_boundaries():
    s = identity_surface()
    boost = 1.5 / (2 * 0.25)
    at = lambda ux, uz: float(stall_factor(s, jnp.array([ux, 0.3, uz])))  # noqa: E731
    assert at(-1.0, 0.25) == boost  # alpha = a_s exactly: pre-stall value
    assert at(-1.0, 0.5) == 1.0  # alpha = a_s + w_s: post-stall
    assert at(-1.0, 0.375) == pytest.approx(0.5 * boost + 0.5, rel=1e-15)  # t = 1/2
    # forward negative (case 1): own angle 0.125, but a_p is the positive angle 0.25
    assert at(-1.0, -0.125) == boost
    assert at(-1.0, -0.25) == 1.0
    assert at(-1.0, 0.0) == at(-1.0, -0.0) == boost
    assert at(0.0, 0.7) == at(0.0, 0.0) == 1.0
    # a_p falls back to a_s where the positive angle is 0
    s0 = identity_surface(stall_alpha=(0.0, 0.125, 0.25, 0.25))
    assert float(stall_factor(s0, jnp.array([-1.0, 0, -0.1]))) == 1.5 / (2 * 0.125)
    assert float(stall_factor(s0, jnp.array([-1.0, 0, 0.1]))) == 1.0


# ---------------------------------------------------------------------------------------
# Gradients
# ---------------------------------------------------------------------------------------

SPECIAL_WINDS = {
    "zero wind": (0.0, 0.0, 0.0),
    "edgewise": (0.0, 0.4, 3.0),
    "spanwise": (0.0, 5.0, 0.0),
    "u_z = 0": (-20.0, 1.0, 0.0),
    "stall onset": (-4.0, 0.0, 1.0),
    "stall end": (-4.0, 0.0, 2.0),
    "negative onset": (-8.0, 0.0, -1.0),
    "reverse onset": (4.0, 0.0, 1.0),
    "reverse end": (4.0, 0.0, -1.25),
}


def _all_finite(tree):
    return all(bool(jnp.all(jnp.isfinite(x))) for x in jax.tree.leaves(tree))


def _derivatives(jac):
    """First and second derivatives of the force w.r.t. everything, and of f_s; jitted once."""

    def fn(s, v, rho, u):
        first = jac(surface_force, argnums=(0, 1, 2, 3))(s, v, rho, u)
        second = jac(jac(surface_force, argnums=1), argnums=(0, 1))(s, v, rho, u)
        stall = jax.grad(stall_factor, argnums=(0, 1))(s, v)
        return first, second, stall

    return jax.jit(fn)


_DERIVATIVES = {"fwd": _derivatives(jax.jacfwd), "rev": _derivatives(jax.jacrev)}


@pytest.mark.parametrize("wind", list(SPECIAL_WINDS))
@pytest.mark.parametrize("stall", ["stall", "no stall"])
def test_gradients_finite_at_special_points(wind, stall):
    kw = {} if stall == "stall" else {"stall_alpha": (0.0,) * 4}
    s = identity_surface(**kw)
    v = jnp.array(SPECIAL_WINDS[wind])
    controls = jnp.zeros(4)  # keep u_s = v exactly so the boundaries are hit exactly
    for mode, derivatives in _DERIVATIVES.items():
        first, second, stall_grad = derivatives(s, v, jnp.asarray(1.2), controls)
        assert _all_finite(first), f"{mode} at {wind}"
        assert _all_finite(second), f"second order {mode} at {wind}"
        assert _all_finite(stall_grad), f"stall factor {mode} at {wind}"


def test_gradient_at_zero_wind_is_zero():
    s = identity_surface()
    for mode in ("fwd", "rev"):
        J, _, _ = _DERIVATIVES[mode](s, jnp.zeros(3), 1.2, jnp.ones(4))
        assert all(bool(jnp.all(x == 0)) for x in jax.tree.leaves(J))


@pytest.mark.parametrize("wind", ["stall onset", "stall end", "negative onset", "reverse onset"])
def test_gradient_continuous_through_stall_boundaries(wind):
    """f_s is C1: the gradient exactly at a boundary equals the limits from both sides."""
    s = identity_surface()
    v = jnp.array(SPECIAL_WINDS[wind])
    dz = jnp.array([0.0, 0.0, 1e-9 * abs(float(v[0]))])  # alpha -/+ 1e-9
    J = jax.jit(jax.jacrev(surface_force, argnums=(0, 1)))
    at, lo, hi = (jax.tree.leaves(J(s, v + k * dz, 1.2)) for k in (0.0, -1.0, 1.0))
    scale = max(float(jnp.max(jnp.abs(a))) for a in at)
    for a, b, c in zip(at, lo, hi, strict=True):
        # a jump in the slope (e.g. a linear instead of a smoothstep blend) would be O(scale)
        assert jnp.max(jnp.abs(a - b)) < 1e-6 * scale
        assert jnp.max(jnp.abs(a - c)) < 1e-6 * scale


INTERIOR_WINDS = {  # region interiors, away from every kink (|d alpha| >= 0.05)
    "forward before": (-10.0, 2.0, 1.0),
    "forward inside": (-10.0, -1.0, 3.75),
    "forward after": (-10.0, 3.0, 9.0),
    "negative before": (-10.0, 1.0, -0.5),
    "negative inside": (-10.0, 1.0, -1.9),
    "reverse inside": (10.0, -2.0, 2.8),
    "reverse negative after": (10.0, 0.5, -6.0),
    "edgewise": (0.0, 1.0, 4.0),
    "u_z = 0": (-10.0, 1.0, 0.0),
}


def _interior_args(wind):
    s = identity_surface(stall_width=(0.25, 0.25, 0.25, 0.25), control_gain=(0, 0, 0, 0.0))
    return (s, jnp.array(INTERIOR_WINDS[wind]), jnp.asarray(1.1), jnp.array([0.2, 0, 0, -0.3]))


@pytest.mark.parametrize("wind", list(INTERIOR_WINDS))
def test_check_grads_away_from_kinks(wind):
    check_grads(_force_jit, _interior_args(wind), order=1, modes=("fwd", "rev"), eps=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("wind", ["forward inside", "negative before", "edgewise"])
def test_check_grads_second_order_away_from_kinks(wind):
    check_grads(_force_jit, _interior_args(wind), order=2, modes=("fwd", "rev"), eps=1e-5)


def test_check_grads_random_orientation_and_controls():
    rng = np.random.default_rng(3)
    s = Surface(rng.normal(size=3), random_rotations(rng, 1)[0], c0=0.7, cz=6.0, cz0=-0.2,
                stall_alpha=(0.3, 0.2, 0.25, 0.25), stall_width=(0.3, 0.3, 0.3, 0.3),
                stall_peak=(1.4, 0.9), control_gain=(0.2, -0.1, 0.05, 0.3))
    for _ in range(5):
        v = jnp.asarray(rng.normal(size=3) * 30)
        u = jnp.array(rng.uniform(-1, 1, 4))
        check_grads(_force_jit, (s, v, 1.0, u), order=1, modes=("fwd", "rev"), eps=1e-6)


# ---------------------------------------------------------------------------------------
# Loads of a stack
# ---------------------------------------------------------------------------------------


def _stack(n, seed=4):
    rng = np.random.default_rng(seed)
    return [Surface(rng.normal(size=3), R, c0=rng.uniform(0.2, 2), cz=rng.uniform(1, 12),
                    cz0=rng.uniform(-0.2, 0.2), airfoil=True,
                    control_gain=rng.uniform(-0.3, 0.3, 4))
            for R in random_rotations(rng, n)]


def test_surface_loads_sums_forces_and_torques_about_cg():
    surfs = _stack(5)
    v_air, omega, cg = np.array([-40.0, 3.0, 5.0]), np.array([0.3, -0.5, 0.2]), np.array(
        [0.2, 0.0, 0.1])
    u = jnp.array([0.1, -0.2, 0.3, 0.5])
    loads = jax.jit(surface_loads)
    F, T = loads(Surface.stack(surfs), v_air, omega, cg, 1.1, u)
    F_ref, T_ref = np.zeros(3), np.zeros(3)
    for s in surfs:
        r = np.asarray(s.position_b) - cg
        f = np.asarray(_force_jit(s, v_air - np.cross(omega, r), 1.1, u))
        F_ref += f
        T_ref += np.cross(r, f)
    np.testing.assert_allclose(F, F_ref, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(T, T_ref, rtol=1e-13, atol=1e-12)
    # moving the moment reference: T' = T + (cg - cg') x F (with omega = 0)
    F0, T0 = loads(Surface.stack(surfs), v_air, np.zeros(3), cg, 1.1, u)
    cg2 = cg + np.array([0.5, -0.1, 0.3])
    F2, T2 = loads(Surface.stack(surfs), v_air, np.zeros(3), cg2, 1.1, u)
    np.testing.assert_allclose(F2, F0, rtol=1e-13)
    np.testing.assert_allclose(T2, T0 + np.cross(cg - cg2, F0), rtol=1e-12, atol=1e-12)


def test_surface_loads_evaluates_the_force_law_once_for_all_surfaces(monkeypatch):
    calls = []
    real = surface_mod.surface_force_s
    monkeypatch.setattr(surface_mod, "surface_force_s", lambda *a: calls.append(1) or real(*a))
    jax.make_jaxpr(surface_loads)(Surface.stack(_stack(7)), jnp.ones(3), jnp.ones(3),
                                  jnp.zeros(3), 1.0, jnp.zeros(4))
    assert len(calls) == 1  # traced once for all 7 surfaces: no Python loop


def test_surface_loads_single_surface_and_bad_shape():
    s = _stack(1)[0]
    args = (jnp.array([-30.0, 1.0, 2.0]), jnp.zeros(3), jnp.zeros(3), 1.0, None)
    F1, _ = surface_loads(s, *args)
    F2, _ = surface_loads(Surface.stack([s]), *args)
    np.testing.assert_allclose(F1, F2, rtol=1e-14, atol=1e-14 * float(jnp.max(jnp.abs(F2))))
    with pytest.raises(InputError, match=r"surfaces: expected one stack"):
        surface_loads(Surface.stack([Surface.stack([s])]), *args)


def test_surface_loads_grad_finite_at_rest():
    """Aircraft at rest in still air, rotating or not: finite gradients of everything."""
    stack = Surface.stack(_stack(4))

    def loss(stack, v, w, cg):
        F, T = surface_loads(stack, v, w, cg, 1.225, jnp.array([0.1, 0.0, 0.0, 0.2]))
        return jnp.sum(F**2) + jnp.sum(T**2) + jnp.sum(F) + jnp.sum(T)

    grad = jax.jit(jax.grad(loss, argnums=(0, 1, 2, 3)))
    for w in (jnp.zeros(3), jnp.array([0.0, 0.4, 0.0])):
        g = grad(stack, jnp.zeros(3), w, jnp.zeros(3))
        assert _all_finite(g)


# ---------------------------------------------------------------------------------------
# Construction: conventions, presets, stacking, validation
# ---------------------------------------------------------------------------------------


def test_from_angles_sign_conventions():
    flat = Surface.from_angles((0, 3, 0), c0=1.0)
    np.testing.assert_allclose(flat.axes_b, np.diag([1.0, -1.0, -1.0]), atol=1e-15)
    inc = Surface.from_angles((0, 3, 0), incidence=0.1, c0=1.0).axes_b
    assert inc[2, 0] < 0 and inc[0, 0] == pytest.approx(np.cos(0.1))  # leading edge up
    dih = Surface.from_angles((0, 3, 0), dihedral=0.2, c0=1.0).axes_b
    tip = -dih[:, 1]  # span axis y_s = z x x points from tip to root at zero angles
    assert tip[1] > 0 and tip[2] == pytest.approx(-np.sin(0.2))  # tip at +y raised (z up)
    swp = Surface.from_angles((0, 3, 0), sweep=0.3, c0=1.0).axes_b
    assert -swp[0, 1] == pytest.approx(-np.sin(0.3))  # tip moved aft
    assert swp[1, 0] == pytest.approx(np.sin(0.3))  # chord turns with the span
    fin = Surface.from_angles((-5, 0, -1), dihedral=np.pi / 2, c0=1.0).axes_b
    np.testing.assert_allclose(fin[:, 2], [0, -1, 0], atol=1e-15)  # fin: z_s = -y_b
    for R in (inc, dih, swp, fin):
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize(("sweep", "dihedral", "incidence"),
                         [(0.3, 0.1, 0.05), (0.5, np.pi / 2, 0.0), (-0.2, -0.15, -0.1)])
def test_from_angles_matches_yasim_wing_frame(sweep, dihedral, incidence):
    """Tip direction (-sin L, cos L cos G, -cos L sin G); chord: body x made perpendicular to
    the span (Gram-Schmidt); up = span x chord; then incidence about the span."""
    span = np.array([-np.sin(sweep), np.cos(sweep) * np.cos(dihedral),
                     -np.cos(sweep) * np.sin(dihedral)])
    chord = np.array([1.0, 0, 0]) - span[0] * span
    chord /= np.linalg.norm(chord)
    up = np.cross(span, chord)
    x = np.cos(incidence) * chord + np.sin(incidence) * up
    z = np.cos(incidence) * up - np.sin(incidence) * chord
    R = np.asarray(Surface.from_angles((0, 1, 0), sweep=sweep, dihedral=dihedral,
                                       incidence=incidence, c0=1.0).axes_b)
    np.testing.assert_allclose(R, np.stack([x, -span, z], axis=1), atol=1e-14)


def test_wing_at_positive_alpha_lifts_up_and_fin_weathercocks():
    wing = Surface.from_angles((0, 2, 0), c0=1.0, airfoil=True)
    a = 5 * DEG
    F = surface_force(wing, -30 * jnp.array([np.cos(a), 0, np.sin(a)]), 1.2)
    assert F[2] < 0 and F[0] < 0  # lift up (-z_b), drag backwards
    fin = Surface.from_angles((-5, 0, -1), dihedral=np.pi / 2, c0=1.0, airfoil=True)
    b = 5 * DEG  # wind from the right: v_air has a -y component
    F = surface_force(fin, -30 * jnp.array([np.cos(b), np.sin(b), 0]), 1.2)
    assert F[1] < 0  # tail pushed left: nose yaws into the wind


def test_from_axes_and_positive_deflection_adds_lift():
    s = Surface.from_axes((1, 2, 3), (1, 0, 0), (0, 0, -1), c0=2.0, cz=10.0,
                          control_gain=(0, 0, 0, 0.5))
    np.testing.assert_allclose(s.axes_b[:, 1], [0, -1, 0])  # y = z x x
    v = jnp.array([-50.0, 0.0, 0.0])
    F0 = surface_force(s, v, 1.2, jnp.zeros(4))
    F1 = surface_force(s, v, 1.2, jnp.array([0, 0, 0, 0.2]))  # flaps: delta = 0.1 rad
    assert F0[2] == pytest.approx(0.0, abs=1e-12) and F1[2] < -1.0
    # a deflection is a rotation about the span: the same as built-in incidence
    inc = Surface.from_angles((1, 2, 3), incidence=0.1, c0=2.0, cz=10.0)
    np.testing.assert_allclose(F1, surface_force(inc, v, 1.2), rtol=1e-13)


def test_airfoil_defaults():
    wing = Surface.from_angles((0, 1, 0), c0=1.0, airfoil=True)
    np.testing.assert_allclose(wing.stall_alpha[:2], 12 * DEG)
    np.testing.assert_allclose(wing.stall_width[:2], 2 * DEG)
    np.testing.assert_allclose(wing.stall_peak, (1.5, 1.0))
    assert float(wing.cz) == 10.0
    body = Surface.from_angles((0, 0, 0), c0=1.0)
    assert np.all(np.asarray(body.stall_alpha) == 0) and float(stall_factor(
        body, jnp.array([-1.0, 0, 0.1]))) == 1.0
    assert Surface.from_angles((0, 0, 0), c0=1.0, airfoil=True, cz=3.0).cz == 3.0
    assert wing.position_b.dtype == jnp.float64  # x64 on in tests: default dtype float64


def test_stack_vmap_construction_and_mirror():
    surfs = _stack(3)
    st = Surface.stack(surfs)
    assert st.batch_shape == (3,) and st.axes_b.shape == (3, 3, 3)
    peaks = jnp.linspace(1.0, 2.0, 5)
    batch = jax.vmap(lambda c: Surface.from_angles((0, 1, 0), c0=1.0, airfoil=True,
                                                   stall_peak=(c, 1.0), incidence=0.1 * c))(peaks)
    assert batch.batch_shape == (5,)
    np.testing.assert_allclose(batch.stall_peak[:, 0], peaks)
    with pytest.raises(InputError, match="non-empty"):
        Surface.stack([])
    # mirror: the twin's force is the mirror image; mirroring twice is the identity
    s = surfs[0]
    m = np.array([1.0, -1.0, 1.0])
    v, u = jnp.array([-30.0, 4.0, 6.0]), jnp.array([0.3, 0.0, 0.2, 0.4])
    u_no_aileron = u.at[1].set(0.0)
    np.testing.assert_allclose(surface_force(s.mirror(), v * m, 1.1, u_no_aileron),
                               m * surface_force(s, v, 1.1, u_no_aileron), rtol=1e-13)
    assert np.linalg.det(np.asarray(s.mirror().axes_b)) == pytest.approx(1.0)
    assert float(s.mirror().control_gain[1]) == -float(s.control_gain[1])
    assert float(s.mirror(flip_aileron=False).control_gain[1]) == float(s.control_gain[1])
    twice = s.mirror().mirror()
    for a, b in zip(jax.tree.leaves(twice), jax.tree.leaves(s), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(st.mirror().position_b[:, 1], -st.position_b[:, 1])


BAD_INPUTS = [
    ({"c0": -1.0}, r"^wing_left\.c0: must be >= 0, got -1\.0$"),
    ({"cz": -0.5}, r"^wing_left\.cz: must be >= 0, got -0\.5$"),
    ({"stall_alpha": (0.2, -0.1, 0, 0)}, r"^wing_left\.stall_alpha\[1\]: must be >= 0"),
    ({"stall_alpha": (0.2, 0.2, 0, 0), "stall_width": (0.03, 0.0, 0, 0)},
     r"^wing_left\.stall_width\[1\]: must be > 0 where the stall angle is nonzero "
     r"\(stall width 0 with stall_alpha\[1\] = 0\.2\), got 0\.0$"),
    ({"stall_peak": (-1.0, 1.0)}, r"^wing_left\.stall_peak\[0\]: must be >= 0, got -1\.0$"),
    ({"stall_peak": (1.5, 0.0)}, r"^wing_left\.stall_peak\[1\]: must be > 0 where a stall "
                                 r"angle uses it \(the reverse flow cases\), got 0\.0$"),
    ({"cz0": float("nan")}, r"^wing_left\.cz0: must be finite, got nan$"),
    ({"stall_width": (0.1, 0.1)}, r"^wing_left\.stall_width: expected shape \(4,\), got \(2,\)$"),
]


@pytest.mark.parametrize(("kw", "message"), BAD_INPUTS)
def test_bad_coefficients_name_surface_and_field(kw, message):
    args = {"c0": 1.0, "airfoil": True, "name": "wing_left"} | kw
    with pytest.raises(InputError, match=message):
        Surface.from_angles((0, -2, 0), **args)


def test_bad_orientation_names_surface_and_field():
    with pytest.raises(InputError, match=r"^tail\.x_axis_b: must be a unit vector, got "
                                         r"\|x_axis_b\| = 1\.1$"):
        Surface.from_axes((0, 0, 0), (1.1, 0, 0), (0, 0, -1), c0=1.0, name="tail")
    with pytest.raises(InputError, match=r"^tail\.z_axis_b: must be perpendicular to x_axis_b"
                                         r" \(orthonormal axes\), got x_axis_b \. z_axis_b = "
                                         r"0\.6$"):
        Surface.from_axes((0, 0, 0), (1, 0, 0), (0.6, 0, -0.8), c0=1.0, name="tail")
    with pytest.raises(InputError, match=r"^fin\.axes_b: must be orthonormal"):
        Surface((0, 0, 0), np.diag([1.0, 1.0, 2.0]), c0=1.0, name="fin")
    with pytest.raises(InputError, match=r"^fin\.axes_b: must be a proper rotation"):
        Surface((0, 0, 0), np.diag([1.0, -1.0, 1.0]), c0=1.0, name="fin")
    with pytest.raises(InputError, match=r"^surface\.c0: must be >= 0"):
        Surface((0, 0, 0), np.eye(3), c0=-2.0)  # default name
