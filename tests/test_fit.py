"""Parameter identification: selection by pattern, synthetic twins, identifiability,
gradients of the loss, bad data and diverging fits."""

import dataclasses
import pathlib
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import flightjax as fj
from flightjax import manoeuvres as mn
from flightjax._identification.fit import IdentifiabilityWarning, fit, make_problem
from flightjax._identification.parameters import Param, ParameterSpace, coefficient_names
from flightjax._identification.twin import SENSOR_NOISE, synthetic_flight

ROOT = pathlib.Path(__file__).resolve().parents[1]
SELECT = ["wing*.c0", "wing*.cz", "wing*.stall_peak", "prop.J0"]
OFF = np.log([1.3, 0.7, 1.3, 0.7])  # a start 30 % off the truth
# weights = the twin's sensor noise, so the fit's variance estimate should come out ~1
WEIGHTS = {k: v for k, v in SENSOR_NOISE.items()} | {"omega_dot_b": 0.05}


@pytest.fixture(scope="module")
def c172():
    cfg = fj.load_aircraft(ROOT / "configs" / "c172.toml")
    return cfg.aircraft, fj.trim(cfg.aircraft, 50.0, 1000.0)


def _manoeuvre(stall: bool):
    m = (mn.input_3211("elevator", 0.1, 1.0, 0.7) + mn.doublet("aileron", 0.2, 7.0, 2.0)
         + mn.doublet("rudder", 0.2, 10.0, 2.0) + mn.throttle_step(-0.2, 13.0))
    if stall:  # idle, then a slow pull through the stall (wing alpha ~17 deg)
        m = m + mn.throttle_step(-0.5, 17.0) + mn.ramp("elevator", 0.12, 18.0, 6.0)
    return m


def test_parameter_space_names_patterns_and_transforms(c172):
    ac, _ = c172
    names = coefficient_names(ac)
    assert "wing[0].right.c0" in names and "prop.J0" in names
    assert "htail[1].left.stall_peak[1]" in names and "engine.mass" in names
    sp = ParameterSpace(ac, ["wing*.c0", Param("prop.J0"), Param("fin*.cz", shared=False)])
    assert sp.names[:2] == ["wing*.c0", "prop.J0"] and sp.names[2] == "fin[0].cz"
    assert len(sp.members[0]) == 12  # 6 segments x 2 halves
    back = sp.apply(sp.initial())
    for a, b in zip(jax.tree.leaves(ac), jax.tree.leaves(back), strict=True):
        np.testing.assert_array_equal(a, b)
    theta = jnp.zeros(sp.size).at[0].set(jnp.log(2.0)).at[1].set(-50.0)
    moved = sp.apply(theta)
    seg = np.array([i for i, n in enumerate(ac.surface_names) if n.startswith("wing[")])
    np.testing.assert_allclose(moved.surfaces.c0[seg], 2 * ac.surfaces.c0[seg], rtol=1e-14)
    assert float(moved.propellers.J0[0]) > 0  # log space keeps it positive
    others = np.array([i for i in range(ac.n_surfaces) if i not in seg])
    np.testing.assert_array_equal(moved.surfaces.c0[others], ac.surfaces.c0[others])
    hub = ParameterSpace(ac, ["prop.position_b[2]"])  # the thrust line, an offset in m
    assert hub.transforms == ["offset"]
    moved_hub = hub.apply(jnp.array([0.25]))
    np.testing.assert_allclose(moved_hub.propellers.position_b[0],
                               ac.propellers.position_b[0] + jnp.array([0.0, 0.0, 0.25]),
                               rtol=0, atol=1e-15)
    eta = ParameterSpace(ac, ["prop.eta_c"]).apply(jnp.array([30.0]))
    assert 0 < float(eta.propellers.eta_c[0]) < 1  # logit keeps it in (0, 1)
    bounded = ParameterSpace(ac, [Param("prop.J0", bounds=(0.3, 0.33))])
    assert bounded.values(bounded.clip(jnp.array([1.0])))[0] == pytest.approx(0.33)
    with pytest.raises(fj.InputError, match="selects no coefficient"):
        ParameterSpace(ac, ["wings*.c0"])
    with pytest.raises(fj.InputError, match="selected twice"):
        ParameterSpace(ac, ["wing*.c0", "wing[0].right.c0"])
    with pytest.raises(fj.InputError, match="at least one"):
        ParameterSpace(ac, [])


def test_dihedral_is_a_fitted_angle_turning_both_halves_in_mirror_image(c172):
    ac, r = c172
    names = coefficient_names(ac)
    assert "wing[0].right.dihedral" in names and "wing[3].left.dihedral" in names
    assert not any(n.startswith(("fin", "fuselage")) and n.endswith(".dihedral")
                   for n in names)  # on the centreline: none
    sp = ParameterSpace(ac, ["wing*.dihedral"])
    assert sp.transforms == ["offset"] and len(sp.members[0]) == 12
    assert np.degrees(sp.nominal_values[0]) == pytest.approx(1.7, abs=1e-9)  # the config's
    back = sp.apply(sp.initial())
    np.testing.assert_allclose(back.surfaces.axes_b, ac.surfaces.axes_b, atol=1e-15)
    theta = jnp.array([np.radians(3.0)])
    moved = sp.apply(theta)
    assert np.degrees(sp.values(theta)[0]) == pytest.approx(4.7, abs=1e-9)
    R = np.asarray(moved.surfaces.axes_b)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.broadcast_to(
        np.eye(3), R.shape), atol=1e-14)  # still rotations
    seg = [i for i, n in enumerate(ac.surface_names) if n.startswith("wing[")]
    right = [i for i in seg if ac.surface_names[i].endswith("right")]
    left = [ac.surface_names.index(ac.surface_names[i].replace("right", "left")) for i in right]
    mirror = np.diag([1.0, -1.0, 1.0])  # y -> -y: the two halves stay mirror images
    for i, j in zip(right, left, strict=True):  # the normals ("up", -z) tilt inboard
        np.testing.assert_allclose(R[j][:, 2], mirror @ R[i][:, 2], atol=1e-14)
        assert R[i][1, 2] < 0 < R[j][1, 2]
    others = [i for i in range(ac.n_surfaces) if i not in seg]
    np.testing.assert_array_equal(R[others], np.asarray(ac.surfaces.axes_b)[others])

    # the physics: more dihedral, more rolling moment against a sideslip from the right
    # (L_v < 0); its derivative with respect to the angle agrees in both modes
    @jax.jit
    def roll_accel(t):  # dp/dt in a sideslip of 2 m/s
        s = r.state
        side = s.v_w + jnp.array([0.0, 2.0, 0.0])
        st = fj.State.create(s.p_w, side, s.q_wb, s.omega_b, s.prop_omega, s.prop_pitch)
        a = sp.apply(t)
        return fj.state_derivative(a, a.mass_properties(), st, r.controls,
                                   jnp.zeros(3)).omega_b[0]

    assert roll_accel(theta) < roll_accel(jnp.zeros(1)) < 0
    fwd = jax.jacfwd(roll_accel)(theta)
    rev = jax.jacrev(roll_accel)(theta)
    fd = (roll_accel(theta + 1e-6) - roll_accel(theta - 1e-6)) / 2e-6
    assert np.all(np.isfinite(fwd)) and float(fwd[0]) < 0
    np.testing.assert_allclose(fwd, rev, rtol=1e-10)
    np.testing.assert_allclose(fwd, fd, rtol=1e-6)


@pytest.fixture(scope="module")
def stall_data(c172):
    ac, r = c172
    return synthetic_flight(ac, r.state, r.controls, _manoeuvre(True), 26.0, 0.02,
                            key=jax.random.PRNGKey(1))


def test_output_error_gradient_matches_finite_difference(c172, stall_data):
    ac, _ = c172
    short = stall_data.crop(0.0, 4.0)
    pb = make_problem(ac, short, SELECT, weights=WEIGHTS)
    loc = pb.initial_locals()

    def loss(theta):
        return 0.5 * jnp.sum(pb.residuals(theta, loc, pb.arrays) ** 2)

    theta = jnp.asarray(OFF) * 0.1
    g = jax.jit(jax.grad(loss))(theta)
    f = jax.jit(loss)
    eps = 1e-6
    for i in range(4):
        e = jnp.zeros(4).at[i].set(eps)
        fd = (f(theta + e) - f(theta - e)) / (2 * eps)
        np.testing.assert_allclose(g[i], fd, rtol=1e-5)


def test_normal_equations_take_the_horizontal_offsets_columns_exactly(c172, stall_data):
    """normal_equations computes the Jacobian of the horizontal position offsets from the
    translation invariance of the dynamics, not by forward mode: the result must equal
    the full jacfwd's (float64 rounding of sums over ~10^3 products: 1e-9 of the largest
    entry is far above it, and a wrong column would be off by its own size).

    The problem has a steady start and a prior, the residuals of theta alone that the
    normal equations add as a block of their own: their loss and gradient must also be
    those of the full residual vector's ``value_and_grad`` (1e-12, 1e-9: sums of ~10^4
    terms; a missing block is off by its own size)."""
    from flightjax._identification.problem import normal_equations
    from flightjax._solvers.levenberg_marquardt import residuals_and_jacobian

    ac, _ = c172
    sel = [*SELECT[:3], Param("prop.J0", prior=(0.3, 0.05))]
    pb = make_problem(ac, stall_data.crop(0.0, 4.0), sel,
                      weights=WEIGHTS | {"accel_b": 0.01}, segment_seconds=1.0,
                      steady_start=True)
    rng = np.random.default_rng(0)
    loc = jnp.asarray(0.01 * rng.normal(size=(pb.n_segments, pb.n_local)))  # m, m/s, rad
    theta = jnp.asarray(OFF) * 0.1
    got = jax.jit(lambda th, lo: normal_equations(pb, th, lo, pb.arrays))(theta, loc)

    def full(th, lo):
        def one(l, a):
            r, (Jg, Jl) = residuals_and_jacobian(pb.segment_residuals, th, l, a,
                                                 argnums=(0, 1))
            return Jg.T @ Jg, Jg.T @ r, Jg.T @ Jl, Jl.T @ Jl, Jl.T @ r

        segments = {k: v for k, v in pb.arrays.items() if k != "steady"}
        Hgg, gg, Hgl, Hll, gl = jax.vmap(one)(lo, segments)
        pr, pJ = residuals_and_jacobian(pb.global_residuals, th, pb.arrays["steady"])
        return Hgg.sum(0) + pJ.T @ pJ, gg.sum(0) + pJ.T @ pr, Hgl, Hll, gl

    want = jax.jit(full)(theta, loc)
    assert pb.n_segments == 4
    for name, a, b in zip(("Hgg", "gg", "Hgl", "Hll", "gl"), got[1:], want, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * np.max(np.abs(b)), err_msg=name)

    def loss(th):
        return 0.5 * jnp.sum(pb.residuals(th, loc, pb.arrays) ** 2)

    value, grad = jax.jit(jax.value_and_grad(loss))(theta)
    np.testing.assert_allclose(0.5 * np.sum(np.asarray(got[0]) ** 2), value, rtol=1e-12)
    np.testing.assert_allclose(got[2], grad, rtol=1e-9, atol=1e-9 * np.max(np.abs(grad)))
    steady_only = pb.global_residuals(theta, pb.arrays["steady"])
    assert steady_only.shape == (6 + 1,) and float(jnp.sum(steady_only[:6] ** 2)) > 1.0


@pytest.mark.slow
def test_twin_output_error_recovers_truth_within_three_standard_errors(c172, stall_data):
    ac, _ = c172
    a, alpha, _ = stall_data.air_data()
    assert np.degrees(np.max(np.asarray(alpha))) > 15  # the flight reaches the stall
    res = fit(ac, stall_data, SELECT, theta0=OFF, weights=WEIGHTS)
    assert res.status == "converged", res.message
    truth = res.initial  # the config's values are the truth; the fit started 30 % off
    z = (res.values - truth) / res.std_errors
    assert np.all(np.abs(z) < 3), (res.table(), z)
    assert np.all(res.identifiable) and not res.warnings
    assert res.loss_history[-1] < 1e-2 * res.loss_history[0]
    # with weights equal to the noise, the normalised loss is ~ 1/2
    assert 0.3 < res.loss_history[-1] < 0.7
    refit = fj.parse_aircraft(fj.format_aircraft(res.aircraft)).aircraft  # saves and loads
    np.testing.assert_array_equal(refit.surfaces.c0, res.aircraft.surfaces.c0)


@pytest.mark.slow
def test_twin_equation_error_recovers_truth_within_three_standard_errors(c172, stall_data):
    ac, _ = c172
    res = fit(ac, stall_data, SELECT, method="equation_error", theta0=OFF, weights=WEIGHTS)
    assert res.status == "converged", res.message
    z = (res.values - res.initial) / res.std_errors
    assert np.all(np.abs(z) < 3), (res.table(), z)


@pytest.mark.slow
def test_cruise_only_flight_says_stall_parameters_are_not_identifiable(c172):
    ac, r = c172
    cruise = synthetic_flight(ac, r.state, r.controls, _manoeuvre(False), 16.0, 0.02,
                              key=jax.random.PRNGKey(2))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        res = fit(ac, cruise, SELECT, theta0=OFF, weights=WEIGHTS, unidentifiable="report")
    said = [str(w.message) for w in caught if w.category is IdentifiabilityWarning]
    assert any("wing*.stall_peak is not identifiable" in m for m in said), said
    assert list(res.warnings) == said
    i = res.names.index("wing*.stall_peak")
    assert not res.identifiable[i]
    # cz and the stall peak trade off before the stall: only their product is seen
    j = res.names.index("wing*.cz")
    assert res.correlation[i, j] < -0.99
    prod = res.values[i] * res.values[j] / (res.initial[i] * res.initial[j])
    assert prod == pytest.approx(1.0, abs=0.02)
    assert not res.fixed  # "report" leaves them free

    # the default holds one of the pair at its prior (here the truth); the other is then
    # determined, and the product is fitted as before
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        held = fit(ac, cruise, SELECT, theta0=OFF, weights=WEIGHTS)
    assert len(held.fixed) == 1 and held.fixed[0] in ("wing*.cz", "wing*.stall_peak")
    k = held.names.index(held.fixed[0])
    other = j if k == i else i
    assert held.theta[k] == 0.0 and held.values[k] == held.initial[k]
    assert held.identifiable[other] and not held.identifiable[k]
    assert np.all(held.identifiable[[n not in held.fixed for n in held.names]])
    assert held.values[other] == pytest.approx(held.initial[other], rel=0.02)
    assert "held at their prior" in held.message and "(not identifiable: held" in held.table()
    assert any("held at its prior value" in str(w.message) for w in caught)


def test_a_hold_that_costs_the_fit_is_undone(c172, stall_data, tmp_path):
    """unidentifiable="fix-if-free", with a threshold no standard error meets: every
    parameter is a candidate for a hold. The fuselage's control gain (a zero Jacobian
    column) is held, since its hold leaves the loss as it was; holding the wing's c0 or
    cz at the start's value (20 % off the truth) raises the loss, so each hold is undone
    and the parameter kept free, at the value it had before (the same fit as without
    those holds, bit for bit: the point is restored). A fit checkpointed in the refit of
    an undone hold resumes bit for bit."""
    truth, _ = c172
    ac = eqx.tree_at(lambda a: (a.surfaces.c0, a.surfaces.cz), truth,
                     (truth.surfaces.c0 * 1.2, truth.surfaces.cz * 0.8))
    short = stall_data.crop(0.0, 4.0)
    sel = ["wing*.c0", "wing*.cz", "fuselage.control_gain[0]"]
    kw = dict(method="equation_error", weights=WEIGHTS, steps=20, iterations_per_call=2,
              unidentifiable="fix-if-free")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        res = fit(ac, short, sel, identifiability_threshold=1e-12, **kw)
    assert res.fixed == ("fuselage.control_gain[0]",)
    assert sorted(res.kept) == ["wing*.c0", "wing*.cz"]
    assert "kept free, holding them at their prior cost the fit" in res.message
    assert "(not identifiable alone: kept" in res.table()
    assert sum("kept free: holding it at its prior raised the loss" in str(w.message)
               for w in caught) == 2
    # the same point as the fit whose only hold is the control gain's; the default "fix"
    # holds all three (every standard error is above the threshold)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        one = fit(ac, short, sel, **kw)
        every = fit(ac, short, sel, identifiability_threshold=1e-12,
                    **{**kw, "unidentifiable": "fix"})
    assert one.fixed == ("fuselage.control_gain[0]",) and not one.kept
    assert len(every.fixed) == 2 and not every.kept  # the last free one is never held
    np.testing.assert_array_equal(res.theta, one.theta)
    # its loss evaluated by the loss program (another compiled program than the solver's)
    assert res.loss_history[-1] == pytest.approx(one.loss_history[-1], rel=1e-12)
    np.testing.assert_allclose(res.values[:2] / res.initial[:2], [1 / 1.2, 1 / 0.8],
                               rtol=0.01)  # the truth recovered

    from flightjax._identification.checkpoint import FitCheckpointer

    ck = FitCheckpointer(tmp_path / "fit.npz", "problem", every=2)
    n_first = len(one.loss_history)  # then the refit of the first hold to be undone

    class Stop(Exception):
        pass

    def stop(state):
        ck(state)
        if len(state["history"]) > n_first + 1:
            raise Stop

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        with pytest.raises(Stop):
            fit(ac, short, sel, identifiability_threshold=1e-12, checkpoint=stop, **kw)
        state = ck.load()
        assert n_first < len(state["history"]) < len(res.loss_history)
        resumed = fit(ac, short, sel, identifiability_threshold=1e-12, resume=state, **kw)
    assert resumed.loss_history == res.loss_history and resumed.kept == res.kept
    np.testing.assert_array_equal(resumed.theta, res.theta)


def test_bad_data_is_a_clear_error(c172, stall_data):
    ac, _ = c172
    no_controls = stall_data.replace(throttle=None)
    with pytest.raises(fj.InputError, match="missing controls throttle"):
        make_problem(ac, no_controls, SELECT)
    with pytest.raises(fj.InputError, match=r"data\[0\].prop_omega"):
        make_problem(ac, stall_data.replace(prop_omega=None), SELECT)
    with pytest.raises(fj.InputError, match="shorter than one segment"):
        make_problem(ac, stall_data.crop(0.0, 1.0), SELECT, segment_seconds=2.0)
    with pytest.raises(fj.InputError, match="method"):
        make_problem(ac, stall_data, SELECT, method="magic")
    with pytest.raises(fj.InputError, match=r"weights.v_w: must be a positive number"):
        make_problem(ac, stall_data, SELECT, weights={"v_w": -1.0})
    with pytest.raises(fj.InputError, match=r"weights.accel: not a channel; .*accel_b"):
        make_problem(ac, stall_data, SELECT, weights={"accel": 0.01})  # a typo, not ignored
    with pytest.raises(fj.InputError, match="non-monotonic|strictly increasing|must be"):
        t = np.asarray(stall_data.t).copy()
        t[5] = t[3]
        stall_data.replace(t=t)


def test_a_parameter_the_data_cannot_see_is_held_at_its_prior(c172, stall_data):
    """fuselage.control_gain[0] is 0 (the fuselage is tied to no control): its scale factor
    changes nothing, its Jacobian column is zero. "report" flags it; the default holds it
    at the starting aircraft's value and fits the rest."""
    ac, _ = c172
    short = stall_data.crop(0.0, 4.0)
    sel = ["wing*.c0", "fuselage.control_gain[0]"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        res = fit(ac, short, sel, method="equation_error", theta0=np.log([1.2, 3.0]),
                  weights=WEIGHTS)
    assert res.fixed == ("fuselage.control_gain[0]",)
    assert res.at_bound == () and "bound" not in res.table()  # unbounded, and one held
    assert res.theta[1] == 0.0 and res.identifiable.tolist() == [True, False]
    assert res.values[0] == pytest.approx(res.initial[0], rel=0.01)  # c0 recovered
    assert np.isnan(res.correlation[1, 0]) and res.correlation[0, 0] == pytest.approx(1.0)
    assert [str(w.message) for w in caught] == list(res.warnings)
    assert "held at its prior value" in res.warnings[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        flagged = fit(ac, short, sel, method="equation_error", theta0=np.log([1.2, 3.0]),
                      weights=WEIGHTS, unidentifiable="report")
    assert not flagged.fixed and not flagged.identifiable[1]
    assert flagged.theta[1] == pytest.approx(np.log(3.0))  # untouched, not fitted
    with pytest.raises(fj.InputError,
                       match="unidentifiable: must be 'fix', 'fix-if-free' or 'report'"):
        fit(ac, short, sel, method="equation_error", unidentifiable="drop")


def test_bounds_hold_inside_the_iteration(c172, stall_data):
    """A bound below the truth: the fit ends on it, and no iteration raises the loss (the
    candidates are projected before they are evaluated, not clipped afterwards)."""
    ac, _ = c172
    short = stall_data.crop(0.0, 4.0)
    v = float(ParameterSpace(ac, ["wing*.c0"]).values(np.zeros(1))[0])
    res = fit(ac, short, [Param("wing*.c0", bounds=(1.1 * v, 2.0 * v))], method="equation_error",
              theta0=np.log([1.5]), weights=WEIGHTS, steps=15, iterations_per_call=3)
    assert res.values[0] == pytest.approx(1.1 * v, rel=1e-12)
    assert all(b <= a for a, b in zip(res.loss_history, res.loss_history[1:]))
    assert "steps limit" in res.message or res.status == "converged"
    # said so: the standard error from the curvature is not that of a free parameter
    assert res.at_bound == (("wing*.c0", "lower"),)
    assert "on a bound: wing*.c0 (lower)" in res.message
    assert "(on its lower bound)" in res.table()
    gain = ParameterSpace(ac, ["htail*.control_gain[0]"]).values(np.zeros(1))[0]
    assert gain < 0  # a scale factor keeps the sign: bounds of the other sign are an error
    with pytest.raises(fj.InputError, match="do not include a positive multiple"):
        ParameterSpace(ac, [Param("htail*.control_gain[0]", bounds=(0.1, 1.0))]).theta_bounds()


def test_offsets_stay_where_the_config_loads(c172, tmp_path):
    """An offset-fitted coefficient with a valid range (engine friction >= 0, idle fraction
    < 1, slipstream >= 0) is bounded by it, for every member of a shared group; bounds
    that reach outside it are refused; the clipped aircraft saves and loads again."""
    ac, _ = c172
    sp = ParameterSpace(ac, ["prop.engine.friction", "prop.engine.idle_fraction",
                             "htail*.slipstream"])
    theta = sp.clip(jnp.array([-5.0, 3.0, -2.0]))
    vals = sp.values(theta)
    assert vals[0] == 0.0 and 1 - 1e-8 < vals[1] < 1.0 and vals[2] == 0.0
    moved = sp.apply(theta)
    assert np.all(np.asarray(moved.surfaces.slipstream) >= 0)
    fj.save_aircraft(moved, tmp_path / "clipped.toml")
    back = fj.load_aircraft(tmp_path / "clipped.toml").aircraft
    assert float(back.engines.friction[0]) == 0.0
    # a negative idle fraction (a steeper throttle law, docs/model.md 4.6) is inside
    low = ParameterSpace(ac, [Param("prop.engine.idle_fraction", bounds=(-1.5, 0.5))])
    assert low.values(low.clip(jnp.array([-9.0])))[0] == pytest.approx(-1.5, abs=1e-12)
    with pytest.raises(fj.InputError, match=r"reach outside .*\[0, inf\]"):
        ParameterSpace(ac, [Param("prop.engine.friction", bounds=(-1.0, 2.0))]).theta_bounds()


def test_the_prior_value_of_each_transform(c172):
    from flightjax._identification.fit import _prior_theta

    ac, _ = c172
    sp = ParameterSpace(ac, ["wing*.c0", "prop.eta_c", "wing*.cz0", "fin*.cz"])
    c0, eta, cz0, _ = sp.values(np.zeros(sp.size))
    sp = ParameterSpace(ac, [Param("wing*.c0", prior=(1.1 * c0, 1.0)),
                             Param("prop.eta_c", prior=(0.5, 0.1)),
                             Param("wing*.cz0", prior=(cz0 + 0.25, 1.0)), "fin*.cz"])
    th = np.asarray(_prior_theta(sp))
    np.testing.assert_allclose(sp.values(th), [1.1 * c0, 0.5, cz0 + 0.25,
                                               sp.values(np.zeros(4))[3]], rtol=1e-12)
    assert th[3] == 0.0  # no prior: the starting aircraft's value


def test_diverging_fit_stops_and_keeps_the_best(c172, stall_data):
    ac, _ = c172
    short = stall_data.crop(0.0, 4.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        res = fit(ac, short, ["wing*.c0"], method="equation_error", optimizer=optax.sgd(1e6),
                  steps=20, iterations_per_call=2, weights=WEIGHTS)
    assert res.status == "diverged" and "keeping the best" in res.message
    assert np.all(np.isfinite(res.theta))
    assert res.loss_history[-1] <= res.loss_history[0]
    assert eqx.tree_equal(jax.tree.structure(res.aircraft), jax.tree.structure(ac))


@pytest.mark.slow
def test_standard_errors_agree_with_scatter_over_20_noise_seeds(c172):
    """20 noise realisations of the same twin flight, fitted at once (vmap over the data):
    the spread of the estimates matches the reported standard errors within 1.5x."""
    from flightjax._identification.fit import covariance, lm_solve

    ac, r = c172
    flights = [synthetic_flight(ac, r.state, r.controls, _manoeuvre(True), 26.0, 0.02,
                                key=jax.random.PRNGKey(100 + k)) for k in range(20)]
    problems = [make_problem(ac, f, SELECT, weights=WEIGHTS) for f in flights]
    pb = problems[0]
    arrays = jax.tree.map(lambda *x: jnp.stack(x), *[p.arrays for p in problems])
    solve = jax.jit(jax.vmap(lambda arr: lm_solve(pb, jnp.asarray(OFF), pb.initial_locals(),
                                                  arr, 12)))
    theta, _, _, losses, info = solve(arrays)
    theta = np.asarray(theta)
    assert np.all(np.abs(np.diff(np.asarray(losses)[:, -2:], axis=1)) <
                  1e-8 * np.asarray(losses)[:, -1:])  # every seed converged
    se = np.array([np.sqrt(np.diag(covariance(pb, **jax.tree.map(lambda x, k=k: x[k], info))))
                   for k in range(20)])
    scatter = theta.std(axis=0, ddof=1)
    ratio = scatter / se.mean(axis=0)
    print("scatter / reported standard error:", dict(zip(SELECT, np.round(ratio, 3),
                                                         strict=True)))
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), ratio
    # and the estimates are unbiased: the mean is within 3 standard errors of the mean
    assert np.all(np.abs(theta.mean(axis=0)) < 3 * scatter / np.sqrt(20))


@pytest.mark.slow
def test_sixty_second_flight_at_120_hz_fits_in_bounded_memory(c172):
    """7200 steps: the fit's memory is bounded by the segment length (forward-mode
    Jacobians per segment), not by the flight's length."""
    import resource

    ac, r = c172
    data = synthetic_flight(ac, r.state, r.controls, _manoeuvre(False), 60.0, 1 / 120,
                            key=jax.random.PRNGKey(5))
    assert data.n_samples == 7201
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        res = fit(ac, data, ["wing*.c0", "prop.J0"], theta0=OFF[[0, 3]], steps=5,
                  weights=WEIGHTS)
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"peak RSS of the test process: {peak_gb:.2f} GB")
    assert peak_gb < 8.0
    assert res.loss_history[-1] < 0.1 * res.loss_history[0]
    np.testing.assert_allclose(res.values, res.initial, rtol=0.01)


def test_output_error_problem_for_an_aircraft_without_propellers():
    """Regression: segmenting zero propeller columns used to raise ZeroDivisionError."""
    cfg = fj.load_aircraft(ROOT / "configs" / "glider.toml")
    r = fj.trim(cfg.aircraft, 27.0, 1000.0, None)
    d = synthetic_flight(cfg.aircraft, r.state, r.controls,
                         mn.doublet("elevator", 0.1, 0.5, 1.0), 4.0, 0.02)
    pb = make_problem(cfg.aircraft, d, ["wing*.c0"])
    assert pb.n_segments == 2 and pb.n_local == 12


def test_yasim_drag_terms_are_fitted_on_a_native_config(c172):
    """``wing*.induced`` and ``wing*.cx`` (docs/model.md, section 3.8) on the note's law:
    selecting them turns the extended law on, which at their neutral values gives the same
    loads to rounding; ``induced`` removes the normal force's drag and keeps the lift."""
    ac, _ = c172
    assert not ac.surfaces.extended
    names = coefficient_names(ac)
    assert "wing[0].right.induced" in names and "fin[0].cx" in names
    sp = ParameterSpace(ac, ["wing*.induced", "wing*.cx"])
    assert sp.transforms == ["offset", "log"] and sp.aircraft.surfaces.extended
    lo, hi = sp.theta_bounds()
    assert lo[0] == 0.0 and hi[0] == np.inf  # a share removed: >= 0
    mp = ac.mass_properties()
    alpha = np.radians(5.0)
    state = fj.State.create(p_w=(0.0, 0.0, -1000.0), v_w=(50 * np.cos(alpha), 0.0,
                                                          50 * np.sin(alpha)),
                            prop_omega=np.full(ac.n_propellers, 240.0))
    c = fj.Controls(throttle=0.5)

    def drag_lift(aircraft):
        f = np.asarray(fj.aircraft_loads(aircraft, mp, state, c, jnp.zeros(3)).force_b)
        return (-(f[0] * np.cos(alpha) + f[2] * np.sin(alpha)),
                -f[2] * np.cos(alpha) + f[0] * np.sin(alpha))

    d0, l0 = drag_lift(ac)
    d1, l1 = drag_lift(sp.apply(sp.initial()))
    assert d1 == pytest.approx(d0, rel=1e-12) and l1 == pytest.approx(l0, rel=1e-12)
    d2, l2 = drag_lift(sp.apply(jnp.array([0.5, 0.0])))
    assert l2 == pytest.approx(l0, rel=1e-9)  # removed along the flow: the lift stays
    assert d2 < d0 - 100.0  # N: half the wings' normal-force drag at 5 deg is gone


def _glider_with_thrust(thruster_thrust=120.0, jet_thrust=80.0):
    """The glider config with a thruster and a jet (both on the throttle) added."""
    ac = fj.load_aircraft(ROOT / "configs" / "glider.toml").aircraft
    return dataclasses.replace(
        ac, thrusters=fj.Thruster.stack([fj.Thruster(thruster_thrust,
                                                     position_b=(1.0, 0.0, 0.1))]),
        thruster_names=("motor",), jets=fj.Jet.stack([fj.Jet(jet_thrust,
                                                            position_b=(0.5, 0.0, -0.1))]),
        jet_names=("jet",)).checked()


def test_thrusters_and_jets_are_fitted_coefficients():
    """A thruster's and a jet's thrust and point of action have names, scale and move, and
    a fit recovers a thruster's thrust from a noise-free twin flight."""
    ac = _glider_with_thrust()
    names = coefficient_names(ac)
    for n in ("motor.thrust", "motor.position_b[2]", "jet.thrust", "jet.afterburner",
              "jet.exhaust_speed", "jet.position_b[0]"):
        assert n in names
    sp = ParameterSpace(ac, ["motor.thrust", "jet.position_b[2]", "jet.exhaust_speed"])
    assert sp.transforms == ["log", "offset", "log"]
    moved = sp.apply(jnp.array([jnp.log(1.5), 0.2, jnp.log(0.5)]))
    np.testing.assert_allclose(moved.thrusters.thrust, [180.0], rtol=1e-14)
    np.testing.assert_allclose(moved.jets.position_b[0], [0.5, 0.0, 0.1], atol=1e-15)
    np.testing.assert_allclose(moved.jets.exhaust_speed, [400.0], rtol=1e-14)
    np.testing.assert_array_equal(moved.jets.thrust, ac.jets.thrust)
    truth = _glider_with_thrust(thruster_thrust=150.0)
    r = fj.trim(ac, 27.0, 1000.0, None)
    controls = eqx.tree_at(lambda c: c.throttle, r.controls, jnp.asarray(0.6))
    d = synthetic_flight(truth, r.state, controls, mn.doublet("elevator", 0.1, 0.5, 1.0),
                         4.0, 0.02, noise={})
    # noise-free data: the loss reaches its rounding floor (~1e-28) by about the 5th
    # iteration, where the relative stall test cannot hold (the predicted decrease is the
    # floor itself), so the fit runs every step it is given: 10, twice what it needs
    res = fit(ac, d, ["motor.thrust"], steps=10)
    # the truth is the minimum; 1e-3 is far above the solver's tolerance and far below
    # the 25 % the fit starts from
    assert res.values[0] == pytest.approx(150.0, rel=1e-3)


@pytest.mark.slow  # the suite's time (three fits); a fit's correctness: the tests above
def test_a_second_fit_of_the_same_model_reuses_the_compiled_solver(c172, stall_data):
    """Fits of one model (aircraft by value, selection, method, dt, weights) to other data
    of the same length run the programs compiled for the first; anything that changes the
    model makes new ones, so a changed aircraft is never fitted with a stale program."""
    from flightjax._identification.fit import lm_solve
    from flightjax._identification.problem import _RESIDUAL_FUNCTIONS

    ac, r = c172
    d1, d2 = stall_data.crop(0.0, 4.0), stall_data.crop(4.0, 8.0)
    d2 = d2.replace(t=d2.t - d2.t[0])
    sel = ["wing*.c0", "wing*.cz"]
    first = fit(ac, d1, sel, steps=5, weights=WEIGHTS)
    traces = eqx.debug.get_num_traces(lm_solve)
    again = fit(ac, d2, sel, steps=5, weights=WEIGHTS)
    assert eqx.debug.get_num_traces(lm_solve) == traces  # no retrace, no recompile
    # the same as building everything afresh (same program, so bit for bit)
    _RESIDUAL_FUNCTIONS.clear()
    fresh = fit(ac, d2, sel, steps=5, weights=WEIGHTS)
    assert eqx.debug.get_num_traces(lm_solve) > traces
    np.testing.assert_array_equal(again.theta, fresh.theta)
    assert again.loss_history == fresh.loss_history
    assert not np.array_equal(again.theta, first.theta)  # other data: another result
    # an aircraft changed by value is another model: its own start and its own result
    other = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * 1.1)
    moved = fit(other, d2, sel, steps=5, weights=WEIGHTS)
    np.testing.assert_allclose(moved.initial[0], 1.1 * again.initial[0], rtol=1e-12)
    assert moved.loss_history[0] != again.loss_history[0]
    # and so is another weighting
    reweighted = fit(ac, d2, sel, steps=5, weights={**WEIGHTS, "p_w": 2.0})
    assert reweighted.loss_history[0] != again.loss_history[0]


def test_fits_report_convergence_where_the_loss_and_step_stop_changing(c172):
    """Convergence is recognised after every iteration, well before the step limit.

    - optax: an Adam whose updates are scaled to exactly zero from its k-th on: the
      parameters and the loss stop changing there, so iteration k + 1 evaluates iteration
      k's point again, bit for bit (the same program on the same values), and the fit
      says converged there (by construction, not by rounding).
    - Levenberg-Marquardt: equation error on the wing's cz0, in which the residuals are
      linear (the force has ``cz0 |u|^2``), from a noise-free twin: the damped Gauss-Newton
      steps shrink by ``lam`` each, the fit converges within a few iterations of the 40
      allowed, and the result is the linear least-squares solution.
    """
    ac, r = c172
    data = synthetic_flight(ac, r.state, r.controls, _manoeuvre(False), 6.0, 0.02, noise={})
    schedule = optax.piecewise_constant_schedule(1.0, {7: 0.0})
    k = next(i for i in range(100) if float(schedule(i)) == 0.0)  # the first zero update
    stops = optax.chain(optax.adam(1e-2), optax.scale_by_schedule(schedule))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        adam = fit(ac, data, ["wing*.c0"], method="equation_error", optimizer=stops,
                   theta0=np.log([1.1]), steps=200, iterations_per_call=4)
    assert adam.status == "converged", adam.message
    # iteration k + 1 evaluates the point of iteration k again: history[0..k+1]
    assert len(adam.loss_history) == k + 2, (k, adam.loss_history)
    assert adam.loss_history[-1] == adam.loss_history[-2]
    assert adam.loss_history[-1] < adam.loss_history[0]

    sel = ["wing*.cz0"]
    pb = make_problem(ac, data, sel, method="equation_error")
    theta0 = jnp.array([0.05])
    lm = fit(ac, data, sel, method="equation_error", theta0=theta0, steps=40, iterations_per_call=3)
    assert lm.status == "converged", lm.message
    assert len(lm.loss_history) - 1 <= 8, lm.loss_history
    # linear residuals: one undamped Gauss-Newton step from anywhere is the solution
    res = jax.jit(lambda th: pb.residuals(th, pb.initial_locals(), pb.arrays))
    J = jax.jit(jax.jacfwd(res))(theta0)
    theta_star = theta0 - jnp.linalg.lstsq(J, res(theta0))[0]
    np.testing.assert_allclose(lm.theta, theta_star, rtol=0, atol=1e-9)


@pytest.mark.slow
def test_a_fit_to_several_conditions_predicts_a_held_out_one(c172):
    """Two training flights at 46 and 60 m/s, a held-out flight at 53 m/s with another
    manoeuvre (synthetic twins, sensor noise). The fitted model's held-out prediction
    error stays within three standard deviations (from the fit's covariance, propagated
    through the prediction's Jacobian over the horizon) of the error of the truth itself,
    which is what the noise in the measured initial state leaves; the start was far
    outside that."""
    from flightjax._identification.prediction import prediction_error

    truth, _ = c172
    sel = ["wing*.c0", "htail*.cz", "prop.J0"]
    off = np.log([1.25, 0.8, 1.1])
    flights = []
    for i, (v, h, m) in enumerate([
            (46.0, 800.0, mn.input_3211("elevator", 0.1, 0.5, 0.6) + mn.throttle_step(0.2, 5.0)),
            (60.0, 1400.0, mn.doublet("elevator", -0.1, 0.5, 1.0) + mn.throttle_step(-0.2, 4.0)),
            (53.0, 1100.0, mn.doublet("elevator", 0.1, 1.0, 1.5) + mn.throttle_step(0.15, 6.0))]):
        r = fj.trim(truth, v, h)
        flights.append(synthetic_flight(truth, r.state, r.controls, m, 8.0, 0.02,
                                        key=jax.random.PRNGKey(20 + i)))
    train, held = flights[:2], flights[2]
    space = ParameterSpace(truth, sel)
    start = space.apply(jnp.asarray(off))
    res = fit(start, train, sel, weights=WEIGHTS, steps=40)
    assert np.all(res.identifiable) and not res.fixed, res.table()
    e_truth = prediction_error(truth, held)
    e_fit = prediction_error(res.aircraft, held)
    e_start = prediction_error(start, held)

    # the 1-sigma spread of the prediction from the parameters' covariance: jacfwd of the
    # predicted channels with respect to theta (of the fitted model), times the covariance
    s0, ctrl, n = held.initial_state(), held.controls(), held.n_samples - 1
    fitted = ParameterSpace(res.aircraft, sel)

    def predicted(theta):
        traj = fj.simulate(fitted.apply(theta), s0, 0.02, n, controls=ctrl)
        e = jax.vmap(fj.rotations.quat_to_euler)(traj.q_wb)
        return jnp.stack([jnp.linalg.norm(traj.v_w, axis=-1), -traj.p_w[:, 2],
                          jnp.degrees(e[:, 1]), jnp.degrees(e[:, 0])], axis=-1)[1:]

    J = jax.jacfwd(predicted)(jnp.zeros(3))  # (n, 4, 3)
    se = res.std_errors / np.abs(res.values)  # theta's standard errors (log scale)
    sigma = np.sqrt(np.mean(np.einsum("nci,i,nci->nc", J, se**2, J), axis=0))  # (4,)
    for c, k in enumerate(("airspeed", "altitude", "pitch", "roll")):
        bound = getattr(e_truth, k) + 3 * sigma[c] + 1e-9
        assert getattr(e_fit, k) <= bound, (k, getattr(e_fit, k), getattr(e_truth, k), sigma)
    for k in ("airspeed", "altitude", "pitch"):  # the wrong start is well outside
        assert getattr(e_start, k) > 3 * (getattr(e_truth, k) + 3 * sigma[
            ("airspeed", "altitude", "pitch").index(k)]), k


def _first_sample(flight):
    """A flight's first state and controls, as simulate takes them."""
    s0 = flight.initial_state()
    c = flight.controls(1)
    return s0, jax.tree.map(lambda x: x[0] if jnp.ndim(x) else x, c)


def test_steady_start_residuals_are_the_body_accelerations_at_each_first_sample(c172,
                                                                                 stall_data):
    """``steady_start=True`` adds six residuals per flight: the rate of change of the
    body-axis velocity and of the body rates at the flight's first sample, over
    ``accel_b`` and ``omega_dot_b``. Checked against finite differences of a rollout from
    that state (independent of the formula ``R^T dv_w/dt - omega_b x v_b``), on a flight
    that starts mid-manoeuvre (rates ~0.1 rad/s, so the rotation term counts) and one
    that starts at the model's own trim, where they vanish to trim's tolerance (1e-10)."""
    ac, r = c172
    trimmed = synthetic_flight(ac, r.state, r.controls, _manoeuvre(False), 2.0, 0.02,
                               noise={})
    turning = stall_data.crop(1.6, 3.6)
    flights = [turning, trimmed]
    sig = {"accel_b": 0.3, "omega_dot_b": 0.02}
    kw = dict(weights=WEIGHTS | sig, segment_seconds=1.0)
    plain = make_problem(ac, flights, SELECT, **kw)
    steady = make_problem(ac, flights, SELECT, steady_start=True, **kw)
    assert steady.n_residuals == plain.n_residuals + 6 * len(flights)
    theta = jnp.asarray(OFF) * 0.1
    residuals = jax.jit(steady.residuals)
    r_all = residuals(theta, steady.initial_locals(), steady.arrays)
    got = np.asarray(r_all[-12:]).reshape(2, 6) * np.array([sig["accel_b"]] * 3
                                                           + [sig["omega_dot_b"]] * 3)

    moved = steady.space.apply(theta)
    h = 1e-4  # s: one-sided second-order differences, truncation ~h^2 |d3x/dt3| << 1e-6
    for k, f in enumerate(flights):
        s0, c0 = _first_sample(f)
        traj = fj.simulate(moved, s0, h, 2, controls=c0)
        R = jax.vmap(fj.rotations.quat_to_matrix)(traj.q_wb)
        v_b = np.einsum("nji,nj->ni", np.asarray(R), np.asarray(traj.v_w))
        w_b = np.asarray(traj.omega_b)
        fd = np.concatenate([(-3 * v_b[0] + 4 * v_b[1] - v_b[2]) / (2 * h),
                             (-3 * w_b[0] + 4 * w_b[1] - w_b[2]) / (2 * h)])
        np.testing.assert_allclose(got[k], fd, rtol=0, atol=1e-6, err_msg=f"flight {k}")
    assert np.max(np.abs(got[0, 3:])) > 0.05  # the manoeuvring start is far from steady

    at_truth = residuals(jnp.zeros(4), steady.initial_locals(), steady.arrays)[-6:]
    accel = np.asarray(at_truth) * np.array([sig["accel_b"]] * 3 + [sig["omega_dot_b"]] * 3)
    np.testing.assert_allclose(accel, 0.0, atol=1e-9)
    with pytest.raises(fj.InputError, match="steady_start: must be True or False"):
        make_problem(ac, flights, SELECT, steady_start="first")


@pytest.mark.slow  # the suite's time (a fit's compile); its parts: the residuals' test above
# and test_normal_equations_take_the_horizontal_offsets_columns_exactly
def test_steady_start_balances_the_fitted_model_at_the_recorded_trim(c172):
    """A model that cannot match the data (its fuselage has twice the truth's drag area, not
    fitted) is fitted by output error to a noise-free flight that starts at the truth's
    trim, with ``steady_start`` and the accelerations weighted at 1e-5: the propeller's
    thrust coefficient and the wing's and the tail's incidence (three unknowns for the
    three accelerations of straight flight that the symmetric ones cannot reach) balance
    the model at the recorded trim. The output error still pulls at the balance (it fits
    the flight with the wrong drag); measured, that pull leaves ~5e-4 at a weight of 1e-4
    (scaling with the weight: ~5e-6 here), against 0.16 m/s^2 unbalanced at the start and
    after the same fit without steady starts."""
    truth, r = c172
    data = synthetic_flight(truth, r.state, r.controls, _manoeuvre(False), 2.0, 0.02,
                            noise={})
    i = [k for k, n in enumerate(truth.surface_names) if n.startswith("fuselage")]
    draggy = eqx.tree_at(lambda a: a.surfaces.c0, truth,
                         jnp.asarray(truth.surfaces.c0).at[np.asarray(i)].multiply(2.0))
    s0, c0 = _first_sample(data)

    def first_accelerations(aircraft):  # du/dt, dw/dt (m/s^2), dq/dt (rad/s^2)
        d = fj.state_derivative(aircraft, aircraft.mass_properties(), s0, c0, jnp.zeros(3))
        a_b = fj.rotations.quat_to_matrix(s0.q_wb).T @ d.v_w
        return np.abs(np.concatenate([np.asarray(a_b)[[0, 2]], np.asarray(d.omega_b)[[1]]]))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IdentifiabilityWarning)
        res = fit(draggy, data, ["wing*.cz0", "htail*.cz0", "prop.F0"], segment_seconds=1.0,
                  weights=WEIGHTS | {"accel_b": 1e-5, "omega_dot_b": 1e-5}, steps=30,
                  steady_start=True, unidentifiable="report")
    assert first_accelerations(draggy)[0] > 0.1  # the extra drag
    balanced = first_accelerations(res.aircraft)
    assert np.all(balanced < 1e-4), (balanced, res.message)
