"""How well a model predicts recorded flights: RMS errors of open-loop predictions.

A prediction starts from the measured state and is driven by the recorded controls only
(no feedback from the measurement), so its error grows with the horizon: the quantity a
user of a fitted model cares about (docs/identification.md, "Validation"). A flight is cut
into windows of `horizon` seconds, each predicted from the measured state at its start;
``horizon=None`` predicts the whole flight in one piece.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._io.flight_data import FlightData
from .._physics.aircraft import Aircraft
from .._physics.rotations import quat_to_euler
from .._physics.state import State
from .._rollout.simulate import simulate
from .._validation import InputError

__all__ = ["PredictionError", "prediction_error", "CHANNELS"]

#: The channels of :class:`PredictionError`: field -> (label, unit).
CHANNELS = {"airspeed": ("airspeed", "m/s"), "altitude": ("altitude", "m"),
            "pitch": ("pitch", "deg"), "roll": ("roll", "deg"), "heading": ("heading", "deg"),
            "p": ("p", "deg/s"), "q": ("q", "deg/s"), "r": ("r", "deg/s")}


class PredictionError(eqx.Module):
    """RMS errors of open-loop predictions (:func:`prediction_error`), pooled over every
    predicted sample (the windows' first samples, equal by construction, left out).

    Fields (floats; ``inf`` where a prediction stopped being finite):

    - `airspeed`: m/s (still air: ``|v_w|``); `altitude`: m; `pitch`, `roll`, `heading`:
      deg (Euler angles z-y-x, differences wrapped to +-180); `p`, `q`, `r`: deg/s (body
      rates).
    - `horizon`: s, the length of each prediction; `n_predictions`: how many were pooled;
      `n_diverged`: how many of them stopped being finite.
    """

    airspeed: float
    altitude: float
    pitch: float
    roll: float
    heading: float
    p: float
    q: float
    r: float
    horizon: float
    n_predictions: int
    n_diverged: int = 0

    def as_dict(self) -> dict[str, float]:
        """``{"airspeed [m/s]": ..., ...}``: the channels with their units."""
        return {f"{lab} [{unit}]": getattr(self, k) for k, (lab, unit) in CHANNELS.items()}

    def __str__(self) -> str:
        parts = ", ".join(f"{lab} {getattr(self, k):.3g} {unit}"
                          for k, (lab, unit) in CHANNELS.items())
        return (f"RMS over {self.n_predictions} prediction(s) of {self.horizon:g} s: {parts}"
                + (f" ({self.n_diverged} diverged)" if self.n_diverged else ""))


@functools.lru_cache(maxsize=16)
def _predict(n_steps: int):
    """Compiled: ``(aircraft, states (W,), dt, controls (W, n_steps)) -> trajectories``."""
    return jax.jit(jax.vmap(lambda ac, s, dt, c: simulate(ac, s, dt, n_steps, controls=c),
                            in_axes=(None, 0, None, 0)))


@jax.jit
def _angles_deg(q_wb):
    return jnp.degrees(jax.vmap(jax.vmap(quat_to_euler))(q_wb))


def _windows(flight: FlightData, n_win: int) -> list[int]:
    return list(range(0, flight.n_samples - n_win, n_win))


def prediction_error(aircraft: Aircraft, data, *, horizon: float | None = None,
                     dt: float | None = None) -> PredictionError:
    """RMS errors of `aircraft`'s open-loop predictions of recorded flights.

    **Arguments:**

    - `aircraft`: the model (an :class:`Aircraft`).
    - `data`: a :class:`FlightData` or a sequence of them (with ``p_w, v_w, q_wb,
      omega_b``, the controls, and ``prop_omega`` for an aircraft with propellers); the
      errors are pooled over all of them.
    - `horizon`: s; each flight is cut into consecutive windows of this length, each
      predicted from the measured state at its start (a trailing part shorter than a
      window is left out). None: each flight is one prediction.
    - `dt`: simulation step, s (flights are resampled to it); default each flight's step.

    **Returns:** a :class:`PredictionError`.
    """
    flights = [data] if isinstance(data, FlightData) else list(data) if isinstance(
        data, Sequence) else None
    if not flights or not all(isinstance(f, FlightData) for f in flights):
        raise InputError("data: expected a FlightData or a non-empty sequence of them, got "
                         f"{type(data).__name__}")
    if horizon is not None and not (isinstance(horizon, int | float)
                                    and math.isfinite(horizon) and horizon > 0):
        raise InputError(f"horizon: must be a number of seconds > 0, got {horizon!r}")
    if dt is not None and not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise InputError(f"dt: must be a number of seconds > 0, got {dt!r}")
    sq = {k: [] for k in CHANNELS}
    n_pred = n_div = 0
    horizons = set()
    for i, f in enumerate(flights):
        g = f.resample(dt) if dt is not None else f
        step = float(np.mean(np.diff(np.asarray(g.t))))
        n_win = g.n_samples - 1 if horizon is None else int(round(horizon / step))
        starts = _windows(g, n_win) if horizon is not None else [0]
        if n_win < 1 or not starts:
            raise InputError(f"data[{i}]: {g.t[-1] - g.t[0]:g} s is shorter than one "
                             f"prediction of horizon = {horizon!r} s")
        horizons.add(round(n_win * step, 9))
        idx = np.asarray(starts)[:, None] + np.arange(n_win + 1)[None, :]  # (W, n_win + 1)
        s0 = _initial_states(g, starts)
        c = g.controls()
        ctrl = jax.tree.map(lambda v: (np.asarray(v)[idx[:, :-1]] if np.ndim(v) == 1
                                       else np.broadcast_to(v, (len(starts),))), c)
        traj = _predict(n_win)(aircraft, s0, step, ctrl)
        sim_v, sim_p = np.asarray(traj.v_w)[:, 1:], np.asarray(traj.p_w)[:, 1:]
        sim_w = np.asarray(traj.omega_b)[:, 1:]
        sim_e = np.asarray(_angles_deg(traj.q_wb))[:, 1:]
        m = idx[:, 1:]
        meas_e = np.asarray(_angles_deg(jnp.asarray(np.asarray(g.q_wb)[m])))
        diffs = {
            "airspeed": np.linalg.norm(sim_v, axis=-1) - np.linalg.norm(
                np.asarray(g.v_w)[m], axis=-1),
            "altitude": np.asarray(g.p_w)[m][..., 2] - sim_p[..., 2],
            "roll": _wrap(sim_e[..., 0] - meas_e[..., 0]),
            "pitch": _wrap(sim_e[..., 1] - meas_e[..., 1]),
            "heading": _wrap(sim_e[..., 2] - meas_e[..., 2]),
        }
        for k, j in (("p", 0), ("q", 1), ("r", 2)):
            diffs[k] = np.degrees(sim_w[..., j] - np.asarray(g.omega_b)[m][..., j])
        finite = np.all(np.isfinite(np.concatenate([v.reshape(v.shape[0], -1)
                                                    for v in diffs.values()], axis=1)), axis=1)
        n_pred += len(starts)
        n_div += int(np.sum(~finite))
        for k, v in diffs.items():
            sq[k].append(np.where(finite[:, None], v, np.inf).reshape(-1) ** 2)
    rms = {k: float(np.sqrt(np.mean(np.concatenate(v)))) for k, v in sq.items()}
    horizon_s = horizons.pop() if len(horizons) == 1 else float("nan")
    return PredictionError(**rms, horizon=horizon_s, n_predictions=n_pred, n_diverged=n_div)


def _initial_states(g: FlightData, starts) -> State:
    """The measured states at the sample indices `starts`, stacked (leaves ``(W, ...)``)."""
    states = [g[k:k + 1].initial_state() for k in starts]
    return jax.tree.map(lambda *x: jnp.stack(x), *states)


def _wrap(deg):
    return (deg + 180.0) % 360.0 - 180.0
