"""Runtime health: status per aircraft inside the compiled scan, held state after a
divergence, isolation within a batch (values and gradients), envelope, checked mode."""

import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._rollout.health import ENVELOPE_LIMITS
from flightjax._rollout.rollout import rollout

ROOT = pathlib.Path(__file__).resolve().parents[1]
N = 40


@pytest.fixture(scope="module")
def glider():
    """The glider trimmed in a steady glide (no propeller: the cheapest to compile)."""
    ac = fj.load_aircraft(ROOT / "configs" / "glider.toml").aircraft
    return ac, fj.trim(ac, airspeed=27.0, altitude=1000.0, climb_angle=None)


def _stack(*trees):
    return jax.tree.map(lambda *x: jnp.stack(x), *trees)


def _leaves_close(a, b):
    """Equal to rounding: 40 steps x 4 stages x ~10 roundings x eps 2.2e-16 ~ 1e-13 of
    each leaf's scale (a stable glide: no growth)."""
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        x, y = np.asarray(x), np.asarray(y)
        np.testing.assert_allclose(x, y, rtol=1e-12,
                                   atol=1e-12 * float(np.max(np.abs(y), initial=0.0)))
    return True


def test_healthy_flight_status_and_same_trajectory_as_simulate(glider):
    ac, r = glider
    traj, status = fj.simulate_with_status(ac, r.state, 0.01, N, r.controls)
    assert bool(status.finite) and bool(status.envelope_ok) and bool(status.ok)
    assert int(status.first_bad_step) == -1 and int(status.first_out_of_envelope_step) == -1
    assert int(status.envelope_flags) == 0
    assert status.first_bad_step.dtype == jnp.int32
    # another compiled program (it masks tangents and checks finiteness): equal to rounding
    assert _leaves_close(traj, fj.simulate(ac, r.state, 0.01, N, r.controls))


def test_diverging_aircraft_is_held_and_does_not_spoil_the_batch(glider):
    """dt = 0.5 s makes RK4 unstable: that aircraft leaves the envelope (body rate), then
    diverges; the others fly exactly as they would alone."""
    ac, r = glider
    dts = jnp.array([0.01, 0.5, 0.02])
    s0 = _seeded(r.state)
    trajs, status = jax.vmap(lambda d: fj.simulate_with_status(ac, s0, d, N,
                                                               r.controls))(dts)
    np.testing.assert_array_equal(status.finite, [True, False, True])
    k = int(status.first_bad_step[1])
    assert 1 < k < N
    assert 0 < int(status.first_out_of_envelope_step[1]) < k
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(trajs))
    held = jax.tree.map(lambda x: x[1], trajs)
    for leaf in jax.tree.leaves(held):
        np.testing.assert_array_equal(leaf[k:], np.broadcast_to(leaf[k - 1], leaf[k:].shape))
    for i in (0, 2):
        alone = fj.simulate(ac, s0, float(dts[i]), N, r.controls)
        for x, y in zip(jax.tree.leaves(jax.tree.map(lambda x, i=i: x[i], trajs)),
                        jax.tree.leaves(alone), strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
    assert float(jnp.mean(trajs.p_w[:, -1, 2])) == pytest.approx(
        float(jnp.mean(trajs.p_w[:, -1, 2])))  # a reduction over the batch is finite


def _seeded(state):
    """The trimmed state with a 1e-9 rad/s perturbation of the body rates: at dt = 0.5 s
    RK4 is unstable, and from an exact trim the growing mode would be seeded by rounding
    (which differs between CPUs: other limits are broken first); a perturbation ten million
    times the rounding makes the divergence the same everywhere (first non-finite state at
    step 8, the envelope left at step 7 on airspeed and body rate)."""
    return eqx.tree_at(lambda s: s.omega_b, state, state.omega_b + 1e-9)


def _fleet_losses(glider):
    ac, r = glider
    weights = jnp.array([1.0, 0.0, 1.0])

    def fleet(scale):
        return eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * scale)

    def loss_plain(scale, states):
        a = fleet(scale)
        tr = jax.vmap(lambda s: fj.simulate(a, s, 0.01, N, r.controls))(states)
        return jnp.sum(weights * tr.p_w[:, -1, 2])

    @jax.jit
    def loss_status(scale, states):
        a = fleet(scale)
        tr, st = jax.vmap(lambda s: fj.simulate_with_status(a, s, 0.01, N, r.controls))(
            states)
        return jnp.sum(weights * tr.p_w[:, -1, 2])

    bad = eqx.tree_at(lambda s: s.v_w, r.state, jnp.array([1e100, 0.0, 0.0]))
    with_bad = _stack(r.state, bad, r.state)  # the middle one diverges at once
    healthy = _stack(r.state, r.state, r.state)  # same shapes: one compilation
    return loss_plain, loss_status, with_bad, healthy


def test_gradient_through_a_batch_with_a_diverged_aircraft(glider):
    """A shared coefficient's gradient with a diverged member (weight 0) in the batch is
    exactly the gradient without it (with plain simulate even the value is NaN)."""
    loss_plain, loss_status, with_bad, healthy = _fleet_losses(glider)
    assert np.isnan(float(jax.jit(loss_plain)(1.0, with_bad)))  # plain simulate: 0 * nan
    value, grad = jax.value_and_grad(loss_status)(1.0, with_bad)
    want_value, want_grad = jax.value_and_grad(loss_status)(1.0, healthy)
    assert np.isfinite(float(want_grad)) and float(want_grad) != 0.0
    assert float(value) == float(want_value)
    assert float(grad) == pytest.approx(float(want_grad), rel=1e-12)


def _held_case(glider):
    ac, r = glider

    def traj(v0):
        s = eqx.tree_at(lambda s: s.v_w, _seeded(r.state), v0)
        tr, st = fj.simulate_with_status(ac, s, 0.5, N, r.controls)  # RK4 unstable
        return tr.p_w[:, 2], st.first_bad_step

    k = int(traj(r.state.v_w)[1])
    assert 6 < k < N  # leaves an early part to compare the modes on
    return (lambda v: traj(v)[0]), r.state.v_w, k


@pytest.mark.slow
def test_both_modes_through_a_divergence(glider):
    """d(altitude)/d(initial velocity) through the divergence, jacrev and jacfwd (the
    custom_jvp step): finite, after the divergence that of the last finite state, and the
    two modes equal before the blow-up (where the trajectory is still well conditioned)."""
    f, v0, k = _held_case(glider)
    jf, jr = jax.jacfwd(f)(v0), jax.jacrev(f)(v0)  # (N + 1, 3) each
    for jac in (jf, jr):
        assert np.all(np.isfinite(np.asarray(jac)))
        np.testing.assert_array_equal(jac[k:], np.broadcast_to(jac[k - 1], jac[k:].shape))
    assert np.any(np.asarray(jr[k - 1]) != 0.0)
    early = slice(0, k - 4)  # the lateral column grows from rounding: absolute tolerance
    np.testing.assert_allclose(jf[early], jr[early], rtol=1e-6,
                               atol=1e-6 * float(np.abs(jr[early]).max()))


def test_envelope_exit_is_reported_with_the_limit_and_no_recompile(glider):
    ac, r = glider
    dive = fj.Controls(elevator=-1.0)
    _, st = fj.simulate_with_status(ac, r.state, 0.05, N, dive,
                                    envelope=fj.Envelope(max_airspeed=28.0))
    n_traces = eqx.debug.get_num_traces(rollout)
    assert bool(st.finite) and not bool(st.envelope_ok)
    k = int(st.first_out_of_envelope_step)
    assert k > 0 and int(st.envelope_flags) == 1  # airspeed only
    _, st2 = fj.simulate_with_status(ac, r.state, 0.05, N, dive,
                                     envelope=fj.Envelope(max_airspeed=1000.0))
    assert bool(st2.envelope_ok)
    high = eqx.tree_at(lambda s: s.p_w, r.state, jnp.array([0.0, 0.0, -25000.0]))
    _, st3 = fj.simulate_with_status(ac, high, 0.05, N, dive)
    assert eqx.debug.get_num_traces(rollout) == n_traces  # limits are traced leaves
    assert int(st3.first_out_of_envelope_step) == 0
    assert ENVELOPE_LIMITS[int(st3.envelope_flags).bit_length() - 1] == "altitude"


def test_checked_mode_names_the_step_and_the_aircraft(glider):
    ac, r = glider
    traj = fj.simulate_checked(ac, r.state, 0.01, N, r.controls)
    assert traj.p_w.shape == (N + 1, 3)
    with pytest.raises(fj.SimulationError, match=r"^the rollout failed:\n  aircraft: left "
                       r"the valid envelope at step \d+ \(t = [0-9.]+ s\) \([a-z, ]*body "
                       r"rate[a-z, ]* beyond its limit\); diverged at step \d+ "
                       r"\(t = [0-9.]+ s\)"):
        fj.simulate_checked(ac, _seeded(r.state), 0.5, N, r.controls)
    fleet = jax.vmap(lambda m: eqx.tree_at(lambda a: a.masses, ac, ac.masses * m))(
        jnp.array([1.0, 1.0, 0.01, 1.0]))  # the light one diverges
    with pytest.raises(fj.SimulationError, match=r"1 of 4 aircraft failed:\n  aircraft 2: "
                       r".*diverged at step \d+") as e:
        fj.simulate_checked(fleet, r.state, 0.01, N, r.controls,
                            in_axes=(0, None, None, None, None))
    assert e.value.indices == [(2,)]
    assert np.all(np.isfinite(np.asarray(e.value.trajectory.p_w)))
    # after your own vmap: check_status
    _, status = jax.vmap(lambda a: fj.simulate_with_status(a, r.state, 0.01, N,
                                                           r.controls))(fleet)
    with pytest.raises(fj.SimulationError, match="aircraft 2: "):
        fj.check_status(status, 0.01)
    fj.check_status(jax.tree.map(lambda x: x[:2], status))  # the healthy ones pass
    with pytest.raises(fj.InputError, match="cannot raise"):
        jax.jit(lambda s: fj.simulate_checked(ac, s, 0.01, 3, r.controls))(r.state)


def test_flight_status_of_a_fitted_aircraft_against_its_data(glider):
    """One status per recorded flight; a bad aircraft is named by flight, step and time."""
    ac, r = glider
    traj = fj.simulate(ac, r.state, 0.05, N, r.controls)
    data = fj.FlightData(t=np.arange(N + 1) * 0.05, p_w=traj.p_w, v_w=traj.v_w,
                         q_wb=traj.q_wb, omega_b=traj.omega_b,
                         **{k: np.full(N + 1, float(getattr(r.controls, k))) for k in
                            ("throttle", "elevator", "aileron", "rudder", "flaps")})
    status = fj.flight_status(ac, [data, data])
    assert status.finite.shape == (2,) and bool(np.all(status.ok))
    light = eqx.tree_at(lambda a: a.masses, ac, ac.masses * 0.01)
    with pytest.raises(fj.SimulationError, match=r"2 of 2 flights failed:\n  flight 0: .*"
                       r"diverged at step \d+ \(t = [0-9.]+ s\)"):
        fj.check_status(fj.flight_status(light, [data, data]), 0.05, label="flight")
