"""simulate: shapes, jit/vmap/grad, no retracing, validation."""

import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import flightjax as fj
from flightjax._rollout.rollout import rollout

from .helpers import principal_body

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


def test_shapes_and_initial_state_first():
    ac = principal_body()
    s0 = fj.State.create(omega_b=[0.1, 0.2, 0.3])
    traj = fj.simulate(ac, s0, 0.01, 7)
    assert traj.p_w.shape == (8, 3) and traj.q_wb.shape == (8, 4)
    assert traj.prop_omega.shape == (8, 0)
    np.testing.assert_array_equal(traj.omega_b[0], s0.omega_b)


def test_float32_by_default():
    code = (
        "import flightjax as fj, numpy as np;"
        "ac = fj.Aircraft.from_masses(np.ones(4), [[1,0,0],[-1,0,0],[0,1,0],[0,0,1]]);"
        "t = fj.simulate(ac, fj.State.create(omega_b=[0,1,0]), 0.01, 3);"
        "assert t.q_wb.dtype == np.float32 and ac.masses.dtype == np.float32, t.q_wb.dtype;"
        "print('ok')"
    )
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "ok"


def test_no_retrace_for_new_values():
    ac = principal_body()
    s0 = fj.State.create(omega_b=[0.1, 0.2, 0.3])
    fj.simulate(ac, s0, 0.01, 13)
    n = eqx.debug.get_num_traces(rollout)
    ac2 = principal_body((1.5, 2.0, 3.0))
    s1 = fj.State.create(omega_b=[1.0, -0.5, 0.3], v_w=[3.0, 0, 0])
    fj.simulate(ac2, s1, 0.02, 13, controls=fj.Controls(throttle=0.5))
    fj.simulate(ac, s1, 0.005, 13)
    assert eqx.debug.get_num_traces(rollout) == n
    fj.simulate(ac, s1, 0.005, 14)  # a new length is a new shape: one more trace
    assert eqx.debug.get_num_traces(rollout) == n + 1


def test_vmap_over_states_and_aircraft_matches_loop():
    ac = principal_body()
    rng = np.random.default_rng(0)
    w = jnp.asarray(rng.normal(size=(5, 3)))
    states = jax.vmap(lambda w: fj.State(jnp.zeros(3), jnp.zeros(3),
                                         jnp.array([1.0, 0, 0, 0]), w, jnp.zeros(0),
                                         jnp.zeros(0)))(w)
    batch = jax.vmap(lambda s: fj.simulate(ac, s, 0.01, 50))(states)
    for i in range(5):
        one = fj.simulate(ac, fj.State.create(omega_b=w[i]), 0.01, 50)
        np.testing.assert_allclose(batch.q_wb[i], one.q_wb, rtol=1e-13, atol=1e-14)
    # a batch of aircraft (different masses) with one state
    masses = jnp.asarray(rng.uniform(0.5, 2.0, size=(4, 6)))
    fleet = jax.vmap(lambda m: fj.Aircraft(masses=m, mass_positions_b=ac.mass_positions_b))(
        masses)
    s0 = fj.State.create(omega_b=[0.3, 1.0, 0.2])
    out = jax.jit(jax.vmap(lambda a: fj.simulate(a, s0, 0.01, 50)))(fleet)
    for i in range(4):
        one = fj.simulate(fj.Aircraft.from_masses(masses[i], ac.mass_positions_b), s0, 0.01, 50)
        np.testing.assert_allclose(out.omega_b[i], one.omega_b, rtol=1e-12, atol=1e-14)


def _one_step_of_a_rigid_body():
    ac = principal_body()
    s0 = fj.State.create(p_w=[0, 0, -100.0], v_w=[10.0, 1.0, -2.0], omega_b=[0.3, 1.0, -0.2])

    def f(masses, pos, omega, v):
        a = fj.Aircraft(masses=masses, mass_positions_b=pos)
        s = fj.State(s0.p_w, v, s0.q_wb, omega, s0.prop_omega, s0.prop_pitch)
        out = fj.simulate_step(a, s, 0.05)
        return out.q_wb, out.omega_b, out.p_w

    return jax.jit(f), (ac.masses, ac.mass_positions_b, s0.omega_b, s0.v_w)


def test_check_grads_one_step():
    """First derivatives in both modes against finite differences (masses, positions,
    rates, velocity: through the inertia tensor and its inverse)."""
    f, args = _one_step_of_a_rigid_body()
    check_grads(f, args, order=1, modes=("fwd", "rev"))


@pytest.mark.slow
def test_check_grads_one_step_second_order():
    """Second derivatives (forward over forward, reverse over reverse): the first-order
    check above is in the default run; the second order compiles six more programs."""
    f, args = _one_step_of_a_rigid_body()
    check_grads(f, args, order=2, modes=("fwd", "rev"))


def test_gradient_through_1000_steps_matches_central_difference():
    ac = principal_body()
    s0 = fj.State.create(omega_b=[0.1, 3.0, 0.1])

    def loss(m0, wx):
        masses = ac.masses.at[0].set(m0).at[1].set(m0)
        a = fj.Aircraft(masses=masses, mass_positions_b=ac.mass_positions_b)
        s = fj.State(s0.p_w, s0.v_w, s0.q_wb, s0.omega_b.at[0].set(wx), s0.prop_omega,
                     s0.prop_pitch)
        traj = fj.simulate(a, s, 2e-3, 1000)
        return jnp.sum(traj.q_wb[-1] * jnp.array([0.3, -1.0, 0.5, 2.0])) + traj.omega_b[-1, 2]

    g = jax.grad(loss, argnums=(0, 1))(1.0, 0.1)
    eps = 1e-6
    fd_m = (loss(1.0 + eps, 0.1) - loss(1.0 - eps, 0.1)) / (2 * eps)
    fd_w = (loss(1.0, 0.1 + eps) - loss(1.0, 0.1 - eps)) / (2 * eps)
    # central difference: truncation ~ eps^2 |f'''| and roundoff ~ 1e-16/eps ~ 1e-10
    np.testing.assert_allclose(g[0], fd_m, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(g[1], fd_w, rtol=1e-6, atol=1e-8)
    assert np.isfinite(g[0]) and np.isfinite(g[1])


@pytest.mark.parametrize("kwargs,match", [
    (dict(q_wb=[1.0, 0.1, 0, 0]), r"state.q_wb: must be a unit quaternion, got norm 1.00498"),
    (dict(p_w=[0, np.nan, 0]), r"state.p_w\[1\]: must be finite, got nan"),
    (dict(omega_b=[0, 0]), r"state.omega_b: expected shape \(3,\), got \(2,\)"),
])
def test_bad_state(kwargs, match):
    with pytest.raises(fj.InputError, match=match):
        fj.State.create(**kwargs)


def test_bad_simulate_inputs_raise_before_tracing():
    ac = principal_body()
    n = eqx.debug.get_num_traces(rollout)
    good = fj.State.create()
    bad_q = fj.State(good.p_w, good.v_w, jnp.array([0.9, 0.0, 0.0, 0.0]), good.omega_b,
                     good.prop_omega, good.prop_pitch)
    with pytest.raises(fj.InputError, match="state.q_wb: must be a unit quaternion"):
        fj.simulate(ac, bad_q, 0.01, 10)
    bad_prop = fj.State.create(prop_omega=[100.0])
    with pytest.raises(fj.InputError, match=r"state.prop_omega: expected shape \(0,\) "
                                            r"\(one entry per propeller"):
        fj.simulate(ac, bad_prop, 0.01, 10)
    with pytest.raises(fj.InputError, match="dt: must be > 0, got -0.01"):
        fj.simulate(ac, good, -0.01, 10)
    with pytest.raises(fj.InputError, match="n_steps: must be a positive integer"):
        fj.simulate(ac, good, 0.01, 0)
    with pytest.raises(fj.InputError, match=r"controls.throttle: expected shape \(10,\)"):
        fj.simulate(ac, good, 0.01, 10, controls=fj.Controls(throttle=jnp.ones(3)))
    with pytest.raises(fj.InputError, match=r"wind_w\[0\]: must be finite"):
        fj.simulate(ac, good, 0.01, 10, wind_w=[np.nan, 0, 0])
    with pytest.raises(fj.InputError, match=r"controls.elevator\[4\]: must be finite"):
        fj.simulate(ac, good, 0.01, 10, controls=fj.Controls(
            elevator=np.where(np.arange(10) == 4, np.nan, 0.0)))
    with pytest.raises(fj.InputError, match="controls: expected a Controls, got dict"):
        fj.simulate(ac, good, 0.01, 10, controls={"throttle": 1.0})
    assert eqx.debug.get_num_traces(rollout) == n


def test_host_and_device_inputs_give_one_program_and_the_same_rollout():
    """Concrete inputs stay NumPy arrays until the compiled program transfers them (no eager
    JAX operation per call): NumPy, Python and JAX inputs give the same rollout, from one
    compiled program, and a rollout inside ``jit`` (traced inputs) the same values."""
    ac = fj.load_aircraft(CONFIGS / "uav.toml").aircraft
    r = fj.trim(ac, 16.0, 100.0)
    n = 8
    elevator = np.asarray(r.controls.elevator) + 0.02 * np.sin(np.arange(n))
    ref = fj.simulate(ac, r.state, 0.01, n, controls=eqx.tree_at(
        lambda c: c.elevator, r.controls, jnp.asarray(elevator)), wind_w=jnp.ones(3))
    traces = eqx.debug.get_num_traces(rollout)
    host = fj.simulate(ac, jax.tree.map(np.asarray, r.state), np.asarray(0.01), n,
                       controls=eqx.tree_at(lambda c: c.elevator, r.controls, elevator),
                       wind_w=[1.0, 1.0, 1.0])
    assert eqx.debug.get_num_traces(rollout) == traces
    inside = jax.jit(lambda s, e, w: fj.simulate(
        ac, s, 0.01, n, controls=eqx.tree_at(lambda c: c.elevator, r.controls, e),
        wind_w=w))(r.state, jnp.asarray(elevator), jnp.ones(3))
    for k in ("p_w", "v_w", "q_wb", "omega_b", "prop_omega"):
        np.testing.assert_array_equal(getattr(host, k), getattr(ref, k))
        # a different program (the outer jit): equal to rounding, 8 steps of 10 ms
        np.testing.assert_allclose(getattr(inside, k), getattr(ref, k), rtol=1e-12,
                                   atol=1e-12 * float(np.abs(getattr(ref, k)).max() + 1))


def test_the_envelope_from_host_device_or_default_gives_one_program_and_one_status():
    """simulate_with_status's envelope (default, NumPy, JAX or traced leaves) goes to the
    compiled program as arguments: the same trajectory and status from one program, a
    changed limit without a new trace, and under ``jit`` the same values."""
    ac = fj.load_aircraft(CONFIGS / "uav.toml").aircraft
    r = fj.trim(ac, 16.0, 100.0)
    n = 8
    ref, st = fj.simulate_with_status(ac, r.state, 0.01, n, controls=r.controls)
    traces = eqx.debug.get_num_traces(rollout)
    for env in (fj.Envelope(), jax.tree.map(np.asarray, fj.Envelope()),
                fj.Envelope(max_airspeed=np.float32(200.0))):
        got, st2 = fj.simulate_with_status(ac, r.state, 0.01, n, controls=r.controls,
                                           envelope=env)
        jax.tree.map(np.testing.assert_array_equal, (got, st2), (ref, st))
    low = fj.Envelope(max_airspeed=10.0)  # the uav trims at 16 m/s: every step outside
    _, st3 = fj.simulate_with_status(ac, r.state, 0.01, n, controls=r.controls, envelope=low)
    assert eqx.debug.get_num_traces(rollout) == traces
    assert bool(st.envelope_ok) and not bool(st3.envelope_ok)
    assert int(st3.first_out_of_envelope_step) == 0 and int(st3.envelope_flags) == 1
    inside = jax.jit(lambda m: fj.simulate_with_status(
        ac, r.state, 0.01, n, controls=r.controls, envelope=fj.Envelope(max_airspeed=m))[1])(
        jnp.asarray(10.0))
    jax.tree.map(np.testing.assert_array_equal, inside, st3)


def test_derivatives_with_respect_to_every_input_in_both_modes():
    """simulate's derivatives (its custom JVP rule: the looped rollout's, only for the inputs
    that have a tangent) against finite differences in both modes, with respect to a
    coefficient scale, the initial state (attitude, rates, propeller speed), the step, a control
    series and a wind series at once; the primal under jvp equals the forward rollout to
    rounding (two programs: the stages written out and in a loop)."""
    ac = fj.load_aircraft(CONFIGS / "uav.toml").aircraft
    r = fj.trim(ac, 16.0, 100.0)
    n = 12
    elevator = r.controls.elevator + 0.05 * jnp.sin(jnp.arange(n) / 3.0)
    wind = jnp.stack([jnp.linspace(0.0, 2.0, n), jnp.zeros(n), 0.3 * jnp.ones(n)], axis=1)

    def run(k, v_w, omega_b, prop_omega, dt, elevator, wind):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, k * ac.surfaces.c0)
        s = eqx.tree_at(lambda s: (s.v_w, s.omega_b, s.prop_omega), r.state,
                        (v_w, omega_b, prop_omega))
        c = eqx.tree_at(lambda c: c.elevator, r.controls, elevator)
        t = fj.simulate(a, s, dt, n, controls=c, wind_w=wind)
        return jnp.concatenate([t.p_w[-1], t.v_w[-1], t.q_wb[-1], t.omega_b[-1],
                                t.prop_omega[-1]])

    args = (jnp.asarray(1.0), r.state.v_w, r.state.omega_b + 0.02, r.state.prop_omega,
            jnp.asarray(0.02), elevator, wind)
    check_grads(run, args, order=1, modes=("fwd", "rev"))
    tangents = jax.tree.map(jnp.ones_like, args)
    value, _ = jax.jvp(run, args, tangents)
    np.testing.assert_allclose(value, run(*args), rtol=1e-12, atol=1e-12)


def test_time_varying_controls_and_wind_accepted():
    ac = principal_body()
    n = 10
    traj = fj.simulate(ac, fj.State.create(), 0.01, n,
                       controls=fj.Controls(throttle=jnp.linspace(0, 1, n)),
                       wind_w=jnp.ones((n, 3)))
    assert traj.p_w.shape == (n + 1, 3)


def test_deprecated_names_warn_and_still_work():
    """The previous release's names, kept for one release: each warns and is the new one."""
    import warnings

    for old, new in (("step", "simulate_step"), ("loads", "aircraft_loads"),
                     ("loads_aircraft", "parse_aircraft"),
                     ("dumps_aircraft", "format_aircraft")):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert getattr(fj, old) is getattr(fj, new)
        assert any(issubclass(w.category, DeprecationWarning) and new in str(w.message)
                   for w in caught), old
    with pytest.raises(AttributeError):
        fj.no_such_name  # noqa: B018
