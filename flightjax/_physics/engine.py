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

Throttle. ``P = P_max(rho) max(idle + (1 - idle) clip(throttle, 0, 1), 0)``: manifold
pressure, and so power, is roughly linear in throttle; `idle_fraction` is the power left at
closed throttle. A negative `idle_fraction` is a steeper law with a dead band: no power up
to the throttle ``-idle / (1 - idle)``, full power at 1 (the steady thrust of JSBSim's
c172p rises that steeply with its throttle, docs/identification.md).

Torque. Constant power above `omega_stall`, ``tau = P / omega``; below it a quadratic that
matches value and slope at `omega_stall` and has zero slope at rest, so the torque is
C^1 and finite as the propeller stops: ``tau(0) = 1.5 P / omega_stall``. (A real piston
engine is closer to constant torque at fixed manifold pressure; constant power is what the
cruise calibration of the propeller assumes, and it makes the propeller speed of a
fixed-pitch aircraft settle where the propeller absorbs the engine's power.) Optional
viscous friction ``friction * omega`` is subtracted (0 at rest, so it never drives the
propeller backwards).

YASim's engines (docs/model.md, section 4.7, equations 4.16-4.19) are three more classes,
one concept with the above (an engine torque law): :class:`YasimPistonEngine` (manifold
pressure, mixture, turbo/supercharger, wastegate, friction, starter, magnetos),
:class:`YasimTurbineEngine` (flat-rated torque through N2) and :class:`YasimElectricEngine`.
Every class is evaluated by :func:`shaft_torque` with one signature, ``(engine,
EngineControls, omega_e, Air) -> tau_e``, dispatched on the class (a static choice: an
aircraft's engines are one stack of one class, :func:`stack_engines`). flightjax's
continuous dynamics use the settled lags (YASim's turbo charge ``c = c*``, the turbine's
``N2 = N2*``); :func:`yasim_charge_step` and :func:`yasim_n2_step` are YASim's one-step
lags for its procedures (:mod:`flightjax._physics.prop_engine`).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _validation as v
from .atmosphere import YASIM_R_AIR, Air, yasim_atmosphere
from .layout import where

__all__ = ["PistonEngine", "engine_torque", "engine_power_available", "RHO_SEA_LEVEL",
           "EngineControls", "YasimPistonEngine", "YasimTurbineEngine", "YasimElectricEngine",
           "ENGINE_CLASSES", "shaft_torque", "stack_engines", "needs_air",
           "yasim_piston_torque", "yasim_throttle_law", "yasim_charge_target", "yasim_charge_step",
           "yasim_turbine_torque", "yasim_n2_target", "yasim_n2_step", "yasim_electric_torque"]

#: kg/m^3, ISA sea-level density (docs/model.md, section 5), the reference of the density ratio.
RHO_SEA_LEVEL = 1.225

_GAGG_FERRAR = 7.55


def _stack(cls, engines):
    engines = list(engines)
    kinds = sorted({type(e).__name__ for e in engines})
    if engines and kinds != [cls.__name__]:
        raise v.InputError("engines: all propellers of an aircraft use the same engine "
                           f"class, got {kinds}")
    return v.stack_modules(cls, engines, "engines", "engine")


class PistonEngine(eqx.Module):
    """A piston engine; every coefficient is an array leaf (stack engines with :meth:`stack`).
    (docs/model.md, equation 4.6).

    - `power_sl`: () W, full-throttle power at sea-level density.
    - `omega_stall`: () rad/s, below this speed the torque stops rising as ``P / omega``.
    - `idle_fraction`: () fraction of full power at closed throttle, < 1; below 0 the
      throttle has a dead band up to ``-idle / (1 - idle)`` (no power there).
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
        v.require_below(f"{name}.idle_fraction", self.idle_fraction, 1.0)
        v.require_nonnegative(f"{name}.friction", self.friction)

    @staticmethod
    def stack(engines) -> PistonEngine:
        """Stack engines into one whose leaves have a leading (n_engines,) axis."""
        return _stack(PistonEngine, engines)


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
    # no negative power: an idle fraction below 0 is a dead band, not a brake
    setting = jnp.maximum(engine.idle_fraction + (1.0 - engine.idle_fraction) * t, 0.0)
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
    w = where(omega >= 0, omega, 0.0)
    ws = engine.omega_stall
    above = w >= ws
    w_hi = where(above, w, ws)  # safe denominator for the P / omega branch
    d = where(above, 0.0, w - ws)
    # Quadratic below omega_stall: value P/ws, slope -P/ws^2 at ws, slope 0 at rest.
    tau_lo = P / ws - P / ws**2 * d - P / (2.0 * ws**3) * d**2
    tau = where(above, P / w_hi, tau_lo)
    return tau - engine.friction * w


# --------------------------------------------------------------------------- YASim's engines

#: Pa, K: YASim's sea-level reference pressure and temperature inside its engines.
YASIM_P0, YASIM_T0 = 101325.0, 288.11
_R_PISTON = 287.1  # J/(kg K): YASim's piston engine uses its own gas constant
_INHG = 3386.389  # Pa per inHg
_NO_WASTEGATE = 1e6 * _INHG  # YASim's default wastegate-mp, 1e6 inHg: no limit
_RUNNING_OMEGA = 60.0 * np.pi / 30.0  # rad/s: a piston engine runs above 60 rpm
#: The most slopes a piston engine's throttle law takes (:func:`yasim_throttle_law`).
MAX_THROTTLE_SLOPES = 16


class EngineControls(NamedTuple):
    """The engine controls of :func:`shaft_torque`, each broadcastable to the engine speed's
    shape, with YASim's values when a control is not mapped (docs/model.md, section 4.7).

    - `throttle`: 0 .. 1 (YASim passes -1 .. 1 on; see each law for its clamp).
    - `mixture`: 0 .. 1 (clipped); default 1 (what yasim-proptest sets; a YASim aircraft
      whose configuration leaves a mapped MIXTURE unset has 0, a dead piston engine).
    - `condition`: turbine condition lever (unclipped, YASim's CONDLEVER), default 1.
    - `boost`: piston turbo/supercharger boost control (unclipped), default 1.
    - `wastegate`: wastegate control (unclipped), default 1.
    - `magnetos`: 0 (off) .. 3 (both); YASim truncates to an int: < 1 off, < 3 costs 10 %
      of the power. Default 3 (what YASim's trim uses).
    - `starter`: != 0 cranks a piston engine that is not running; default 0.
    """

    throttle: Any = 0.0
    mixture: Any = 1.0
    condition: Any = 1.0
    boost: Any = 1.0
    wastegate: Any = 1.0
    magnetos: Any = 3.0
    starter: Any = 0.0


def _scalars(name, pairs, positive=(), nonnegative=()):
    out = {key: v.as_array(f"{name}.{key}", val, ()) for key, val in pairs}
    for key in positive:
        v.require_positive(f"{name}.{key}", out[key])
    for key in nonnegative:
        v.require_nonnegative(f"{name}.{key}", out[key])
    return out


class YasimPistonEngine(eqx.Module):
    """YASim's ``<piston-engine>`` (and the legacy ``eng-power`` form of ``<propeller>``):
    manifold pressure from throttle, turbo or supercharger and wastegate, fuel burned from
    the mixture and the manifold density. (docs/model.md, equations 4.16-4.17)

    Every field an array leaf:

    - `power`: () W, rated power ``P_r`` (``eng-power``).
    - `omega_rated`: () rad/s, rated engine speed ``omega_r`` (``eng-rpm``).
    - `min_throttle`: () manifold-pressure fraction at closed throttle (``min-throttle``),
      < 1; below 0 the engine gives no torque up to the throttle ``-m / (1 - m)``.
    - `turbo_mul`: () boost pressure ratio at rated speed (``turbo-mul``; 1 = none).
    - `wastegate_mp`: () Pa, the wastegate's manifold-pressure limit (``wastegate-mp``).
    - `rho_rated`: () kg/m^3, the manifold density at which the engine makes ``P_r``
      (1.225; with ``turbo-mul``, YASim recomputes it from the boosted pressure, 4.16).
    - `supercharger`: () 1: the charge follows at once (``supercharger``), else 0.
    - `turbo_lag`: () s, the charge's 90 % time (``turbo-lag``; only YASim's time step,
      :func:`yasim_charge_step`, uses it: flightjax's dynamics use the settled charge).
    - `throttle_slopes`: (K,) > 0, the relative slopes of the throttle law over K equal
      throttle intervals (:func:`yasim_throttle_law`; a flightjax extension, not in
      YASim's files). The default ``(1,)`` is YASim's straight line; a stacked aircraft's
      engines share one K.
    - `friction`: () N m s/rad, >= 0, a viscous friction torque ``friction * omega_e``
      (equation 4.28; a flightjax extension, not in YASim's files; the default 0 is
      YASim's engine).
    """

    power: jax.Array
    omega_rated: jax.Array
    min_throttle: jax.Array
    turbo_mul: jax.Array
    wastegate_mp: jax.Array
    rho_rated: jax.Array
    supercharger: jax.Array
    turbo_lag: jax.Array
    throttle_slopes: jax.Array
    friction: jax.Array

    def __init__(self, power, omega_rated, *, min_throttle=0.1, turbo_mul=None,
                 wastegate_mp=None, turbo_lag=2.0, supercharger=False, throttle_slopes=(1.0,),
                 friction=0.0, name: str = "engine"):
        """Build and validate from YASim's attributes in SI units (W, rad/s, Pa, s).

        `turbo_mul` None is YASim's engine without ``turbo-mul``: no boost, the wastegate
        not read (no limit) and ``rho_rated = 1.225``. With `turbo_mul`, `wastegate_mp`
        defaults to YASim's 1e6 inHg (no limit) and ``rho_rated`` is the density of
        ``P* = min(P0 turbo_mul, wastegate_mp)`` compressed adiabatically from
        ``(P0, T0) = (101325 Pa, 288.11 K)``. `throttle_slopes`: 1 to
        :data:`MAX_THROTTLE_SLOPES` positive numbers (the default: YASim's linear law).
        `friction`: N m s/rad, >= 0 (the default 0: YASim's engine). Traceable (jnp) in
        every number.
        """
        slopes = v.as_array(f"{name}.throttle_slopes", throttle_slopes)
        if slopes.ndim != 1 or not 1 <= slopes.shape[0] <= MAX_THROTTLE_SLOPES:
            raise v.InputError(f"{name}.throttle_slopes: expected 1 to {MAX_THROTTLE_SLOPES} "
                               f"numbers, got shape {tuple(slopes.shape)}")
        v.require_positive(f"{name}.throttle_slopes", slopes)
        f = _scalars(name, [("power", power), ("omega_rated", omega_rated),
                            ("min_throttle", min_throttle), ("turbo_lag", turbo_lag),
                            ("supercharger", float(bool(supercharger))),
                            ("friction", friction)],
                     positive=("power", "omega_rated", "turbo_lag"), nonnegative=("friction",))
        v.require_below(f"{name}.min_throttle", f["min_throttle"], 1.0)
        if turbo_mul is None:
            turbo = v.as_array(f"{name}.turbo_mul", 1.0, ())
            gate = v.as_array(f"{name}.wastegate_mp", _NO_WASTEGATE, ())
            rho_r = v.as_array(f"{name}.rho_rated", RHO_SEA_LEVEL, ())
        else:
            turbo = v.as_array(f"{name}.turbo_mul", turbo_mul, ())
            gate = v.as_array(f"{name}.wastegate_mp",
                              _NO_WASTEGATE if wastegate_mp is None else wastegate_mp, ())
            v.require_positive(f"{name}.turbo_mul", turbo)
            v.require_positive(f"{name}.wastegate_mp", gate)
            p_star = jnp.minimum(YASIM_P0 * turbo, gate)
            t_star = YASIM_T0 * (p_star / YASIM_P0) ** (2.0 / 7.0)
            rho_r = p_star / (_R_PISTON * t_star)
        self.power, self.omega_rated = f["power"], f["omega_rated"]
        self.min_throttle, self.turbo_lag = f["min_throttle"], f["turbo_lag"]
        self.supercharger = f["supercharger"]
        self.turbo_mul, self.wastegate_mp, self.rho_rated = turbo, gate, rho_r
        self.throttle_slopes = slopes
        self.friction = f["friction"]

    @staticmethod
    def stack(engines) -> YasimPistonEngine:
        """Stack engines into one whose leaves have a leading (n_engines,) axis."""
        return _stack(YasimPistonEngine, engines)


class YasimTurbineEngine(eqx.Module):
    """YASim's ``<turbine-engine>`` (turboprop/turboshaft): torque proportional to throttle
    and density up to a flat rating, delivered through N2. (docs/model.md, equation 4.18)

    - `power`: () W (``eng-power``) and `omega_rated`: () rad/s (``eng-rpm``): with
      `density_rated` () kg/m^3 (YASim's standard density at ``alt``) they give the maximum
      torque ``T_max = (power / omega_rated) 1.225 / density_rated``.
    - `flat_rating`: () W, the power limit (``flat-rating``).
    - `n2_low_idle`, `n2_high_idle`, `n2_max`: () % (``n2-low-idle`` 50, ``n2-high-idle``
      70, ``n2-max`` 100).
    """

    power: jax.Array
    omega_rated: jax.Array
    density_rated: jax.Array
    flat_rating: jax.Array
    n2_low_idle: jax.Array
    n2_high_idle: jax.Array
    n2_max: jax.Array

    def __init__(self, power, omega_rated, flat_rating, *, altitude_rated=None,
                 density_rated=None, n2_low_idle=50.0, n2_high_idle=70.0, n2_max=100.0,
                 name: str = "engine"):
        """Build and validate from YASim's attributes in SI units (W, rad/s, m, W).

        Give exactly one of `altitude_rated` (m, YASim's ``alt``; the density then comes
        from :func:`flightjax._physics.atmosphere.yasim_atmosphere`) and `density_rated`.
        Traceable (jnp) in every number.
        """
        if (altitude_rated is None) == (density_rated is None):
            raise v.InputError(f"{name}.density_rated: give exactly one of altitude_rated "
                               "and density_rated")
        if density_rated is None:
            alt = v.as_array(f"{name}.altitude_rated", altitude_rated, ())
            density_rated = yasim_atmosphere(alt).density
        f = _scalars(name, [("power", power), ("omega_rated", omega_rated),
                            ("density_rated", density_rated), ("flat_rating", flat_rating),
                            ("n2_low_idle", n2_low_idle), ("n2_high_idle", n2_high_idle),
                            ("n2_max", n2_max)],
                     positive=("power", "omega_rated", "density_rated", "flat_rating"))
        if all(v.is_concrete(f[k]) for k in ("n2_low_idle", "n2_high_idle", "n2_max")):
            if not float(f["n2_max"]) > max(float(f["n2_low_idle"]), float(f["n2_high_idle"])):
                raise v.InputError(f"{name}.n2_max: must exceed both idle N2 values, got "
                                   f"{float(f['n2_max'])!r}")
        for key, val in f.items():
            setattr(self, key, val)

    @staticmethod
    def stack(engines) -> YasimTurbineEngine:
        """Stack engines into one whose leaves have a leading (n_engines,) axis."""
        return _stack(YasimTurbineEngine, engines)


class YasimElectricEngine(eqx.Module):
    """YASim's ``<electric-engine>``: an ideal DC motor whose terminal voltage is the
    throttle above 5 %. (docs/model.md, equation 4.19)

    - `voltage`: () V (``voltage``).
    - `kv`: () rad/s per V, the speed constant (``Kv`` in rpm/V times pi/30).
    - `resistance`: () ohm (``Rm``).
    """

    voltage: jax.Array
    kv: jax.Array
    resistance: jax.Array

    def __init__(self, voltage, kv, resistance, *, name: str = "engine"):
        """Build and validate from YASim's attributes in SI units (V, rad/s/V, ohm)."""
        f = _scalars(name, [("voltage", voltage), ("kv", kv), ("resistance", resistance)],
                     positive=("voltage", "kv", "resistance"))
        for key, val in f.items():
            setattr(self, key, val)

    @staticmethod
    def stack(engines) -> YasimElectricEngine:
        """Stack engines into one whose leaves have a leading (n_engines,) axis."""
        return _stack(YasimElectricEngine, engines)


#: The engine classes an aircraft's ``engines`` stack may be (one class per aircraft).
ENGINE_CLASSES = (PistonEngine, YasimPistonEngine, YasimTurbineEngine, YasimElectricEngine)


def stack_engines(engines):
    """Stack engines of one class (:data:`ENGINE_CLASSES`) into one with a leading
    ``(n_engines,)`` axis on every leaf. (docs/model.md, section 4.7)

    Raises :class:`flightjax.InputError` when they are of different classes: all
    propellers of an aircraft use one engine class (the kernel dispatches on it).
    """
    engines = list(engines)
    if not engines:
        raise v.InputError("engines: need at least one engine to stack")
    cls = type(engines[0])
    if cls not in ENGINE_CLASSES:
        raise v.InputError(f"engines: not an engine class: {cls.__name__}")
    return _stack(cls, engines)


def needs_air(engine) -> bool:
    """Whether the engine's law needs the air's pressure and temperature, not only its
    density (a static property of the class). (docs/model.md, section 4.7)"""
    return isinstance(engine, YasimPistonEngine | YasimTurbineEngine)


def _supercharged_or_running(engine, running):
    return (engine.supercharger > 0) | running


def _running(controls: EngineControls, omega_e):
    return (jnp.abs(controls.magnetos) >= 1.0) & (omega_e > _RUNNING_OMEGA)


def yasim_charge_target(engine: YasimPistonEngine, controls: EngineControls, omega_e):
    """``(c*, c*_lag)``: the charge (manifold-pressure ratio) the boost makes at the engine
    speed, and the value YASim's lag approaches (``c*`` reduced to ``1 + (c* - 1)/4`` while
    a non-supercharged engine is not running). (docs/model.md, equation 4.16)

    All shapes broadcast (``()`` for one engine); `omega_e` rad/s (engine speed).
    """
    x = omega_e / engine.omega_rated
    pos = x > 0
    xs = where(pos, x, 1.0)
    # 1.795206541 * 0.55620178^x * x^1.246708471: 1 near the rated speed, 0 at rest
    rpm_factor = where(pos, 1.795206541 * jnp.exp(xs * np.log(0.55620178)
                                                  + 1.246708471 * jnp.log(xs)), 0.0)
    target = 1.0 + controls.boost * (engine.turbo_mul - 1.0) * rpm_factor
    running = _running(controls, omega_e)
    lagged = where(_supercharged_or_running(engine, running), target,
                   1.0 + 0.25 * (target - 1.0))
    return target, lagged


def yasim_piston_torque(engine: YasimPistonEngine, controls: EngineControls, omega_e,
                        air: Air, charge=None):
    """YASim's piston-engine shaft torque (N m) at engine speed `omega_e` (rad/s).
    (docs/model.md, equations 4.16-4.17, and the fitted friction of 4.28)

    **Arguments:** `engine`; `controls` (:class:`EngineControls`; throttle clipped to
    [0, 1], mixture to [0, 1]); `omega_e` rad/s; `air` (:class:`Air`: the ambient pressure
    Pa and temperature K are used); `charge`: the charge state of YASim's lag, or None for
    the settled charge (flightjax's dynamics and YASim's trim). Shapes broadcast.

    **Returns:** N m, positive driving. Finite everywhere: where YASim computes a power of a
    negative manifold pressure (negative throttle, or ``min_throttle - 0.008 turbo_mul < 0``
    at closed throttle) the engine burns nothing here instead of a NaN.
    """
    P, T = air.pressure, air.temperature
    w = omega_e
    running = _running(controls, w)
    target, lagged = yasim_charge_target(engine, controls, w)
    c = lagged if charge is None else where(engine.supercharger > 0, target, charge)
    m = engine.min_throttle - 0.008 * engine.turbo_mul
    thr = yasim_throttle_law(engine.throttle_slopes, controls.throttle)
    mp = P * c
    mp = where(running, mp * (m + (1.0 - m) * thr), mp)
    c_safe = where(c > 0, c, 1.0)
    mp = jnp.minimum(mp, jnp.maximum(controls.wastegate * engine.wastegate_mp, mp / c_safe))
    ratio = mp / P
    ok = ratio > 0
    # manifold density mp / (R_p T (mp/P)^(2/7)) = P / (R_p T) (mp/P)^(5/7)
    rho_m = where(ok, P / (_R_PISTON * T)
                  * jnp.exp((5.0 / 7.0) * jnp.log(where(ok, ratio, 1.0))), 0.0)
    x = w / engine.omega_rated
    # fuel flow and burnable fuel per f_0 (the rated flow), divided by x = omega/omega_r:
    # both are proportional to x, which cancels from their ratio and from the torque
    # power / omega = P_r x burned / omega = (P_r / omega_r) burned
    fuel = jnp.clip(controls.mixture, 0.0, 1.0) * (1.1 * 11.0 / 8.0)
    burnable = rho_m / engine.rho_rated
    okb = burnable > 0
    r = fuel / where(okb, burnable, 1.0)
    rich = fuel + (burnable - fuel) * (r - 0.625) * (4.0 / 3.0)
    burned = where(r < 0.625, fuel, where(r > 1.375, burnable, rich))
    burned = where(okb & running, burned, 0.0)
    burned = where(controls.magnetos < 3.0, 0.9 * burned, burned)
    unit = engine.power / engine.omega_rated
    tau = unit * burned  # 0 unless running (above 60 rpm)
    tau = where((controls.starter != 0) & ~running, tau + 0.15 * unit, tau)
    friction = 0.08 * unit * jnp.minimum(1.0, 2.0 - 2.0 * x)
    tau = where((w > 0) & (x < 1.0), tau - friction, tau)
    return tau - engine.friction * w  # the fitted viscous friction (4.28; 0 in YASim)


def yasim_throttle_law(throttle_slopes, throttle):
    """The throttle law ``g`` of YASim's piston engine, ``MP = p c (m + (1 - m) g)``: with
    K slopes ``s_k`` over the throttle intervals ``[k/K, (k+1)/K]``,
    ``g(t) = sum_k s_k clip(K t - k, 0, 1) / sum_k s_k`` at ``t = clip(throttle, 0, 1)``.
    (docs/model.md, equation 4.27)

    Continuous, piecewise linear, increasing, ``g(0) = 0`` and ``g(1) = 1`` for any
    positive slopes; equal slopes are YASim's ``g(t) = t`` (with K = 1 returned as ``t``
    itself). `throttle_slopes` ``(K, *S)``: the slopes on the leading axis, ``S``
    broadcasting with the throttle's shape (one engine: ``(K,)``; the kernel layout:
    ``(K, n_engines, *L)``).
    """
    t = jnp.clip(throttle, 0.0, 1.0)
    k_count = throttle_slopes.shape[0]
    if k_count == 1:
        return t
    rising = sum(throttle_slopes[k] * jnp.clip(k_count * t - k, 0.0, 1.0)
                 for k in range(k_count))
    return rising / sum(throttle_slopes[k] for k in range(k_count))


def yasim_charge_step(engine: YasimPistonEngine, controls: EngineControls, omega_e, charge,
                      dt):
    """YASim's charge after one time step `dt` (s) of its lag (implicit Euler, 90 % in
    ``turbo_lag``; a supercharger follows at once). (docs/model.md, equation 4.16)"""
    target, lagged = yasim_charge_target(engine, controls, omega_e)
    c = where(engine.supercharger > 0, target, charge)
    k = 2.3 / engine.turbo_lag
    return (c + dt * k * lagged) / (1.0 + dt * k)


def _turbine_parts(engine: YasimTurbineEngine, controls: EngineControls, omega_e, air: Air):
    rho = air.pressure / (YASIM_R_AIR * air.temperature)
    full = engine.power / engine.omega_rated * (rho / engine.density_rated)  # T_max rho/1.225
    tau = jnp.clip(controls.throttle, -1.0, 1.0) * full
    over = tau * omega_e > engine.flat_rating  # implies omega_e != 0
    tau = where(over, engine.flat_rating / where(over, omega_e, 1.0), tau)
    n2_min = engine.n2_low_idle + (engine.n2_high_idle - engine.n2_low_idle) * controls.condition
    span = engine.n2_max - n2_min
    running = controls.condition > 0.001
    target = where(running, n2_min + span * (tau / full), 0.0)
    return full, n2_min, span, target


def yasim_n2_target(engine: YasimTurbineEngine, controls: EngineControls, omega_e, air: Air):
    """The turbine's N2 target (%) at the controls, engine speed (rad/s) and air (its
    pressure and temperature give the density, ``rho = p / (287.058 T)``); 0 with the
    condition lever at or below 0.001. (docs/model.md, equation 4.18)"""
    return _turbine_parts(engine, controls, omega_e, air)[3]


def yasim_turbine_torque(engine: YasimTurbineEngine, controls: EngineControls, omega_e,
                         air: Air, n2=None):
    """YASim's turbine shaft torque (N m) at engine speed `omega_e` (rad/s), with N2 `n2`
    (%, YASim's lagged state) or None for the settled ``N2 = N2*`` (flightjax's dynamics,
    YASim's trim): then the flat-rated ``throttle T_max rho/1.225`` while the condition
    lever is above 0.001, and a braking ``-N2_min/(N2_max - N2_min) T_max rho/1.225`` below.
    Throttle clipped to [-1, 1] as YASim's thruster does. (docs/model.md, equation 4.18)"""
    full, n2_min, span, target = _turbine_parts(engine, controls, omega_e, air)
    n2 = target if n2 is None else n2
    return (n2 - n2_min) / where(span != 0, span, 1.0) * full


def yasim_n2_step(engine: YasimTurbineEngine, controls: EngineControls, omega_e, air: Air, n2,
                  dt):
    """YASim's N2 (%) after one time step `dt` (s): ``(N2 + 1.15 dt N2*) / (1 + 1.15 dt)``.
    (docs/model.md, equation 4.18)"""
    target = yasim_n2_target(engine, controls, omega_e, air)
    return (n2 + 1.15 * dt * target) / (1.0 + 1.15 * dt)


def yasim_electric_torque(engine: YasimElectricEngine, controls: EngineControls, omega_e):
    """YASim's electric motor torque (N m) at speed `omega_e` (rad/s): with ``omega_0 =
    voltage kv`` and the stall torque ``tau_0 = voltage / (kv R)``,
    ``((throttle - 0.05) / 0.95 - omega_e / omega_0) tau_0`` above 5 % throttle, else 0.
    (docs/model.md, equation 4.19)"""
    thr = jnp.clip(controls.throttle, -1.0, 1.0)
    omega0 = engine.voltage * engine.kv
    tau0 = engine.voltage / (engine.kv * engine.resistance)
    return where(thr > 0.05, ((thr - 0.05) / 0.95 - omega_e / omega0) * tau0, 0.0)


def shaft_torque(engine, controls: EngineControls, omega_e, air: Air, *, charge=None,
                 n2=None):
    """The engine's shaft torque (N m) at engine speed `omega_e` (rad/s), for every engine
    class, dispatched statically on the class. (docs/model.md, equations 4.6, 4.16-4.19)

    **Arguments:** `engine` (one of :data:`ENGINE_CLASSES`, single or in the kernel layout);
    `controls` (:class:`EngineControls`); `omega_e` rad/s; `air` (:class:`Air`; flightjax's
    :class:`PistonEngine` and YASim's electric motor read only what they need: the density,
    nothing); `charge`, `n2`: YASim's lag states (None: settled). Shapes broadcast.

    **Returns:** N m, positive driving the propeller.
    """
    if isinstance(engine, PistonEngine):
        return engine_torque(engine, controls.throttle, omega_e, air.density)
    if isinstance(engine, YasimPistonEngine):
        return yasim_piston_torque(engine, controls, omega_e, air, charge)
    if isinstance(engine, YasimTurbineEngine):
        return yasim_turbine_torque(engine, controls, omega_e, air, n2)
    if isinstance(engine, YasimElectricEngine):
        return yasim_electric_torque(engine, controls, omega_e)
    raise v.InputError(f"engines: not an engine class: {type(engine).__name__}")
