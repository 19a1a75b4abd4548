"""Propeller model (docs/model.md, section 4.1) against an independent numpy reference."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from jax.test_util import check_grads

from flightjax._physics.propeller import Propeller, efficiency_constants, propeller_forces
from flightjax._validation import InputError

# --------------------------------------------------------------------------------------
# Reference: docs/model.md section 4.1 written out literally, one scalar point at a time, with the
# note's own tau = F / gamma (not the library's geometric-sum form) and lambda = J / J0.


def ref_forces(J0, F0, eta_c, r, n, v, omega, rho):
    lam_c = (n + 1.0) ** (-1.0 / n)
    beta = 1.0 / (lam_c - lam_c ** (n + 1))
    w = max(omega, 0.0)
    V2 = v * v + (r * w) ** 2
    lam_s = 1.0 - 0.25 * r / J0

    def F(lam):
        return 0.5 * rho * V2 * F0 * (1.0 - max(lam, lam_s)) / (1.0 - lam_c)

    def tau(lam):
        if lam == 1.0:  # the 0/0 limit, the closed form (4.5)
            return 0.5 * rho * V2 * F0 * J0 / (n * eta_c * beta * (1.0 - lam_c))
        return F(lam) / (eta_c * beta * (1.0 - lam**n) / J0)

    if v <= 0:
        lam = 0.0
    elif w == 0:
        lam = math.inf
    else:
        lam = (v / w) / J0
    if lam < 1.0:
        return F(lam), tau(lam)
    inv = 0.0 if lam == math.inf else 1.0 / lam
    return -F(inv), 2.0 * tau(1.0) - tau(inv)


def ref_regime(J0, r, v, omega):
    if omega <= 0:
        return "stopped"
    if v <= 0:
        return "static"
    lam = (v / omega) / J0
    if lam == 1.0:
        return "lambda_one"
    if lam > 1.0:
        return "windmilling"
    return "thrust_stall" if lam < 1.0 - 0.25 * r / J0 else "normal"


# --------------------------------------------------------------------------------------
# Library calls over arrays of coefficients: one template propeller, leaves replaced.


def forces_fn(n):
    base = Propeller(J0=1.0, F0=1.0, radius=1.0, inertia=1.0, n=n)

    def f(J0, F0, eta_c, r, v, omega, rho):
        p = eqx.tree_at(lambda p: (p.J0, p.F0, p.eta_c, p.radius), base, (J0, F0, eta_c, r))
        return propeller_forces(p, v, omega, rho)

    return f


def scales(J0, F0, eta_c, r, n, v, omega, rho):
    """Natural thrust and torque scales of a point (for the absolute part of tolerances)."""
    lam_c, beta = efficiency_constants(n)
    q = 0.5 * rho * (v**2 + (r * np.maximum(omega, 0)) ** 2) * F0
    return q, q * J0 / (eta_c * beta * (1 - lam_c) * n)


def random_points(rng, N):
    """Points spread over every regime; lambda kept 1% away from 1 (except exact ones)."""
    J0 = np.exp(rng.uniform(np.log(0.05), np.log(3.0), N))
    r = rng.uniform(0.2, 1.5, N)
    F0 = np.exp(rng.uniform(np.log(0.01), np.log(2.0), N))
    eta = rng.uniform(0.5, 1.0, N)
    rho = rng.uniform(0.3, 1.3, N)
    omega = rng.uniform(10.0, 400.0, N)
    lam = np.exp(rng.uniform(np.log(1e-3), np.log(20.0), N))
    lam = np.where(np.abs(lam - 1) < 0.01, lam * 1.05, lam)
    v = lam * omega * J0
    k = np.arange(N)
    v = np.where(k % 11 == 0, -rng.uniform(0, 50, N), v)  # static, inflow from behind
    v = np.where(k % 13 == 0, 0.0, v)  # static, v = 0
    omega = np.where(k % 17 == 0, 0.0, omega)  # stopped (with v >, =, < 0)
    omega = np.where(k % 19 == 0, -rng.uniform(0, 5, N), omega)  # omega < 0 == stopped
    J0 = np.where(k % 23 == 0, 100.0, J0)  # feathered
    # lambda = 1 exactly: omega a power of two, J0 dyadic, so v = omega J0 is exact.
    one = k % 29 == 0
    omega = np.where(one, 256.0, omega)
    J0 = np.where(one, 0.375, J0)
    v = np.where(one, 96.0, v)
    return J0, F0, eta, r, v, omega, rho


@pytest.mark.parametrize("n", [8, 4])
def test_matches_numpy_reference_in_every_regime(n):
    rng = np.random.default_rng(n)
    pts = random_points(rng, 3000)
    J0, F0, eta, r, v, omega, rho = pts
    T, Q = jax.jit(jax.vmap(forces_fn(n)))(*map(jnp.asarray, pts))
    T, Q = np.asarray(T), np.asarray(Q)
    regimes = set()
    for i in range(len(J0)):
        args = (J0[i], F0[i], eta[i], r[i], n, v[i], omega[i], rho[i])
        T_ref, Q_ref = ref_forces(*args)
        sT, sQ = scales(*args)
        assert abs(T[i] - T_ref) <= 1e-12 * max(abs(T_ref), sT), (i, args, T[i], T_ref)
        assert abs(Q[i] - Q_ref) <= 1e-12 * max(abs(Q_ref), sQ), (i, args, Q[i], Q_ref)
        regimes.add(ref_regime(J0[i], r[i], v[i], omega[i]))
        if J0[i] == 100.0 and omega[i] > 0:
            regimes.add("feathered")
    assert regimes == {"static", "normal", "thrust_stall", "lambda_one", "windmilling",
                       "stopped", "feathered"}


@settings(max_examples=40, deadline=None)
@given(v=st.floats(5.0, 250.0), omega=st.floats(20.0, 600.0), rho=st.floats(0.2, 1.4),
       power=st.floats(1e3, 2e6), eta=st.floats(0.3, 1.0), margin=st.floats(1.05, 4.0),
       n=st.sampled_from([4, 8]))
def test_cruise_point_reproduced(v, omega, rho, power, eta, margin, n):
    lam_c, _ = efficiency_constants(n)
    radius = margin * 4 * (1 - lam_c) * v / (omega * lam_c)  # J0 < r / (4 (1 - lam_c))
    p = Propeller.from_cruise(v, omega, power_cruise=power, radius=radius, density_cruise=rho,
                              eta_cruise=eta, inertia=1.0, n=n)
    thrust, torque = propeller_forces(p, v, omega, rho)
    np.testing.assert_allclose(float(thrust), eta * power / v, rtol=1e-12)
    np.testing.assert_allclose(float(torque) * omega, power, rtol=1e-12)


def test_cruise_from_altitude_uses_the_standard_atmosphere():
    from flightjax._physics.atmosphere import isa

    kw = dict(power_cruise=120e3, radius=0.9, inertia=2.0)
    a = Propeller.from_cruise(60.0, 250.0, altitude_cruise=3000.0, **kw)
    b = Propeller.from_cruise(60.0, 250.0, density_cruise=float(isa(3000.0).density), **kw)
    np.testing.assert_allclose(float(a.F0), float(b.F0), rtol=1e-14)
    with pytest.raises(InputError, match="exactly one"):
        Propeller.from_cruise(60.0, 250.0, **kw)


# --------------------------------------------------------------------------------------
# Smoothness and derivatives.

P_ARGS = dict(J0=0.6, F0=0.3, eta_c=0.85, r=0.9, rho=1.1)


def _f(n=8):
    f = forces_fn(n)
    return lambda J0, F0, eta_c, r, v, omega, rho: jnp.stack(f(J0, F0, eta_c, r, v, omega, rho))


@pytest.mark.parametrize("wrt", ["v", "omega", "J0"])
def test_c1_across_lambda_one(wrt):
    """Value and first derivative continuous across lambda = 1, from one-sided differences."""
    # lambda = 1 exactly, by dyadic numbers (v = omega J0 = 96 without rounding)
    base = dict(P_ARGS, J0=0.375, v=96.0, omega=256.0)
    f = _f()
    order = ["J0", "F0", "eta_c", "r", "v", "omega", "rho"]

    def g(x):
        return f(*[x if k == wrt else base[k] for k in order])

    x1 = base[wrt]
    h = 1e-6 * x1
    f0, fp, fm = g(x1), g(x1 + h), g(x1 - h)
    right, left = (fp - f0) / h, (f0 - fm) / h
    assert np.all(np.abs(right) > 1e-3)  # both thrust and torque really vary here
    np.testing.assert_allclose(right, left, rtol=1e-4)
    d = 1e-12 * x1  # no jump: values just either side of the switch equal the value at it
    for side in (g(x1 + d), g(x1 - d)):
        np.testing.assert_allclose(side, f0, rtol=1e-9, atol=1e-9 * abs(float(f0[1])))
    # Exact derivatives on either side of the branch switch agree to O(distance).
    jac = jax.jacfwd(g)
    np.testing.assert_allclose(jac(x1 * (1 + 1e-10)), jac(x1 * (1 - 1e-10)), rtol=1e-7)
    assert float(f0[0]) == 0.0  # zero thrust at lambda = 1 ...
    assert float(f0[1]) > 0.0  # ... but not zero torque


EDGE_CASES = {
    "omega_zero_v_pos": dict(v=40.0, omega=0.0),
    "omega_zero_v_zero": dict(v=0.0, omega=0.0),
    "omega_zero_v_neg": dict(v=-10.0, omega=0.0),
    "omega_neg": dict(v=40.0, omega=-3.0),
    "v_zero": dict(v=0.0, omega=150.0),
    "v_neg": dict(v=-20.0, omega=150.0),
    "lambda_one": dict(v=0.375 * 256.0, omega=256.0, J0=0.375),
    "feathered": dict(v=60.0, omega=150.0, J0=100.0),
    "feathered_stopped": dict(v=60.0, omega=0.0, J0=100.0),
    "J0_beyond_design_range": dict(v=60.0, omega=150.0, J0=1e4),  # finite, just unusual
}


@pytest.mark.parametrize("case", sorted(EDGE_CASES))
def test_finite_values_and_gradients_at_edges(case):
    args = dict(P_ARGS, **EDGE_CASES[case])
    order = ["J0", "F0", "eta_c", "r", "v", "omega", "rho"]
    x = [jnp.asarray(args[k]) for k in order]
    val = _f()(*x)
    jac = jax.jacrev(_f(), argnums=tuple(range(7)))(*x)
    assert np.all(np.isfinite(val))
    assert all(np.all(np.isfinite(j)) for j in jac)
    jac_fwd = jax.jacfwd(_f(), argnums=tuple(range(7)))(*x)
    for a, b in zip(jac, jac_fwd, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_stopped_propeller_limit_is_continuous():
    """omega -> 0+ at v > 0 approaches the omega = 0 value (1/lambda -> 0 is a limit)."""
    order = ["J0", "F0", "eta_c", "r", "v", "omega", "rho"]
    args = dict(P_ARGS, v=40.0)
    f = _f()
    at0 = f(*[0.0 if k == "omega" else args[k] for k in order])
    near = f(*[1e-7 if k == "omega" else args[k] for k in order])
    np.testing.assert_allclose(near, at0, rtol=1e-9)
    assert float(at0[0]) < 0  # a stopped propeller in forward flight is pure drag


GRAD_POINTS = {
    "normal": dict(v=60.0, omega=200.0),  # lambda = 0.5
    "thrust_stall": dict(v=5.0, omega=200.0, J0=0.3),  # lambda = 0.083 < lambda_s = 0.25
    "windmilling": dict(v=240.0, omega=200.0),  # lambda = 2
    "deep_windmilling": dict(v=60.0, omega=2.0),
    "static_v_neg": dict(v=-15.0, omega=200.0),
    "feathered": dict(v=60.0, omega=150.0, J0=100.0),
    "n4_normal": dict(v=60.0, omega=200.0, n=4),
}


@pytest.mark.parametrize("case", sorted(GRAD_POINTS))
def test_check_grads_fwd_and_rev(case):
    args = dict(P_ARGS, **GRAD_POINTS[case])
    n = args.pop("n", 8)
    f = _f(n)
    order = ["J0", "F0", "eta_c", "r", "v", "omega", "rho"]
    x = tuple(jnp.asarray(args[k]) for k in order)
    check_grads(f, x, order=1, modes=("fwd", "rev"), eps=1e-6)


def test_grad_over_a_sweep_has_no_nan():
    rng = np.random.default_rng(7)
    pts = [jnp.asarray(a) for a in random_points(rng, 10_000)]
    f = forces_fn(8)

    def loss(*a):
        T, Q = f(*a)
        return T + 0.1 * Q

    grads = jax.jit(jax.vmap(jax.grad(loss, argnums=tuple(range(7)))))(*pts)
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g)))


# --------------------------------------------------------------------------------------
# Construction.

CRUISE = dict(v_cruise=60.0, omega_cruise=250.0, power_cruise=120e3, radius=0.9,
              density_cruise=1.0, inertia=2.0)


@pytest.mark.parametrize("field,value,message", [
    ("radius", -1.0, r"prop\.radius: must be > 0, got -1\.0"),
    ("radius", 0.0, r"prop\.radius: must be > 0"),
    ("v_cruise", 0.0, r"prop\.v_cruise: must be > 0"),
    ("omega_cruise", 0.0, r"prop\.omega_cruise: must be > 0"),
    ("power_cruise", -5.0, r"prop\.power_cruise: must be > 0"),
    ("eta_cruise", 0.0, r"prop\.eta_c: must be in \(0\.0, 1\.0\]"),
    ("eta_cruise", 1.2, r"prop\.eta_c: must be in \(0\.0, 1\.0\]"),
    ("axis_b", (1.0, 1.0, 0.0), r"prop\.axis_b: must be a unit vector"),
    ("axis_b", (1.0, 0.0), r"prop\.axis_b: expected shape \(3,\)"),
    ("inertia", 0.0, r"prop\.inertia: must be > 0"),
    ("spin", 0.5, r"prop\.spin: must be \+1 or -1"),
    ("density_cruise", float("nan"), r"prop\.density_cruise: must be finite"),
])
def test_bad_input_is_a_clear_input_error(field, value, message):
    with pytest.raises(InputError, match=message):
        Propeller.from_cruise(**dict(CRUISE, **{field: value}))


def test_stall_at_cruise_is_rejected():
    # J0 = 60 / (250 lambda_c) = 0.316 m; the bound is r / (4 (1 - lambda_c)) = 1.04 r.
    with pytest.raises(InputError, match=r"prop\.radius: thrust stall at cruise"):
        Propeller.from_cruise(**dict(CRUISE, radius=0.3))
    Propeller.from_cruise(**dict(CRUISE, radius=0.31))  # just inside the bound


def test_direct_construction_checks_names_and_stops():
    with pytest.raises(InputError, match=r"left\.J0: must be > 0"):
        Propeller(J0=-0.1, F0=1.0, radius=1.0, inertia=1.0, name="left")
    with pytest.raises(InputError, match=r"p\.J0_coarse: must satisfy"):
        Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, J0_fine=0.6, J0_coarse=0.4,
                  name="p")
    with pytest.raises(InputError, match=r"p\.omega_target: must be > 0 when governor"):
        Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, governor_gain=1.0, name="p")
    with pytest.raises(InputError, match=r"p\.n: must be an int"):
        Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, n=2.5, name="p")


def test_stack_and_vmap():
    a = Propeller.from_cruise(**CRUISE)
    b = Propeller.from_cruise(**dict(CRUISE, v_cruise=70.0, spin=-1.0,
                                     position_b=(0.0, 2.0, 0.0)))
    s = Propeller.stack([a, b])
    assert s.J0.shape == (2,) and s.position_b.shape == (2, 3) and s.n == 8
    T, Q = jax.vmap(propeller_forces, in_axes=(0, None, None, None))(s, 60.0, 250.0, 1.0)
    np.testing.assert_allclose(T[0], propeller_forces(a, 60.0, 250.0, 1.0)[0], rtol=1e-13)
    np.testing.assert_allclose(Q[1], propeller_forces(b, 60.0, 250.0, 1.0)[1], rtol=1e-13)
    with pytest.raises(InputError, match="exponent n"):
        Propeller.stack([a, Propeller.from_cruise(**dict(CRUISE, n=4))])


def test_constructor_traces_under_jit():
    """Built inside jit (tracer coefficients) the checks are skipped, the values flow."""

    @jax.jit
    def thrust(v):
        p = Propeller.from_cruise(v, 250.0, power_cruise=120e3, radius=0.9,
                                  density_cruise=1.0, inertia=2.0)
        return propeller_forces(p, v, 250.0, 1.0)[0]

    np.testing.assert_allclose(thrust(60.0), 0.85 * 120e3 / 60.0, rtol=1e-12)


# --------------------------------------------------------------------------------------
# YASim's law (docs/model.md, section 4.6, equations 4.11-4.13).


def ref_yasim_forces(J, F0, eta_c, r, v, omega, rho, C_max=math.inf, n=4):
    """Equations 4.11-4.13 written out literally, one scalar point (YASim's F / gamma)."""
    lam_c = (n + 1.0) ** (-1.0 / n)
    beta = 1.0 / (lam_c - lam_c ** (n + 1))
    q = 0.5 * rho * (v * v + (r * omega) ** 2) * F0
    lam = (max(v, 0.0) / max(omega, 0.001)) / J
    if lam == 1.0:
        lam = 0.9999
    C = min((1.0 - lam) / (1.0 - lam_c), C_max)
    thrust = q * C
    if lam > 1.0:
        tau1 = q * J / (n * eta_c * beta * (1.0 - lam_c))
        return thrust, tau1 * (1.0 - (lam - 1.0) / 0.2)
    return thrust, thrust / ((eta_c * beta / J) * (1.0 - lam**n))


def yasim_fn(n=4):
    base = Propeller(J0=1.0, F0=1.0, radius=1.0, inertia=1.0, law="yasim", n=n)

    def f(J, F0, eta_c, r, C_max, v, omega, rho):
        p = eqx.tree_at(lambda p: (p.J0, p.F0, p.eta_c, p.radius, p.C_max), base,
                        (J, F0, eta_c, r, C_max))
        return propeller_forces(p, v, omega, rho)

    return f


def test_yasim_law_matches_the_literal_equations():
    rng = np.random.default_rng(7)
    N = 2000
    J = np.exp(rng.uniform(np.log(0.05), np.log(3.0), N))
    F0 = np.exp(rng.uniform(np.log(0.01), np.log(2.0), N))
    eta, r = rng.uniform(0.5, 1.0, N), rng.uniform(0.2, 1.5, N)
    rho, omega = rng.uniform(0.3, 1.3, N), rng.uniform(10.0, 400.0, N)
    lam = np.exp(rng.uniform(np.log(1e-3), np.log(3.0), N))
    lam = np.where(np.abs(lam - 1) < 0.01, lam * 1.05, lam)
    v = lam * omega * J
    k = np.arange(N)
    v = np.where(k % 11 == 0, -rng.uniform(0, 50, N), v)
    omega = np.where(k % 17 == 0, 0.0, omega)  # below YASim's floor
    omega = np.where(k % 19 == 0, -rng.uniform(0, 5, N), omega)  # backwards: V^2 keeps it
    C_max = np.where(k % 3 == 0, rng.uniform(0.5, 2.5, N), np.inf)
    one = k % 29 == 0  # lambda = 1 exactly (dyadic): YASim's 0.9999
    omega, J, v = np.where(one, 256.0, omega), np.where(one, 0.375, J), np.where(one, 96.0, v)
    T, Q = jax.jit(jax.vmap(yasim_fn()))(*map(jnp.asarray, (J, F0, eta, r, C_max, v, omega,
                                                              rho)))
    for i in range(N):
        T_ref, Q_ref = ref_yasim_forces(J[i], F0[i], eta[i], r[i], v[i], omega[i], rho[i],
                                        C_max[i])
        s = 0.5 * rho[i] * (v[i] ** 2 + (r[i] * omega[i]) ** 2) * F0[i]
        assert abs(T[i] - T_ref) <= 1e-11 * max(abs(T_ref), s), (i, T[i], T_ref)
        assert abs(Q[i] - Q_ref) <= 1e-9 * max(abs(Q_ref), s * J[i]), (i, Q[i], Q_ref)


# prototype (YASim 2020.3's law, checked against the tools): a propeller calibrated at
# 60 m/s, 250 rad/s, density 1.0, 120 kW, radius 1 m (J_d = 0.35888370749309295 m,
# F0 = 0.05143721633888049 m^2), with and without the take-off cap of 150 kW at 270 rad/s
# (C_max = 1.0708634924782285): (v, omega, rho) -> (thrust N, torque N m) at J = J_d.
YASIM_POINTS = [
    ((0.0, 250.0, 1.225), (5944.22130900234, 1342.6946956805289),
     (2108.616890209825, 476.29934461210183)),
    ((-10.0, 200.0, 1.1), (3424.6478620746866, 773.5675170804),
     (1214.8387399465194, 274.41063302321385)),
    ((30.0, 250.0, 1.0), (3276.430122176143, 749.4559445513859),
     (1746.1069170847727, 399.4073305498453)),
    ((60.0, 250.0, 1.0), (1700.0, 480.00000000000006), None),
    ((80.0, 200.0, 0.9), (-371.4493121269609, 78.20894684867001), None),
    ((71.77674149861859, 200.0, 1.0), (0.35055397852509856, 197.989590214036), None),
    ((110.0, 200.0, 1.0), (-2154.0736916509986, -379.7865324874382), None),
    ((150.0, 100.0, 0.8), (-6418.423591944416, -1698.2687394319335), None),
    ((40.0, 0.0, 1.0), (-13845262.64843047, -3909243.6152503393), None),
    ((40.0, -3.0, 1.0), (-13923142.25082789, -3931233.1105861217), None),
    ((5.0, 300.0, 1.2), (7997.810856311658, 1806.5727376237544),
     (2975.2670386856153, 672.0634453361894)),
]


def test_yasim_law_matches_the_prototype():
    from flightjax._physics.propeller import takeoff_thrust_cap

    p = Propeller.from_cruise(60.0, 250.0, power_cruise=120e3, radius=1.0, density_cruise=1.0,
                              inertia=1.0, law="yasim")
    np.testing.assert_allclose([p.J0, p.F0], [0.35888370749309295, 0.05143721633888049],
                               rtol=1e-15)
    cap = takeoff_thrust_cap(p, 150e3, 270.0)
    np.testing.assert_allclose(cap, 1.0708634924782285, rtol=1e-14)
    capped = eqx.tree_at(lambda p: p.C_max, p, cap)
    for (v, w, rho), free, limited in YASIM_POINTS:
        np.testing.assert_allclose(propeller_forces(p, v, w, rho), free, rtol=1e-12)
        np.testing.assert_allclose(propeller_forces(capped, v, w, rho), limited or free,
                                   rtol=1e-12)
    # the cap's definition: the static torque at the take-off speed is P0 / omega0
    np.testing.assert_allclose(propeller_forces(capped, 0.0, 270.0, 1.225)[1], 150e3 / 270.0,
                               rtol=1e-13)


def test_yasim_law_at_lambda_one_and_the_windmill_point():
    f = yasim_fn()
    args = [jnp.asarray(x) for x in (0.375, 0.3, 0.85, 0.9, jnp.inf, 96.0, 256.0, 1.1)]
    T, Q = f(*args)
    lam_c, _ = efficiency_constants(4)
    q = 0.5 * 1.1 * (96.0**2 + (0.9 * 256.0) ** 2) * 0.3
    np.testing.assert_allclose(T, q * 1e-4 / (1 - lam_c), rtol=1e-9)  # YASim's 0.9999
    for jac in (jax.jacrev, jax.jacfwd):
        assert all(np.all(np.isfinite(np.asarray(g)))
                   for g in jac(lambda *a: jnp.stack(f(*a)), argnums=tuple(range(8)))(*args))
    # the torque is zero at lambda = 1.2 and continuous at lambda = 1
    args[5] = jnp.asarray(1.2 * 0.375 * 256.0)
    assert abs(float(f(*args)[1])) < 1e-9 * q
    lo, hi = (f(*args[:5], jnp.asarray(0.375 * 256.0 * s), *args[6:])[1]
              for s in (1 - 1e-9, 1 + 1e-9))
    np.testing.assert_allclose(lo, hi, rtol=1e-7)


@pytest.mark.parametrize("point", [
    dict(v=60.0, omega=200.0, C_max=jnp.inf),   # normal
    dict(v=5.0, omega=300.0, C_max=1.2),        # capped (take-off)
    dict(v=100.0, omega=200.0, C_max=jnp.inf),  # windmilling, lambda in (1, 1.2)
    dict(v=150.0, omega=100.0, C_max=2.0),      # beyond the windmill point
    dict(v=-15.0, omega=200.0, C_max=jnp.inf),  # inflow from behind
])
def test_yasim_law_check_grads(point):
    x = tuple(jnp.asarray(a) for a in (0.4, 0.3, 0.85, 0.9, point["C_max"], point["v"],
                                       point["omega"], 1.1))
    free = [i for i in range(8) if not (i == 4 and not np.isfinite(float(x[4])))]

    def f(*y):
        z = list(x)
        for i, yi in zip(free, y, strict=True):
            z[i] = yi
        return jnp.stack(yasim_fn()(*z))

    check_grads(f, tuple(x[i] for i in free), order=1, modes=("fwd", "rev"), eps=1e-6)


def test_the_note_law_is_unchanged_by_the_new_fields():
    """law="note" ignores gear, manual pitch and spin (the kernel's concern) and takes no
    cap: the forces are those of the note's law (the reference at the top)."""
    p = Propeller(J0=0.6, F0=0.3, radius=0.9, inertia=1.0, gear_ratio=0.5, spin=0.0)
    for v, w in [(60.0, 200.0), (5.0, 200.0), (240.0, 200.0), (40.0, 0.0)]:
        np.testing.assert_allclose(propeller_forces(p, v, w, 1.1),
                                   ref_forces(0.6, 0.3, 0.85, 0.9, 8, v, w, 1.1), rtol=1e-12)
    with pytest.raises(InputError, match="C_max"):
        Propeller(J0=0.6, F0=0.3, radius=0.9, inertia=1.0, C_max=1.5)
    # YASim's law has no thrust-stall check at cruise
    Propeller.from_cruise(**dict(CRUISE, radius=0.3), law="yasim")
