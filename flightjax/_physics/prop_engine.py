"""YASim's procedures for a propeller and its engine: the torque balance its solver and
tools trim to (``stabilize``) and its one time step (``integrate``) (docs/model.md,
section 4.10).

flightjax's own dynamics do not use these: there the propeller speed and pitch are states
of the continuous equations (section 4.4) and the engines' lags are settled. These are for
re-creating what YASim's ``yasim`` and ``yasim-proptest`` tools compute, which trim every
thruster before each evaluation and step it once per table row.

Both work elementwise on any shape (one propeller ``()``, a stack ``(n,)``, the kernel's
``(n, *L)``) and in jnp: :func:`stabilize` solves the balance properly (a bracket, bisection
and an implicit-function correction, so its derivatives are those of the exact root in both
autodiff modes); ``method="yasim"`` runs YASim's own step-halving loop instead, pass for
pass, for a bug-compatible value.

Conventions: ``omega_e`` is the ENGINE speed (YASim's state), the propeller turns at
``gear_ratio * omega_e``; ``J`` (m) is YASim's pitch parameter, flightjax's ``J0_eff``
(``prop_pitch = log(J / J0)``); YASim's ``moment`` is ``spin * inertia * gear_ratio`` (so
that its engine-speed equation, with inertia ``|moment| gear_ratio = inertia
gear_ratio^2``, is flightjax's rotor equation 4.9).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from .. import _validation as v
from .atmosphere import Air
from .engine import (
    EngineControls,
    YasimPistonEngine,
    YasimTurbineEngine,
    shaft_torque,
    yasim_charge_step,
    yasim_n2_step,
    yasim_piston_torque,
    yasim_turbine_torque,
)
from .layout import where
from .propeller import Propeller, propeller_forces

__all__ = ["PropellerTrim", "YasimPropState", "PropellerStep", "stabilize", "integrate",
           "fixed_pitch_J", "READINGS", "YASIM_START_OMEGA"]

#: How a governed propeller's speed setting is read by :func:`stabilize`: YASim's trim reads
#: min/max-rpm as ENGINE speeds ("engine"), its runtime governor as PROPELLER speeds.
READINGS = ("engine", "propeller")

#: rad/s: the engine speed YASim's trim of a fixed-pitch propeller starts from.
YASIM_START_OMEGA = 52.0

_GRID = 12  # the fixed-pitch bracket search: omega_start * 2^k, |k| <= 12


class PropellerTrim(NamedTuple):
    """The result of :func:`stabilize`, each field of the inputs' broadcast shape.
    (docs/model.md, equation 4.24)

    - `omega_engine`: rad/s, the engine speed (YASim's state).
    - `J`: m, the pitch parameter (flightjax's ``J0_eff``).
    - `thrust`: N along the axis; `prop_torque`: N m, the aerodynamic torque at the
      propeller shaft; `engine_torque`: N m at the engine (settled lags).
    - `converged`: bool, the balance was solved (False: a fixed-pitch propeller whose
      engine cannot turn it within the bracket, or YASim's loop ran its 100 passes; a
      governed one on a pitch stop counts as converged, as in YASim).
    - `prop_omega`: rad/s (``gear_ratio * omega_engine``) and `prop_pitch`
      (``log(J / J0)``): the same point as flightjax state values.
    """

    omega_engine: Any
    J: Any
    thrust: Any
    prop_torque: Any
    engine_torque: Any
    converged: Any
    prop_omega: Any
    prop_pitch: Any


class YasimPropState(NamedTuple):
    """The state YASim steps for a propeller and its engine (:func:`integrate`).
    (docs/model.md, equation 4.25)

    - `omega_engine`: rad/s; `J`: m (YASim's pitch parameter);
    - `charge`: a piston engine's turbo charge (1: none; ignored by the other engines);
    - `n2`: % a turbine's N2 (ignored by the other engines).
    """

    omega_engine: Any
    J: Any
    charge: Any = 1.0
    n2: Any = 0.0


class PropellerStep(NamedTuple):
    """What one :func:`integrate` step reports (the values at the START of the step, as
    YASim stores them). (docs/model.md, equation 4.25)

    - `thrust`: N along the axis; `prop_torque`: N m at the propeller shaft;
      `engine_torque`: N m at the engine.
    - `reaction_torque`: N m along the axis on the airframe, YASim's ``-sign(moment) tau_e``
      (0 for a contra pair).
    - `angular_momentum`: kg m^2/s along the axis, YASim's ``omega_e moment gear_ratio``
      (after the step; 0 for a contra pair).
    """

    thrust: Any
    prop_torque: Any
    engine_torque: Any
    reaction_torque: Any
    angular_momentum: Any


def fixed_pitch_J(propeller: Propeller, pitch_command=0.0):
    """The pitch parameter (m) of a propeller that is not governed: ``J0``, or for a
    manual-pitch one ``J0 2^(2 - 4 clip(p, 0, 1))``. (docs/model.md, equation 4.15)"""
    manual = propeller.J0 * jnp.exp2(2.0 - 4.0 * jnp.clip(pitch_command, 0.0, 1.0))
    return where(propeller.manual_pitch > 0, manual, propeller.J0)


def _governed(propeller):
    return (propeller.governor_gain > 0) & ~(propeller.manual_pitch > 0)


def _trim_controls(controls: EngineControls) -> EngineControls:
    # YASim's trim runs the engine with magnetos on both and the starter off
    return controls._replace(magnetos=3.0, starter=0.0)


def _evaluate(propeller, engine, controls, v_axial, air, omega_e, J):
    """``(delta, thrust, prop torque, engine torque)``, ``delta = tau_e - gear tau_p``."""
    gear = propeller.gear_ratio
    thrust, tau_p = propeller_forces(propeller, v_axial, gear * omega_e, air.density, J0=J)
    tau_e = shaft_torque(engine, controls, omega_e, air)
    return tau_e - gear * tau_p, thrust, tau_p, tau_e


def _bisect(f, lo, hi, n: int):
    """``f(lo) > 0 >= f(hi)`` elementwise; `n` halvings, the midpoint of the last bracket."""

    def body(_, b):
        lo, hi = b
        mid = 0.5 * (lo + hi)
        pos = f(mid) > 0
        return where(pos, mid, lo), where(pos, hi, mid)

    shape = jnp.broadcast_shapes(jnp.shape(f(lo)), jnp.shape(lo), jnp.shape(hi))
    lo, hi = jax.lax.fori_loop(0, n, body, (jnp.broadcast_to(lo, shape),
                                            jnp.broadcast_to(hi, shape)))
    return 0.5 * (lo + hi)


def _implicit(f, x):
    """`x` (a root of `f`, found without derivatives) with the derivative of the exact root:
    ``x - (f(x) - sg f(x)) / sg f'(x)`` has the value `x` and, by the implicit-function
    theorem, the derivative ``-(df/dp) / f'`` in both autodiff modes."""
    x = jax.lax.stop_gradient(x)
    fx, dfx = jax.jvp(f, (x,), (jnp.ones_like(x),))
    dfx = jax.lax.stop_gradient(dfx)
    tiny = jnp.finfo(dfx.dtype).tiny ** 0.5
    ok = jnp.abs(dfx) > tiny
    return x - where(ok, (fx - jax.lax.stop_gradient(fx)) / where(ok, dfx, 1.0), 0.0)


def _solve(propeller, engine, controls, v_axial, air, omega_set, J_fixed, omega_start):
    """The exact balance: governed ``(omega_set, J*)``, fixed ``(omega*, J_fixed)``."""
    sg = jax.lax.stop_gradient
    P, E, C, V, A = sg((propeller, engine, controls, v_axial, air))
    dtype = jnp.result_type(omega_set, J_fixed, float)
    n_iter = 60 if dtype == jnp.float64 else 30

    # governed: the pitch, on log J between the stops; delta falls as the pitch coarsens
    def d_gov(P, E, C, V, A, x):
        return _evaluate(P, E, C, V, A, omega_set, jnp.exp(x))[0]

    lo, hi = jnp.log(P.J0_fine), jnp.log(P.J0_coarse)
    d_fine, d_coarse = d_gov(P, E, C, V, A, lo), d_gov(P, E, C, V, A, hi)
    x_gov = _bisect(lambda x: d_gov(P, E, C, V, A, x), lo, hi, n_iter + 8)
    x_gov = _implicit(lambda x: d_gov(propeller, engine, controls, v_axial, air, x), x_gov)
    J_gov = where(d_coarse >= 0, propeller.J0_coarse,
                  where(d_fine <= 0, propeller.J0_fine, jnp.exp(x_gov)))

    # fixed pitch: the engine speed, on log omega, bracketed from YASim's start in the
    # direction its loop walks (the first sign change it would meet)
    def d_fix(P, E, C, V, A, x):
        return _evaluate(P, E, C, V, A, jnp.exp(x), J_fixed)[0]

    x0 = jnp.broadcast_to(jnp.log(jnp.asarray(omega_start, dtype)), jnp.shape(d_fine))
    step = jnp.log(2.0)
    d0 = d_fix(P, E, C, V, A, x0)
    up = d0 > 0
    # the grid x0 +- k step, k = 1.._GRID, evaluated at once (a leading grid axis); the
    # first k whose sign has changed, in the direction of the walk, brackets the root
    k = jnp.arange(1, _GRID + 1, dtype=dtype).reshape((_GRID,) + (1,) * jnp.ndim(x0))
    x_up, x_dn = x0 + k * step, x0 - k * step
    hit = where(up, d_fix(P, E, C, V, A, x_up) <= 0, d_fix(P, E, C, V, A, x_dn) > 0)
    found = jnp.any(hit, axis=0)
    first = jnp.argmax(hit, axis=0).astype(dtype) + 1.0  # 1 where none: unused
    b_lo = where(found, where(up, x0 + (first - 1.0) * step, x0 - first * step), x0)
    b_hi = where(found, where(up, x0 + first * step, x0 - (first - 1.0) * step), x0)
    edge = where(up, x0 + _GRID * step, x0 - _GRID * step)
    x_fix = _bisect(lambda x: d_fix(P, E, C, V, A, x), b_lo, b_hi, n_iter)
    x_fix = _implicit(lambda x: d_fix(propeller, engine, controls, v_axial, air, x), x_fix)
    x_fix = where(found, x_fix, edge)

    governed = _governed(propeller)
    omega_e = where(governed, omega_set, jnp.exp(x_fix))
    J = where(governed, J_gov, J_fixed)
    return omega_e, J, governed | found


def _yasim_loop(propeller, engine, controls, v_axial, air, omega_set, J_fixed, omega_start,
                passes: int = 100):
    """YASim's trim loop, pass for pass (step 10, halved on each change of direction; the
    engine speed moves by the step, or the pitch by a factor 1 +- 0.005 step)."""
    governed = _governed(propeller)
    gear = propeller.gear_ratio
    inertia = propeller.inertia * gear**2  # |moment gear|
    dtype = jnp.result_type(omega_set, J_fixed, float)
    shape = jnp.shape(_evaluate(propeller, engine, controls, v_axial, air,
                                jnp.asarray(omega_start, dtype), J_fixed)[0] + omega_set)
    omega0 = jnp.broadcast_to(where(governed, omega_set, omega_start), shape).astype(dtype)
    J_start = where(governed, propeller.J0_coarse, J_fixed)  # scale(1e6): coarse stop
    J_start = jnp.broadcast_to(J_start, shape).astype(dtype)
    zero = jnp.zeros(shape, dtype)
    state0 = (omega0, J_start, zero + 10.0, jnp.zeros(shape, bool), jnp.zeros(shape, bool),
              zero, zero, zero)

    def body(_, s):
        omega, J, step, climbing, done, T_last, Qp_last, Qe_last = s
        d, T, Qp, Qe = _evaluate(propeller, engine, controls, v_axial, air, omega, J)
        T_last = where(done, T_last, T)
        Qp_last = where(done, Qp_last, Qp)
        Qe_last = where(done, Qe_last, Qe)
        stop = done | (jnp.abs(d / inertia) < 0.1)
        pos = d > 0
        halve = where(pos, ~climbing, climbing)
        step_new = where(halve, 0.5 * step, step)
        sign = where(pos, 1.0, -1.0)
        J_new = jnp.clip(J * (1.0 + sign * 0.005 * step_new), propeller.J0_fine,
                         propeller.J0_coarse)
        omega_new = omega + sign * step_new
        keep_ = stop
        omega = where(keep_ | governed, omega, omega_new)
        J = where(keep_ | ~governed, J, J_new)
        step = where(keep_, step, step_new)
        climbing = where(keep_, climbing, pos)
        return omega, J, step, climbing, stop, T_last, Qp_last, Qe_last

    omega, J, _, _, done, T, Qp, Qe = jax.lax.fori_loop(0, passes, body, state0)
    return omega, J, done, T, Qp, Qe


def _at_yasim_point(propeller, engine, controls, v_axial, air, omega_set, J_fixed, omega_l,
                    J_l, converged):
    """The point YASim's loop stopped at, with the derivatives of the exact root there
    (:func:`_implicit` at that point): on a pitch stop those of the stop, where the loop
    gave up none."""
    governed = _governed(propeller)
    J_imp = _implicit(lambda J: _evaluate(propeller, engine, controls, v_axial, air,
                                          omega_set, J)[0], J_l)
    w_imp = _implicit(lambda w: _evaluate(propeller, engine, controls, v_axial, air, w,
                                          J_fixed)[0], omega_l)
    sg = jax.lax.stop_gradient
    at_fine = J_l <= sg(propeller.J0_fine)
    at_coarse = J_l >= sg(propeller.J0_coarse)
    J_gov = where(at_fine, propeller.J0_fine, where(
        at_coarse, propeller.J0_coarse, where(converged, J_imp, J_l)))
    omega_e = where(governed, omega_set, where(converged, w_imp, omega_l))
    J = where(governed, J_gov, J_fixed)
    return omega_e, J


def stabilize(propeller: Propeller, engine, controls: EngineControls, v_axial, air: Air, *,
              speed_setting=None, pitch_command=0.0, reading: str = "engine",
              method: str = "solve", omega_start=YASIM_START_OMEGA) -> PropellerTrim:
    """The torque balance ``tau_e(omega_e) = gear tau_p(gear omega_e, J)`` that YASim's
    solver, its "max thrust" and yasim-proptest trim every propeller to (YASim's
    ``PropEngine::stabilize``). (docs/model.md, equation 4.24)

    A governed propeller (``governor_gain > 0``) holds its engine at the speed setting and
    the pitch ``J`` in ``[J0_fine, J0_coarse]`` balances the torques (on a stop when it
    cannot: the coarse stop if the engine is too strong, the fine one if too weak). A fixed
    (or manual) pitch propeller keeps ``J`` (:func:`fixed_pitch_J`) and the engine speed
    balances: the first root YASim's walk from `omega_start` meets (upwards if the engine
    torque exceeds the load there, else downwards), bracketed on ``omega_start 2^k``,
    ``|k| <= 12``. The engine runs with magnetos 3 and the starter off, lags settled.

    **Arguments:**

    - `propeller`: a :class:`Propeller` (any law; YASim's is ``law="yasim"``).
    - `engine`: an engine of :data:`flightjax._physics.engine.ENGINE_CLASSES`.
    - `controls`: :class:`flightjax._physics.engine.EngineControls` (its `magnetos` and
      `starter` are overridden: 3 and 0).
    - `v_axial`: m/s, airspeed along the axis (positive moving forward).
    - `air`: :class:`flightjax._physics.atmosphere.Air` (kg/m^3, Pa, K).
    - `speed_setting`: rad/s, a governed propeller's ``min + advance (max - min)`` of
      YASim's min/max-rpm; default ``propeller.omega_target``.
    - `pitch_command`: 0 .. 1, a manual-pitch propeller's PROPPITCH.
    - `reading`: ``"engine"`` (YASim's trim: the setting is the engine speed) or
      ``"propeller"`` (its runtime governor: the propeller speed, engine ``setting /
      gear_ratio``).
    - `method`: ``"solve"`` (the exact root, with implicit derivatives) or ``"yasim"``
      (YASim's loop, pass for pass: at most 100 passes, stopping at ``|delta| < 0.1
      inertia gear_ratio^2``; its values are YASim's, its derivatives those of the exact
      root evaluated at the point where the loop stopped, on a stop those of the stop,
      none where the loop gave up).
    - `omega_start`: rad/s, YASim's 52.

    **Returns:** a :class:`PropellerTrim`. All arguments broadcast elementwise.
    """
    if reading not in READINGS:
        raise v.InputError(f"reading: must be one of {READINGS}, got {reading!r}")
    if method not in ("solve", "yasim"):
        raise v.InputError(f"method: must be 'solve' or 'yasim', got {method!r}")
    controls = _trim_controls(controls)
    setting = propeller.omega_target if speed_setting is None else jnp.asarray(speed_setting)
    omega_set = setting if reading == "engine" else setting / propeller.gear_ratio
    J_fixed = fixed_pitch_J(propeller, pitch_command)
    if method == "solve":
        omega_e, J, converged = _solve(propeller, engine, controls, v_axial, air, omega_set,
                                       J_fixed, omega_start)
        _, thrust, tau_p, tau_e = _evaluate(propeller, engine, controls, v_axial, air,
                                            omega_e, J)
    else:
        omega_e, J, converged, thrust, tau_p, tau_e = _yasim_loop(
            *jax.lax.stop_gradient((propeller, engine, controls, v_axial, air, omega_set,
                                    J_fixed)), omega_start)
        omega_e, J = _at_yasim_point(propeller, engine, controls, v_axial, air, omega_set,
                                     J_fixed, omega_e, J, converged)
        _, *live = _evaluate(propeller, engine, controls, v_axial, air, omega_e, J)
        # YASim's values; where its loop converged, the same point evaluated with live
        # coefficients (for the derivatives); where it gave up, its last values
        thrust, tau_p, tau_e = (where(converged, a, b)
                                for a, b in zip(live, (thrust, tau_p, tau_e), strict=True))
    return PropellerTrim(omega_e, J, thrust, tau_p, tau_e, converged,
                         propeller.gear_ratio * omega_e, jnp.log(J / propeller.J0))


def integrate(propeller: Propeller, engine, state: YasimPropState, controls: EngineControls,
              v_axial, air: Air, dt, *, speed_setting=None, pitch_command=0.0):
    """One time step of YASim's propeller and engine (``PropEngine::integrate``): the forces
    at the current state, the engine's lag (turbo charge, turbine N2), an explicit Euler
    step of the engine speed, and YASim's multiplicative governor. (docs/model.md,
    equations 4.25-4.26)

    **Arguments:**

    - `propeller`, `engine`, `v_axial`, `air`, `pitch_command`: as :func:`stabilize`.
    - `state`: :class:`YasimPropState` (engine speed rad/s, ``J`` m, charge, N2 %).
    - `controls`: :class:`flightjax._physics.engine.EngineControls` as the thruster holds
      them (YASim steps with the thruster's own magnetos and starter: an unmapped MAGNETOS
      is 0 there, a dead engine).
    - `dt`: s.
    - `speed_setting`: rad/s, the governed propeller's setting, read here as the
      PROPELLER speed (YASim's runtime governor: engine target ``setting / gear_ratio``);
      default ``propeller.omega_target``.

    **Returns:** ``(new_state, PropellerStep)``. Elementwise; differentiable (the governor's
    switch and the stops are kinks).
    """
    gear = propeller.gear_ratio
    inertia = propeller.inertia * gear**2  # |moment gear|
    J = where(propeller.manual_pitch > 0, fixed_pitch_J(propeller, pitch_command), state.J)
    w = state.omega_engine
    thrust, tau_p = propeller_forces(propeller, v_axial, gear * w, air.density, J0=J)
    w = where(w == 0, 0.001, w)
    tau_p_e = gear * tau_p
    charge, n2 = state.charge, state.n2
    if isinstance(engine, YasimPistonEngine):
        tau_e = yasim_piston_torque(engine, controls, w, air, charge=charge)
        charge = yasim_charge_step(engine, controls, w, charge, dt)
    elif isinstance(engine, YasimTurbineEngine):
        n2 = yasim_n2_step(engine, controls, w, air, n2, dt)
        tau_e = yasim_turbine_torque(engine, controls, w, air, n2=n2)
    else:
        tau_e = shaft_torque(engine, controls, w, air)
    w = jnp.abs(w + dt * (tau_e - tau_p_e) / inertia)  # YASim reflects a negative speed
    moment_gear = propeller.spin * inertia
    step = PropellerStep(thrust, tau_p, tau_e, -propeller.spin * tau_e, w * moment_gear)
    setting = propeller.omega_target if speed_setting is None else jnp.asarray(speed_setting)
    governed = _governed(propeller)
    target = setting / gear  # engine speed
    ok = governed & (target > 0)
    want = tau_e * (w / where(ok, target, 1.0)) ** 2
    f = where(tau_p_e < want, 1.04, 1.0 / 1.04)
    err = jnp.abs((tau_p_e - want) / inertia)
    f = where(err < 10.0, 1.0 + (f - 1.0) * 0.1 * err, f)
    J_gov = jnp.clip(J * f, propeller.J0_fine, propeller.J0_coarse)
    J = where(ok, J_gov, J)
    return YasimPropState(w, J, charge, n2), step
