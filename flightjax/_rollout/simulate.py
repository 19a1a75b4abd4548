"""Rollouts of one aircraft: :func:`simulate`, :func:`simulate_with_status` and the checked
forms, on the one rollout loop (:func:`flightjax._rollout.rollout.rollout`) and the one
kernel (lane shape ``()``)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from jax.custom_derivatives import SymbolicZero

from .._physics import derivative as dk
from .._physics.aircraft import Aircraft
from .._physics.controls import Controls, checked_fields
from .._physics.state import State
from .._validation import InputError, as_array, host_or_traced, is_concrete
from .health import Envelope, SimStatus, check_status
from .integrator import rk4_step
from .rollout import CONTROL_FIELDS, rollout

__all__ = ["simulate", "simulate_step", "simulate_with_status", "simulate_checked",
           "flight_status", "rollout_inputs"]


def rollout_inputs(aircraft: Aircraft, state0: State, dt, n_steps: int,
                   controls: Controls | None, wind_w):
    """Validate the inputs of a one-aircraft rollout and bring them to the loop's form:
    ``(dt, ctrl, wind)`` with `ctrl` one ``(1, t)`` array per control field and `wind`
    ``(1, t, 3)``.

    Raises :class:`flightjax.InputError` naming the field (concrete values only).
    """
    if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 1:
        raise InputError(f"n_steps: must be a positive integer, got {n_steps!r}")
    if not isinstance(aircraft, Aircraft):
        raise InputError(f"aircraft: expected an Aircraft, got {type(aircraft).__name__}")
    if not isinstance(state0, State):
        raise InputError(f"state0: expected a State, got {type(state0).__name__}")
    state0.validate(aircraft.n_propellers)
    # concrete inputs stay NumPy arrays until the compiled program transfers them: no
    # eager JAX operation here (each is a dispatch of its own, docs/performance.md)
    dt = as_array("dt", dt, (), host=True)
    if is_concrete(dt) and not float(dt) > 0:
        raise InputError(f"dt: must be > 0, got {float(dt)!r}")
    fields = checked_fields(controls, n_steps, host=True)
    dtype = state0.v_w.dtype
    ctrl = tuple(None if (x := fields[f]) is None
                 else host_or_traced(x, dtype).reshape((1, -1)) for f in CONTROL_FIELDS)
    if wind_w is None:
        wind = np.zeros((1, 1, 3), dtype)
    else:
        shape = (3,) if np.ndim(wind_w) == 1 else (n_steps, 3)
        wind = host_or_traced(as_array("wind_w", wind_w, shape, host=True),
                              dtype).reshape((1, -1, 3))
    return dt, ctrl, wind


def _rollout_one(aircraft, state0, dt, ctrl, wind, one, n_steps, envelope, unroll_stages):
    # `one` is an argument of the compiled program, not a constant, so that XLA cannot
    # fold the materialisations of flightjax._physics.layout.keep (x / 1) away: with it
    # folded, one c172 rollout step compiled to 160 kernels instead of 149 and ran 1.35x
    # slower (issue 15)
    prep = dk.prepare(aircraft, one=one)
    return rollout(prep, state0, dt, ctrl, wind, n_lanes=0, n_steps=n_steps,
                   envelope=envelope, unroll_stages=unroll_stages)


@functools.partial(jax.custom_jvp, nondiff_argnums=(7,))
def _rollout_unrolled(aircraft, state0, dt, ctrl, wind, one, envelope, n_steps):
    """The rollout with RK4's stages written out (the faster forward program), whose
    derivatives are those of the rollout with the stages in a loop (the same map to
    rounding, in a program a quarter the size: ``jax.grad`` of a 60-step c172 rollout
    traced, lowered and compiled in a third of the time)."""
    return _rollout_one(aircraft, state0, dt, ctrl, wind, one, n_steps, envelope, True)


def _rollout_unrolled_jvp(n_steps, primals, tangents):
    # only the inputs with a tangent are differentiated (the others, the aircraft's
    # integer indices among them, are closed over as constants)
    flat, tree = jax.tree.flatten(primals)
    flat_t = tree.flatten_up_to(tangents)
    live = [not isinstance(t, SymbolicZero) for t in flat_t]

    def looped(*live_primals):
        it = iter(live_primals)
        *args, envelope = tree.unflatten([next(it) if d else p
                                          for p, d in zip(flat, live, strict=True)])
        return _rollout_one(*args, n_steps, envelope, False)

    return jax.jvp(looped, [p for p, d in zip(flat, live, strict=True) if d],
                   [t for t, d in zip(flat_t, live, strict=True) if d])


_rollout_unrolled.defjvp(_rollout_unrolled_jvp, symbolic_zeros=True)


def _simulate_impl(aircraft, state0, dt, ctrl, wind, one, n_steps, envelope,
                   unroll_stages=True):
    if unroll_stages:
        return _rollout_unrolled(aircraft, state0, dt, ctrl, wind, one, envelope, n_steps)
    return _rollout_one(aircraft, state0, dt, ctrl, wind, one, n_steps, envelope,
                        unroll_stages)


_simulate = jax.jit(_simulate_impl, static_argnames=("n_steps", "unroll_stages"))


def _one(state0: State):
    """The runtime 1.0 of :func:`flightjax._physics.layout.keep`, in the state's dtype (a
    NumPy scalar array: the compiled program's argument, not an eager JAX operation)."""
    return np.ones((), jnp.result_type(state0.v_w))


def simulate(aircraft: Aircraft, state0: State, dt, n_steps: int,
             controls: Controls | None = None, wind_w=None) -> State:
    """Roll one aircraft forward with fixed-step RK4 (docs/model.md, section 6).

    **Arguments:**

    - `aircraft`: the :class:`Aircraft` parameters.
    - `state0`: the initial :class:`State`.
    - `dt`: step, s (a traced value: changing it does not recompile).
    - `n_steps`: number of steps (static: one compilation per value).
    - `controls`: a :class:`Controls` whose fields are scalars (constant) or have shape
      ``(n_steps,)`` (one value per step, held over the step); default: all zero.
    - `wind_w`: wind, m/s, world axes: ``(3,)`` constant or ``(n_steps, 3)`` per step;
      default still air.

    **Returns:** a :class:`State` whose leaves have a leading time axis of length
    ``n_steps + 1`` (the initial state first), sampled every `dt`.

    Compiled with ``jax.jit`` on first use for each shape; works under ``vmap`` (over
    states, aircraft, controls), ``grad``, ``jacfwd`` and an outer ``jit``. Concrete inputs
    are validated first and raise :class:`flightjax.InputError` naming the field. For
    many aircraft, :func:`flightjax.simulate_batch` runs the same kernel with the batch as
    its lanes (several times faster than ``vmap`` of this). The forward rollout writes out
    RK4's four stages; its derivatives are taken through the stages in a loop (the same
    values to rounding, a program a quarter the size: docs/model.md, section 6), so under
    ``jvp`` or ``grad`` the primal trajectory is that of the looped rollout.
    """
    dt, ctrl, wind = rollout_inputs(aircraft, state0, dt, n_steps, controls, wind_w)
    return _simulate(aircraft, state0, dt, ctrl, wind, _one(state0), n_steps=n_steps,
                     envelope=None)


def simulate_looped(aircraft: Aircraft, state0: State, dt, n_steps: int,
                    controls: Controls | None = None, wind_w=None) -> State:
    """:func:`simulate` with RK4's stages in a loop (a smaller program: the fits use it,
    whose Jacobians compile 2.6 times faster so; the same values to rounding)."""
    dt, ctrl, wind = rollout_inputs(aircraft, state0, dt, n_steps, controls, wind_w)
    return _simulate(aircraft, state0, dt, ctrl, wind, _one(state0), n_steps=n_steps,
                     envelope=None, unroll_stages=False)


def simulate_step(aircraft: Aircraft, state: State, dt, controls: Controls | None = None,
                  wind_w=None) -> State:
    """One RK4 step of one aircraft, quaternion renormalised (not compiled: use inside
    your own ``jit``; :func:`simulate` is the compiled rollout).

    **Arguments:** as for :func:`simulate`, with scalar controls and a ``(3,)`` wind.

    **Returns:** the :class:`State` after `dt` seconds.
    """
    controls = Controls() if controls is None else controls
    wind_w = jnp.zeros(3, state.v_w.dtype) if wind_w is None else jnp.asarray(wind_w)
    prep = dk.prepare(aircraft)
    inputs = dk.frames(prep, controls.channels())
    return dk.renormalize(rk4_step(lambda y: dk.derivative(prep, y, inputs, wind_w), state,
                                   dt))


@functools.cache
def _default_envelope() -> Envelope:
    """``Envelope()`` with NumPy leaves, built once (on first use, not at import): its
    converters are eager JAX operations, a dispatch each per call."""
    return jax.tree.map(np.asarray, Envelope())


def simulate_with_status(aircraft: Aircraft, state0: State, dt, n_steps: int,
                         controls: Controls | None = None, wind_w=None, *,
                         envelope: Envelope | None = None) -> tuple[State, SimStatus]:
    """:func:`simulate` with a health status computed inside the compiled scan.

    **Arguments:** as :func:`simulate` (`aircraft`, `state0`, `dt` s, `n_steps` static,
    `controls` scalars or ``(n_steps,)``, `wind_w` m/s ``(3,)`` or ``(n_steps, 3)``), plus
    `envelope`: the valid :class:`Envelope` (default ``Envelope()``).

    **Returns:** ``(trajectory, status)``: a :class:`State` with a leading time axis of
    ``n_steps + 1`` and a :class:`SimStatus`. After a divergence the trajectory holds the
    last finite state (``status.first_bad_step`` says where).

    Works under ``vmap`` (one status per aircraft), ``jit``, ``grad`` and ``jacfwd``; the
    gradient of a diverged aircraft is that of its held (finite) trajectory
    (:func:`flightjax._rollout.health.masked`). Concrete inputs are validated as in
    :func:`simulate`; as there, derivatives are taken through RK4's stages in a loop.
    """
    dt, ctrl, wind = rollout_inputs(aircraft, state0, dt, n_steps, controls, wind_w)
    envelope = _default_envelope() if envelope is None else envelope
    if not isinstance(envelope, Envelope):
        raise InputError(f"envelope: expected a flightjax.Envelope, got "
                         f"{type(envelope).__name__}")
    dtype = state0.v_w.dtype
    envelope = jax.tree.map(lambda x: host_or_traced(x, dtype), envelope)
    return _simulate(aircraft, state0, dt, ctrl, wind, _one(state0), n_steps=n_steps,
                     envelope=envelope)


def simulate_checked(aircraft: Aircraft, state0: State, dt, n_steps: int,
                     controls: Controls | None = None, wind_w=None, *,
                     envelope: Envelope | None = None, in_axes=None,
                     check_envelope: bool = True) -> State:
    """:func:`simulate_with_status`, then raise :class:`flightjax.SimulationError` on
    failure.

    **Arguments:** as :func:`simulate_with_status`, plus

    - `in_axes`: None for one aircraft; else the ``jax.vmap`` in_axes of
      ``(aircraft, state0, dt, controls, wind_w)`` for a batch (e.g. ``(0, None, None,
      None, None)`` for a fleet flying from one state), and errors name each failing
      aircraft's index.
    - `check_envelope`: also raise when an aircraft leaves the envelope (default True).

    **Returns:** the trajectory (batched like the call) when every aircraft stayed finite
    (and inside the envelope). Must be called outside ``jit``: the check is in Python.
    """
    if in_axes is None:
        traj, status = simulate_with_status(aircraft, state0, dt, n_steps, controls, wind_w,
                                            envelope=envelope)
    else:
        controls = Controls() if controls is None else controls
        if wind_w is None:
            wind_w = jnp.zeros(3, state0.v_w.dtype)
        dt = jnp.asarray(dt, state0.v_w.dtype)

        def one(a, s, d, c, w):
            return simulate_with_status(a, s, d, n_steps, c, w, envelope=envelope)

        traj, status = jax.vmap(one, in_axes=in_axes)(aircraft, state0, dt, controls, wind_w)
    if any(not is_concrete(x) for x in jax.tree.leaves(status)):
        raise InputError("simulate_checked: called under jit/vmap/grad, where it cannot "
                         "raise; use simulate_with_status and check the status")
    check_status(status, dt, envelope=check_envelope, trajectory=traj)
    return traj


def flight_status(aircraft: Aircraft, flights, *, dt=None,
                  envelope: Envelope | None = None) -> SimStatus:
    """Fly `aircraft` along each recorded flight (from its first sample, with its recorded
    controls) and return one :class:`SimStatus` per flight, stacked: the health check of a
    fitted aircraft against the data it was fitted to.

    **Arguments:**

    - `aircraft`: the :class:`Aircraft` (e.g. ``fit(...).aircraft``).
    - `flights`: a :class:`flightjax.FlightData` or a sequence of them (``p_w, v_w, q_wb,
      omega_b`` and the controls recorded; ``prop_omega`` with propellers).
    - `dt`: s, the step; default each flight's mean sample interval (the data are
      resampled onto the uniform grid first when they are not uniform).
    - `envelope`: the valid :class:`Envelope` (default ``Envelope()``).

    **Returns:** a :class:`SimStatus` whose leaves have a leading ``(n_flights,)`` axis;
    :func:`flightjax.check_status` turns it into an error naming the flight, the step and
    the time.
    """
    from .._io.flight_data import FlightData

    flights = [flights] if isinstance(flights, FlightData) else list(flights)
    if not flights:
        raise InputError("flights: need at least one FlightData")
    statuses = []
    for i, data in enumerate(flights):
        if not isinstance(data, FlightData):
            raise InputError(f"flights[{i}]: expected a FlightData, got {type(data).__name__}")
        t = np.asarray(data.t)
        if t.shape[0] < 2:
            raise InputError(f"flights[{i}]: needs at least two samples, got {t.shape[0]}")
        step = float(np.mean(np.diff(t))) if dt is None else float(dt)
        if not np.allclose(np.diff(t), step, rtol=1e-6, atol=0.0):
            data = data.resample(step)
        n = data.n_samples - 1
        prop = None if aircraft.n_propellers else ()
        _, st = simulate_with_status(aircraft, data.initial_state(prop_omega=prop), step, n,
                                     controls=data.controls(), envelope=envelope)
        statuses.append(st)
    return jax.tree.map(lambda *x: jnp.stack(x), *statuses)
