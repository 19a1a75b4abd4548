"""The flight-data schema: channels, units, value ranges, metadata, and the checks.

Shared by :class:`flightjax.FlightData` and the file readers (which name CSV columns and
lines in their messages instead of array indices).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Mapping

import jax
import numpy as np

from .._validation import InputError

__all__ = ["CHANNELS", "CONTROL_CHANNELS", "RANGES", "QUAT_ATOL", "Metadata", "channel_problem",
           "as_float_array"]

#: The control channels, in file order.
CONTROL_CHANNELS = ("throttle", "elevator", "aileron", "rudder", "flaps")

#: Every optional channel, in file order: name -> (components, unit). A component list of
#: None is a scalar channel ``(n,)``; ``prop_omega`` has one component per propeller.
CHANNELS: dict[str, tuple[tuple[str, ...] | None, str]] = {
    "p_w": (("p_n", "p_e", "p_d"), "m"),
    "v_w": (("v_n", "v_e", "v_d"), "m/s"),
    "q_wb": (("q_w", "q_x", "q_y", "q_z"), "-"),
    "omega_b": (("p", "q", "r"), "rad/s"),
    "prop_omega": ((), "rad/s"),
    "throttle": (None, "-"),
    "elevator": (None, "-"),
    "aileron": (None, "-"),
    "rudder": (None, "-"),
    "flaps": (None, "-"),
    "accel_b": (("a_x", "a_y", "a_z"), "m/s^2"),
    "airspeed": (None, "m/s"),
    "alpha": (None, "rad"),
    "beta": (None, "rad"),
}

#: Allowed value ranges (closed) of bounded channels.
RANGES = {"throttle": (0.0, 1.0), "elevator": (-1.0, 1.0), "aileron": (-1.0, 1.0),
          "rudder": (-1.0, 1.0), "flaps": (0.0, 1.0), "airspeed": (0.0, math.inf)}

#: Tolerance on ``| |q_wb| - 1 |`` (as for :meth:`flightjax.State.create`).
QUAT_ATOL = 1e-6

_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*\Z")


class Metadata(Mapping):
    """An immutable, hashable mapping ``str -> str | int | float | bool`` (the static part of a
    :class:`FlightData`): aircraft name, source, true coefficients of synthetic data...

    Keys match ``[A-Za-z_][A-Za-z0-9_.-]*``; floats must be finite.
    """

    __slots__ = ("_d",)

    def __init__(self, items=()):
        d = dict(items.items() if isinstance(items, Mapping) else items)
        for k, v in d.items():
            if not isinstance(k, str) or not _KEY.match(k):
                raise InputError(f"metadata: keys must match [A-Za-z_][A-Za-z0-9_.-]*, got {k!r}")
            if isinstance(v, np.generic):
                v = d[k] = v.item()
            if not isinstance(v, str | int | float | bool):
                raise InputError(f"metadata[{k!r}]: must be a str, int, float or bool, got {v!r}")
            if isinstance(v, float) and not math.isfinite(v):
                raise InputError(f"metadata[{k!r}]: must be finite, got {v!r}")
        self._d = d

    def __getitem__(self, key):
        return self._d[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._d)

    def __len__(self) -> int:
        return len(self._d)

    def __hash__(self) -> int:
        return hash(frozenset((k, (type(v), v)) for k, v in self._d.items()))

    def __eq__(self, other) -> bool:
        if not isinstance(other, Mapping):
            return NotImplemented
        return dict(self) == dict(other) and all(
            type(v) is type(other[k]) for k, v in self._d.items()
        )

    def __repr__(self) -> str:
        return f"Metadata({self._d!r})"


def as_float_array(x):
    """Concrete inputs become float64 numpy arrays (exact file round trips); tracers and
    None pass through."""
    if x is None or isinstance(x, jax.core.Tracer):
        return x
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"flight data: values must be numbers, got {x!r}") from None


def channel_problem(name: str, a: np.ndarray, t: np.ndarray | None = None):
    """The first problem with one channel's concrete values, as ``(row, component,
    message)``, or None. ``t`` is given for the time channel's own check."""
    if name == "t":
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argmax(bad))
            return i, None, f"must be finite, got {float(a[i])!r}"
        step = np.diff(a)
        if (step <= 0).any():
            i = int(np.argmax(step <= 0)) + 1
            return i, None, (f"must be strictly increasing, got {float(a[i])!r} after "
                             f"{float(a[i - 1])!r} "
                             f"(time is never repaired)")
        return None
    bad = ~np.isfinite(a)
    if bad.any():
        i, *c = (int(j) for j in np.argwhere(bad)[0])
        return i, (c[0] if c else None), f"must be finite, got {float(a[bad].flat[0])!r}"
    if name in RANGES:
        lo, hi = RANGES[name]
        bad = (a < lo) | (a > hi)
        if bad.any():
            i = int(np.argmax(bad))
            return i, None, f"must be in [{lo}, {hi}], got {float(a[i])!r}"
    if name == "q_wb":
        err = np.abs(np.linalg.norm(a, axis=-1) - 1.0)
        if (err > QUAT_ATOL).any():
            i = int(np.argmax(err > QUAT_ATOL))
            return i, None, f"must be a unit quaternion, got norm {float(np.linalg.norm(a[i]))!r}"
    return None
