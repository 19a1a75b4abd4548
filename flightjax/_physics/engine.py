"""Piston engine: shaft torque from throttle, air density and propeller speed
(docs/model.md, section 4.2).

Power law. A normally aspirated piston engine loses power with altitude faster than the
density ratio ``sigma = rho / rho_0``; the Gagg-Ferrar law (Gagg and Ferrar, 1934; the
standard in aircraft performance texts) captures the friction losses that do not fall
with density::

    P_max(rho) = P_sl * max((sigma - (1 - sigma) / 7.55), 0)        sigma = rho / 1.225

It is 1 at sea level, about 0.71 at 3 km, and reaches 0 only at ``sigma = 0.117`` (about
17 km), far above a piston aircraft's ceiling, where its kink is. The simple
``P ∝ sigma`` law gives 5 % more power at 3 km. Superchargers and
turbochargers (full power up to a critical altitude) are not modelled.

Throttle. ``P = P_max(rho) (idle + (1 - idle) clip(throttle, 0, 1))``: manifold pressure, and
so power, is roughly linear in throttle; `idle_fraction` is the power left at closed throttle.

Torque. Constant power above `omega_stall`, ``tau = P / omega``; below it a quadratic that
matches value and slope at `omega_stall` and has zero slope at rest, so the torque is
C^1 and finite as the propeller stops: ``tau(0) = 1.5 P / omega_stall``. (A real piston
engine is closer to constant torque at fixed manifold pressure; constant power is what the
cruise calibration of the propeller assumes, and it makes the propeller speed of a
fixed-pitch aircraft settle where the propeller absorbs the engine's power.) Optional
viscous friction ``friction * omega`` is subtracted (0 at rest, so it never drives the
propeller backwards).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _validation as v

__all__ = ["PistonEngine", "engine_torque", "engine_power_available", "RHO_SEA_LEVEL"]

#: kg/m^3, ISA sea-level density (docs/model.md, section 5), the reference of the density ratio.
RHO_SEA_LEVEL = 1.225

_GAGG_FERRAR = 7.55


class PistonEngine(eqx.Module):
    """A piston engine; every coefficient is an array leaf (stack engines with :meth:`stack`).
    (docs/model.md, equation 4.6).

    - `power_sl`: () W, full-throttle power at sea-level density.
    - `omega_stall`: () rad/s, below this speed the torque stops rising as ``P / omega``.
    - `idle_fraction`: () fraction of full power at closed throttle, in [0, 1).
    - `friction`: () N m s/rad, viscous friction coefficient, >= 0.
    - `density_lapse`: () in [0, 1]: 1 for a normally aspirated piston engine (the
      Gagg-Ferrar lapse), 0 for an engine whose power does not depend on the air (an
      electric motor); values between blend the two.
    """

    power_sl: jax.Array
    omega_stall: jax.Array
    idle_fraction: jax.Array
    friction: jax.Array
    density_lapse: jax.Array

    def __init__(self, power_sl, omega_stall=60.0, idle_fraction=0.05, friction=0.0,
                 density_lapse=1.0, *, name: str = "engine"):
        """Build and validate an engine; `name` is used in error messages only."""
        self.power_sl = v.as_array(f"{name}.power_sl", power_sl, ())
        self.omega_stall = v.as_array(f"{name}.omega_stall", omega_stall, ())
        self.idle_fraction = v.as_array(f"{name}.idle_fraction", idle_fraction, ())
        self.friction = v.as_array(f"{name}.friction", friction, ())
        self.density_lapse = v.as_array(f"{name}.density_lapse", density_lapse, ())
        v.require_range(f"{name}.density_lapse", self.density_lapse, 0.0, 1.0)
        v.require_positive(f"{name}.power_sl", self.power_sl)
        v.require_positive(f"{name}.omega_stall", self.omega_stall)
        v.require_range(f"{name}.idle_fraction", self.idle_fraction, 0.0, 1.0, hi_open=True)
        v.require_nonnegative(f"{name}.friction", self.friction)

    @staticmethod
    def stack(engines) -> PistonEngine:
        """Stack engines into one whose leaves have a leading (n_engines,) axis."""
        engines = list(engines)
        if not engines:
            raise v.InputError("engines: need at least one engine to stack")
        return jax.tree.map(lambda *xs: jnp.stack(xs), *engines)


def engine_power_available(engine: PistonEngine, throttle, density):
    """Shaft power (W, shape ()) at the given throttle (0..1, clipped) and density (kg/m^3).
    (docs/model.md, equation 4.6)

    Gagg-Ferrar altitude law (weighted by `density_lapse`) times the throttle law of the
    module docstring.
    """
    sigma = density / RHO_SEA_LEVEL
    gagg_ferrar = jnp.maximum(sigma - (1.0 - sigma) / _GAGG_FERRAR, 0.0)
    altitude_factor = 1.0 - engine.density_lapse * (1.0 - gagg_ferrar)
    t = jnp.clip(throttle, 0.0, 1.0)
    setting = engine.idle_fraction + (1.0 - engine.idle_fraction) * t
    return engine.power_sl * altitude_factor * setting


def engine_torque(engine: PistonEngine, throttle, omega, density):
    """Engine shaft torque driving the propeller. (docs/model.md, equation 4.6).

    **Arguments:**

    - `engine`: a single (unstacked) :class:`PistonEngine`.
    - `throttle`: () 0 .. 1 (clipped).
    - `omega`: () rad/s, propeller (= crankshaft) speed; values < 0 are treated as 0.
    - `density`: () kg/m^3, air density.

    **Returns:** () N m, positive in the direction of rotation. C^1 in `omega` (see the
    module docstring), finite at rest: ``1.5 P / omega_stall`` there.
    """
    P = engine_power_available(engine, throttle, density)
    w = jnp.where(omega >= 0, omega, 0.0)
    ws = engine.omega_stall
    above = w >= ws
    w_hi = jnp.where(above, w, ws)  # safe denominator for the P / omega branch
    d = jnp.where(above, 0.0, w - ws)
    # Quadratic below omega_stall: value P/ws, slope -P/ws^2 at ws, slope 0 at rest.
    tau_lo = P / ws - P / ws**2 * d - P / (2.0 * ws**3) * d**2
    tau = jnp.where(above, P / w_hi, tau_lo)
    return tau - engine.friction * w
