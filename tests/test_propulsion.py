"""Aircraft-level propulsion loads and the constant-speed governor."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from flightjax._physics.engine import PistonEngine, engine_torque
from flightjax._physics.governor import effective_J0, pitch_rate
from flightjax._physics.propeller import Propeller, propeller_forces
from flightjax._physics.propulsion import propulsion_loads

CRUISE = dict(v_cruise=60.0, omega_cruise=250.0, power_cruise=120e3, radius=0.9,
              density_cruise=1.0, inertia=2.0)
RHO = 1.0
#: Sea-level power such that full throttle at RHO = 1.0 gives 150 kW (Gagg-Ferrar).
_S = RHO / 1.225
P_SL = 150e3 / (_S - (1 - _S) / 7.55)


def one(**kw):
    return Propeller.stack([Propeller.from_cruise(**dict(CRUISE, **kw))])


def engines(k=1):
    return PistonEngine.stack([PistonEngine(P_SL)] * k)


def loads(props, engs, omega, pitch, v_air=(-60.0, 0.0, 0.0), omega_b=(0.0, 0.0, 0.0),
          cg=(0.0, 0.0, 0.0), throttle=0.8, target=0.0, feather=0.0):
    return propulsion_loads(props, engs, jnp.asarray(omega), jnp.asarray(pitch),
                            jnp.asarray(v_air), jnp.asarray(omega_b), jnp.asarray(cg), RHO,
                            throttle, target, feather)


def test_single_propeller_loads_by_hand():
    pos = np.array([1.5, 0.4, -0.2])
    axis = np.array([np.cos(0.05), 0.0, -np.sin(0.05)])  # tilted up a little
    p = Propeller.from_cruise(**CRUISE, position_b=pos, axis_b=axis, spin=-1.0)
    cg = np.array([0.3, 0.0, 0.1])
    omega_b = np.array([0.1, -0.2, 0.3])
    v_air = np.array([-55.0, 3.0, 4.0])
    L = loads(Propeller.stack([p]), engines(), [240.0], [0.0], v_air, omega_b, cg)
    r = pos - cg
    v_axial = -np.dot(v_air - np.cross(omega_b, r), axis)
    T, Q = propeller_forces(p, v_axial, 240.0, RHO)
    Qe = engine_torque(PistonEngine(P_SL), 0.8, 240.0, RHO)
    np.testing.assert_allclose(L.force_b, T * axis, rtol=1e-14)
    np.testing.assert_allclose(L.torque_b, np.cross(r, T * axis) + Qe * axis, rtol=1e-13)
    np.testing.assert_allclose(L.h_b, -2.0 * 240.0 * axis, rtol=1e-14)
    np.testing.assert_allclose(L.prop_omega_dot, [(Qe - Q) / 2.0], rtol=1e-13)
    np.testing.assert_allclose(L.prop_pitch_dot, [0.0])  # fixed pitch


def test_counter_rotating_pair_cancels_yaw_roll_and_momentum():
    left = Propeller.from_cruise(**CRUISE, position_b=(0.5, -2.0, 0.0), spin=1.0)
    right = Propeller.from_cruise(**CRUISE, position_b=(0.5, 2.0, 0.0), spin=-1.0)
    L = loads(Propeller.stack([left, right]), engines(2), [240.0, 240.0], [0.0, 0.0],
              throttle=jnp.array([0.8, 0.8]))
    np.testing.assert_allclose(L.h_b, 0.0, atol=1e-12)
    np.testing.assert_allclose(L.torque_b, 0.0, atol=1e-9)
    assert float(L.force_b[0]) > 0
    # The right propeller slower (less thrust): the left one yaws the nose right, which is
    # positive yaw about z down.
    L2 = loads(Propeller.stack([left, right]), engines(2), [240.0, 120.0], [0.0, 0.0],
               throttle=jnp.array([0.8, 0.8]))
    assert float(L2.torque_b[2]) > 0.0


def test_no_propellers():
    L = loads(None, None, jnp.zeros(0), jnp.zeros(0))
    assert L.force_b.shape == (3,) and L.prop_omega_dot.shape == (0,)
    np.testing.assert_array_equal(L.torque_b, 0.0)


def test_effective_J0_stops_feather_and_gradient():
    p = Propeller.from_cruise(**CRUISE, J0_fine=0.2, J0_coarse=0.6, governor_gain=2.0)
    J0 = float(p.J0)
    np.testing.assert_allclose(effective_J0(p, 0.1, 0.0), J0 * np.exp(0.1), rtol=1e-14)
    assert float(effective_J0(p, -3.0, 0.0)) == pytest.approx(0.2)
    assert float(effective_J0(p, 3.0, 0.0)) == pytest.approx(0.6)
    assert float(effective_J0(p, 0.0, 1.0)) == pytest.approx(100.0)
    # the geometric feather blend (4.7), on a stop and off it
    np.testing.assert_allclose(effective_J0(p, 0.1, 0.3),
                               (J0 * np.exp(0.1)) ** 0.7 * 100.0 ** 0.3, rtol=1e-14)
    np.testing.assert_allclose(effective_J0(p, 3.0, 0.3), 0.6 ** 0.7 * 100.0 ** 0.3,
                               rtol=1e-14)
    manual = Propeller.from_cruise(**CRUISE, manual_pitch=1.0)
    np.testing.assert_allclose(effective_J0(manual, 0.7, 0.0, 0.25),
                               float(manual.J0) * 2.0 ** (2.0 - 4.0 * 0.25), rtol=1e-14)
    assert float(jax.grad(lambda s: effective_J0(p, s, 0.0))(3.0)) == 0.0  # against a stop
    g = eqx.filter_grad(lambda p: effective_J0(p, 0.1, 0.0))(p)
    np.testing.assert_allclose(g.J0, np.exp(0.1), rtol=1e-14)  # gradients reach J0
    g = jax.grad(lambda f: effective_J0(p, 0.1, f))(0.5)
    assert np.isfinite(float(g)) and float(g) > 0  # smooth feather command


def test_pitch_rate_sign_target_and_anti_windup():
    p = Propeller.from_cruise(**CRUISE, J0_fine=0.2, J0_coarse=0.6, governor_gain=2.0)
    assert float(pitch_rate(p, 260.0, 0.0, 0.0, 0.0)) == pytest.approx(2.0 * 10 / 250)
    assert float(pitch_rate(p, 260.0, 0.0, 300.0, 0.0)) < 0  # control target overrides
    assert float(pitch_rate(p, 100.0, -3.0, 0.0, 0.0)) == 0.0  # on the fine stop
    assert float(pitch_rate(p, 400.0, -3.0, 0.0, 0.0)) > 0  # leaves it at once
    assert float(pitch_rate(p, 400.0, 3.0, 0.0, 0.0)) == 0.0  # on the coarse stop
    assert float(pitch_rate(p, 260.0, 0.0, 0.0, 1.0)) == 0.0  # feathered: held
    fixed = Propeller.from_cruise(**CRUISE)
    assert float(pitch_rate(fixed, 400.0, 0.0, 0.0, 0.0)) == 0.0


def rollout(props, throttle, dt=0.01, target=0.0, feather=0.0, omega0=250.0):
    """RK4 on (prop_omega, prop_pitch) at constant airspeed; throttle (n_steps,)."""
    n = props.J0.shape[0]
    engs = engines(n)

    def rhs(y, thr):
        L = loads(props, engs, y[:n], y[n:], throttle=thr, target=target, feather=feather)
        return jnp.concatenate([L.prop_omega_dot, L.prop_pitch_dot])

    def step(y, thr):
        k1 = rhs(y, thr)
        k2 = rhs(y + dt / 2 * k1, thr)
        k3 = rhs(y + dt / 2 * k2, thr)
        k4 = rhs(y + dt * k3, thr)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y, y

    y0 = jnp.concatenate([jnp.full(n, omega0), jnp.zeros(n)])
    return jax.lax.scan(step, y0, throttle)[1]


@jax.jit
def _governor_runs(throttle):
    gov = rollout(one(governor_gain=2.0), throttle)
    fixed = rollout(one(), throttle)
    return gov, fixed


def test_governor_holds_target_after_throttle_step():
    t = np.arange(2000) * 0.01
    throttle = jnp.where(t < 5.0, 0.6, 1.0)  # step at 5 s
    gov, fixed = _governor_runs(throttle)
    settled_before = (t > 4.0) & (t < 5.0)
    settled_after = t > 10.0
    err_gov = np.abs(np.asarray(gov[:, 0]) / 250.0 - 1)
    err_fixed = np.abs(np.asarray(fixed[:, 0]) / 250.0 - 1)
    assert err_gov[settled_before].max() < 0.01
    assert err_gov[settled_after].max() < 0.01
    assert float(gov[-1, 1]) > float(gov[int(4.9 / 0.01), 1])  # coarser pitch for more power
    assert err_fixed[settled_after].min() > 0.03  # without the governor the speed runs away


def test_feathered_propeller_stops_and_stays_at_zero():
    # Feather in cruise with the engine at idle: the propeller winds down to rest; the
    # omega >= 0 boundary holds it there, without NaN values or gradients.
    props = one(governor_gain=2.0)
    t = np.arange(3000) * 0.01

    def final_speed(J0):
        p = eqx.tree_at(lambda p: p.J0, props, J0)
        e = PistonEngine.stack([PistonEngine(P_SL, idle_fraction=0.0)])
        n = 1

        def rhs(y):
            L = propulsion_loads(p, e, y[:n], y[n:], jnp.array([-60.0, 0, 0]), jnp.zeros(3),
                                 jnp.zeros(3), RHO, 0.0, 0.0, 1.0)
            return jnp.concatenate([L.prop_omega_dot, L.prop_pitch_dot])

        def step(y, _):
            y = y + 0.01 * rhs(y)  # Euler: overshoots below 0 are the point of the test
            return y, y

        return jax.lax.scan(step, jnp.array([250.0, 0.0]), t)[1][:, 0]

    w = jax.jit(final_speed)(props.J0)
    assert float(w[-1]) <= 0.0 and float(w.min()) > -1.0  # stopped, held near 0
    assert float(w[len(w) // 10]) < 250.0
    g = jax.jit(jax.grad(lambda J0: final_speed(J0).sum()))(props.J0)
    assert np.all(np.isfinite(np.asarray(g)))


def test_rate_is_non_negative_at_zero_speed():
    p = one()
    e = PistonEngine.stack([PistonEngine(P_SL, idle_fraction=0.0)])
    for w in (0.0, -0.5):
        L = propulsion_loads(p, e, jnp.array([w]), jnp.zeros(1), jnp.array([-60.0, 0, 0]),
                             jnp.zeros(3), jnp.zeros(3), 0.5 * RHO, 0.0, 0.0, 1.0)
        assert float(L.prop_omega_dot[0]) >= 0.0
        np.testing.assert_array_equal(L.h_b, 0.0)


def test_gradients_through_loads_are_finite():
    props = Propeller.stack([Propeller.from_cruise(**CRUISE, governor_gain=2.0)] * 2)

    def f(props, engs, omega):
        L = loads(props, engs, omega, jnp.array([0.1, -0.1]), omega_b=(0.1, 0.2, 0.3))
        return jnp.sum(L.force_b) + jnp.sum(L.torque_b) + jnp.sum(L.prop_omega_dot)

    for omega in ([240.0, 0.0], [0.0, 0.0], [250.0, 500.0]):
        g = eqx.filter_grad(f)(props, engines(2), jnp.asarray(omega))
        for leaf in jax.tree.leaves(g):
            assert np.all(np.isfinite(np.asarray(leaf)))
