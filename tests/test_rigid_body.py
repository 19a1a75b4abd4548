"""Euler's equation, torque-free motion and the world-frame angular momentum invariant."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import flightjax as fj
from flightjax._physics.rotations import quat_to_matrix

from .helpers import principal_body


def test_angular_acceleration_closed_form_and_sign():
    I = jnp.diag(jnp.array([1.0, 2.0, 3.0]))
    w = jnp.array([0.1, 3.0, 0.1])
    tau = jnp.array([0.5, -0.2, 0.1])
    h = jnp.array([0.3, 0.0, -0.4])
    got = fj.angular_acceleration(I, w, tau, h)
    # I dw/dt = tau - w x (I w + h), written out component by component
    L = np.array([1 * 0.1 + 0.3, 2 * 3.0, 3 * 0.1 - 0.4])
    expect = (np.asarray(tau) - np.cross(np.asarray(w), L)) / np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(got, expect, rtol=1e-14)
    # The design note's sign (tau + w x I w) gives the opposite gyroscopic term.
    note = (np.asarray(tau) + np.cross(np.asarray(w), np.asarray(I @ w))) / np.array([1, 2, 3])
    assert not np.allclose(fj.angular_acceleration(I, w, tau), note)
    # Precomputed inverse gives the same answer.
    np.testing.assert_allclose(fj.angular_acceleration(I, w, tau, h, jnp.linalg.inv(I)), got,
                               rtol=1e-14)


def test_check_grads_angular_acceleration():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 3))
    I = jnp.asarray(A @ A.T + 3 * np.eye(3))
    args = tuple(jnp.asarray(rng.normal(size=3)) for _ in range(3))
    check_grads(lambda I, w, t, h: fj.angular_acceleration(I, w, t, h), (I, *args), order=2,
                modes=("fwd", "rev"))


def _spin(h_b=None, seconds=20.0, dt=1e-3):
    ac = principal_body((1.0, 2.0, 3.0))
    mp = ac.mass_properties()
    np.testing.assert_allclose(mp.inertia_b, np.diag([1.0, 2.0, 3.0]), atol=1e-14)
    s0 = fj.State.create(omega_b=[0.1, 3.0, 0.1])
    n = int(round(seconds / dt))
    if h_b is None:
        traj = fj.simulate(ac, s0, dt, n)
        h = jnp.zeros(3)
    else:
        # a constant rotor momentum: integrate the body alone with h in Euler's equation
        h = jnp.asarray(h_b)

        @jax.jit
        def roll(s0):
            def f(y):
                q, w = y
                return (fj.rotations.quat_derivative(q, w),
                        fj.angular_acceleration(mp.inertia_b, w, jnp.zeros(3), h,
                                                mp.inertia_inv_b))

            def body(y, _):
                q, w = fj.rk4_step(f, y, dt)
                y = (fj.rotations.quat_normalize(q), w)
                return y, y

            return jax.lax.scan(body, (s0.q_wb, s0.omega_b), None, length=n)[1]

        q, w = roll(s0)
        traj = fj.State(q_wb=q, omega_b=w, p_w=None, v_w=None, prop_omega=None,
                        prop_pitch=None)
    L_w = jax.vmap(lambda q, w: quat_to_matrix(q) @ (mp.inertia_b @ w + h))(traj.q_wb,
                                                                            traj.omega_b)
    E = jax.vmap(lambda w: 0.5 * w @ mp.inertia_b @ w)(traj.omega_b)
    return traj, np.asarray(L_w), np.asarray(E)


def test_torque_free_intermediate_axis_conserves_world_momentum_and_flips():
    traj, L_w, E = _spin()
    L0 = L_w[0]
    assert np.max(np.linalg.norm(L_w - L0, axis=1)) / np.linalg.norm(L0) < 1e-9
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-9
    wy = np.asarray(traj.omega_b[:, 1])
    assert wy.max() > 2.5 and wy.min() < -2.5, "the intermediate-axis flip must be visible"


def test_torque_free_with_rotor_momentum_conserves_world_momentum():
    h_b = [0.5, -0.3, 1.0]
    traj, L_w, E = _spin(h_b=h_b)
    L0 = L_w[0]
    assert np.max(np.linalg.norm(L_w - L0, axis=1)) / np.linalg.norm(L0) < 1e-9
    # the note's sign would not conserve it: check the invariant is sensitive
    ac = principal_body()
    mp = ac.mass_properties()
    w = jnp.array([0.1, 3.0, 0.1])
    wrong = jnp.linalg.solve(mp.inertia_b, jnp.cross(w, mp.inertia_b @ w + jnp.asarray(h_b)))
    right = fj.angular_acceleration(mp.inertia_b, w, jnp.zeros(3), jnp.asarray(h_b))
    np.testing.assert_allclose(wrong, -right, rtol=1e-14)


@pytest.mark.parametrize("seconds", [5.0])
def test_free_fall(seconds):
    ac = principal_body()
    s0 = fj.State.create(p_w=[0.0, 0.0, -1000.0], v_w=[10.0, 0.0, 0.0])
    traj = fj.simulate(ac, s0, 0.01, int(seconds / 0.01))
    t = seconds
    np.testing.assert_allclose(traj.p_w[-1], [10.0 * t, 0.0, -1000.0 + 0.5 * 9.80665 * t**2],
                               rtol=1e-12)
