"""YASim's control mapping (``<control-input>`` -> outputs) as data and as a jnp function
(docs/yasim.md, section 10).

A YASim file maps property values (``/controls/flight/elevator``, ...) to the inputs of
its objects ("FLAP0 of the hstab", "THROTTLE of propeller 0"). The structure is static
(:class:`ControlStructure`: objects, outputs, mappings, the configurations' setting lists);
the mappings' ranges ``src0 src1 dst0 dst1`` are numbers of the model (differentiable).
:func:`evaluate` computes every output's left and right value from property values
(traceable), :func:`configuration_values` gives the property values YASim's solver uses in
the approach and cruise configurations, and :data:`FLIGHT_CHANNELS` /
:func:`channel_of` map FlightGear properties to flightjax's control channels with their
signs (flightjax's pilot signs: positive elevator = nose up, aileron = roll right, rudder
= yaw right; FlightGear's ``/controls/flight/elevator`` is positive nose down).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping as MappingABC
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["CONTROL_NAMES", "control_range", "output_clamp", "ControlObject", "Output",
           "Mapping", "Setting", "ControlStructure", "evaluate", "configuration_values",
           "Channel", "FLIGHT_CHANNELS", "ENGINE_CHANNELS", "channel_of",
           "canonical_property", "inputs_from_channels", "ELEVATOR_TRIM", "TAIL_INCIDENCE"]

#: The control names YASim 2020.3 accepts in ``control=`` (any other makes it stop).
CONTROL_NAMES = (
    "THROTTLE", "MIXTURE", "CONDLEVER", "STARTER", "MAGNETOS", "ADVANCE", "REHEAT", "PROP",
    "BRAKE", "STEER", "EXTEND", "HEXTEND", "LEXTEND", "LACCEL", "INCIDENCE", "FLAP0", "FLAP1",
    "SLAT", "SPOILER", "VECTOR", "FLAP0EFFECTIVENESS", "FLAP1EFFECTIVENESS", "BOOST",
    "CASTERING", "PROPPITCH", "PROPFEATHER", "COLLECTIVE", "CYCLICAIL", "CYCLICELE",
    "ROTORGEARENGINEON", "TILTYAW", "TILTPITCH", "TILTROLL", "ROTORBRAKE",
    "ROTORENGINEMAXRELTORQUE", "ROTORRELTARGET", "ROTORBALANCE", "REVERSE_THRUST",
    "WASTEGATE", "WINCHRELSPEED", "HITCHOPEN", "PLACEWINCH", "FINDAITOW",
)

#: The property YASim's solver sets to the solved approach elevator (appended last).
ELEVATOR_TRIM = "/controls/flight/elevator-trim"
#: Marker of the solver's tail-incidence setting in a configuration's setting list.
TAIL_INCIDENCE = "<tail incidence>"

_DEG20 = 20.0 * float(np.float32(math.pi) / np.float32(180.0))


def control_range(control: str) -> tuple[float, float]:
    """The natural range of a control: the default ``src0 src1`` and ``dst0 dst1`` of its
    mappings (INCIDENCE in rad)."""
    if control == "INCIDENCE":
        return -_DEG20, _DEG20
    if control in ("FLAP0", "FLAP1", "STEER", "CYCLICELE", "CYCLICAIL", "COLLECTIVE",
                   "WINCHRELSPEED"):
        return -1.0, 1.0
    if control == "MAGNETOS":
        return 0.0, 3.0
    if control in ("FLAP0EFFECTIVENESS", "FLAP1EFFECTIVENESS"):
        return 1.0, 10.0
    return 0.0, 1.0


_CLAMPS = {
    "FLAP0": (-1.0, 1.0), "FLAP1": (-1.0, 1.0), "SPOILER": (0.0, 1.0), "SLAT": (0.0, 1.0),
    "FLAP0EFFECTIVENESS": (1.0, 10.0), "FLAP1EFFECTIVENESS": (1.0, 10.0),
    "THROTTLE": (-1.0, 1.0), "MIXTURE": (0.0, 1.0), "ADVANCE": (0.0, 1.0),
    "PROPPITCH": (0.0, 1.0), "REHEAT": (0.0, 1.0), "VECTOR": (0.0, 1.0),
}


def output_clamp(control: str) -> tuple[float, float] | None:
    """The range the receiving object clamps a control's value to (None: not clamped;
    INCIDENCE outside the wing's limits is ignored by YASim, not clamped)."""
    return _CLAMPS.get(control)


@dataclass(frozen=True)
class ControlObject:
    """What controls act on: `kind` (wing, hstab, vstab, mstab, propeller, jet, thruster,
    gear, hook, launchbar, hitch, rotor, rotorgear), `index` (into the structure's wings,
    thrusters or gear for those; a count of its kind otherwise), `line` (the XML line)."""

    kind: str
    index: int
    line: int


@dataclass(frozen=True)
class Output:
    """One control output: `object` (index into ``ControlStructure.objects``), `section`
    (the wing section current when it was created: it only keeps outputs apart, an output
    acts on the whole wing), `control` (a :data:`CONTROL_NAMES` entry), `line`,
    `transition_time` (s, 0: none), `properties` ((prop, min, max) of control-output)."""

    object: int
    section: int
    control: str
    line: int
    transition_time: float = 0.0
    properties: tuple[tuple[str, float, float], ...] = ()

    @property
    def range(self) -> tuple[float, float]:
        """The control's natural range (:func:`control_range`; INCIDENCE in rad)."""
        return control_range(self.control)


@dataclass(frozen=True)
class Mapping:
    """One ``<control-input>``: `property` (as written), `output` (index), the presence
    flags `split`, `invert`, `square`, `line`. Its ``src0 src1 dst0 dst1`` are row `index`
    of the model's ``numbers.mappings``."""

    property: str
    output: int
    split: bool
    invert: bool
    square: bool
    line: int


@dataclass(frozen=True)
class Setting:
    """One entry of a configuration's setting list: `property` and `row` (index into
    ``numbers.approach["settings"]`` / ``["cruise"]``), or ``row = -1`` for the solver's
    tail-incidence setting (inserted where the hstab's INCIDENCE input is)."""

    property: str
    row: int


@dataclass(frozen=True)
class ControlStructure:
    """The control mapping of one file (static).

    - `objects`, `outputs` (creation order: also the order YASim applies them, so a later
      output of the same control on the same object wins), `mappings` (file order).
    - `properties`: every input property, in order of first use.
    - `tail_incidence_property`: the property of the hstab's INCIDENCE input, or None (then
      the solver sets the tail incidence on the hstab directly).
    - `settings`: ``{"approach": (Setting, ...), "cruise": (...)}`` as tuples of pairs.
    """

    objects: tuple[ControlObject, ...]
    outputs: tuple[Output, ...]
    mappings: tuple[Mapping, ...]
    properties: tuple[str, ...]
    tail_incidence_property: str | None
    settings: tuple[tuple[str, tuple[Setting, ...]], ...]

    def settings_of(self, configuration: str) -> tuple[Setting, ...]:
        """The setting list of ``"approach"`` or ``"cruise"``."""
        return dict(self.settings)[configuration]

    def outputs_of(self, kind: str, index: int, control: str) -> tuple[int, ...]:
        """Indices of the outputs of `control` on the object (`kind`, `index`), in
        creation order (the last one is what YASim's object ends up with)."""
        objs = {i for i, o in enumerate(self.objects) if o.kind == kind and o.index == index}
        return tuple(i for i, o in enumerate(self.outputs)
                     if o.object in objs and o.control == control)


def _namespace(*trees):
    for tree in trees:
        for leaf in jax.tree.leaves(tree):
            if isinstance(leaf, jax.core.Tracer):
                return jnp
    return np


def _clamp(xp, x, a, b):
    # YASim's clamp: a if x < a, else b if x > b, else x (src0 > src1 gives only a or b)
    return xp.where(x < a, a, xp.where(x > b, b, x))


def evaluate(controls: ControlStructure, mappings: MappingABC, values: MappingABC, *,
             clamp: bool = True):
    """Every output's (left, right) value from property values, as YASim's control map
    computes them. jax.numpy where anything is traced (differentiable in the values and
    the mapping numbers), numpy in float64 otherwise.

    **Arguments:**

    - `controls`: the file's :class:`ControlStructure`.
    - `mappings`: the model's ``numbers.mappings`` (``src0 src1 dst0 dst1``, each
      ``(n_mappings,)``).
    - `values`: property (as written in the file) -> value (a scalar, or arrays of one
      common shape ``S``). A mapping whose property is not given contributes 0 (not its
      ``dst0``), as in YASim.
    - `clamp`: apply the receiving objects' clamps (:func:`output_clamp`; flaps -1..1,
      spoilers and slats 0..1, effectiveness 1..10, throttle -1..1, ...).

    **Returns:** ``(left, right)``, each ``(n_outputs, *S)``. Per output the mappings'
    values ``m = dst0 + (clamp(x, src0, src1) - src0) / (src1 - src0) (dst1 - dst0)`` are
    squared (``m |m|``) and negated as flagged, and summed; the right value takes ``-m`` for
    `split` mappings. A wing's +y (left) half gets the left value of FLAP0/FLAP1/SPOILER,
    its mirrored half the right value; SLAT and every other control use the left value.
    """
    xp = _namespace(mappings, values)
    if xp is np:
        mappings = {k: np.asarray(v, dtype=np.float64) for k, v in mappings.items()}
        values = {k: np.asarray(v, dtype=np.float64) for k, v in values.items()}
    n_out = len(controls.outputs)
    vals = []
    shapes = [xp.shape(v) for v in values.values()]
    shape = xp.broadcast_shapes(*shapes) if shapes else ()
    src0, src1 = xp.asarray(mappings["src0"]), xp.asarray(mappings["src1"])
    dst0, dst1 = xp.asarray(mappings["dst0"]), xp.asarray(mappings["dst1"])
    dtype = xp.result_type(src0, float)
    zero = xp.zeros(shape, dtype)
    for k, m in enumerate(controls.mappings):
        if m.property not in values:
            vals.append(zero)
            continue
        x = xp.broadcast_to(xp.asarray(values[m.property], dtype), shape)
        a, b = src0[k], src1[k]
        v = dst0[k] + (_clamp(xp, x, a, b) - a) / (b - a) * (dst1[k] - dst0[k])
        if m.square:
            v = v * xp.abs(v)
        if m.invert:
            v = -v
        vals.append(v)
    if not controls.mappings:
        return xp.zeros((n_out, *shape), dtype), xp.zeros((n_out, *shape), dtype)
    v = xp.stack(vals)  # (n_map, *S)
    to_out = np.zeros((n_out, len(controls.mappings)))
    split = np.ones(len(controls.mappings))
    for k, m in enumerate(controls.mappings):
        to_out[m.output, k] = 1.0
        split[k] = -1.0 if m.split else 1.0
    to_out = xp.asarray(to_out, dtype)
    left = xp.tensordot(to_out, v, axes=1)
    right = xp.tensordot(to_out * xp.asarray(split, dtype), v, axes=1)
    if clamp:
        lo = np.full(n_out, -np.inf)
        hi = np.full(n_out, np.inf)
        for i, o in enumerate(controls.outputs):
            c = output_clamp(o.control)
            if c is not None:
                lo[i], hi[i] = c
        pad = (slice(None),) + (None,) * len(shape)
        lo_a, hi_a = xp.asarray(lo, dtype)[pad], xp.asarray(hi, dtype)[pad]
        left, right = xp.clip(left, lo_a, hi_a), xp.clip(right, lo_a, hi_a)
    return left, right


def configuration_values(controls: ControlStructure, numbers, configuration: str, *,
                         elevator=0.0, tail_incidence=0.0) -> dict:
    """The property values YASim's solver feeds in a configuration: property -> value.

    ``"approach"``: the ``<approach>`` control-settings in file order, the tail-incidence
    setting where the hstab's INCIDENCE input appears in the file (only with such an
    input; its value is `tail_incidence`, the solver's variable, as the property value), and
    last :data:`ELEVATOR_TRIM` = `elevator` (the solved approach elevator). ``"cruise"``:
    its settings and the tail-incidence setting. A property set twice keeps the last value;
    every other property is 0 in the solver (absent here: :func:`evaluate` treats absent
    properties as contributing 0).

    `numbers` is the model's :class:`~flightjax.yasim.Numbers` (the setting values are its
    ``approach["settings"]`` / ``cruise["settings"]``). Values are jnp scalars (traced
    where the numbers are).
    """
    cfg = getattr(numbers, configuration)
    out: dict = {}
    for s in controls.settings_of(configuration):
        out.pop(s.property, None)  # a later setting moves to the end (file order)
        out[s.property] = tail_incidence if s.row < 0 else cfg["settings"][s.row]
    if configuration == "approach":
        out.pop(ELEVATOR_TRIM, None)
        out[ELEVATOR_TRIM] = elevator
    return out


# --------------------------------------------------------------------------- channels


@dataclass(frozen=True)
class Channel:
    """A flightjax control channel that a FlightGear property carries: `name`, `sign`
    (property value = sign * channel value) and `engine` (the engine index of
    ``/controls/engines/engine[i]/...`` properties, else None)."""

    name: str
    sign: float
    engine: int | None = None


#: FlightGear flight-control properties (canonical form, :func:`canonical_property`) ->
#: (flightjax channel, sign). FlightGear's elevator is positive stick forward (nose down),
#: flightjax's positive nose up: the signs were checked on the 18 corpus aircraft from the
#: hstab's, wing's and fins' flap lift increments (docs/yasim.md, section 10).
FLIGHT_CHANNELS: dict[str, tuple[str, float]] = {
    "controls/flight/elevator": ("elevator", -1.0),
    "controls/flight/elevator-trim": ("elevator_trim", -1.0),
    "controls/flight/aileron": ("aileron", 1.0),
    "controls/flight/aileron-trim": ("aileron_trim", 1.0),
    "controls/flight/rudder": ("rudder", 1.0),
    "controls/flight/rudder-trim": ("rudder_trim", 1.0),
    "controls/flight/flaps": ("flaps", 1.0),
    "controls/flight/spoilers": ("spoilers", 1.0),
    "controls/flight/speedbrake": ("speedbrake", 1.0),
    "controls/flight/slats": ("slats", 1.0),
    # the filtered pilot inputs some aircraft map instead (an aircraft's own property
    # rules copy the pilot's controls there, e.g. the PA-24 and PA-28)
    "controls/flight/elevator_in": ("elevator", -1.0),
    "controls/flight/aileron_in": ("aileron", 1.0),
    "controls/flight/rudder_in": ("rudder", 1.0),
}

#: ``/controls/engines/engine[i]/<name>`` -> flightjax channel (sign +1, per engine i).
ENGINE_CHANNELS: dict[str, str] = {
    "throttle": "throttle", "mixture": "mixture", "propeller-pitch": "pitch_command",
    "condition": "condition", "reheat": "reheat", "boost": "boost",
    "propeller-feather": "prop_feather", "magnetos": "magnetos", "starter": "starter",
}

_ENGINE = re.compile(r"controls/engines/engine(?:\[(\d+)\])?/([\w-]+)")


def canonical_property(prop: str) -> str:
    """A property path in one form: no leading ``/``, no ``[0]`` (``engine[0]`` and
    ``engine`` are the same FlightGear node)."""
    p = prop.strip().lstrip("/")
    return re.sub(r"\[0+\]", "", p)


def channel_of(prop: str) -> Channel | None:
    """The flightjax channel a FlightGear property carries, or None (``/sim/...``, gear,
    brakes, doors, magnetos, aircraft-specific properties: held at their configuration's
    value)."""
    p = canonical_property(prop)
    if p in FLIGHT_CHANNELS:
        name, sign = FLIGHT_CHANNELS[p]
        return Channel(name, sign)
    m = _ENGINE.fullmatch(p)
    if m and m.group(2) in ENGINE_CHANNELS:
        return Channel(ENGINE_CHANNELS[m.group(2)], 1.0, int(m.group(1) or 0))
    return None


def inputs_from_channels(controls: ControlStructure, channels: MappingABC,
                         held: MappingABC) -> dict:
    """Property values from flightjax channel values, for :func:`evaluate`.

    **Arguments:**

    - `channels`: channel name -> value (scalar or array of one shape ``S``); a per-engine
      channel (``throttle``, ...) takes an array whose LAST axis is the engine, or one
      value for all engines. A channel not given leaves its properties at their `held`
      value.
    - `held`: property -> value for everything that is not a channel (the configuration's
      values, :func:`configuration_values`); properties in neither are left out (they
      contribute 0).

    Property value = sign * channel value (:data:`FLIGHT_CHANNELS`).
    """
    out = {}
    for prop in controls.properties:
        ch = channel_of(prop)
        if ch is not None and ch.name in channels:
            v = jnp.asarray(channels[ch.name])
            if ch.engine is not None and v.ndim > 0:
                v = v[..., ch.engine]
            out[prop] = ch.sign * v
        elif prop in held:
            out[prop] = held[prop]
    return out
