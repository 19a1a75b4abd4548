"""The schema of aircraft config files: every section, key, type, unit, default and check.

This table is the single source of truth: the loader validates against it and
``docs/config-reference.md`` is generated from it (:func:`reference_markdown`; a test
checks the two agree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .._physics.controls import SURFACE_CHANNELS

__all__ = ["Field", "SCHEMA", "SECTION_KINDS", "validate_document", "reference_markdown"]

REQUIRED = object()  #: the key must be given
OMIT = object()  #: optional; left out of the description when absent

CHANNELS = SURFACE_CHANNELS

#: Bounds that keep a loaded aircraft buildable and compilable in reasonable time: a wing
#: half of 10^9 segments, or an efficiency exponent of 10^6 (a Python loop of that length
#: at every trace), is a hang, not an aircraft.
MAX_SEGMENTS = 100
MAX_EXPONENT = 32


@dataclass(frozen=True)
class Field:
    """One key of a config section.

    - `kind`: ``str``, ``float``, ``int``, ``bool``, ``vec3``, ``floats2``, ``floats4``,
      ``matrix3``, ``channel``, ``table`` (a sub-table) or ``tables`` (an array of tables).
    - `check`: ``positive``, ``nonnegative``, ``fraction`` (0..1), ``below1`` (0..1),
      ``eta`` (0 < x <= 1), ``spin`` (+1 or -1), ``unit`` (nonzero vector), ``int>=1``,
      ``int>=2``, ``segments`` (1 .. :data:`MAX_SEGMENTS`), ``exponent`` (2 ..
      :data:`MAX_EXPONENT`) or None.
    """

    name: str
    kind: str
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    check: str | None = None


F = Field
SCHEMA: dict[str, list[Field]] = {
    "": [
        F("aircraft", "table", REQUIRED, doc="General information."),
        F("mass", "tables", REQUIRED, doc="Point masses; at least one."),
        F("wing", "tables", [], doc="Wings, tails and fins as tapered panels (shorthand)."),
        F("surface", "tables", [], doc="Raw aerodynamic surfaces (docs/model.md, section 3)."),
        F("propeller", "tables", [], doc="Propellers, each with its engine."),
        F("control", "tables", [],
          doc="Control ties by surface name (alternative to ties inside a wing/surface)."),
    ],
    "control": [
        F("surface", "str", REQUIRED,
          doc="Name of a [[surface]], or of a [[wing]] (all its segments)."),
        F("channel", "channel", REQUIRED, doc="elevator, aileron, rudder or flaps."),
        F("gain_deg", "float", REQUIRED, "deg",
          "Rotation about the span axis per unit input (positive: more lift; a mirrored "
          "wing's left half gets the opposite sign for ailerons)."),
    ],
    "aircraft": [
        F("name", "str", REQUIRED, doc="Name of the aircraft."),
        F("cruise_speed", "float", None, "m/s",
          "Design cruise true airspeed (the default airspeed of trims and demos).",
          "positive"),
        F("cruise_altitude", "float", 0.0, "m", "Design cruise altitude (geometric)."),
        F("reference_area", "float", None, "m^2",
          "Reference area for coefficients; default: the first wing's area.", "positive"),
        F("reference_span", "float", None, "m", "Reference span; default: first wing's span.",
          "positive"),
        F("reference_chord", "float", None, "m",
          "Reference chord; default: area / span.", "positive"),
    ],
    "mass": [
        F("name", "str", REQUIRED, doc="Unique name."),
        F("mass", "float", REQUIRED, "kg", "Mass.", "positive"),
        F("position", "vec3", REQUIRED, "m", "Position, body axes (x fwd, y right, z down)."),
    ],
    "wing": [
        F("name", "str", REQUIRED, doc="Unique name; segments are named name[k].right/left."),
        F("root", "vec3", REQUIRED, "m", "Leading edge of the root chord, body axes."),
        F("root_chord", "float", REQUIRED, "m", "Chord at the root.", "positive"),
        F("tip_chord", "float", REQUIRED, "m", "Chord at the tip.", "positive"),
        F("semispan", "float", REQUIRED, "m",
          "Length of one half (root to tip, along the panel).", "positive"),
        F("sweep_deg", "float", 0.0, "deg", "Quarter-chord sweep, positive aft."),
        F("dihedral_deg", "float", 0.0, "deg",
          "Dihedral, positive tip up; 90 with mirror = false makes a vertical fin whose "
          "lift (positive deflection) points to the left."),
        F("incidence_deg", "float", 0.0, "deg", "Root incidence, positive leading edge up."),
        F("twist_deg", "float", 0.0, "deg", "Tip incidence minus root incidence (linear)."),
        F("segments", "int", 4, "", "Spanwise segments per half (more at control edges), "
          "at most 100.", "segments"),
        F("mirror", "bool", True, "", "Add the mirror image (left half)."),
        F("cd0", "float", 0.01, "", "Zero-lift drag coefficient of the panel (per area).",
          "positive"),
        F("lift_slope", "float", None, "1/rad",
          "Pre-stall lift-curve slope per area; default 2 pi A / (A + 2).", "positive"),
        F("cl0", "float", 0.0, "", "Lift coefficient at zero angle (camber)."),
        F("stall_alpha_deg", "floats4", [12.0, 12.0, 13.0, 13.0], "deg",
          "Stall angles: forward +, forward -, reverse +, reverse -; 0 = no stall.",
          "nonnegative"),
        F("stall_width_deg", "floats4", [2.0, 2.0, 0.57, 0.57], "deg", "Stall widths.",
          "nonnegative"),
        F("stall_peak", "floats2", [1.5, 1.0], "",
          "Pre-stall / post-stall 45-deg lift peak ratio: forward, reverse.", "positive"),
        F("control", "tables", [], doc="Control surfaces over a span fraction."),
    ],
    "wing.control": [
        F("channel", "channel", REQUIRED, doc="elevator, aileron, rudder or flaps."),
        F("span_start", "float", REQUIRED, "", "Inner edge, fraction of the semispan.",
          "fraction"),
        F("span_end", "float", REQUIRED, "", "Outer edge, fraction of the semispan.",
          "fraction"),
        F("gain_deg", "float", REQUIRED, "deg",
          "Effective incidence change per unit input on the right half (positive: more "
          "lift); the mirrored half gets the opposite sign for ailerons."),
    ],
    "surface": [
        F("name", "str", REQUIRED, doc="Unique name."),
        F("position", "vec3", REQUIRED, "m", "Where the force acts, body axes."),
        F("axes", "matrix3", OMIT, "",
          "Surface-to-body rotation, rows of R_s (columns are the x, y, z axes)."),
        F("x_axis", "vec3", OMIT, "", "Chord axis (towards the leading edge), body axes.",
          "unit"),
        F("z_axis", "vec3", OMIT, "", "Symmetry (lift) axis, body axes.", "unit"),
        F("incidence_deg", "float", 0.0, "deg", "Used without axes/x_axis: incidence."),
        F("dihedral_deg", "float", 0.0, "deg", "Used without axes/x_axis: dihedral."),
        F("sweep_deg", "float", 0.0, "deg", "Used without axes/x_axis: sweep."),
        F("c0", "float", REQUIRED, "m^2", "Total drag scale (carries the area).",
          "nonnegative"),
        F("cz", "float", 1.0, "", "z drag relative to x and y.", "nonnegative"),
        F("cz0", "float", 0.0, "", "z force offset (lift at zero angle)."),
        F("stall_alpha_deg", "floats4", [0.0, 0.0, 0.0, 0.0], "deg",
          "Stall angles (see wing); 0 = no stall.", "nonnegative"),
        F("stall_width_deg", "floats4", [0.0, 0.0, 0.0, 0.0], "deg", "Stall widths.",
          "nonnegative"),
        F("stall_alpha", "floats4", OMIT, "rad",
          "Stall angles in radians (instead of stall_alpha_deg; save_aircraft writes "
          "these, exactly).", "nonnegative"),
        F("stall_width", "floats4", OMIT, "rad", "Stall widths in radians.", "nonnegative"),
        F("stall_peak", "floats2", [1.0, 1.0], "", "Stall peaks: forward, reverse.",
          "positive"),
        F("control", "tables", [], doc="Control ties of this surface."),
    ],
    "surface.control": [
        F("channel", "channel", REQUIRED, doc="elevator, aileron, rudder or flaps."),
        F("gain_deg", "float", OMIT, "deg",
          "Rotation about the span axis per unit input (positive: more lift)."),
        F("gain", "float", OMIT, "rad/unit", "The same in radians (instead of gain_deg)."),
    ],
    "propeller": [
        F("name", "str", REQUIRED, doc="Unique name."),
        F("position", "vec3", REQUIRED, "m", "Hub position, body axes."),
        F("axis", "vec3", [1.0, 0.0, 0.0], "", "Thrust direction, body axes.", "unit"),
        F("spin", "int", 1, "", "+1: turns right-handed about the axis, -1: opposite.",
          "spin"),
        F("radius", "float", REQUIRED, "m", "Characteristic radius (about 0.75 tip radius).",
          "positive"),
        F("inertia", "float", REQUIRED, "kg m^2", "Rotor moment of inertia.", "positive"),
        F("exponent", "int", 8, "", "Efficiency exponent n (8: the note; 4: YASim), "
          "2 to 32.", "exponent"),
        F("eta_cruise", "float", 0.85, "", "Peak (cruise) efficiency.", "eta"),
        F("cruise_speed", "float", OMIT, "m/s", "Cruise true airspeed.", "positive"),
        F("cruise_rpm", "float", OMIT, "rpm", "Propeller speed at cruise.", "positive"),
        F("cruise_power", "float", OMIT, "W", "Engine power absorbed at cruise.", "positive"),
        F("cruise_altitude", "float", OMIT, "m", "Cruise altitude (or cruise_density)."),
        F("cruise_density", "float", OMIT, "kg/m^3", "Cruise air density.", "positive"),
        F("J0", "float", OMIT, "m", "Model coefficient J0 (instead of cruise figures).",
          "positive"),
        F("F0", "float", OMIT, "m^2", "Model coefficient F0 (with J0).", "positive"),
        F("J0_fine", "float", OMIT, "m", "Fine pitch stop (default J0/4).", "positive"),
        F("J0_coarse", "float", OMIT, "m", "Coarse pitch stop (default 4 J0).", "positive"),
        F("J0_feather", "float", OMIT, "m", "Feathered J0 (default 100).", "positive"),
        F("governor_gain", "float", 0.0, "1/s", "Constant-speed governor gain; 0 = fixed.",
          "nonnegative"),
        F("omega_target", "float", OMIT, "rad/s", "Governor target (default cruise speed).",
          "nonnegative"),
        F("engine", "table", REQUIRED, doc="The engine driving this propeller."),
    ],
    "propeller.engine": [
        F("power_sl", "float", REQUIRED, "W", "Full-throttle power at sea level.", "positive"),
        F("omega_stall", "float", 60.0, "rad/s", "Below this the torque stops rising.",
          "positive"),
        F("idle_fraction", "float", 0.05, "", "Power fraction at closed throttle.", "below1"),
        F("friction", "float", 0.0, "N m s/rad", "Viscous friction.", "nonnegative"),
        F("density_lapse", "float", 1.0, "",
          "1: piston engine (power lapses with density, Gagg-Ferrar); 0: electric motor.",
          "fraction"),
    ],
}

#: Sections that are arrays of tables (``[[mass]]``) rather than single tables.
SECTION_KINDS = {f.name if not p else f"{p}.{f.name}": f.kind
                 for p, fields in SCHEMA.items() for f in fields if f.kind in ("table", "tables")}


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _fmt(x) -> str:
    return repr(x) if not isinstance(x, str) else repr(x[:60])


def _value(kind: str, x, path: str, problems: list[str]):
    """Check the type of one value; returns it converted (floats) or None on error."""
    def bad(what):
        problems.append(f"{path}: expected {what}, got {_fmt(x)}")

    if kind == "str":
        if not isinstance(x, str) or not x.strip():
            return bad("a non-empty string")
        return x
    if kind == "bool":
        return x if isinstance(x, bool) else bad("true or false")
    if kind == "int":
        return x if isinstance(x, int) and not isinstance(x, bool) else bad("an integer")
    if kind == "channel":
        if x not in CHANNELS:
            return bad("one of " + ", ".join(CHANNELS))
        return x
    if kind == "float":
        if not _is_number(x):
            return bad("a number")
        if not math.isfinite(x):
            problems.append(f"{path}: must be finite, got {x!r}")
            return None
        return float(x)
    n = {"vec3": 3, "floats2": 2, "floats4": 4}.get(kind)
    if n is not None:
        if not isinstance(x, list) or len(x) != n:
            return bad(f"a list of {n} numbers")
        out = [_value("float", v, f"{path}[{i}]", problems) for i, v in enumerate(x)]
        return None if any(v is None for v in out) else out
    if kind == "matrix3":
        if not isinstance(x, list) or len(x) != 3:
            return bad("3 rows of 3 numbers")
        rows = [_value("vec3", r, f"{path}[{i}]", problems) for i, r in enumerate(x)]
        return None if any(r is None for r in rows) else rows
    raise AssertionError(kind)


def _check(check: str | None, x, path: str, problems: list[str]) -> None:
    if check is None or x is None:
        return
    values = x if isinstance(x, list) else [x]
    for i, v in enumerate(values):
        p = f"{path}[{i}]" if isinstance(x, list) and check != "unit" else path
        msg = {
            "positive": None if v > 0 else "must be > 0",
            "nonnegative": None if v >= 0 else "must be >= 0",
            "fraction": None if 0 <= v <= 1 else "must be in [0, 1]",
            "below1": None if 0 <= v < 1 else "must be in [0, 1)",
            "eta": None if 0 < v <= 1 else "must be in (0, 1]",
            "spin": None if v in (1, -1) else "must be +1 or -1",
            "int>=1": None if v >= 1 else "must be >= 1",
            "int>=2": None if v >= 2 else "must be >= 2",
            "segments": None if 1 <= v <= MAX_SEGMENTS else f"must be in 1 .. {MAX_SEGMENTS}",
            "exponent": None if 2 <= v <= MAX_EXPONENT else f"must be in 2 .. {MAX_EXPONENT}",
            "unit": None,
        }[check]
        if msg:
            problems.append(f"{p}: {msg}, got {_fmt(v)}")
            return
    if check == "unit" and not math.hypot(*x) > 1e-9:
        problems.append(f"{path}: must be a nonzero vector, got {x!r}")


def _section(schema_key: str, table, path: str, problems: list[str]) -> dict | None:
    if not isinstance(table, dict):
        problems.append(f"{path}: expected a table, got {_fmt(table)}")
        return None
    fields = {f.name: f for f in SCHEMA[schema_key]}
    for key in table:
        if key not in fields:
            near = [k for k in fields if k.lower() == str(key).lower()
                    or k.startswith(str(key)[:4])]
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            known = ", ".join(fields)
            problems.append(f"{path + '.' if path else ''}{key}: unknown key{hint}; "
                            f"known keys: {known}")
    out: dict[str, Any] = {}
    for f in fields.values():
        p = f"{path}.{f.name}" if path else f.name
        if f.name not in table:
            if f.default is REQUIRED:
                problems.append(f"{p}: missing (required{', ' + f.unit if f.unit else ''})")
            elif f.default is not OMIT:
                out[f.name] = list(f.default) if isinstance(f.default, list) else f.default
            continue
        x = table[f.name]
        sub = f"{schema_key}.{f.name}" if schema_key else f.name
        if f.kind == "table":
            out[f.name] = _section(sub, x, p, problems)
        elif f.kind == "tables":
            if not isinstance(x, list) or not all(isinstance(t, dict) for t in x):
                problems.append(f"{p}: expected an array of tables ([[{f.name}]]), "
                                f"got {_fmt(x)}")
                continue
            out[f.name] = [_section(sub, t, f"{p}[{i}]", problems) for i, t in enumerate(x)]
        else:
            v = _value(f.kind, x, p, problems)
            _check(f.check, v, p, problems)
            out[f.name] = v
    return out


def validate_document(doc: dict, problems: list[str]) -> dict:
    """Validate a parsed TOML document; appends every problem to `problems`."""
    return _section("", doc, "", problems) or {}


def reference_markdown() -> str:
    """The config reference (every section and key) as markdown."""
    lines = ["# Config file reference", "",
             "Generated from `flightjax/config_schema.py` (the loader's schema) by",
             "`python -m flightjax.config_schema > docs/config-reference.md`; a test keeps the",
             "two in step. Files are TOML; units are SI except where a key ends in `_deg`",
             "(degrees) or `_rpm`. Unknown keys are errors.", ""]
    for section, fields in SCHEMA.items():
        title = "top level" if not section else (
            f"[[{section}]]" if SECTION_KINDS.get(section) == "tables" else f"[{section}]")
        lines += [f"## {title}", "", "| key | type | unit | default | meaning |",
                  "|---|---|---|---|---|"]
        for f in fields:
            default = ("required" if f.default is REQUIRED else "optional"
                       if f.default is OMIT or f.default is None else f"`{f.default!r}`")
            lines.append(f"| `{f.name}` | {f.kind} | {f.unit} | {default} | {f.doc} |")
        lines.append("")
    return "\n".join(lines)

