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
input tangents of a non-finite step (double-where, docs/model.md, section 7, applied to a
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

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.state import State
from .._validation import InputError, is_concrete

__all__ = ["Envelope", "SimStatus", "SimulationError", "ENVELOPE_LIMITS", "masked",
           "check_status", "describe_status"]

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
        :data:`ENVELOPE_LIMITS` ``[i]``. NaN breaks every limit. Components first: one
        aircraft (``(3,)`` vectors) gives a scalar, the kernel layout ``(3, *L)`` one mask
        per lane."""
        dv = [state.v_w[i] - wind_w[i] for i in range(3)]
        airspeed2 = dv[0] ** 2 + dv[1] ** 2 + dv[2] ** 2
        w = state.omega_b
        rate2 = w[0] ** 2 + w[1] ** 2 + w[2] ** 2
        alt = -state.p_w[2]
        checks = [
            ~(airspeed2 <= self.max_airspeed ** 2),
            ~(rate2 <= self.max_rate ** 2),
            ~((alt >= self.min_altitude) & (alt <= self.max_altitude)),
            ~jnp.all(jnp.abs(state.prop_omega) <= self.max_prop_speed, axis=0),
            ~jnp.all(jnp.abs(state.prop_pitch) <= self.max_pitch, axis=0),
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


def masked(step):
    """`step` ``(args, y, k) -> y'`` (one aircraft) with its tangents masked to zero where
    its output is not finite.

    A step whose output is not finite is discarded by the rollout (it holds the last
    finite state), but reverse mode would still multiply the discarded step's non-finite
    partial derivatives by the zero cotangent, and ``0 * nan = nan`` would reach every
    parameter. The custom JVP masks the INPUT tangents (and the output's) of a non-finite
    step, so that the transpose selects zeros instead (double-where, docs/model.md,
    section 7, applied to a whole step): forward and reverse mode then give exactly the
    derivative of the held trajectory. Nothing changes for a finite step.
    """
    def finite(tree):
        leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
        return jnp.all(jnp.stack(leaves)) if leaves else jnp.bool_(True)

    @jax.custom_jvp
    def g(args, y, k):
        return step(args, y, k)

    @g.defjvp
    def g_jvp(primals, tangents):
        args, y, k = primals
        t_args, t_y, _ = tangents
        out = step(args, y, k)
        bad = ~finite(out)
        t_args, t_y = jax.tree.map(lambda t: jnp.where(bad, jnp.zeros_like(t), t),
                                   (t_args, t_y))
        _, t_out = jax.jvp(lambda a, s: step(a, s, k), (args, y), (t_args, t_y))
        t_out = jax.tree.map(lambda t: jnp.where(bad, jnp.zeros_like(t), t), t_out)
        return out, t_out

    return g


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
