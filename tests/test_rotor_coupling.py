"""Rotor-airframe coupling through flightjax.simulate: angular momentum and precession.

The propellers here have ``F0 = 0`` (no aerodynamic force or torque: set with ``tree_at``,
since the constructor insists on F0 > 0), so the only torques are internal (engine on
rotor, reaction on airframe) and uniform gravity exerts none about the CG: the world-frame
angular momentum ``R(q) (I omega + h)`` must stay constant.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._physics.engine import PistonEngine
from flightjax._physics.propeller import Propeller
from flightjax._physics.rigid_body import angular_momentum_w
from flightjax._physics.rotations import quat_from_euler, quat_to_euler, quat_to_matrix

I_P = 3.0  # kg m^2, rotor inertia


def no_aero_propeller(axis_b=(1.0, 0.0, 0.0), spin=1.0, position_b=(2.0, 0.0, 0.0)):
    p = Propeller.from_cruise(60.0, 250.0, power_cruise=120e3, radius=0.9, density_cruise=1.0,
                              inertia=I_P, axis_b=axis_b, spin=spin, position_b=position_b)
    return eqx.tree_at(lambda p: p.F0, p, jnp.asarray(0.0))


def aircraft(prop, power_sl=50e3, idle=0.05):
    # Unequal masses off the axes: a full, non-diagonal inertia tensor.
    masses = np.array([300.0, 250.0, 120.0, 120.0, 60.0, 40.0])
    pos = np.array([[1.0, 0.0, 0.0], [-0.5, 0.2, 0.1], [0.0, 4.0, -0.2], [0.0, -4.0, -0.3],
                    [-4.0, 0.0, -0.5], [0.5, 0.3, 0.8]])
    return fj.Aircraft.from_masses(masses, pos, propellers=Propeller.stack([prop]),
                                   engines=PistonEngine.stack([PistonEngine(power_sl,
                                                                            idle_fraction=idle)]),
                                   propeller_names=("prop",))


def world_momentum(ac, traj):
    """``R(q) (I omega + h)`` at every sample, ``(T, 3)`` (one compiled map over time: a
    Python loop of eager calls over 2001 samples took 40 s)."""
    mp = ac.mass_properties()
    p = jax.tree.map(lambda x: x[0], ac.propellers)

    def at(q_wb, omega_b, prop_omega):
        h = p.spin * p.inertia * prop_omega[0] * p.axis_b
        return angular_momentum_w(quat_to_matrix(q_wb), mp.inertia_b, omega_b, h)

    return np.asarray(jax.jit(jax.vmap(at))(traj.q_wb, traj.omega_b, traj.prop_omega))


def test_world_angular_momentum_conserved_with_engine_spinning_up_the_rotor():
    axis = np.array([0.98, 0.1, -0.17])
    axis = axis / np.linalg.norm(axis)
    ac = aircraft(no_aero_propeller(axis_b=axis, spin=-1.0, position_b=(2.0, 0.3, -0.1)))
    s0 = fj.State.create(p_w=(0.0, 0.0, -1500.0), v_w=(60.0, 0.0, 0.0),
                         q_wb=quat_from_euler(0.1, 0.05, 0.3), omega_b=(0.3, -0.5, 0.8),
                         prop_omega=(150.0,))
    traj = fj.simulate(ac, s0, 0.005, 2000, fj.Controls(throttle=1.0))  # 10 s
    L = world_momentum(ac, traj)
    # The engine really works: the rotor speeds up, and the airframe's own momentum changes.
    assert float(traj.prop_omega[-1, 0]) > 200.0
    mp = ac.mass_properties()
    L_frame = np.array([np.asarray(quat_to_matrix(traj.q_wb[k]) @ (mp.inertia_b
                                                                    @ traj.omega_b[k]))
                        for k in (0, -1)])
    assert np.linalg.norm(L_frame[1] - L_frame[0]) > 1e-2 * np.linalg.norm(L[0])
    drift = np.max(np.linalg.norm(L - L[0], axis=1)) / np.linalg.norm(L[0])
    assert drift < 1e-9, drift


@pytest.mark.parametrize("spin", [1.0, -1.0])
def test_yaw_rate_precesses_in_pitch_as_euler_predicts(spin):
    """h along +x_b (spin +1) and a yaw rate r > 0 about z_b (down): Euler's equation gives
    I dω/dt = -ω x h = -(0, r h, 0), a nose-down pitch acceleration (q < 0): the classic
    "yaw right, nose drops" of a propeller turning clockwise seen from the cockpit. The
    opposite spin pitches the nose up."""
    ac = aircraft(no_aero_propeller(spin=spin), idle=0.0)
    r, w_p = 0.2, 250.0
    s0 = fj.State.create(p_w=(0.0, 0.0, -1500.0), v_w=(60.0, 0.0, 0.0),
                         omega_b=(0.0, 0.0, r), prop_omega=(w_p,))
    traj = fj.simulate(ac, s0, 0.001, 100, fj.Controls(throttle=0.0))  # 0.1 s, no power
    q_rate = np.asarray(traj.omega_b[:, 1])
    pitch = np.array([float(quat_to_euler(q)[1]) for q in traj.q_wb])
    assert np.sign(q_rate[-1]) == -spin and np.sign(pitch[-1]) == -spin
    # Initial pitch acceleration: dω/dt = -I^-1 (ω x (I ω + h)) at t = 0.
    mp = ac.mass_properties()
    omega0 = np.array([0.0, 0.0, r])
    h0 = spin * I_P * w_p * np.array([1.0, 0.0, 0.0])
    Iinv = np.linalg.inv(np.asarray(mp.inertia_b))
    wdot0 = -Iinv @ np.cross(omega0, np.asarray(mp.inertia_b) @ omega0 + h0)
    wdot0_gyro = -Iinv @ np.cross(omega0, h0)
    assert np.sign(wdot0_gyro[1]) == -spin
    fd = (np.asarray(traj.omega_b[1]) - np.asarray(traj.omega_b[0])) / 0.001
    np.testing.assert_allclose(fd, wdot0, rtol=2e-2, atol=1e-3 * np.abs(wdot0).max())
    # Without the rotor's momentum there is no gyroscopic pitch.
    still = fj.State.create(p_w=(0.0, 0.0, -1500.0), v_w=(60.0, 0.0, 0.0),
                            omega_b=(0.0, 0.0, r), prop_omega=(0.0,))
    traj0 = fj.simulate(ac, still, 0.001, 100, fj.Controls(throttle=0.0))
    assert abs(float(traj0.omega_b[-1, 1])) < 0.05 * abs(q_rate[-1])
