"""Test-flight manoeuvres as data: input schedules added to a trimmed condition.

A :class:`Manoeuvre` is a tuple of primitive inputs (:class:`Pulse`, :class:`Ramp`), each
an offset on one control channel, plus an optional stop condition. Manoeuvres compose with
``+`` (offsets add). :meth:`Manoeuvre.schedule` turns one into per-step offsets, and
:meth:`Manoeuvre.apply` adds them to trim values, clipped to each channel's range. The same
manoeuvre can drive JSBSim (:func:`flightjax.jsbsim.record`) and flightjax
(:meth:`Manoeuvre.controls`), and serialises to JSON (no code) for a flight's metadata.

Signs are flightjax's pilot signs: positive elevator = nose up, aileron = roll right,
rudder = yaw right. Times are seconds from the start of the recording.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

from .._physics.controls import Controls
from .._validation import InputError

__all__ = ["Pulse", "Ramp", "Manoeuvre", "pulse", "step", "ramp", "doublet", "input_3211",
           "throttle_step", "stall_entry", "CHANNEL_RANGES"]

#: Control channels and their (closed) ranges.
CHANNEL_RANGES = {"throttle": (0.0, 1.0), "elevator": (-1.0, 1.0), "aileron": (-1.0, 1.0),
                  "rudder": (-1.0, 1.0), "flaps": (0.0, 1.0)}


def _number(name, x, *, positive=False, allow_inf=False) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise InputError(f"{name}: must be a number, got {x!r}") from None
    if math.isnan(v) or (math.isinf(v) and not allow_inf) or (positive and not v > 0):
        raise InputError(f"{name}: must be {'> 0' if positive else 'finite'}, got {x!r}")
    return v


def _channel(channel) -> str:
    if channel not in CHANNEL_RANGES:
        raise InputError(f"channel: must be one of {', '.join(CHANNEL_RANGES)}, got {channel!r}")
    return channel


@dataclasses.dataclass(frozen=True)
class Pulse:
    """Offset `amplitude` on `channel` for ``start <= t < start + duration`` (s);
    ``duration = inf`` makes a step."""

    channel: str
    start: float
    duration: float
    amplitude: float

    def __post_init__(self):
        object.__setattr__(self, "channel", _channel(self.channel))
        object.__setattr__(self, "start", _number("start", self.start))
        object.__setattr__(self, "duration", _number("duration", self.duration, positive=True,
                                                     allow_inf=True))
        object.__setattr__(self, "amplitude", _number("amplitude", self.amplitude))

    def offset(self, t: np.ndarray, eps: float) -> np.ndarray:
        """``(n,)`` offsets at times ``t`` (s); `eps` absorbs rounding of sample times."""
        on = (t + eps >= self.start) & (t + eps < self.start + self.duration)
        return np.where(on, self.amplitude, 0.0)


@dataclasses.dataclass(frozen=True)
class Ramp:
    """Offset ``rate * (t - start)`` on `channel` (per s) for ``start <= t < start +
    duration``, held at ``rate * duration`` afterwards."""

    channel: str
    start: float
    duration: float
    rate: float

    def __post_init__(self):
        object.__setattr__(self, "channel", _channel(self.channel))
        object.__setattr__(self, "start", _number("start", self.start))
        object.__setattr__(self, "duration", _number("duration", self.duration, positive=True))
        object.__setattr__(self, "rate", _number("rate", self.rate))

    def offset(self, t: np.ndarray, eps: float) -> np.ndarray:
        """``(n,)`` offsets at times ``t`` (s)."""
        return self.rate * np.clip(t - self.start, 0.0, self.duration)


_KINDS = {"pulse": Pulse, "ramp": Ramp}


@dataclasses.dataclass(frozen=True)
class Manoeuvre:
    """A sum of inputs on top of trim.

    - `inputs`: tuple of :class:`Pulse` / :class:`Ramp`.
    - `stop_alpha_rad`: if set, a recorder stops once the angle of attack exceeds it.
    """

    inputs: tuple = ()
    stop_alpha_rad: float | None = None

    def __post_init__(self):
        inputs = tuple(self.inputs)
        if not all(isinstance(i, Pulse | Ramp) for i in inputs):
            raise InputError(f"inputs: must be Pulse or Ramp objects, got {inputs!r}")
        object.__setattr__(self, "inputs", inputs)
        if self.stop_alpha_rad is not None:
            object.__setattr__(self, "stop_alpha_rad",
                               _number("stop_alpha_rad", self.stop_alpha_rad))

    def __add__(self, other: Manoeuvre) -> Manoeuvre:
        if not isinstance(other, Manoeuvre):
            return NotImplemented
        stops = [s for s in (self.stop_alpha_rad, other.stop_alpha_rad) if s is not None]
        return Manoeuvre(self.inputs + other.inputs, min(stops) if stops else None)

    def schedule(self, dt, n: int) -> dict[str, np.ndarray]:
        """Offsets at the sample times ``t_k = k dt``, ``k = 0 .. n - 1``.

        **Arguments:** `dt`: step, s (> 0); `n`: number of samples.

        **Returns:** ``{channel: (n,) offset}`` for every channel in :data:`CHANNEL_RANGES`
        (zeros where the manoeuvre leaves a channel alone).
        """
        dt = _number("dt", dt, positive=True)
        if not isinstance(n, int) or n < 1:
            raise InputError(f"n: must be a positive integer, got {n!r}")
        t = dt * np.arange(n)
        out = {c: np.zeros(n) for c in CHANNEL_RANGES}
        for i in self.inputs:
            out[i.channel] = out[i.channel] + i.offset(t, 1e-9 * dt)
        return out

    def apply(self, trim: dict, dt, n: int) -> dict[str, np.ndarray]:
        """Absolute inputs ``clip(trim + offset)`` per channel, ``(n,)`` each.

        **Arguments:** `trim`: ``{channel: value}`` (missing channels are 0); `dt`, `n`: as
        in :meth:`schedule`.
        """
        unknown = set(trim) - set(CHANNEL_RANGES)
        if unknown:
            raise InputError(f"trim: unknown channel(s) {sorted(unknown)}")
        return {c: np.clip(float(trim.get(c, 0.0)) + off, *CHANNEL_RANGES[c])
                for c, off in self.schedule(dt, n).items()}

    def controls(self, trim: dict, dt, n_steps: int, **fixed) -> Controls:
        """The manoeuvre as a :class:`flightjax.Controls` time series (``(n_steps,)`` per
        channel) for ``flightjax.simulate``; `fixed`: other :class:`Controls` fields."""
        return Controls(**self.apply(trim, dt, n_steps), **fixed)

    def to_json(self) -> str:
        """A JSON description (data only), readable by :meth:`from_json`."""
        items = [{"kind": "pulse" if isinstance(i, Pulse) else "ramp", **dataclasses.asdict(i)}
                 for i in self.inputs]
        return json.dumps({"inputs": items, "stop_alpha_rad": self.stop_alpha_rad})

    @classmethod
    def from_json(cls, text: str) -> Manoeuvre:
        """Inverse of :meth:`to_json`; raises :class:`flightjax.InputError` on bad input."""
        try:
            d = json.loads(text)
            inputs = tuple(_KINDS[i.pop("kind")](**i) for i in d["inputs"])
            return cls(inputs, d.get("stop_alpha_rad"))
        except InputError:
            raise
        except (ValueError, KeyError, TypeError, AttributeError) as e:
            raise InputError(f"manoeuvre: not a manoeuvre description ({e})") from None


# --- the usual test inputs ----------------------------------------------------------


def pulse(channel: str, amplitude: float, start: float, duration: float) -> Manoeuvre:
    """A single rectangular pulse of `amplitude` for `duration` s from `start` s."""
    return Manoeuvre((Pulse(channel, start, duration, amplitude),))


def step(channel: str, amplitude: float, start: float) -> Manoeuvre:
    """A step of `amplitude` at `start` s, held to the end."""
    return Manoeuvre((Pulse(channel, start, math.inf, amplitude),))


def ramp(channel: str, rate: float, start: float, duration: float) -> Manoeuvre:
    """A ramp at `rate` per s for `duration` s from `start` s, then held."""
    return Manoeuvre((Ramp(channel, start, duration, rate),))


def doublet(channel: str, amplitude: float, start: float, duration: float) -> Manoeuvre:
    """``+amplitude`` for ``duration / 2`` then ``-amplitude`` for ``duration / 2`` (s): total
    length `duration`, from `start` s."""
    half = _number("duration", duration, positive=True) / 2
    return Manoeuvre((Pulse(channel, start, half, amplitude),
                      Pulse(channel, start + half, half, -amplitude)))


def input_3211(channel: str, amplitude: float, start: float, unit_duration: float) -> Manoeuvre:
    """The 3-2-1-1 input: ``+a`` for 3 units, ``-a`` for 2, ``+a`` for 1, ``-a`` for 1
    (units of `unit_duration` s, 7 units in all), from `start` s."""
    u = _number("unit_duration", unit_duration, positive=True)
    parts, t0 = [], float(start)
    for k, sign in ((3, 1.0), (2, -1.0), (1, 1.0), (1, -1.0)):
        parts.append(Pulse(channel, t0, k * u, sign * amplitude))
        t0 += k * u
    return Manoeuvre(tuple(parts))


def throttle_step(amplitude: float, start: float) -> Manoeuvre:
    """A throttle step of `amplitude` (e.g. -0.2) at `start` s, held."""
    return step("throttle", amplitude, start)


def stall_entry(rate: float = 0.05, start: float = 1.0, stall_alpha_rad: float = 0.28,
                idle: bool = True) -> Manoeuvre:
    """Throttle to idle (if `idle`) at `start` s, then pull the elevator up at `rate` per s
    (nose up, saturating at full up) until alpha exceeds `stall_alpha_rad` (the recorder
    stops there).

    **Arguments:** `rate`: elevator rate, 1/s (> 0); `start`: s; `stall_alpha_rad`: rad;
    `idle`: cut the throttle.
    """
    m = ramp("elevator", _number("rate", rate, positive=True), start, 2.0 / rate)
    if idle:
        m = m + step("throttle", -1.0, start)
    return Manoeuvre(m.inputs, _number("stall_alpha_rad", stall_alpha_rad, positive=True))
