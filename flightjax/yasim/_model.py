"""A parsed YASim aircraft: a static :class:`Structure` and a :class:`Numbers` pytree
(docs/yasim.md, section 3).

:func:`parse` reads a file the way YASim 2020.3 does (start tags in document order, the
"current object" rule, section chaining, configurations) and splits what it finds into

- the **structure**: kinds, counts, names, lines, the wing sections and their
  segmentation (segment counts computed once, here, from the file's numbers with YASim's
  float32 arithmetic), flap/slat/spoiler memberships, mirrored halves, the version level,
  the order of the ``yasim -m`` mass rows and the control mapping. It is hashable (frozen
  dataclasses and tuples) and never traced;
- the **numbers**: every attribute value a derivative could be asked for, in SI units (m,
  kg, rad, s, m/s, W, N, Pa), as float arrays of an :class:`equinox.Module` (tables: one
  dict of ``(n,)`` columns per element kind, keyed by the XML attribute name).

Everything computed from the numbers (:mod:`._geometry`, :mod:`._mass`, :mod:`._summary`,
:mod:`._controls`) is traceable (:func:`array_namespace`): ``jax.grad`` and ``jax.vmap``
over variants of the numbers of one structure work. The segment counts, memberships and
other discrete choices stay those of the file's numbers under differentiation.

Positions in the numbers are in YASim's axes (x forward, y left, z up), as in the file;
the surfaces and masses built from them are converted to flightjax's FRD body axes.
"""

from __future__ import annotations

import math
import os
import warnings
from collections import defaultdict
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._validation import InputError
from ._controls import (
    CONTROL_NAMES,
    ControlObject,
    ControlStructure,
    Mapping,
    Output,
    Setting,
    channel_of,
    control_range,
)
from ._schema import ELEMENTS, read_element
from ._xml import Element, YasimWarning, iter_document, read_file, read_text

__all__ = ["array_namespace", "concrete", "VERSIONS", "ORIGINAL", "V32", "V2017_2",
           "V2018_1", "BOUNDS", "Interval",
           "Section", "Wing", "Fuselage", "Point", "Thruster", "Configuration", "Structure",
           "Numbers", "YasimModel", "parse", "parse_text", "MAX_SURFACES"]

ORIGINAL, V32, V2017_2, V2018_1 = 0, 1, 2, 3
#: The version literals YASim 2020.3 accepts (exactly); anything else is ORIGINAL.
VERSIONS = {"YASIM_VERSION_ORIGINAL": ORIGINAL, "YASIM_VERSION_32": V32, "2017.2": V2017_2,
            "2018.1": V2018_1, "YASIM_VERSION_CURRENT": V2018_1}
VERSION_NAMES = ("ORIGINAL", "YASIM_VERSION_32", "2017.2", "2018.1")

#: The entries of a section's boundary vector (see :class:`Interval`).
BOUNDS = ("0", "1", "flap0.start", "flap0.end", "flap1.start", "flap1.end",
          "spoiler.start", "spoiler.end", "slat.start", "slat.end")
_CONTROLS = ("flap0", "flap1", "spoiler", "slat")

#: Most surfaces one aircraft may have (a YASim file has tens to a few hundred).
MAX_SURFACES = 20000

_F32 = np.float32


# --------------------------------------------------------------------------- structure


@dataclass(frozen=True)
class Interval:
    """A piece of a wing section between two consecutive boundaries (docs/yasim.md,
    section 4).

    `start`, `end`: indices into the section's boundary vector (:data:`BOUNDS`: 0, 1 and
    the start/end of flap0, flap1, spoiler, slat; where two coincide, the first in that
    order). `segments`: the number of segments (fixed). `flap0` .. `slat`: whether the
    interval's midpoint lies strictly inside that control's span.
    """

    start: int
    end: int
    segments: int
    flap0: bool = False
    flap1: bool = False
    spoiler: bool = False
    slat: bool = False


@dataclass(frozen=True)
class Section:
    """One ``<wing>``/``<hstab>``/``<vstab>``/``<mstab>`` element (row of
    ``numbers.sections``): its `wing` (index into ``Structure.wings``), `number` within the
    wing, `line`, `append`, whether it has a `stall` element, which `controls` (flap0,
    flap1, spoiler, slat) it has, `camber_positive` (camber > 0 chooses the negative-stall
    law), `twisted` (twist != 0: at least 8 segments per interval), `intervals`."""

    wing: int
    number: int
    line: int
    append: bool
    stall: bool
    controls: tuple[str, ...]
    camber_positive: bool
    twisted: bool
    intervals: tuple[Interval, ...] = ()


@dataclass(frozen=True)
class Wing:
    """A YASim Wing object: all ``<wing>`` elements (the main wing), all ``<hstab>``
    elements (the tail), or one ``<vstab>``/``<mstab>``.

    - `kind`, `owner` (``"wing"``, ``"hstab"``, ``"vstab[0]"``, ``"mstab[1]"``), `line`,
      `mirrored` (all but vstabs), `sections` (rows of ``numbers.sections``).
    - `transonic`: the flow regime (the last section's ``flow`` decides).
    - `mcrit_row`: the section whose ``mcrit`` applies (-1: YASim's 1.0).
    - `incidence_min_row`, `incidence_max_row`: the sections whose
      ``incidence-min-deg``/``-max-deg`` set the wing's incidence limits (-1: -20, 20 deg).
    """

    kind: str
    owner: str
    line: int
    mirrored: bool
    sections: tuple[int, ...]
    transonic: bool = False
    mcrit_row: int = -1
    incidence_min_row: int = -1
    incidence_max_row: int = -1


@dataclass(frozen=True)
class Fuselage:
    """A ``<fuselage>``: `owner` (``"fuselage[i]"``), `line`, `segments` (fixed)."""

    owner: str
    line: int
    segments: int


@dataclass(frozen=True)
class Point:
    """An element with a position: ``<ballast>``, ``<weight>``, ``<tank>`` or ``<gear>``.
    `owner` (``"ballast[0]"``), `line`; `text`: its string attribute (the weight's
    ``mass-prop``), `flag`: the tank's ``jet`` / whether the gear gives ``upx``."""

    owner: str
    line: int
    text: str = ""
    flag: bool = False


@dataclass(frozen=True)
class Thruster:
    """A ``<propeller>``, ``<jet>`` or ``<thruster>`` (in file order; thruster index =
    position in ``Structure.thrusters``).

    - `kind`, `row` (index into ``numbers.propellers`` / ``jets`` / ``thrusters``),
      `owner`, `line`;
    - `actionpt`, `dir`: whether an ``<actionpt>`` / ``<dir>`` was given (else the force
      acts at the origin for a propeller, at x, y, z for jets and thrusters; direction
      +x, or ``vx vy vz`` for a thruster);
    - `engine`: ``("piston-engine" | "turbine-engine" | "electric-engine", row)``,
      ``("legacy", row)`` (the propeller's own ``eng-power``), or None;
    - `given`: the optional attributes given (those without a default, e.g.
      ``takeoff-power``, ``max-rpm``; their number is 0 when absent).
    - `flags`: the boolean attributes that are true, of the element and its engine
      (``contra``, ``manual-pitch``, ``supercharger``).
    """

    kind: str
    row: int
    owner: str
    line: int
    actionpt: bool = False
    dir: bool = False
    engine: tuple[str, int] | None = None
    given: tuple[str, ...] = ()
    flags: tuple[str, ...] = ()


@dataclass(frozen=True)
class Configuration:
    """``"approach"`` or ``"cruise"``: its `line`; `solve_weights` ((weight index, row of
    ``numbers.<config>["solve-weights"]``) that set each weight: the last entry for an
    index wins, every other weight is 0)."""

    name: str
    line: int
    solve_weights: tuple[tuple[int, int], ...]


@dataclass(frozen=True)
class Structure:
    """The static part of a parsed file (hashable; never traced). docs/yasim.md, section 3.

    - `source`, `version` (0 ORIGINAL, 1 YASIM_VERSION_32, 2 2017.2, 3 2018.1 = CURRENT),
      `version_string` (as written, or None), `solver_mode`.
    - `wings` (compile order: wing, hstab, then vstabs and mstabs in file order),
      `sections` (rows of ``numbers.sections``, compile order), `fuselages`, `ballast`,
      `weights`, `tanks`, `gear` (file order), `thrusters` (propellers, jets, thrusters in
      file order).
    - `body_order`: the ballast and weights in file order, ``(kind, index)``: the first
      rows of ``yasim -m``.
    - `configurations`: approach, cruise. `controls`: :class:`ControlStructure`.
    - `mass_rows`: ``(kind, index)`` of every ``yasim -m`` row: ``ballast``/``weight``
      (file order), ``surface`` (index into the aero surfaces), ``thruster``, ``tank``.
    """

    source: str
    version: int
    version_string: str | None
    solver_mode: int
    wings: tuple[Wing, ...]
    sections: tuple[Section, ...]
    fuselages: tuple[Fuselage, ...]
    ballast: tuple[Point, ...]
    weights: tuple[Point, ...]
    tanks: tuple[Point, ...]
    gear: tuple[Point, ...]
    thrusters: tuple[Thruster, ...]
    body_order: tuple[tuple[str, int], ...]
    configurations: tuple[Configuration, ...]
    controls: ControlStructure
    n_aero: int = 0
    mass_rows: tuple[tuple[str, int], ...] = ()

    def configuration(self, name: str) -> Configuration:
        """The :class:`Configuration` named ``"approach"`` or ``"cruise"``."""
        for c in self.configurations:
            if c.name == name:
                return c
        raise InputError(f"configuration: must be 'approach' or 'cruise', got {name!r}")

    def wing_of(self, kind: str) -> int:
        """Index of the main wing (``"wing"``) or the tail (``"hstab"``) in `wings`."""
        for i, w in enumerate(self.wings):
            if w.kind == kind:
                return i
        return -1

    @property
    def version_name(self) -> str:
        """The version level's name (ORIGINAL, YASIM_VERSION_32, 2017.2, 2018.1)."""
        return VERSION_NAMES[self.version]


# --------------------------------------------------------------------------- numbers


class Numbers(eqx.Module):
    """The file's numbers in SI units (docs/yasim.md, section 3): the leaves a derivative
    can be taken with respect to. Every table is a dict of ``(n,)`` float columns keyed by
    the XML attribute name (a :class:`~flightjax.yasim._schema.Choice` by its key, e.g.
    ``mass`` for ``mass``/``mass-lbs``/``mass-kg``); lengths m, masses kg, angles rad,
    speeds m/s, altitudes m, powers W, forces N, rotation rates rad/s, pressures Pa.
    Positions are in YASim's axes (x forward, y left, z up).

    - `airplane`: scalars ``mass`` (empty mass), ``cg-min``, ``cg-max``, ``mtow``.
    - `approach`, `cruise`: scalars ``speed``, ``alt``, ``glide-angle``, ``fuel`` (and
      ``aoa`` for the approach), ``settings`` (the control-setting values, file order) and
      ``solve-weights`` (kg, file order).
    - `sections`: one row per wing section (``Structure.sections``): ``x y z chord length
      incidence twist sweep taper dihedral camber idrag pdrag mcrit incidence-min-deg
      incidence-max-deg``, ``stall.aoa stall.width stall.peak``, and ``flap0.start
      flap0.end flap0.lift flap0.drag`` likewise for flap1 and spoiler, ``slat.start
      slat.end slat.aoa slat.drag`` (the slat's aoa as written: YASim uses it as radians).
      Absent elements and attributes are 0 (``Structure`` says what is present).
    - `fuselages`: ``ax ay az bx by bz width taper midpoint cx cy cz idrag``.
    - `ballast`: ``x y z mass``; `weights`: ``x y z size``; `tanks`: ``x y z capacity``;
      `gear`: ``x y z upx upy upz compression`` (up (0, 0, 1) where not given).
    - `propellers`, `jets`, `thrusters`, `piston_engines`, `turbine_engines`,
      `electric_engines`: every attribute of the schema (optional ones without a
      default: 0), and for the three thruster kinds ``actionpt.x/y/z``, ``dir.x/y/z``.
    - `mappings`: ``src0 src1 dst0 dst1`` of every control-input (defaults: the
      control's range).
    """

    airplane: dict
    approach: dict
    cruise: dict
    sections: dict
    fuselages: dict
    ballast: dict
    weights: dict
    tanks: dict
    gear: dict
    propellers: dict
    jets: dict
    thrusters: dict
    piston_engines: dict
    turbine_engines: dict
    electric_engines: dict
    mappings: dict

    def astype(self, dtype) -> Numbers:
        """The same numbers as arrays of `dtype` (e.g. ``jnp.float64``)."""
        return jax.tree.map(lambda x: jnp.asarray(x, dtype), self)


_SECTION_COLUMNS = (
    "x", "y", "z", "chord", "length", "incidence", "twist", "sweep", "taper", "dihedral",
    "camber", "idrag", "pdrag", "mcrit", "incidence-min-deg", "incidence-max-deg",
    "stall.aoa", "stall.width", "stall.peak",
    *(f"{c}.{k}" for c in ("flap0", "flap1", "spoiler") for k in ("start", "end", "lift",
                                                                  "drag")),
    "slat.start", "slat.end", "slat.aoa", "slat.drag")
_THRUSTER_EXTRA = ("actionpt.x", "actionpt.y", "actionpt.z", "dir.x", "dir.y", "dir.z")


def _numeric_keys(tag: str) -> tuple[str, ...]:
    from ._schema import Choice

    keys = []
    for a in ELEMENTS[tag].attrs:
        if isinstance(a, Choice):
            keys.append(a.key)
        elif a.kind == "number" and a.modelled:
            keys.append(a.name)
    return tuple(keys)


_COLUMNS = {
    "sections": _SECTION_COLUMNS,
    "fuselages": _numeric_keys("fuselage"),
    "ballast": ("x", "y", "z", "mass"),
    "weights": ("x", "y", "z", "size"),
    "tanks": ("x", "y", "z", "capacity"),
    "gear": ("x", "y", "z", "upx", "upy", "upz", "compression"),
    "propellers": _numeric_keys("propeller") + _THRUSTER_EXTRA,
    "jets": _numeric_keys("jet") + _THRUSTER_EXTRA,
    "thrusters": _numeric_keys("thruster") + _THRUSTER_EXTRA,
    "piston_engines": _numeric_keys("piston-engine"),
    "turbine_engines": _numeric_keys("turbine-engine"),
    "electric_engines": _numeric_keys("electric-engine"),
    "mappings": ("src0", "src1", "dst0", "dst1"),
}


# --------------------------------------------------------------------------- arrays


def array_namespace(*trees):
    """The array module the functions of the numbers compute with: ``jax.numpy`` where any
    leaf is a JAX tracer (inside ``grad``, ``vmap``, ``jit``), else ``numpy`` (concrete
    numbers are evaluated eagerly in float64: exact and without compiling anything)."""
    for tree in trees:
        for leaf in jax.tree.leaves(tree):
            if isinstance(leaf, jax.core.Tracer):
                return jnp
    return np


def concrete(tree):
    """`tree` with every leaf as a float64 numpy array (the numpy path of
    :func:`array_namespace`)."""
    return jax.tree.map(lambda x: np.asarray(x, dtype=np.float64), tree)


# --------------------------------------------------------------------------- the model


@dataclass(frozen=True, eq=False)
class YasimModel:
    """A parsed YASim aircraft (:func:`parse`).

    - `structure`: :class:`Structure` (static), `numbers`: :class:`Numbers` (arrays).
    - `warnings`: the messages of the :class:`~flightjax.yasim.YasimWarning` s the parse
      emitted (unread attributes, elements flightjax does not model, ...).
    - `document`: the root :class:`~flightjax.yasim._xml.Element` of the file.

    The methods are shorthands for the module functions with this model's numbers (or
    `numbers`, e.g. a traced or batched variant of the same structure).
    """

    structure: Structure
    numbers: Numbers
    warnings: tuple[str, ...] = ()
    document: Element | None = field(default=None, repr=False, compare=False)

    def surfaces(self, configuration: str = "approach", numbers: Numbers | None = None):
        """The aerodynamic surfaces in flightjax's frames, before the solver's factors
        (:func:`flightjax.yasim.surfaces`; arrays ``(n_surfaces, ...)``, m, rad)."""
        from ._geometry import surfaces

        return surfaces(self.structure, self.numbers if numbers is None else numbers,
                        configuration)

    def mass(self, configuration: str = "approach", numbers: Numbers | None = None):
        """YASim's mass model in a configuration (:func:`flightjax.yasim.mass_model`:
        kg, m, kg m^2)."""
        from ._mass import mass_model

        return mass_model(self.structure, self.numbers if numbers is None else numbers,
                          configuration)

    def summary(self, configuration: str = "approach", numbers: Numbers | None = None):
        """The ``yasim -test`` summary numbers (:func:`flightjax.yasim.summary`; m, m^2,
        rad, kg, YASim axes)."""
        from ._summary import summary

        return summary(self.structure, self.numbers if numbers is None else numbers,
                       configuration)

    def m_table(self, configuration: str = "approach") -> str:
        """The ``yasim -m`` table text (:func:`flightjax.yasim.m_table`)."""
        from ._summary import m_table

        return m_table(self.mass(configuration))


# --------------------------------------------------------------------------- parsing


class _Walk:
    """One pass over the start tags in document order, as YASim's parser makes it."""

    def __init__(self, root: Element):
        self.root = root
        self.source = root.source
        self.notes: dict[str, list[str]] = defaultdict(list)
        self.unread: list = []
        self.lenient: list = []
        self.not_modelled: dict[str, list[int]] = defaultdict(list)
        self.rows: dict[str, list[dict]] = defaultdict(list)
        self.wings: list[dict] = []  # mutable wing records
        self.sections: list[dict] = []  # mutable section records (file order)
        self.fuselages: list[dict] = []
        self.points: dict[str, list[Point]] = defaultdict(list)
        self.thrusters: list[dict] = []
        self.body_order: list[tuple[str, int]] = []
        self.config_seen: dict[str, int] = {}
        self.config_values: dict[str, dict] = {}
        self.settings: dict[str, list] = {"approach": [], "cruise": []}
        self.setting_values: dict[str, list[float]] = {"approach": [], "cruise": []}
        self.solve_weights: dict[str, list[tuple[int, float, int]]] = {"approach": [],
                                                                      "cruise": []}
        self.current_config: str | None = None
        # control mapping
        self.objects: list[ControlObject] = []
        self.outputs: list[dict] = []
        self.mappings: list[Mapping] = []
        self.mapping_rows: list[dict] = []
        self.properties: list[str] = []
        self.tail_incidence_property: str | None = None
        # the current object: ("wing", section record, object, section number),
        # ("thruster", thruster record, object, 0) or (tag, object, 0)
        self.current: tuple | None = None
        self.counts: dict[str, int] = defaultdict(int)

    def fail(self, el: Element, message: str):
        raise InputError(f"{el.where()}: {message}")

    # -- objects --------------------------------------------------------------------
    def new_object(self, kind: str, index: int, line: int) -> int:
        self.objects.append(ControlObject(kind, index, line))
        return len(self.objects) - 1

    def output(self, el: Element, control: str) -> int:
        if self.current is None:
            self.fail(el, "a control element needs an object before it (a wing, "
                          "propeller, gear, ...); YASim's behaviour is undefined here")
        obj, section = self.current[-2], self.current[-1]
        for i, o in enumerate(self.outputs):
            if o["object"] == obj and o["section"] == section and o["control"] == control:
                return i
        self.outputs.append(dict(object=obj, section=section, control=control,
                                 line=el.line, transition_time=0.0, properties=[]))
        return len(self.outputs) - 1

    def use_property(self, prop: str):
        if prop not in self.properties:
            self.properties.append(prop)

    # -- elements -------------------------------------------------------------------
    def run(self) -> None:
        root = self.root
        if root.tag != "airplane":
            self.fail(root, "the root element of a YASim file must be <airplane> (YASim "
                            "stops on any other)")
        for el in iter_document(root):
            tag = el.tag
            spec = ELEMENTS.get(tag)
            if spec is None:
                self.fail(el, "unknown element (YASim 2020.3 stops on it: \"Unexpected "
                              "tag\"); known: " + ", ".join(sorted(ELEMENTS)))
            if tag == "airplane" and el is not root:
                self.fail(el, "<airplane> must be the root element and appear once")
            a = read_element(el, self.unread, self.lenient)
            if spec.role == "not modelled" or tag == "gear":
                self.not_modelled[tag].append(el.line)
            getattr(self, "_" + tag.replace("-", "_"))(el, a)

    def _airplane(self, el, a):
        self.airplane = {k: a[k] for k in ("mass", "cg-min", "cg-max", "mtow")}
        self.solver_mode = a["solver-mode"]
        v = a["version"]
        self.version_string = v
        if v is None:
            self.version = ORIGINAL
        elif v in VERSIONS:
            self.version = VERSIONS[v]
        else:
            self.version = ORIGINAL
            self.notes["version"].append(
                f"{el.where()} version={v!r}: not one of YASim's version literals ("
                + ", ".join(VERSIONS) + "): YASim builds the aircraft as ORIGINAL")

    def _configuration(self, el, a, name):
        if name in self.config_seen:
            self.notes["configuration"].append(
                f"{el.where()}: a second <{name}>: its attributes replace the first's "
                f"(line {self.config_seen[name]}); settings and solve-weights accumulate")
        self.config_seen[name] = el.line
        self.config_values[name] = a
        self.current_config = name

    def _approach(self, el, a):
        self._configuration(el, a, "approach")

    def _cruise(self, el, a):
        self._configuration(el, a, "cruise")

    def _solve_weight(self, el, a):
        if self.current_config is None:
            self.notes["ignored"].append(f"{el.where()}: before any <approach>/<cruise>: "
                                         "YASim's solver never uses it")
            return
        lst = self.solve_weights[self.current_config]
        lst.append((a["idx"], a["weight"], el.line))

    def _control_setting(self, el, a):
        if self.current_config is None:
            self.notes["ignored"].append(f"{el.where()}: before any <approach>/<cruise>: "
                                         "YASim's solver never uses it")
            return
        cfg = self.current_config
        self.use_property(a["axis"])
        self.settings[cfg].append(Setting(a["axis"], len(self.setting_values[cfg])))
        self.setting_values[cfg].append(a["value"])

    def _cockpit(self, el, a):
        pass

    # -- wings -------------------------------------------------------------------------
    def _wing_object(self, tag: str, el) -> int:
        if tag in ("wing", "hstab"):
            for i, w in enumerate(self.wings):
                if w["kind"] == tag:
                    return i
        k = sum(1 for w in self.wings if w["kind"] == tag)
        owner = tag if tag in ("wing", "hstab") else f"{tag}[{k}]"
        self.wings.append(dict(kind=tag, owner=owner, line=el.line, mirrored=tag != "vstab",
                               sections=[], transonic=False, mcrit_row=-1,
                               incidence_min_row=-1, incidence_max_row=-1))
        w = len(self.wings) - 1
        self.wings[w]["object"] = self.new_object(tag, w, el.line)
        return w

    def _wing_like(self, el, a):
        w = self._wing_object(el.tag, el)
        wing = self.wings[w]
        number = len(wing["sections"])
        append = a["append"]
        if not append:
            missing = [k for k in ("x", "y", "z", "chord") if a[k] is None]
            if missing:
                self.fail(el, f"missing attribute {missing[0]} (YASim stops here; "
                              "give append=\"1\" to chain to the previous section)")
        if number > 0:
            given = [k for k in ("x", "y", "z", "chord", "incidence") if el.has(k)]
            if given:
                self.notes["chained"].append(
                    f"{el.where()}: {', '.join(given)} of a chained section are ignored "
                    "(YASim: root = previous tip, chord = previous tip chord, incidence = "
                    "previous incidence + twist)")
        elif append:
            self.notes["chained"].append(
                f"{el.where()}: append on the first section of {wing['owner']}: YASim "
                "roots it at (0, 0, 0) with chord 0, so it has no area")
        if a["length"] < 0:
            self.fail(el, f"length: must be >= 0, got {a['length']!r}")
        row = {k: 0.0 for k in _SECTION_COLUMNS}
        for k in ("length", "incidence", "twist", "sweep", "taper", "dihedral", "camber",
                  "idrag", "pdrag", "mcrit"):
            row[k] = a[k]
        if not append:
            for k in ("x", "y", "z", "chord"):
                row[k] = a[k]
        else:
            row["incidence"] = 0.0  # not read with append
        for k, d in (("incidence-min-deg", -20.0), ("incidence-max-deg", 20.0)):
            row[k] = a[k] if k in a else d * _DEG2RAD
        sec = dict(wing=w, number=number, line=el.line, append=append, stall=False,
                   controls={}, row=row, el=el)
        self.sections.append(sec)
        wing["sections"].append(sec)
        # the flow regime belongs to the whole Wing: the last section decides
        if el.has("flow"):
            if a["flow"] == "TRANSONIC":
                wing["transonic"] = True
                if 0.0 < a["mcrit"] <= 1.0:
                    wing["mcrit_row"] = sec
                else:
                    self.notes["flow"].append(f"{el.where()} mcrit={a['mcrit']!r}: outside "
                                              "(0, 1]: YASim keeps the previous value")
            elif a["flow"] != "SUBSONIC":
                self.notes["flow"].append(f"{el.where()} flow={a['flow']!r}: neither "
                                          "SUBSONIC nor TRANSONIC: YASim ignores it")
        else:
            wing["transonic"] = False
        if el.tag == "hstab":
            if el.has("incidence-min-deg"):
                wing["incidence_min_row"] = sec
            if el.has("incidence-max-deg"):
                wing["incidence_max_row"] = sec
        self.current = ("wing", sec, wing["object"], number)

    _wing = _hstab = _vstab = _mstab = _wing_like

    def _section(self, el) -> dict:
        if self.current is None or self.current[0] != "wing":
            what = "nothing" if self.current is None else f"<{self.current[0]}>"
            self.fail(el, "applies to the last wing, hstab, vstab or mstab, but the last "
                          f"object is {what} (YASim's behaviour is undefined here)")
        return self.current[1]

    def _stall(self, el, a):
        sec = self._section(el)
        sec["stall"] = True
        sec["row"].update({"stall.aoa": a["aoa"], "stall.width": a["width"],
                           "stall.peak": a["peak"]})

    def _flap(self, el, a):
        sec = self._section(el)
        if el.tag in sec["controls"]:
            self.notes["repeated"].append(f"{el.where()}: replaces the <{el.tag}> of line "
                                          f"{sec['controls'][el.tag]} (YASim keeps the last)")
        sec["controls"][el.tag] = el.line
        for k in ("start", "end", "drag", "aoa" if el.tag == "slat" else "lift"):
            sec["row"][f"{el.tag}.{k}"] = a[k]

    _flap0 = _flap1 = _spoiler = _slat = _flap

    # -- bodies ------------------------------------------------------------------------
    def _fuselage(self, el, a):
        self.fuselages.append(dict(line=el.line, row={k: a[k] for k in _COLUMNS["fuselages"]},
                                   el=el))

    def _point(self, el, table: str, owner_tag: str, row: dict, text="", flag=False) -> int:
        i = len(self.points[table])
        self.points[table].append(Point(f"{owner_tag}[{i}]", el.line, text, flag))
        self.rows[table].append(row)
        return i

    def _ballast(self, el, a):
        i = self._point(el, "ballast", "ballast", {k: a[k] for k in ("x", "y", "z", "mass")})
        self.body_order.append(("ballast", i))

    def _weight(self, el, a):
        i = self._point(el, "weights", "weight", {k: a[k] for k in ("x", "y", "z", "size")},
                        text=a["mass-prop"])
        self.body_order.append(("weight", i))

    def _tank(self, el, a):
        self._point(el, "tanks", "tank", {k: a[k] for k in ("x", "y", "z", "capacity")},
                    flag=a["jet"])

    def _gear(self, el, a):
        has_up = el.has("upx")
        if has_up:
            for k in ("upy", "upz"):
                if a[k] is None:
                    self.fail(el, f"missing attribute {k} (required with upx; YASim stops)")
            if a["upx"] == a["upy"] == a["upz"] == 0:
                self.fail(el, "upx, upy, upz: the up vector must not be zero")
        row = {k: a[k] for k in ("x", "y", "z", "compression")}
        row.update(upx=a["upx"] if has_up else 0.0, upy=a["upy"] if has_up else 0.0,
                   upz=a["upz"] if has_up else 1.0)
        i = self._point(el, "gear", "gear", row, flag=has_up)
        self.current = ("gear", self.new_object("gear", i, el.line), 0)

    # -- propulsion ----------------------------------------------------------------------
    def _thruster_like(self, el, a, table: str):
        keys = _COLUMNS[table]
        row = {k: (a[k] if a.get(k) is not None else 0.0) for k in keys
               if k not in _THRUSTER_EXTRA}
        row.update({"actionpt.x": 0.0, "actionpt.y": 0.0, "actionpt.z": 0.0,
                    "dir.x": 1.0, "dir.y": 0.0, "dir.z": 0.0})
        given = tuple(k for k in keys if k in a and a[k] is not None
                      and _is_optional(el.tag, k))
        if el.tag == "thruster":
            if a["vx"] == a["vy"] == a["vz"] == 0:
                self.fail(el, "vx, vy, vz: the thrust direction must not be zero")
        idx = len(self.rows[table])
        self.rows[table].append(row)
        t = dict(kind=el.tag, row=idx, owner=f"{el.tag}[{idx}]", line=el.line,
                 actionpt=False, dir=False, engine=None, given=given, el=el,
                 flags=tuple(k for k in ("contra", "manual-pitch") if a.get(k)))
        if el.tag == "propeller" and a.get("eng-power") is not None:
            if a.get("eng-rpm") is None:
                self.fail(el, "missing attribute eng-rpm (required with eng-power)")
            t["engine"] = ("legacy", idx)
        self.thrusters.append(t)
        self.current = ("thruster", t, self.new_object(el.tag, len(self.thrusters) - 1,
                                                       el.line), 0)

    def _propeller(self, el, a):
        for k in ("takeoff-power", "max-rpm"):
            partner = {"takeoff-power": "takeoff-rpm", "max-rpm": "min-rpm"}[k]
            if a[k] is not None and a[partner] is None:
                self.fail(el, f"missing attribute {partner} (required with {k})")
        self._thruster_like(el, a, "propellers")

    def _jet(self, el, a):
        self._thruster_like(el, a, "jets")

    def _thruster(self, el, a):
        self._thruster_like(el, a, "thrusters")

    def _current_thruster(self, el, what: str) -> dict:
        if self.current is None or self.current[0] != "thruster":
            self.fail(el, f"applies to the last {what}, but there is none before it "
                          "(YASim's behaviour is undefined here)")
        return self.current[1]

    def _engine(self, el, a):
        t = self._current_thruster(el, "<propeller>")
        if t["kind"] != "propeller":
            self.fail(el, f"applies to the last <propeller>, but the last thruster is "
                          f"<{t['kind']}> line {t['line']}")
        table = el.tag.replace("-", "_") + "s"
        if el.tag == "turbine-engine" and el.has("n2-low-idle"):
            for k in ("n2-high-idle", "n2-max"):
                if not el.has(k):
                    self.fail(el, f"missing attribute {k} (required with n2-low-idle)")
        keys = _COLUMNS[table]
        row = {k: (a[k] if a.get(k) is not None else 0.0) for k in keys}
        self.rows[table].append(row)
        t["engine"] = (el.tag, len(self.rows[table]) - 1)
        if a.get("supercharger"):
            t["flags"] += ("supercharger",)
        t.setdefault("engine_given", []).append(
            tuple(k for k in keys if a.get(k) is not None and _is_optional(el.tag, k)))

    _piston_engine = _turbine_engine = _electric_engine = _engine

    def _actionpt(self, el, a):
        t = self._current_thruster(el, "<propeller>, <jet> or <thruster>")
        t["actionpt"] = True
        table = {"propeller": "propellers", "jet": "jets", "thruster": "thrusters"}[t["kind"]]
        self.rows[table][t["row"]].update({f"actionpt.{k}": a[k] for k in "xyz"})

    def _dir(self, el, a):
        t = self._current_thruster(el, "<propeller>, <jet> or <thruster>")
        if a["x"] == a["y"] == a["z"] == 0:
            self.fail(el, "x, y, z: the thrust direction must not be zero")
        t["dir"] = True
        table = {"propeller": "propellers", "jet": "jets", "thruster": "thrusters"}[t["kind"]]
        self.rows[table][t["row"]].update({f"dir.{k}": a[k] for k in "xyz"})

    # -- not modelled objects ------------------------------------------------------------
    def _other_object(self, el, a):
        if el.tag == "rotorgear":
            for i, o in enumerate(self.objects):
                if o.kind == "rotorgear":
                    self.current = ("rotorgear", i, 0)
                    return
        k = self.counts[el.tag]
        self.counts[el.tag] += 1
        self.current = (el.tag, self.new_object(el.tag, k, el.line), 0)

    _hook = _launchbar = _hitch = _rotor = _rotorgear = _other_object

    def _tow(self, el, a):
        if self.current is None or self.current[0] != "hitch":
            self.fail(el, "applies to the last <hitch>, but the last object is not one "
                          "(YASim's behaviour is undefined here)")

    _winch = _tow

    # -- controls ------------------------------------------------------------------------
    def _control_input(self, el, a):
        control = a["control"]
        if control not in CONTROL_NAMES:
            self.fail(el, f"control: unknown control {control!r} (YASim stops); known: "
                          + ", ".join(CONTROL_NAMES))
        out = self.output(el, control)
        lo, hi = control_range(control)
        given = [k for k in ("src0", "src1", "dst0", "dst1") if a[k] is not None]
        if given and len(given) < 4:
            missing = [k for k in ("src0", "src1", "dst0", "dst1") if a[k] is None]
            self.fail(el, f"missing attribute {missing[0]} (src0, src1, dst0 and dst1 go "
                          "together)")
        if given:
            row = {k: a[k] for k in ("src0", "src1", "dst0", "dst1")}
        else:
            row = dict(src0=lo, src1=hi, dst0=lo, dst1=hi)
        if row["src0"] == row["src1"]:
            self.fail(el, f"src1: must differ from src0, got {row['src1']!r} (YASim divides "
                          "by src1 - src0)")
        for flag in ("split", "invert", "square"):
            if a[flag] and el.attributes[flag].strip().lower() in ("false", "0", "no"):
                self.notes["flags"].append(
                    f"{el.where()} {flag}={el.attributes[flag]!r}: a presence flag: YASim "
                    f"applies {flag} whatever the value")
        self.use_property(a["axis"])
        self.mappings.append(Mapping(a["axis"], out, a["split"], a["invert"], a["square"],
                                     el.line))
        self.mapping_rows.append(row)
        obj = self.objects[self.outputs[out]["object"]]
        if control == "INCIDENCE" and obj.kind == "hstab":
            self.tail_incidence_property = a["axis"]
            for cfg in ("approach", "cruise"):
                self.settings[cfg].append(Setting(a["axis"], -1))

    def _control_output(self, el, a):
        control = a["control"]
        if control not in CONTROL_NAMES:
            self.fail(el, f"control: unknown control {control!r} (YASim stops)")
        out = self.output(el, control)
        lo, hi = control_range(control)
        self.outputs[out]["properties"].append(
            (a["prop"], lo if a["min"] is None else a["min"], hi if a["max"] is None
             else a["max"]))

    def _control_speed(self, el, a):
        control = a["control"]
        if control not in CONTROL_NAMES:
            self.fail(el, f"control: unknown control {control!r} (YASim stops)")
        out = self.output(el, control)
        self.outputs[out]["transition_time"] = a["transition-time"]


_DEG2RAD = float(np.float32(math.pi) / np.float32(180.0))


def _is_optional(tag: str, key: str) -> bool:
    from ._schema import OPTIONAL, Attr

    for a in ELEMENTS[tag].attrs:
        if isinstance(a, Attr) and a.name == key:
            return a.default is OPTIONAL
    return False


# --------------------------------------------------------------------------- segmentation


def _segment_section(sec: dict, root_chord32, twist: float) -> tuple[Interval, ...]:
    """The intervals of a section and their segment counts, in float32 as YASim."""
    row = sec["row"]
    vals = [_F32(0.0), _F32(1.0)]
    for c in _CONTROLS:
        if c in sec["controls"]:
            vals += [_F32(row[f"{c}.start"]), _F32(row[f"{c}.end"])]
        else:
            vals += [_F32(0.0), _F32(0.0)]
    unique = sorted(set(vals))
    ref = {v: vals.index(v) for v in unique}  # first entry of BOUNDS with that value
    length32 = _F32(row["length"])
    mean_chord32 = _F32(_F32(root_chord32 * _F32(_F32(row["taper"]) + _F32(1.0)))
                        * _F32(0.5))
    with np.errstate(divide="ignore", invalid="ignore"):
        seg_len32 = (_F32(mean_chord32 / length32) if length32 != 0 else _F32(np.inf))
    out = []
    for s32, e32 in zip(unique[:-1], unique[1:], strict=True):
        mid32 = _F32(_F32(s32 + e32) / _F32(2.0))
        member = {}
        for c in _CONTROLS:
            member[c] = bool(c in sec["controls"] and _F32(row[f"{c}.start"]) < mid32
                             < _F32(row[f"{c}.end"]))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = _F32(_F32(e32 - s32) / seg_len32)
        n = int(math.ceil(float(ratio))) if np.isfinite(ratio) else 0
        if twist != 0 and n < 8:
            n = 8
        if n > MAX_SURFACES:
            raise InputError(f"{sec['el'].where()}: {n} segments in one interval (length "
                             f"{row['length']!r} m against a mean chord of "
                             f"{float(mean_chord32)!r} m); at most {MAX_SURFACES}")
        out.append(Interval(ref[s32], ref[e32], n, **member))
    return tuple(out)


def _fuselage_segments(f: dict) -> int:
    r = f["row"]
    fwd32 = np.array([r["ax"], r["ay"], r["az"]], _F32) - np.array([r["bx"], r["by"], r["bz"]],
                                                                   _F32)
    dot32 = _F32(_F32(_F32(fwd32[0] * fwd32[0]) + _F32(fwd32[1] * fwd32[1]))
                 + _F32(fwd32[2] * fwd32[2]))
    length32 = _F32(math.sqrt(float(dot32)))
    el = f["el"]
    if length32 == 0:
        raise InputError(f"{el.where()}: zero length (a = b): YASim stops (\"Zero length "
                         "fuselage\")")
    if not r["width"] > 0:
        raise InputError(f"{el.where()} width: must be > 0, got {r['width']!r}")
    with np.errstate(over="ignore"):
        ratio = _F32(length32 / _F32(r["width"]))
    n = int(math.ceil(float(ratio)))
    if n > MAX_SURFACES:
        raise InputError(f"{el.where()}: {n} segments (length / width); at most "
                         f"{MAX_SURFACES}")
    return n


# --------------------------------------------------------------------------- assembly


def _columns(rows: list[dict], keys: tuple[str, ...]) -> dict:
    return {k: np.array([r.get(k, 0.0) for r in rows], dtype=np.float64) for k in keys}


def _build(root: Element) -> tuple[Structure, Numbers, list[str]]:
    w = _Walk(root)
    w.run()
    el = root
    kinds = [x["kind"] for x in w.wings]
    if "wing" not in kinds or "hstab" not in kinds:
        raise InputError(f"{el.where()}: flightjax imports fixed-wing aircraft: a <wing> and "
                         "an <hstab> are required (without both YASim takes its helicopter "
                         "path)")
    for name in ("approach", "cruise"):
        if name not in w.config_values:
            raise InputError(f"{el.where()}: missing element <{name}> (YASim's solver needs "
                             "the approach and cruise configurations)")
    # compile order: wing, hstab, then the stabs in file order
    order = ([i for i, x in enumerate(w.wings) if x["kind"] == "wing"]
             + [i for i, x in enumerate(w.wings) if x["kind"] == "hstab"]
             + [i for i, x in enumerate(w.wings) if x["kind"] in ("vstab", "mstab")])
    new_index = {old: new for new, old in enumerate(order)}
    sections: list[Section] = []
    section_rows: list[dict] = []
    wings: list[Wing] = []
    row_of: dict[int, int] = {}
    for old in order:
        x = w.wings[old]
        rows = []
        chord32 = None
        for sec in x["sections"]:
            r = sec["row"]
            if sec["number"] == 0:
                chord32 = _F32(r["chord"])
            intervals = _segment_section(sec, chord32, r["twist"])
            chord32 = _F32(chord32 * _F32(r["taper"]))
            row_of[id(sec)] = len(sections)
            rows.append(len(sections))
            sections.append(Section(
                wing=new_index[old], number=sec["number"], line=sec["line"],
                append=sec["append"], stall=sec["stall"],
                controls=tuple(c for c in _CONTROLS if c in sec["controls"]),
                camber_positive=r["camber"] > 0, twisted=r["twist"] != 0,
                intervals=intervals))
            section_rows.append(r)

        def ref(s):
            return -1 if s == -1 else row_of[id(s)]

        wings.append(Wing(kind=x["kind"], owner=x["owner"], line=x["line"],
                          mirrored=x["mirrored"], sections=tuple(rows),
                          transonic=x["transonic"], mcrit_row=ref(x["mcrit_row"]),
                          incidence_min_row=ref(x["incidence_min_row"]),
                          incidence_max_row=ref(x["incidence_max_row"])))
    fuselages = tuple(Fuselage(f"fuselage[{i}]", f["line"], _fuselage_segments(f))
                      for i, f in enumerate(w.fuselages))
    objects = tuple(ControlObject(o.kind, new_index[o.index], o.line)
                    if o.kind in ("wing", "hstab", "vstab", "mstab") else o
                    for o in w.objects)
    controls = ControlStructure(
        objects=objects,
        outputs=tuple(Output(o["object"], o["section"], o["control"], o["line"],
                             o["transition_time"], tuple(o["properties"]))
                      for o in w.outputs),
        mappings=tuple(w.mappings), properties=tuple(w.properties),
        tail_incidence_property=w.tail_incidence_property,
        settings=tuple((c, tuple(w.settings[c])) for c in ("approach", "cruise")))
    configurations = []
    for name in ("approach", "cruise"):
        n_weights = len(w.points["weights"])
        last: dict[int, int] = {}
        for k, (idx, _, line) in enumerate(w.solve_weights[name]):
            if not 0 <= idx < n_weights:
                raise InputError(f"{root.source}, line {line}, <solve-weight> idx: must "
                                 f"index a <weight> (0 .. {n_weights - 1}), got {idx}")
            last[idx] = k
        configurations.append(Configuration(name, w.config_seen[name],
                                            tuple(sorted(last.items()))))
    thrusters = []
    for t in w.thrusters:
        given = t["given"] + tuple(g for gs in t.get("engine_given", []) for g in gs)
        if t["kind"] == "propeller" and t["engine"] is None:
            raise InputError(f"{t['el'].where()}: a propeller needs an engine (a "
                             "<piston-engine>, <turbine-engine> or <electric-engine> after "
                             "it, or eng-power and eng-rpm on it)")
        thrusters.append(Thruster(t["kind"], t["row"], t["owner"], t["line"], t["actionpt"],
                                  t["dir"], t["engine"], given, t["flags"]))
    structure = Structure(
        source=root.source, version=w.version, version_string=w.version_string,
        solver_mode=w.solver_mode, wings=tuple(wings), sections=tuple(sections),
        fuselages=fuselages, ballast=tuple(w.points["ballast"]),
        weights=tuple(w.points["weights"]), tanks=tuple(w.points["tanks"]),
        gear=tuple(w.points["gear"]), thrusters=tuple(thrusters),
        body_order=tuple(w.body_order), configurations=tuple(configurations),
        controls=controls)
    n_aero = (sum(it.segments * (2 if wings[s.wing].mirrored else 1)
                  for s in sections for it in s.intervals)
              + sum(f.segments for f in fuselages))
    if n_aero + len(structure.weights) + len(structure.gear) > MAX_SURFACES:
        raise InputError(f"{root.source}: {n_aero} surfaces; at most {MAX_SURFACES}")
    mass_rows = (structure.body_order + tuple(("surface", i) for i in range(n_aero))
                 + tuple(("thruster", i) for i in range(len(thrusters)))
                 + tuple(("tank", i) for i in range(len(structure.tanks))))
    structure = _replace(structure, n_aero=n_aero, mass_rows=mass_rows)

    def scalar(v):
        return np.asarray(v, dtype=np.float64)

    def config_numbers(name):
        a = w.config_values[name]
        keys = ("speed", "alt", "glide-angle", "fuel") + (("aoa",) if name == "approach"
                                                         else ())
        d = {k: scalar(a[k]) for k in keys}
        d["settings"] = np.array(w.setting_values[name], dtype=np.float64)
        d["solve-weights"] = np.array([v for _, v, _ in w.solve_weights[name]],
                                      dtype=np.float64)
        return d

    numbers = Numbers(
        airplane={k: scalar(v) for k, v in w.airplane.items()},
        approach=config_numbers("approach"), cruise=config_numbers("cruise"),
        sections=_columns(section_rows, _SECTION_COLUMNS),
        fuselages=_columns([f["row"] for f in w.fuselages], _COLUMNS["fuselages"]),
        **{t: _columns(w.rows[t], _COLUMNS[t])
           for t in ("ballast", "weights", "tanks", "gear", "propellers", "jets",
                     "thrusters", "piston_engines", "turbine_engines", "electric_engines")},
        mappings=_columns(w.mapping_rows, _COLUMNS["mappings"]))
    return structure, numbers, _messages(w, structure)


def _replace(s: Structure, **changes) -> Structure:
    import dataclasses

    return dataclasses.replace(s, **changes)


def _lines(lines: list[int]) -> str:
    lines = sorted(set(lines))
    head = ", ".join(map(str, lines[:8]))
    return f"line{'s' if len(lines) > 1 else ''} {head}" + (", ..." if len(lines) > 8 else "")


_NOT_MODELLED = {
    "gear": "landing gear: ground contact is not modelled (each gear is a drag surface "
            "only)",
    "hook": "arrestor hook", "launchbar": "catapult launch bar", "hitch": "tow/winch hitch",
    "tow": "tow rope", "winch": "winch", "rotor": "helicopter rotor",
    "rotorgear": "helicopter rotor gear", "cockpit": "cockpit (eye point)",
}


def _messages(w: _Walk, structure: Structure) -> list[str]:
    src = structure.source
    msgs = []
    if w.unread:
        by: dict[tuple[str, str], list[int]] = defaultdict(list)
        for el, name in w.unread:
            by[(el.tag, name)].append(el.line)
        merged: dict[tuple[str, str], list[str]] = defaultdict(list)  # same tag and lines
        for (t, n), ls in by.items():
            merged[(t, _lines(ls))].append(n)
        msgs.append(f"{src}: attributes YASim 2020.3 does not read (ignored): "
                    + "; ".join(f"<{t}> {', '.join(ns)} ({ls})"
                                for (t, ls), ns in merged.items()))
    if w.not_modelled:
        msgs.append(f"{src}: elements flightjax does not model for flight: "
                    + "; ".join(f"<{t}> x{len(ls)} ({_lines(ls)}): {_NOT_MODELLED[t]}"
                                for t, ls in w.not_modelled.items()))
    if w.lenient:
        msgs.append(f"{src}: malformed values of attributes flightjax does not model, read "
                    "as YASim reads them: "
                    + "; ".join(f"{el.where()} {n}={text!r} -> {value}"
                                for el, n, text, value in w.lenient))
    for key in ("version", "configuration", "ignored", "chained", "repeated", "flow",
                "flags"):
        if w.notes.get(key):
            msgs.append("; ".join(w.notes[key]))
    held = [p for p in structure.controls.properties if channel_of(p) is None]
    if held:
        msgs.append(f"{src}: control properties that are not flightjax control channels, "
                    "held at their configuration's value (0 where it sets none): "
                    + ", ".join(held))
    return msgs


def _finish(structure, numbers, msgs, root, stacklevel) -> YasimModel:
    for m in msgs:
        warnings.warn(YasimWarning(m), stacklevel=stacklevel + 1)
    model = YasimModel(structure, numbers, tuple(msgs), root)
    _validate(model)
    return model


def _validate(model: YasimModel) -> None:
    """Checks on the concrete numbers that YASim would turn into NaN or nonsense."""
    from ._geometry import aero_segments

    seg = aero_segments(model.structure, model.numbers)
    weight = np.asarray(seg.weight, dtype=float)
    info = seg.info
    bad = np.flatnonzero(~(weight >= 0))
    if bad.size:
        i = int(bad[0])
        raise InputError(f"{model.structure.source}, line {info[i].line}: a segment of "
                         f"{info[i].owner} has area {weight[i]!r} m^2 < 0 (a negative chord "
                         "or taper); YASim's mass weight (area^1.5) would be NaN")
    if not np.sum(weight * np.sqrt(np.maximum(weight, 0.0))) > 0:
        raise InputError(f"{model.structure.source}: the surfaces have no area: YASim "
                         "cannot distribute the empty mass over them")


def parse(path: str | os.PathLike) -> YasimModel:
    """Read a YASim aircraft file into a :class:`YasimModel` (docs/yasim.md, sections 2-3).

    Never executes or fetches anything. Raises :class:`~flightjax.InputError` naming file,
    line, element and attribute for malformed XML, DTDs and entities, unknown elements,
    missing required attributes and malformed numbers; emits one
    :class:`~flightjax.yasim.YasimWarning` per kind of surprise (attributes YASim does not
    read, elements flightjax does not model, control properties held fixed, ...), also
    kept in ``model.warnings``. The numbers are float64 numpy arrays (exact; JAX converts
    them to its default dtype where they are traced).
    """
    root = read_file(path)
    structure, numbers, msgs = _build(root)
    return _finish(structure, numbers, msgs, root, 2)


def parse_text(text: str | bytes, source: str = "<string>") -> YasimModel:
    """:func:`parse` for XML text; `source` names it in messages."""
    root = read_text(text, source)
    structure, numbers, msgs = _build(root)
    return _finish(structure, numbers, msgs, root, 2)

