"""Piston engine: power law, low-speed torque, validation, derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from flightjax._physics.engine import (
    RHO_SEA_LEVEL,
    PistonEngine,
    engine_power_available,
    engine_torque,
)
from flightjax._validation import InputError

ENGINE = PistonEngine(power_sl=150e3, omega_stall=60.0, idle_fraction=0.05, friction=0.0)


def test_constant_power_above_stall_speed():
    for w in [60.0, 150.0, 280.0]:
        tau = float(engine_torque(ENGINE, 1.0, w, RHO_SEA_LEVEL))
        np.testing.assert_allclose(tau * w, 150e3, rtol=1e-14)


def test_gagg_ferrar_altitude_and_throttle_laws():
    rho = 0.9
    sigma = rho / RHO_SEA_LEVEL
    P = float(engine_power_available(ENGINE, 0.4, rho))
    expect = 150e3 * (sigma - (1 - sigma) / 7.55) * (0.05 + 0.95 * 0.4)
    np.testing.assert_allclose(P, expect, rtol=1e-14)
    assert float(engine_power_available(ENGINE, 0.0, RHO_SEA_LEVEL)) == pytest.approx(7500.0)
    assert float(engine_power_available(ENGINE, 1.7, RHO_SEA_LEVEL)) == pytest.approx(150e3)
    assert float(engine_power_available(ENGINE, 1.0, 0.0)) == 0.0  # no air, no power


def test_torque_finite_and_c1_at_low_speed():
    def tau(w):
        return engine_torque(ENGINE, 1.0, w, RHO_SEA_LEVEL)

    np.testing.assert_allclose(float(tau(0.0)), 1.5 * 150e3 / 60.0, rtol=1e-14)
    # flat at rest: -P/ws^2 + (P/(2 ws^3)) 2 ws cancel to rounding
    assert abs(float(jax.grad(tau)(0.0))) <= 4 * 2.2e-16 * 150e3 / 60.0**2
    assert float(tau(-5.0)) == float(tau(0.0))  # omega < 0 treated as 0
    ws = 60.0
    d_lo = jax.grad(tau)(ws * (1 - 1e-12))
    d_hi = jax.grad(tau)(ws * (1 + 1e-12))
    np.testing.assert_allclose(d_lo, d_hi, rtol=1e-9)
    np.testing.assert_allclose(d_hi, -150e3 / ws**2, rtol=1e-9)
    np.testing.assert_allclose(tau(ws * (1 - 1e-12)), tau(ws * (1 + 1e-12)), rtol=1e-10)
    w = jnp.linspace(0.0, 300.0, 3001)
    t = jax.vmap(tau)(w)
    assert np.all(np.diff(np.asarray(t)) <= 0)  # monotone: the stall torque is the maximum


def test_friction_opposes_rotation_and_vanishes_at_rest():
    e = PistonEngine(power_sl=150e3, friction=0.2)
    assert float(engine_torque(e, 0.5, 200.0, 1.0)) == pytest.approx(
        float(engine_torque(ENGINE, 0.5, 200.0, 1.0)) - 40.0)
    assert float(engine_torque(e, 0.5, 0.0, 1.0)) == float(engine_torque(ENGINE, 0.5, 0.0, 1.0))


@pytest.mark.parametrize("w", [20.0, 150.0])
def test_check_grads(w):
    def f(power, ws, idle, fric, throttle, omega, rho):
        e = PistonEngine(power, ws, idle, fric)
        return engine_torque(e, throttle, omega, rho)

    args = tuple(jnp.asarray(x) for x in (150e3, 60.0, 0.05, 0.1, 0.6, w, 1.0))
    check_grads(f, args, order=1, modes=("fwd", "rev"), eps=1e-6)


@pytest.mark.parametrize("field,value,message", [
    ("power_sl", 0.0, r"engine\.power_sl: must be > 0"),
    ("omega_stall", -1.0, r"engine\.omega_stall: must be > 0"),
    ("idle_fraction", 1.0, r"engine\.idle_fraction: must be in \[0\.0, 1\.0\)"),
    ("friction", -0.1, r"engine\.friction: must be >= 0"),
])
def test_bad_input_is_a_clear_input_error(field, value, message):
    kw = dict(power_sl=1e5, omega_stall=60.0, idle_fraction=0.05, friction=0.0)
    kw[field] = value
    with pytest.raises(InputError, match=message):
        PistonEngine(**kw)


def test_stack():
    s = PistonEngine.stack([ENGINE, PistonEngine(power_sl=80e3)])
    assert s.power_sl.shape == (2,)
    t = jax.vmap(engine_torque, in_axes=(0, None, None, None))(s, 1.0, 200.0, RHO_SEA_LEVEL)
    np.testing.assert_allclose(t, [150e3 / 200.0, 80e3 / 200.0], rtol=1e-14)


def test_density_lapse_zero_is_an_electric_motor():
    from flightjax._physics.engine import PistonEngine, engine_power_available

    piston = PistonEngine(1000.0)
    electric = PistonEngine(1000.0, density_lapse=0.0, idle_fraction=0.0)
    rho_3km = 0.909
    assert float(engine_power_available(electric, 1.0, rho_3km)) == 1000.0
    p = float(engine_power_available(piston, 1.0, rho_3km))
    sigma = rho_3km / 1.225
    assert abs(p - 1000.0 * (sigma - (1 - sigma) / 7.55)) < 1e-9
    import pytest

    import flightjax as fj

    with pytest.raises(fj.InputError, match=r"engine.density_lapse: must be in \[0.0, 1.0\]"):
        PistonEngine(1000.0, density_lapse=2.0)
