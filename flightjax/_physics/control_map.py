"""The control map: how the pilot's controls move an aircraft's parts (docs/model.md,
section 3.9).

flightjax's own configs tie a surface to the controls by a rotation per unit input
(``Surface.control_gain``, equation 3.2) and every propeller to the throttle. A YASim
aircraft instead routes each input through its ``<control-input>`` mappings to *outputs*
(an elevator is a flap on the tail), and each output moves parts of one object. The
:class:`ControlMap` holds that routing, as YASim evaluates it (docs/model.md, equation
3.13):

1. each mapping ``m`` reads one control channel (or holds a constant property value),
   ``x = scale_m * channel``, and maps it affinely,
   ``v = dst0 + (clip(x, src0, src1) - src0) / (src1 - src0) (dst1 - dst0)``;
   optionally squares it (``v |v|``) and inverts it (``-v``); ``active_m`` (1 or 0)
   says whether the property is set at all (YASim: an unset property contributes 0, not
   ``dst0``);
2. each output sums its mappings, left ``L = sum v`` and right ``R = sum s v`` (``s = -1``
   for a split mapping, e.g. ailerons);
3. each surface takes its flap, slat, spoiler and incidence from one output (its side's
   value), clipped to the part's range.

Everything is evaluated once per step, in the kernel layout (lanes last).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _validation as val
from .layout import where

__all__ = ["ControlMap", "CHANNELS", "channel_values", "outputs", "surface_actuators"]

#: The control channels a mapping can read (the fields of :class:`flightjax.Controls`).
CHANNELS = ("throttle", "elevator", "aileron", "rudder", "flaps", "prop_speed_target",
            "prop_feather", "elevator_trim", "aileron_trim", "rudder_trim", "spoilers",
            "speedbrake", "slats", "mixture", "condition", "boost", "wastegate", "magnetos",
            "starter", "pitch_command", "reheat", "thrust_vector", "reverse_thrust")


class ControlMap(eqx.Module):
    """The routing of controls to parts (docs/model.md, equation 3.13). `M` mappings,
    `n_outputs` outputs, `n` surfaces.

    - `channel`: static ``M`` tuple of ``(name, index)``: the channel of
      :data:`CHANNELS` a mapping reads, and its element for a per-engine channel
      (``-1``: the channel is one value for all); ``("", -1)``: a held property, `value`.
    - `scale`: ``(M,)`` from the flightjax channel (pilot's signs, SI) to the property's
      value; `value`: ``(M,)`` the held value of a mapping without a channel.
    - `active`: ``(M,)`` 1 where the property is set, 0 where it is not (contributes 0).
    - `src0`, `src1`, `dst0`, `dst1`: ``(M,)`` the affine map of each mapping.
    - `square`, `invert`, `split`: static ``M`` tuples of bools.
    - `output`: static ``M`` tuple, the output each mapping feeds.
    - `n_outputs`: static int.
    - `surface_parts`: static dict ``part -> n tuple of (output, side)`` for ``"flap"``,
      ``"slat"``, ``"spoiler"``, ``"incidence"``; output ``-1``: not driven (0); side 0
      takes the left value, 1 the right.
    - `incidence_range`: ``(n, 2)`` rad, the limits of each surface's driven incidence.
    - `thruster_parts`: static dict ``(element kind, control) -> (outputs, lo, hi)``
      (e.g. ``("propellers", "throttle")``): the output driving each element of the kind
      (-1: none, the control's default), clipped to ``[lo, hi]``; a propulsion control of
      :class:`flightjax.Controls` (``throttle``, ``mixture``, ...) for the kernel.
    """

    channel: tuple = eqx.field(static=True)
    scale: jax.Array
    value: jax.Array
    active: jax.Array
    src0: jax.Array
    src1: jax.Array
    dst0: jax.Array
    dst1: jax.Array
    square: tuple = eqx.field(static=True)
    invert: tuple = eqx.field(static=True)
    split: tuple = eqx.field(static=True)
    output: tuple = eqx.field(static=True)
    n_outputs: int = eqx.field(static=True)
    surface_parts: dict = eqx.field(static=True)
    incidence_range: jax.Array
    thruster_parts: dict = eqx.field(static=True)

    def __check_init__(self):
        m = len(self.channel)
        for name in ("square", "invert", "split", "output"):
            if len(getattr(self, name)) != m:
                raise val.InputError(f"ControlMap.{name}: {len(getattr(self, name))} entries "
                                     f"for {m} mappings")
        for name, idx in self.channel:
            if name and name not in CHANNELS:
                raise val.InputError(f"ControlMap.channel: unknown channel {name!r}; the "
                                     f"channels are {CHANNELS}")
        bad = [o for o in self.output if not 0 <= o < self.n_outputs]
        if bad:
            raise val.InputError(f"ControlMap.output: {bad[0]} is not an output "
                                 f"(0..{self.n_outputs - 1})")
        if val.is_concrete(self.src0) and val.is_concrete(self.src1):
            same = np.asarray(self.src0) == np.asarray(self.src1)
            if same.any():
                i = int(np.argmax(same))
                raise val.InputError(f"ControlMap.src1[{i}]: must differ from src0 "
                                     f"({float(np.asarray(self.src0)[i])!r})")

    def with_active(self, active) -> ControlMap:
        """A copy whose mappings are set (1) or unset (0) as `active` ``(M,)`` says (a
        YASim configuration sets some properties only)."""
        return eqx.tree_at(lambda c: c.active, self, jnp.asarray(active, self.active.dtype))


def channel_values(channels: dict, cm: ControlMap, lanes: tuple = ()):
    """The property value each mapping reads, ``M`` arrays of lane shape: the scaled
    channel (its engine's element for a per-engine channel) or the held value
    (docs/model.md, equation 3.13)."""
    out = []
    for m, (name, idx) in enumerate(cm.channel):
        if not name:
            out.append(jnp.broadcast_to(cm.value[m], lanes))
            continue
        x = jnp.asarray(channels[name])
        if idx >= 0 and x.ndim > len(lanes):  # a per-engine channel, (n_engines, *L)
            x = x[idx]
        out.append(jnp.broadcast_to(cm.scale[m] * x, lanes))
    return out


def _per_mapping(a, lanes: tuple):
    """A mapping coefficient ``(M,)`` (shared) or ``(M, *L)`` (per aircraft) as
    ``(M, *L)``-broadcastable."""
    return a.reshape(a.shape + (1,) * len(lanes)) if a.ndim == 1 else a


def _output_slots(cm: ControlMap):
    """Static gather indices of each output's mappings, in mapping order: ``(n_outputs,
    k)`` rows into the mappings' values with a zero row appended (index ``M``: no more
    mappings), and the right side's signs (-1 for a split mapping)."""
    m_count = len(cm.output)
    feeds = [[m for m in range(m_count) if cm.output[m] == o] for o in range(cm.n_outputs)]
    k = max([len(f) for f in feeds] + [0])
    idx = np.full((cm.n_outputs, k), m_count, dtype=np.int32)
    sign = np.ones((cm.n_outputs, k))
    for o, f in enumerate(feeds):
        idx[o, :len(f)] = f
        sign[o, :len(f)] = [-1.0 if cm.split[m] else 1.0 for m in f]
    return idx, sign


def outputs(cm: ControlMap, channels: dict, lanes: tuple = ()):
    """``(left, right)``: each ``(n_outputs, *L)``, the outputs' values (docs/model.md,
    equation 3.13).

    Evaluated for all mappings at once (a handful of array operations, whatever their
    number); each output sums its mappings in mapping order, as YASim does."""
    dtype = cm.src0.dtype
    x = jnp.stack([jnp.asarray(c, dtype) for c in channel_values(channels, cm, lanes)]) \
        if cm.channel else jnp.zeros((0,) + lanes, dtype)                      # (M, *L)
    lo, hi = _per_mapping(cm.src0, lanes), _per_mapping(cm.src1, lanes)
    # YASim's clamp: below src0 -> src0, else above src1 -> src1 (a reversed range,
    # src0 > src1, so gives only dst0 or dst1)
    xc = where(x < lo, lo, where(x > hi, hi, x))
    frac = (xc - lo) / (hi - lo)
    dst0, dst1 = _per_mapping(cm.dst0, lanes), _per_mapping(cm.dst1, lanes)
    v = dst0 + frac * (dst1 - dst0)
    if any(cm.square):
        square = _per_mapping(np.asarray(cm.square), lanes)
        v = where(square, v * jnp.abs(v), v)
    if any(cm.invert):
        v = v * _per_mapping(np.where(cm.invert, -1.0, 1.0).astype(dtype), lanes)
    v = _per_mapping(cm.active, lanes) * v
    v = jnp.concatenate([v, jnp.zeros((1,) + v.shape[1:], v.dtype)])  # row M: nothing
    idx, sign = _output_slots(cm)
    left = right = jnp.zeros((cm.n_outputs,) + v.shape[1:], v.dtype)
    for j in range(idx.shape[1]):  # k: the most mappings feeding one output (1-3)
        term = v[idx[:, j]]
        left = left + term
        if (sign[:, j] < 0).any():
            term = term * _per_mapping(sign[:, j].astype(dtype), lanes)
        right = right + term
    shape = (cm.n_outputs,) + jnp.broadcast_shapes(v.shape[1:], lanes)
    return jnp.broadcast_to(left, shape), jnp.broadcast_to(right, shape)


_PART_RANGE = {"flap": (-1.0, 1.0), "slat": (0.0, 1.0), "spoiler": (0.0, 1.0)}


class _Parts(NamedTuple):
    flap: jax.Array
    slat: jax.Array
    spoiler: jax.Array
    incidence: jax.Array


def surface_actuators(cm: ControlMap, left, right, n_surfaces: int, lanes: tuple = ()):
    """The flap, slat, spoiler and incidence of every surface, each ``(n, *L)``, from the
    outputs (:func:`outputs`), clipped to each part's range (flaps [-1, 1], slats and
    spoilers [0, 1], incidence to `incidence_range`; docs/model.md, equation 3.13).

    One gather per part (the routes are static indices), whatever the number of
    surfaces."""
    left, right = jnp.asarray(left), jnp.asarray(right)
    n_out = left.shape[0]
    zero = jnp.zeros((1,) + left.shape[1:], left.dtype)
    both = jnp.stack([jnp.concatenate([left, zero]), jnp.concatenate([right, zero])])
    parts = {}
    for part in ("flap", "slat", "spoiler", "incidence"):
        routes = cm.surface_parts.get(part, ((-1, 0),) * n_surfaces)
        if not routes:
            value = jnp.zeros((0,) + lanes, cm.src0.dtype)
        else:
            out = np.array([o if o >= 0 else n_out for o, _ in routes], dtype=np.int32)
            side = np.array([side for _, side in routes], dtype=np.int32)
            value = jnp.broadcast_to(both[side, out], (len(routes),) + lanes)  # (n, *L)
        if part == "incidence":
            r = cm.incidence_range  # (n, 2), or (n, 2, *L) for a batch of aircraft
            if r.ndim == 2:
                r = r.reshape(r.shape + (1,) * len(lanes))
            value = jnp.clip(value, r[:, 0], r[:, 1])
        else:
            value = jnp.clip(value, *_PART_RANGE[part])
        parts[part] = value
    return _Parts(**parts)
