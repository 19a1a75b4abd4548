"""What YASim 2020.3 reads from an aircraft file: every element, attribute, default and unit.

This table is the single source of truth of the importer: :mod:`._model` converts every
attribute with it (XML units -> SI, with YASim's own float32 conversion constants),
reports the attributes YASim would not read, and raises for the elements YASim rejects
(docs/yasim.md, section 2).

Unit conversions use YASim's constants rounded to float32 (YASim computes in float32); the
products are evaluated in float64.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import InputError
from ._xml import Element, boolean, c_atof, integer, number

__all__ = ["REQUIRED", "OPTIONAL", "Attr", "Choice", "ElementSpec", "ELEMENTS", "UNITS",
           "SI_UNITS", "read_element", "DEG2RAD", "LBS2KG", "FT2M", "KTS2MPS"]

REQUIRED = "<required>"  #: YASim stops when the attribute is missing
OPTIONAL = "<optional>"  #: no default: its absence changes what YASim does


def _f32(x: float) -> float:
    return float(np.float32(x))


#: YASim's conversion constants (float32 values).
LBS2KG = _f32(0.45359237)
DEG2RAD = float(np.float32(math.pi) / np.float32(180.0))
FT2M = _f32(0.3048)
KTS2MPS = float(np.float32(1852.0) / np.float32(3600.0))
KMH2MPS = float(np.float32(1.0) / np.float32(3.6))
HP2W = _f32(745.700)
LBS2N = _f32(4.44822)
RPM2RAD = float(np.float32(math.pi) / np.float32(30.0))
INHG2PA = _f32(3386.389)
CIN2CM = _f32(1.6387064e-5)

#: XML unit -> factor to the SI unit of :data:`SI_UNITS`.
UNITS: dict[str, float] = {
    "1": 1.0, "m": 1.0, "s": 1.0, "kg": 1.0, "kg m^2": 1.0, "K": 1.0, "V": 1.0, "ohm": 1.0,
    "rad": 1.0,  # a number YASim uses as radians although it may be meant as degrees
    "deg": DEG2RAD, "lb": LBS2KG, "ft": FT2M, "kt": KTS2MPS, "km/h": KMH2MPS, "hp": HP2W,
    "rpm": RPM2RAD, "lbf": LBS2N, "inHg": INHG2PA, "in^3": CIN2CM,
    "rpm/V": 1.0, "lb/(hp h)": 1.0, "lb/(lbf h)": 1.0, "%": 1.0,  # kept as written
}
#: XML unit -> the unit of the converted value.
SI_UNITS: dict[str, str] = {
    "deg": "rad", "lb": "kg", "ft": "m", "kt": "m/s", "km/h": "m/s", "hp": "W",
    "rpm": "rad/s", "lbf": "N", "inHg": "Pa", "in^3": "m^3",
}


@dataclass(frozen=True)
class Attr:
    """One attribute of an element.

    - `kind`: ``number`` (a float, converted to SI), ``int``, ``bool`` (``true`` or an
      integer), ``flag`` (true when present, whatever its value), ``string``.
    - `default`: in XML units; :data:`REQUIRED` or :data:`OPTIONAL`.
    - `unit`: the XML unit (a key of :data:`UNITS`).
    - `modelled`: False for attributes YASim reads but flightjax does not use (gear
      contact, hitches, ...): they are read the way YASim reads them (C ``atof``), a
      malformed value is only reported, and they are not part of the model's numbers.
    """

    name: str
    kind: str = "number"
    default: Any = REQUIRED
    unit: str = "1"
    modelled: bool = True
    doc: str = ""


@dataclass(frozen=True)
class Choice:
    """Alternative attributes for one quantity (``mass`` | ``mass-lbs`` | ``mass-kg``): the
    first present one in `options` order is read, with its unit; `key` names the value."""

    key: str
    options: tuple[tuple[str, str], ...]
    default: Any = REQUIRED
    doc: str = ""


@dataclass(frozen=True)
class ElementSpec:
    """An element YASim 2020.3 accepts.

    - `role`: ``modelled`` (part of the flightjax model), ``control`` (control mapping),
      ``configuration`` (solver configurations), or ``not modelled`` (read by YASim,
      named in a warning by flightjax: gear contact, hitches, rotors, ...).
    - `check`: False where flightjax does not know every attribute YASim reads (rotors):
      their attributes are neither checked nor reported.
    """

    tag: str
    attrs: tuple[Attr | Choice, ...]
    role: str = "modelled"
    doc: str = ""
    check: bool = True


A, C = Attr, Choice
_POS = (A("x", unit="m"), A("y", unit="m"), A("z", unit="m"))
_MASS = C("mass", (("mass", "lb"), ("mass-lbs", "lb"), ("mass-kg", "kg")))
_SPEED = C("speed", (("speed", "kt"), ("speed-kt", "kt"), ("speed-kmh", "km/h")))
_ALT = C("alt", (("alt", "ft"), ("alt-ft", "ft"), ("alt-m", "m")), 0.0)


def _wing_attrs(dihedral: float, hstab: bool = False) -> tuple:
    attrs = (
        A("x", default=OPTIONAL, unit="m", doc="root chord midpoint (required unless append)"),
        A("y", default=OPTIONAL, unit="m"), A("z", default=OPTIONAL, unit="m"),
        A("chord", default=OPTIONAL, unit="m", doc="root chord (required unless append)"),
        A("length", unit="m", doc="along the section's span axis"),
        A("append", "bool", False, doc="chain to the previous section"),
        A("incidence", default=0.0, unit="deg"), A("twist", default=0.0, unit="deg"),
        A("sweep", default=0.0, unit="deg", doc="of the chord-midpoint line, positive aft"),
        A("taper", default=1.0), A("dihedral", default=dihedral, unit="deg"),
        A("camber", default=0.0), A("idrag", default=1.0),
        C("pdrag", (("effectiveness", "1"), ("pdrag", "1")), 1.0,
          doc="section force scale (effectiveness is the old name and wins)"),
        A("flow", "string", OPTIONAL, doc="SUBSONIC or TRANSONIC"),
        A("mcrit", default=0.6, doc="critical Mach number (TRANSONIC only)"),
    )
    if hstab:
        attrs += (A("incidence-max-deg", default=20.0, unit="deg"),
                  A("incidence-min-deg", default=-20.0, unit="deg"))
    return attrs


_FLAP = (A("start"), A("end"), A("lift"), A("drag"))
_ELEMENTS = (
    ElementSpec("airplane", (
        _MASS, A("version", "string", OPTIONAL),
        A("cg-min", default=0.25), A("cg-max", default=0.30),
        C("mtow", (("mtow-lbs", "lb"), ("mtow-kg", "kg")), 0.0),
        A("solver-mode", "int", 1)), doc="the aircraft: empty mass"),
    ElementSpec("approach", (_SPEED, _ALT, A("glide-angle", default=0.0, unit="deg"),
                             A("aoa", default=0.0, unit="deg"), A("fuel", default=0.2)),
                "configuration"),
    ElementSpec("cruise", (_SPEED, _ALT, A("glide-angle", default=0.0, unit="deg"),
                           A("fuel", default=0.5)), "configuration"),
    ElementSpec("solve-weight", (
        A("idx", "int"), C("weight", (("weight", "lb"), ("weight-lbs", "lb"),
                                      ("weight-kg", "kg")))), "configuration"),
    ElementSpec("control-setting", (A("axis", "string"), A("value", default=0.0)),
                "configuration"),
    ElementSpec("cockpit", tuple(A(p.name, unit="m", modelled=False) for p in _POS),
                "not modelled", "the pilot's eye point (no mass, no aerodynamics)"),
    ElementSpec("wing", _wing_attrs(0.0)),
    ElementSpec("hstab", _wing_attrs(0.0, hstab=True)),
    ElementSpec("vstab", _wing_attrs(90.0)),
    ElementSpec("mstab", _wing_attrs(0.0)),
    ElementSpec("stall", (A("aoa", unit="deg"), A("width", default=2.0, unit="deg"),
                          A("peak", default=1.5))),
    ElementSpec("flap0", _FLAP), ElementSpec("flap1", _FLAP), ElementSpec("spoiler", _FLAP),
    ElementSpec("slat", (A("start"), A("end"),
                         A("aoa", unit="rad", doc="YASim uses the number as radians"),
                         A("drag"))),
    ElementSpec("fuselage", (
        A("ax", unit="m"), A("ay", unit="m"), A("az", unit="m"),
        A("bx", unit="m"), A("by", unit="m"), A("bz", unit="m"), A("width", unit="m"),
        A("taper", default=1.0), A("midpoint", default=0.5),
        A("cx", default=1.0), A("cy", default=1.0), A("cz", default=1.0),
        A("idrag", default=1.0))),
    ElementSpec("ballast", (*_POS, _MASS)),
    ElementSpec("weight", (*_POS, A("mass-prop", "string"), A("size", default=0.0, unit="m"))),
    ElementSpec("tank", (*_POS, A("jet", "flag", False),
                         C("capacity", (("capacity", "lb"), ("capacity-lbs", "lb"),
                                        ("capacity-kg", "kg"))))),
    ElementSpec("propeller", (
        *_POS, A("mass", unit="lb"), A("moment", unit="kg m^2"), A("radius", unit="m"),
        A("cruise-speed", unit="kt"), A("cruise-rpm", unit="rpm"),
        A("cruise-power", unit="hp"), A("cruise-alt", unit="ft"),
        A("fine-stop", default=0.25), A("coarse-stop", default=4.0),
        A("takeoff-power", default=OPTIONAL, unit="hp"),
        A("takeoff-rpm", default=OPTIONAL, unit="rpm"),
        A("max-rpm", default=OPTIONAL, unit="rpm"), A("min-rpm", default=OPTIONAL, unit="rpm"),
        A("contra", "bool", False), A("manual-pitch", "flag", False),
        A("gear-ratio", default=1.0),
        A("eng-power", default=OPTIONAL, unit="hp", doc="legacy engine"),
        A("eng-rpm", default=OPTIONAL, unit="rpm"),
        A("displacement", default=OPTIONAL, unit="in^3"),
        A("compression", default=OPTIONAL), A("turbo-mul", default=OPTIONAL),
        A("wastegate-mp", default=1e6, unit="inHg"))),
    ElementSpec("piston-engine", (
        A("eng-power", unit="hp"), A("eng-rpm", unit="rpm"),
        A("displacement", default=OPTIONAL, unit="in^3"), A("compression", default=8.0),
        A("min-throttle", default=0.1), A("turbo-mul", default=1.0),
        A("wastegate-mp", default=1e6, unit="inHg"), A("turbo-lag", default=2.0, unit="s"),
        A("supercharger", "bool", False))),
    ElementSpec("turbine-engine", (
        A("eng-power", unit="hp"), A("eng-rpm", unit="rpm"), A("alt", unit="ft"),
        A("flat-rating", unit="hp"), A("n2-low-idle", default=50.0, unit="%"),
        A("n2-high-idle", default=70.0, unit="%"), A("n2-max", default=100.0, unit="%"),
        A("bsfc", default=0.5, unit="lb/(hp h)"))),
    ElementSpec("electric-engine", (A("Kv", unit="rpm/V"), A("voltage", unit="V"),
                                    A("Rm", unit="ohm"))),
    ElementSpec("jet", (
        *_POS, _MASS, A("thrust", unit="lbf"), A("afterburner", default=0.0, unit="lbf"),
        A("rotate", default=0.0, unit="deg"), A("reverse", default=0.2),
        A("n1-idle", default=55.0, unit="%"), A("n1-max", default=102.0, unit="%"),
        A("n2-idle", default=73.0, unit="%"), A("n2-max", default=103.0, unit="%"),
        A("tsfc", default=0.8, unit="lb/(lbf h)"), A("atsfc", default=0.0, unit="lb/(lbf h)"),
        A("egt", default=OPTIONAL, unit="K"), A("epr", default=OPTIONAL),
        A("exhaust-speed", default=OPTIONAL, unit="kt"),
        A("spool-time", default=4.0, unit="s"))),
    ElementSpec("thruster", (*_POS, A("vx"), A("vy"), A("vz"), A("thrust", unit="lbf"))),
    ElementSpec("actionpt", _POS, doc="force point of the current thruster"),
    ElementSpec("dir", (A("x"), A("y"), A("z")), doc="thrust direction of the current thruster"),
    ElementSpec("gear", (
        *_POS, A("upx", default=OPTIONAL), A("upy", default=OPTIONAL),
        A("upz", default=OPTIONAL), A("compression", default=1.0, unit="m"),
        *(A(n, default=d, modelled=False) for n, d in (
            ("skid", 0.0), ("initial-load", 0.0), ("sfric", 0.8), ("dfric", 0.7),
            ("spring", 1.0), ("damp", 1.0), ("on-water", 0.0), ("on-solid", 1.0),
            ("ignored-by-solver", 0.0), ("spring-factor-not-planing", 1.0),
            ("speed-planing", 0.0), ("reduce-friction-by-extension", 0.0),
            ("stiction", 0.0), ("stiction-abs", 0.0)))),
        doc="landing gear: a drag surface in flightjax (no ground contact)"),
    ElementSpec("hook", tuple(A(n, default=d, modelled=False) for n, d in (
        ("x", REQUIRED), ("y", REQUIRED), ("z", REQUIRED), ("length", 1.0),
        ("down-angle", 70.0), ("up-angle", 0.0))), "not modelled", "arrestor hook"),
    ElementSpec("launchbar", tuple(A(n, default=d, modelled=False) for n, d in (
        ("x", REQUIRED), ("y", REQUIRED), ("z", REQUIRED), ("holdback-x", OPTIONAL),
        ("holdback-y", OPTIONAL), ("holdback-z", OPTIONAL), ("length", 1.0),
        ("down-angle", 45.0), ("up-angle", -45.0), ("holdback-length", 2.0))),
        "not modelled", "catapult launch bar"),
    ElementSpec("hitch", (A("name", "string", modelled=False),
                          *(A(n, modelled=False) for n in ("x", "y", "z")),
                          A("force-is-calculated-by-other", "bool", False, modelled=False)),
                "not modelled", "tow or winch hitch"),
    ElementSpec("tow", tuple(A(n, default=OPTIONAL, modelled=False) for n in (
        "length", "elastic-constant", "break-force", "weight-per-meter",
        "mp-auto-connect-period")), "not modelled", "tow rope of the current hitch"),
    ElementSpec("winch", tuple(A(n, default=d, modelled=False) for n, d in (
        ("x", 0.0), ("y", 0.0), ("z", 0.0), ("max-speed", OPTIONAL), ("power", OPTIONAL),
        ("max-force", OPTIONAL), ("initial-tow-length", OPTIONAL),
        ("max-tow-length", OPTIONAL), ("min-tow-length", OPTIONAL))),
        "not modelled", "winch of the current hitch"),
    ElementSpec("rotor", (), "not modelled", "helicopter rotor", check=False),
    ElementSpec("rotorgear", (), "not modelled", "helicopter rotor gear", check=False),
    ElementSpec("control-input", (
        A("axis", "string"), A("control", "string"), A("split", "flag", False),
        A("invert", "flag", False), A("square", "flag", False),
        A("src0", default=OPTIONAL), A("src1", default=OPTIONAL),
        A("dst0", default=OPTIONAL), A("dst1", default=OPTIONAL)), "control"),
    ElementSpec("control-output", (
        A("control", "string"), A("prop", "string"), A("side", "string", "left"),
        A("min", default=OPTIONAL), A("max", default=OPTIONAL)), "control"),
    ElementSpec("control-speed", (A("control", "string"),
                                  A("transition-time", default=0.0, unit="s")), "control"),
)


#: Every element YASim 2020.3 accepts, by tag; any other tag makes YASim stop.
ELEMENTS: dict[str, ElementSpec] = {e.tag: e for e in _ELEMENTS}


def _convert(el: Element, name: str, kind: str, unit: str, modelled: bool, lenient: list):
    if kind == "flag":
        return True
    if kind == "string":
        return el.attributes[name]
    if kind == "bool":
        if modelled:
            return boolean(el, name)
        text = el.attributes[name]
        try:
            return boolean(el, name)
        except InputError:
            lenient.append((el, name, text, "false"))
            return False
    if kind == "int":
        return integer(el, name)
    if modelled:
        return number(el, name) * UNITS[unit]
    try:
        return number(el, name) * UNITS[unit]
    except InputError:
        value = c_atof(el.attributes[name])
        lenient.append((el, name, el.attributes[name], repr(value)))
        return value * UNITS[unit]


def _default(d, kind: str, unit: str):
    if d is OPTIONAL or kind in ("string", "flag", "bool", "int"):
        return None if d is OPTIONAL else d
    return float(d) * UNITS[unit]


def read_element(el: Element, unread: list, lenient: list) -> dict[str, Any]:
    """Every attribute of `el` that YASim reads, converted: key -> value.

    Numbers are in SI units (:data:`SI_UNITS`), with defaults filled in; an optional
    attribute without a default that is absent is None; a flag is True when present. The
    attributes YASim does not read are appended to `unread` as ``(element, name)``, and the
    malformed values of attributes flightjax does not model to `lenient` as ``(element,
    name, text, what YASim reads)``.

    Raises :class:`~flightjax.InputError` naming file, line, element and attribute for a
    missing required attribute and for a malformed value of a modelled one.
    """
    spec = ELEMENTS[el.tag]
    known: set[str] = set()
    out: dict[str, Any] = {}
    for a in spec.attrs:
        if isinstance(a, Choice):
            names = [n for n, _ in a.options]
            known.update(names)
            given = [(n, u) for n, u in a.options if el.has(n)]
            if given:
                n, u = given[0]
                out[a.key] = number(el, n) * UNITS[u]
            elif a.default is REQUIRED:
                raise InputError(f"{el.where()}: missing attribute {' or '.join(names)} "
                                 "(YASim stops here)")
            else:
                out[a.key] = _default(a.default, "number", a.options[0][1])
            continue
        known.add(a.name)
        if el.has(a.name):
            out[a.name] = _convert(el, a.name, a.kind, a.unit, a.modelled, lenient)
        elif a.default is REQUIRED:
            raise InputError(f"{el.where()}: missing attribute {a.name} (YASim stops here)")
        elif a.kind == "flag":
            out[a.name] = False
        else:
            out[a.name] = _default(a.default, a.kind, a.unit)
    if spec.check:
        unread.extend((el, n) for n in el.attributes if n not in known)
    return out
