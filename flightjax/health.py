"""Runtime health of rollouts: a status per aircraft, computed inside the compiled scan.

:func:`simulate_with_status` is :func:`flightjax.simulate` plus a :class:`SimStatus`:

- `finite` / `first_bad_step`: the first time index whose state is not finite (NaN or
  inf). From there on the aircraft's state is **held** at its last finite value, so a
  diverging aircraft cannot put NaN into a reduction over a batch (a mean loss, a plot's
  axis limits), and its gradient contributions after the divergence are exactly zero (see
  below), so it does not spoil the gradient of the others either.
- `envelope_ok` / `first_out_of_envelope_step` / `envelope_flags`: the first time index
  whose (finite) state is outside the valid :class:`Envelope`, and which limits it broke.
  Leaving the envelope is reported only; the rollout goes on unchanged.

Everything is computed with ``jnp.where`` inside the scan: no exception inside ``jit`` or
``vmap``, one compilation per shape, and under ``vmap`` every aircraft gets its own
status. The checked mode, :func:`simulate_checked` (or :func:`check_status` after your own
batched call), runs the compiled rollout and then raises :class:`SimulationError` in
Python, naming the step, the time and the aircraft's index in the batch.

Gradients through a divergence. A step whose output is not finite is discarded by a
``where``; but reverse mode still multiplies the discarded step's (non-finite) partial
derivatives by the zero cotangent, and ``0 * nan = nan`` would reach every shared
parameter. The step is therefore wrapped in a ``custom_jvp`` whose tangent rule masks the
input tangents of a non-finite step (double-where, MODEL.md section 6, applied to a
whole step): forward and reverse mode then give exactly the derivative of the held
trajectory. Nothing changes for a step whose output is finite.

The valid envelope (defaults; docs/reliability.md): airspeed <= 200 m/s, body rate
``|omega_b| <= 20 rad/s``, altitude in [-500 m, 20 km], propeller speeds
``|prop_omega| <= 3000 rad/s``, pitch states ``|prop_pitch| <= 10``. The NaN/inf sweep
(``tests/test_nan_sweep.py``) samples exactly this box: inside it, loads, derivatives and
all their gradients are finite. Outside it the model is not validated (no compressibility
above ~0.6 Mach, the standard atmosphere beyond 20 km is not what flight needs), and
nothing guarantees a finite result.
"""

from __future__ import annotations

import collections

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._validation import InputError, as_array, is_concrete
from .aircraft import Aircraft
from .controls import Controls
from .simulate import _step
from .state import State

__all__ = ["Envelope", "SimStatus", "SimulationError", "ENVELOPE_LIMITS",
           "simulate_with_status", "simulate_checked", "check_status", "describe_status",
           "flight_status"]

#: How many times the compiled rollout has been traced (for recompile tests).
TRACE_COUNTS: collections.Counter = collections.Counter()

#: Names of the bits of ``SimStatus.envelope_flags``, lowest bit first.
ENVELOPE_LIMITS = ("airspeed", "body rate", "altitude", "propeller speed", "pitch state")


class Envelope(eqx.Module):
    """The valid envelope of a rollout (array leaves: changing a limit does not recompile).

    - `max_airspeed`: m/s, ``|v_w - wind_w|``.
    - `max_rate`: rad/s, ``|omega_b|`` (Euclidean norm).
    - `min_altitude`, `max_altitude`: m, geometric altitude ``-p_w[2]``.
    - `max_prop_speed`: rad/s, ``|prop_omega|`` of every propeller.
    - `max_pitch`: ``|prop_pitch|`` of every propeller (log pitch ratio).
    """

    max_airspeed: jax.Array = eqx.field(converter=jnp.asarray, default=200.0)
    max_rate: jax.Array = eqx.field(converter=jnp.asarray, default=20.0)
    min_altitude: jax.Array = eqx.field(converter=jnp.asarray, default=-500.0)
    max_altitude: jax.Array = eqx.field(converter=jnp.asarray, default=20000.0)
    max_prop_speed: jax.Array = eqx.field(converter=jnp.asarray, default=3000.0)
    max_pitch: jax.Array = eqx.field(converter=jnp.asarray, default=10.0)

    def violations(self, state: State, wind_w) -> jax.Array:
        """``int32`` bitmask of the limits `state` breaks (0: inside); bit ``i`` is
        :data:`ENVELOPE_LIMITS` ``[i]``. One aircraft; NaN breaks every limit."""
        airspeed2 = jnp.sum((state.v_w - wind_w) ** 2)
        rate2 = jnp.sum(state.omega_b ** 2)
        alt = -state.p_w[2]
        checks = [
            ~(airspeed2 <= self.max_airspeed ** 2),
            ~(rate2 <= self.max_rate ** 2),
            ~((alt >= self.min_altitude) & (alt <= self.max_altitude)),
            ~jnp.all(jnp.abs(state.prop_omega) <= self.max_prop_speed),
            ~jnp.all(jnp.abs(state.prop_pitch) <= self.max_pitch),
        ]
        bits = [c.astype(jnp.int32) << i for i, c in enumerate(checks)]
        return bits[0] | bits[1] | bits[2] | bits[3] | bits[4]


class SimStatus(eqx.Module):
    """Health of one rollout (under ``vmap``, every leaf gets the batch's leading axes).

    - `finite`: bool, every state of the trajectory was finite.
    - `first_bad_step`: int32, time index of the first non-finite state, -1 if none. The
      trajectory holds the last finite state from there on.
    - `envelope_ok`: bool, every (finite) state was inside the :class:`Envelope`.
    - `first_out_of_envelope_step`: int32, first time index outside it, -1 if none (0: the
      initial state).
    - `envelope_flags`: int32 bitmask of the limits broken at that index
      (:data:`ENVELOPE_LIMITS`), 0 if none.

    Time index ``k`` is the state at ``t = k dt`` (index 0 is the initial state).
    """

    finite: jax.Array
    first_bad_step: jax.Array
    envelope_ok: jax.Array
    first_out_of_envelope_step: jax.Array
    envelope_flags: jax.Array

    @property
    def ok(self) -> jax.Array:
        """Finite and inside the envelope."""
        return self.finite & self.envelope_ok


class SimulationError(InputError):
    """A checked rollout diverged or left its envelope.

    - `status`: the :class:`SimStatus` (batched like the call).
    - `trajectory`: the :class:`State` trajectory (finite: diverged aircraft are held).
    - `indices`: list of batch indices (tuples; ``()`` for a single aircraft) that failed.
    """

    def __init__(self, message, status, trajectory, indices):
        super().__init__(message)
        self.status = status
        self.trajectory = trajectory
        self.indices = indices


def _all_finite(tree) -> jax.Array:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.bool_(True)


@jax.custom_jvp
def _masked_step(aircraft, mp, state, controls, wind_w, dt):
    """One RK4 step whose tangents are masked to zero where its output is not finite."""
    return _step(aircraft, mp, state, controls, wind_w, dt, looped=True)


@_masked_step.defjvp
def _masked_step_jvp(primals, tangents):
    out = _step(*primals, looped=True)
    bad = ~_all_finite(out)
    # Mask the INPUT tangents, so that the transpose (reverse mode) selects zeros instead
    # of multiplying the step's non-finite partials by a zero cotangent.
    tangents = jax.tree.map(lambda t: jnp.where(bad, jnp.zeros_like(t), t), tangents)
    _, t_out = jax.jvp(lambda *a: _step(*a, looped=True), primals, tangents)
    t_out = jax.tree.map(lambda t: jnp.where(bad, jnp.zeros_like(t), t), t_out)
    return out, t_out


def _select(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def _rollout_status_impl(aircraft, state0, dt, controls, wind_w, envelope, n_steps):
    TRACE_COUNTS["simulate_with_status"] += 1
    mp = aircraft.mass_properties()
    ctrl_series = jax.tree.map(lambda x: x.ndim > 0, controls)
    wind_series = wind_w.ndim == 2
    i32 = jnp.int32
    w0 = wind_w[0] if wind_series else wind_w
    flags0 = envelope.violations(state0, w0)
    ok0 = _all_finite(state0)
    first_bad0 = jnp.where(ok0, i32(-1), i32(0))
    first_env0 = jnp.where(ok0 & (flags0 != 0), i32(0), i32(-1))
    carry0 = (state0, first_bad0, first_env0, jnp.where(first_env0 == 0, flags0, i32(0)))

    def body(carry, k):
        state, first_bad, first_env, env_flags = carry
        c = jax.tree.map(lambda x, s: x[k] if s else x, controls, ctrl_series)
        w = wind_w[k] if wind_series else wind_w
        new = _masked_step(aircraft, mp, state, c, w, dt)
        diverged = first_bad >= 0
        ok = _all_finite(new)
        state = _select(diverged | ~ok, state, new)  # hold the last finite state
        first_bad = jnp.where(~diverged & ~ok, (k + 1).astype(i32), first_bad)
        flags = envelope.violations(state, w)
        leaves = (first_env < 0) & ok & ~diverged & (flags != 0)
        first_env = jnp.where(leaves, (k + 1).astype(i32), first_env)
        env_flags = jnp.where(leaves, flags, env_flags)
        return (state, first_bad, first_env, env_flags), state

    (_, first_bad, first_env, env_flags), traj = jax.lax.scan(body, carry0,
                                                              jnp.arange(n_steps))
    traj = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), state0, traj)
    status = SimStatus(finite=first_bad < 0, first_bad_step=first_bad,
                       envelope_ok=first_env < 0, first_out_of_envelope_step=first_env,
                       envelope_flags=env_flags)
    return traj, status


_rollout_status = jax.jit(_rollout_status_impl, static_argnames=("n_steps",))


def simulate_with_status(aircraft: Aircraft, state0: State, dt, n_steps: int,
                         controls: Controls | None = None, wind_w=None, *,
                         envelope: Envelope | None = None) -> tuple[State, SimStatus]:
    """:func:`flightjax.simulate` with a health status computed inside the compiled scan.

    **Arguments:** as :func:`flightjax.simulate` (`aircraft`, `state0`, `dt` s, `n_steps`
    static, `controls` scalars or ``(n_steps,)``, `wind_w` m/s ``(3,)`` or
    ``(n_steps, 3)``), plus `envelope`: the valid :class:`Envelope` (default
    ``Envelope()``).

    **Returns:** ``(trajectory, status)``: a :class:`State` with a leading time axis of
    ``n_steps + 1`` and a :class:`SimStatus`. After a divergence the trajectory holds the
    last finite state (``status.first_bad_step`` says where).

    Works under ``vmap`` (one status per aircraft), ``jit``, ``grad`` and ``jacfwd``; the
    gradient of a diverged aircraft is that of its held (finite) trajectory. Concrete
    inputs are validated as in :func:`flightjax.simulate`.
    """
    if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 1:
        raise InputError(f"n_steps: must be a positive integer, got {n_steps!r}")
    state0.validate(aircraft.n_propellers)
    dt = as_array("dt", dt, ())
    if is_concrete(dt) and not float(dt) > 0:
        raise InputError(f"dt: must be > 0, got {float(dt)!r}")
    controls = Controls() if controls is None else controls
    controls = controls.validated(n_steps)
    if wind_w is None:
        wind_w = jnp.zeros(3, state0.v_w.dtype)
    else:
        shape = (3,) if np.ndim(wind_w) == 1 else (n_steps, 3)
        wind_w = as_array("wind_w", wind_w, shape)
    envelope = Envelope() if envelope is None else envelope
    if not isinstance(envelope, Envelope):
        raise InputError(f"envelope: expected a flightjax.Envelope, got "
                         f"{type(envelope).__name__}")
    dtype = state0.v_w.dtype
    envelope = jax.tree.map(lambda x: jnp.asarray(x, dtype), envelope)
    return _rollout_status(aircraft, state0, dt, controls, wind_w, envelope, n_steps=n_steps)


def describe_status(status: SimStatus, dt=None, *, envelope: bool = True,
                    limit: int = 10, label: str = "aircraft") -> tuple[list[str], list[tuple]]:
    """Readable problems of a (possibly batched) concrete :class:`SimStatus`.

    **Arguments:** `status`; `dt` (s, optional: adds the time of each event); `envelope`:
    also report envelope exits; `limit`: at most this many lines (a final line counts the
    rest); `label`: what a batch entry is called (``"flight"`` for :func:`flight_status`).

    **Returns:** ``(lines, indices)``: one line per failing aircraft, e.g.
    ``"aircraft 3: diverged at step 52 (t = 0.52 s): non-finite state; the last finite
    state is held"``, and the failing batch indices (tuples; ``()`` unbatched).
    """
    leaves = jax.tree.leaves(status)
    if any(not is_concrete(x) for x in leaves):
        raise InputError("status: cannot describe a traced status (call outside jit)")
    bad = np.asarray(status.first_bad_step)
    env = np.asarray(status.first_out_of_envelope_step)
    flags = np.asarray(status.envelope_flags)
    failing = (bad >= 0) | ((env >= 0) if envelope else False)
    indices = [tuple(int(i) for i in idx) for idx in np.argwhere(failing)]
    dt = None if dt is None else np.asarray(dt)

    def when(k, idx):
        if dt is None:
            return f"step {k}"
        t = k * (float(dt[idx]) if dt.ndim and dt.shape else float(dt))
        return f"step {k} (t = {t:.6g} s)"

    lines = []
    for idx in indices[:limit]:
        who = label if not idx else f"{label} {idx[0] if len(idx) == 1 else idx}"
        parts = []
        if envelope and env[idx] >= 0:
            names = [n for i, n in enumerate(ENVELOPE_LIMITS) if int(flags[idx]) >> i & 1]
            parts.append(f"left the valid envelope at {when(int(env[idx]), idx)} "
                         f"({', '.join(names)} beyond its limit)")
        if bad[idx] >= 0:
            parts.append(f"diverged at {when(int(bad[idx]), idx)}: non-finite state; the "
                         "last finite state is held")
        lines.append(f"{who}: " + "; ".join(parts))
    if len(indices) > limit:
        lines.append(f"... and {len(indices) - limit} more")
    return lines, indices


def check_status(status: SimStatus, dt=None, *, envelope: bool = True,
                 trajectory: State | None = None, label: str = "aircraft") -> None:
    """Raise :class:`SimulationError` if any aircraft of a concrete (possibly batched)
    status diverged, or (with `envelope`) left the valid envelope.

    The checked mode for your own ``vmap``/``jit`` calls of :func:`simulate_with_status`:
    the status is computed in the compiled code; this raises outside it, naming the step
    (and the time, given `dt`) and each failing aircraft's index in the batch.
    """
    lines, indices = describe_status(status, dt, envelope=envelope, label=label)
    if indices:
        n = int(np.size(np.asarray(status.finite)))
        head = (f"{len(indices)} of {n} {label}{'s' if label != 'aircraft' else ''} failed"
                if np.ndim(status.finite) else "the rollout failed")
        raise SimulationError(head + ":\n  " + "\n  ".join(lines), status, trajectory,
                              indices)


def simulate_checked(aircraft: Aircraft, state0: State, dt, n_steps: int,
                     controls: Controls | None = None, wind_w=None, *,
                     envelope: Envelope | None = None, in_axes=None,
                     check_envelope: bool = True) -> State:
    """:func:`simulate_with_status`, then raise :class:`SimulationError` on failure.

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
    :func:`check_status` turns it into an error naming the flight, the step and the time.
    """
    from .data import FlightData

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
