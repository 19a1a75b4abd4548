"""Trim: the state and controls of steady, straight flight, found on all axes at once.

Unknowns ``z`` (all scaled to order one): angle of attack ``alpha``, sideslip ``beta``,
throttle, elevator, aileron, rudder, and per propeller its speed and pitch state. Wings are
level (bank 0) and the flight path is given (airspeed, climb angle, heading). Residuals: the
body-axis accelerations ``dv_b/dt`` (m/s^2), angular accelerations ``dω/dt`` (rad/s^2),
and per propeller ``d(omega_p)/dt`` scaled by ``I_p / (rho V^2 S c)`` and the pitch rate.

The solver is the shared Levenberg-Marquardt iteration (:mod:`flightjax._solvers`) with
exact Jacobians (``jax.jacfwd``) inside ``lax.while_loop``, stopping when the largest
residual is below the tolerance or the iteration has stalled (no steady solution), so
:func:`trim_solve` compiles, batches with ``vmap`` and differentiates:
its output is the converged point plus one implicit Newton correction whose Jacobian is
held constant, so derivatives follow the implicit-function theorem,
``dz*/dp = -J^+ dr/dp`` (pseudo-inverse: directions that no residual sees, such as the pitch
of a fixed-pitch propeller, get zero derivative).

:func:`trim` is the checked entry point: it validates the inputs, runs the compiled solver,
and raises :class:`TrimError` (carrying the :class:`TrimResult`) with a message that names
the cause when there is no steady solution within the control limits.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._physics.atmosphere import isa
from .._physics.controls import Controls
from .._physics.derivative import state_derivative
from .._physics.rotations import quat_from_euler, quat_to_matrix
from .._physics.state import State
from .._solvers import levenberg_marquardt as _lm
from .._validation import InputError, as_array, is_concrete

__all__ = ["TrimResult", "TrimError", "trim", "trim_solve", "RESIDUAL_NAMES"]

#: Names of the first six residuals (body-axis accelerations, then angular accelerations).
RESIDUAL_NAMES = ("du/dt", "dv/dt", "dw/dt", "dp/dt", "dq/dt", "dr/dt")
_CONTROL_NAMES = ("throttle", "elevator", "aileron", "rudder")


class TrimResult(eqx.Module):
    """A trimmed flight condition (one aircraft; a batch adds leading axes).

    - `state`: the trimmed :class:`State` (position ``(0, 0, -altitude)``).
    - `controls`: the trimmed :class:`Controls`.
    - `alpha`, `beta`: rad, angle of attack and sideslip.
    - `climb_angle`: rad, flight-path angle (given, or solved in a glide).
    - `residuals`: ``(6 + 2 n_propellers,)`` at the solution: ``dv_b/dt`` (m/s^2),
      ``dω/dt`` (rad/s^2), then the scaled propeller-speed and pitch rates.
    - `converged`: bool, max |residual| below the tolerance.
    - `iterations`: int, Levenberg-Marquardt iterations taken (a diagnostic: the count to
      reach a tolerance depends on rounding).
    """

    state: State
    controls: Controls
    alpha: jnp.ndarray
    beta: jnp.ndarray
    climb_angle: jnp.ndarray
    residuals: jnp.ndarray
    converged: jnp.ndarray
    iterations: jnp.ndarray


class TrimError(InputError):
    """No steady flight within the limits; `.result` holds the best point found."""

    def __init__(self, message: str, result: TrimResult):
        super().__init__(message)
        self.result = result


def _unpack(aircraft: Aircraft, z, airspeed, altitude, climb_angle, heading, omega_ref,
            base_controls: Controls, glide: bool = False):
    n = aircraft.n_propellers
    alpha, beta, throttle, elevator, aileron, rudder = (z[i] for i in range(6))
    if glide:  # the third unknown is the flight-path angle; throttle stays as given
        climb_angle, throttle = throttle, jnp.asarray(base_controls.throttle, z.dtype)
    prop_omega = omega_ref * (1.0 + z[6:6 + n])
    prop_pitch = z[6 + n:6 + 2 * n]
    if n:
        # A fixed-pitch propeller's pitch state is not an unknown (it would trade off against
        # the throttle): hold it at 0 so the trim is unique.
        prop_pitch = jnp.where(aircraft.propellers.governor_gain > 0, prop_pitch, 0.0)
    v_b = airspeed * jnp.stack([jnp.cos(alpha) * jnp.cos(beta), jnp.sin(beta),
                                jnp.sin(alpha) * jnp.cos(beta)])
    # Pitch angle that puts the velocity on the climb angle with wings level
    # (Stevens & Lewis, "rate of climb constraint" with bank 0).
    a = jnp.cos(alpha) * jnp.cos(beta)
    b = jnp.sin(alpha) * jnp.cos(beta)
    sg = jnp.sin(climb_angle)
    theta = jnp.arctan2(a * b + sg * jnp.sqrt(jnp.maximum(a * a - sg * sg + b * b, 0.0)),
                        a * a - sg * sg)
    q_wb = quat_from_euler(jnp.zeros_like(theta), theta, heading)
    v_w = quat_to_matrix(q_wb) @ v_b
    state = State(p_w=jnp.stack([jnp.zeros_like(altitude), jnp.zeros_like(altitude),
                                 -altitude]),
                  v_w=v_w, q_wb=q_wb, omega_b=jnp.zeros(3, v_w.dtype), prop_omega=prop_omega,
                  prop_pitch=prop_pitch)
    controls = Controls(**{**{f.name: getattr(base_controls, f.name)
                              for f in dataclasses.fields(base_controls)},
                           "throttle": throttle, "elevator": elevator, "aileron": aileron,
                           "rudder": rudder})
    return state, controls, alpha, beta, climb_angle


def _residuals(aircraft, mp, z, args, glide):
    airspeed, altitude, climb_angle, heading, omega_ref, base = args
    state, controls, _, _, _ = _unpack(aircraft, z, airspeed, altitude, climb_angle, heading,
                                       omega_ref, base, glide)
    d = state_derivative(aircraft, mp, state, controls, jnp.zeros(3, z.dtype))
    R = quat_to_matrix(state.q_wb)
    dv_b = R.T @ d.v_w  # omega = 0, so dv_b/dt = R^T dv_w/dt
    rho = isa(altitude).density
    scale = aircraft.reference_area * aircraft.reference_chord * rho * airspeed**2
    prop = (aircraft.propellers.inertia * d.prop_omega / scale
            if aircraft.propellers is not None else d.prop_omega)
    return jnp.concatenate([dv_b, d.omega_b, prop, d.prop_pitch])


def _initial_guess(aircraft: Aircraft, dtype, glide: bool):
    n = aircraft.n_propellers
    z = jnp.zeros(6 + 2 * n, dtype)
    return z.at[0].set(0.05).at[2].set(-0.05 if glide else 0.5)


#: The trim's damping factors (down after a better step, up after a worse one): the
#: unknowns are scaled to order one and the residuals vanish at the solution, so the
#: iteration is best near Gauss-Newton; (10, 10) takes 79 iterations for the 18 trims of
#: the C172-like and UAV configs at three speeds and altitudes each, the shared default
#: (3, 4) 123.
_DAMPING = (10.0, 10.0)


def trim_solve(aircraft: Aircraft, airspeed, altitude, climb_angle=0.0, heading=0.0,
               controls: Controls | None = None, *, tol: float = 1e-10,
               max_iter: int = 100, z0=None, glide: bool = False) -> TrimResult:
    """The compiled trim solver (no checks, no exceptions): use inside ``jit``/``vmap``.

    **Arguments:** as :func:`trim`; `z0` an optional initial guess of the unknowns;
    `glide` (static) solves for the flight-path angle instead of the throttle.

    **Returns:** a :class:`TrimResult`; check ``converged``.
    """
    dtype = jnp.result_type(float)
    airspeed = jnp.asarray(airspeed, dtype)
    altitude = jnp.asarray(altitude, dtype)
    climb_angle = jnp.asarray(climb_angle, dtype)
    heading = jnp.asarray(heading, dtype)
    base = Controls() if controls is None else controls
    mp = aircraft.mass_properties()
    if aircraft.propellers is not None:
        omega_ref = jnp.where(aircraft.propellers.omega_target > 0,
                              aircraft.propellers.omega_target, 200.0)
    else:
        omega_ref = jnp.zeros((0,), dtype)
    args = (airspeed, altitude, climb_angle, heading, omega_ref, base)
    z_init = (_initial_guess(aircraft, dtype, glide) if z0 is None
              else jnp.asarray(z0, dtype))

    def res(z, ac=aircraft, mp=mp, args=args):
        return _residuals(ac, mp, z, args, glide)

    ac_c, args_c, mp_c = jax.lax.stop_gradient((aircraft, args, mp))

    def res_const(z):
        return _residuals(ac_c, mp_c, z, args_c, glide)

    linear = _lm.DenseNormalEquations(floor=1.0)  # the unknowns are scaled to order one
    rtol = _lm.default_tolerance(dtype)

    def evaluate(z):
        r, J = _lm.residuals_and_jacobian(res_const, z)
        # J itself rides along: the implicit correction below needs it at the solution
        return 0.5 * jnp.sum(r**2), (J.T @ J, J.T @ r, r, J)

    def cond(c):
        carry, k = c
        return (jnp.max(jnp.abs(carry.ne[2])) > tol) & ~carry.converged & (k < max_iter)

    def body(c):
        carry, k = c
        return _lm.iterate(carry, evaluate, linear, rtol, rtol, damping=_DAMPING), k + 1

    z_init = jax.lax.stop_gradient(z_init)
    n = z_init.shape[0]
    carry = _lm.start(z_init, 1e-3, (jnp.eye(n, dtype=dtype), jnp.zeros(n, dtype),
                                     jnp.full(n, jnp.inf, dtype), jnp.zeros((n, n), dtype)))
    # the loop's first pass only evaluates the start (k = -1: not counted as an
    # iteration); one copy of the Jacobian's program, not a second one before the loop
    carry, iters = jax.lax.while_loop(cond, body, (carry, jnp.asarray(-1)))
    z_star = carry.x
    z_star = jax.lax.stop_gradient(z_star)
    # Implicit-function correction: value ~ z*, derivative -J^+ dr/dp, with the Jacobian
    # the solver evaluated at z* (the carry's normal equations are those at its x)
    J_pinv = jnp.linalg.pinv(jax.lax.stop_gradient(carry.ne[3]), rtol=1e-10)
    z_out = z_star - J_pinv @ res(z_star)
    state, ctrl, alpha, beta, gamma = _unpack(aircraft, z_out, airspeed, altitude,
                                              climb_angle, heading, omega_ref, base, glide)
    residuals = res(z_out)
    converged = jnp.max(jnp.abs(jax.lax.stop_gradient(residuals))) <= 10 * tol
    return TrimResult(state=state, controls=ctrl, alpha=alpha, beta=beta, climb_angle=gamma,
                      residuals=residuals, converged=converged, iterations=iters)


_trim_jit = jax.jit(trim_solve, static_argnames=("tol", "max_iter", "glide"))


def _diagnose(aircraft: Aircraft, result: TrimResult, stall_alpha: float | None,
              glide: bool) -> str | None:
    """Why a trim is not a valid steady flight, or None if it is."""
    result = jax.device_get(result)  # one transfer for every value looked at below
    c = result.controls
    problems = []
    thr = float(c.throttle)
    if aircraft.n_propellers + aircraft.n_jets + aircraft.n_thrusters == 0 and not glide:
        problems.append("no propulsion: an aircraft without propellers, jets or thrusters "
                        "can only glide (trim with climb_angle=None)")
    elif thr > 1.0 + 1e-9:
        problems.append(f"not enough power: needs throttle {thr:.3g} > 1")
    if thr < -1e-9:
        problems.append(f"too much power even at idle: needs throttle {thr:.3g} < 0 "
                        "(descend, or the engine's idle power is too high)")
    for name in ("elevator", "aileron", "rudder"):
        v = float(getattr(c, name))
        if abs(v) > 1.0 + 1e-9:
            problems.append(f"not enough {name}: needs {name} {v:+.3g} outside [-1, 1]")
    alpha = float(result.alpha)
    if stall_alpha is not None and abs(np.tan(alpha)) > np.tan(stall_alpha):
        problems.append(f"angle of attack {np.degrees(alpha):.3g} deg is beyond the stall "
                        f"({np.degrees(stall_alpha):.3g} deg): too slow for this aircraft")
    if aircraft.propellers is not None and np.any(np.asarray(result.state.prop_omega) < 0):
        problems.append("a propeller would have to turn backwards")
    if not bool(result.converged):
        r = np.asarray(result.residuals)
        names = list(RESIDUAL_NAMES) + [f"prop[{i}] speed" for i in range(
            aircraft.n_propellers)] + [f"prop[{i}] pitch" for i in range(aircraft.n_propellers)]
        worst = int(np.argmax(np.abs(r)))
        problems.append(f"no steady solution found: largest residual {names[worst]} = "
                        f"{r[worst]:.3g} after {int(result.iterations)} iterations")
    return "; ".join(problems) if problems else None


def trim(aircraft: Aircraft, airspeed, altitude, climb_angle=0.0, *, heading=0.0,
         controls: Controls | None = None, stall_alpha: float | None = None,
         tol: float | None = None, max_iter: int = 100, check: bool = True) -> TrimResult:
    """Trim an aircraft in steady, straight, wings-level flight.

    **Arguments:**

    - `aircraft`: the :class:`Aircraft`.
    - `airspeed`: m/s, true airspeed (still air).
    - `altitude`: m, geometric altitude.
    - `climb_angle`: rad, flight-path angle (positive climbing); ``None`` trims a steady
      glide at the given throttle (default 0): the flight-path angle is solved instead of
      the throttle (for gliders, or an engine-out glide).
    - `heading`: rad, yaw angle of the body.
    - `controls`: fixed settings of the controls that are not solved for (flaps,
      propeller speed target, feather); throttle, elevator, aileron, rudder are solved.
    - `stall_alpha`: rad, the wing's stall angle, to refuse trims beyond it (optional).
    - `tol`: residual tolerance (default 1e-10 in float64, 1e-4 in float32).
    - `check`: raise :class:`TrimError` when the trim is not a valid steady flight.

    **Returns:** a :class:`TrimResult`. Differentiable with respect to the aircraft's
    coefficients and the flight condition (implicit-function gradient).

    Raises :class:`TrimError` with the cause (not enough power or elevator, beyond the
    stall, no convergence) and the per-axis residuals, never a silent wrong answer.
    """
    airspeed = as_array("airspeed", airspeed, (), host=True)
    altitude = as_array("altitude", altitude, (), host=True)
    glide = climb_angle is None
    climb_angle = as_array("climb_angle", 0.0 if glide else climb_angle, (), host=True)
    if is_concrete(airspeed) and not float(airspeed) > 0:
        raise InputError(f"airspeed: must be > 0, got {float(airspeed)!r}")
    if tol is None:
        tol = 1e-10 if airspeed.dtype == jnp.float64 else 1e-4
    result = _trim_jit(aircraft, airspeed, altitude, climb_angle, heading, controls,
                       tol=tol, max_iter=max_iter, glide=glide)
    if check and is_concrete(result.residuals):
        why = _diagnose(aircraft, result, stall_alpha, glide)
        if why is not None:
            r = np.asarray(result.residuals)
            detail = ", ".join(f"{n} = {v:.2g}" for n, v in zip(RESIDUAL_NAMES, r[:6],
                                                                 strict=True))
            raise TrimError(f"trim at {float(airspeed):.4g} m/s, {float(altitude):.5g} m: "
                            f"{why} (residuals: {detail})", result)
    return result
