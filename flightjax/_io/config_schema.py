"""The schema of aircraft config files: every section, key, type, unit, default and check.

This table is the single source of truth: the loader validates against it and
``docs/config-reference.md`` is generated from it (:func:`reference_markdown`; a test
checks the two agree).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .._physics.control_map import CHANNELS as MAP_CHANNELS
from .._physics.controls import SURFACE_CHANNELS
from .._physics.surface import YASIM_TERMS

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
      ``floats`` (a non-empty list of numbers),
      ``matrix3``, ``channel``, ``choice`` (one of `choices`), ``route`` (two integers:
      an output and a side), ``ints`` (a list of integers), ``table`` (a sub-table) or
      ``tables`` (an array of tables).
    - `check`: ``positive``, ``nonnegative``, ``fraction`` (0..1), ``below1`` (< 1),
      ``eta`` (0 < x <= 1), ``spin`` (+1 or -1), ``unit`` (nonzero vector), ``int>=1``,
      ``int>=2``, ``segments`` (1 .. :data:`MAX_SEGMENTS`), ``exponent`` (2 ..
      :data:`MAX_EXPONENT`), ``binary`` (0 or 1) or None.
    - `choices`: the allowed strings of a ``choice``.
    """

    name: str
    kind: str
    default: Any = REQUIRED
    unit: str = ""
    doc: str = ""
    check: str | None = None
    choices: tuple[str, ...] = ()


F = Field

#: The YASim surface terms: unit and meaning (docs/model.md, section 3.8); every one is
#: optional and neutral at its default, which keeps the design note's law.
_TERM_DOCS = {
    "cx": ("", "Scale of the chordwise force.", "nonnegative"),
    "cy": ("", "Scale of the spanwise force.", "nonnegative"),
    "shear": ("rad", "YASim's incidence (plus twist) as a shear of the flow.", None),
    "shear_tilt": ("", "1: the shear tilts the chordwise force (YASim >= 32); 0: the "
                   "normal force (YASim's ORIGINAL).", "fraction"),
    "induced": ("", "YASim's induced-drag factor k (equation 3.9).", None),
    "flap_lift": ("", "Flap lift increment per unit flap (YASim's flap lift - 1).", None),
    "flap_drag": ("", "Flap drag factor.", "nonnegative"),
    "flap_effectiveness": ("", "Flap effectiveness.", "nonnegative"),
    "slat_alpha": ("rad", "Stall-angle shift of a full slat.", None),
    "slat_drag": ("", "Slat drag factor.", "nonnegative"),
    "slat_always": ("", "1: the full slat shift whatever the slat (YASim's ORIGINAL).",
                    "fraction"),
    "spoiler_lift": ("", "Stall-factor scale of a full spoiler (any sign).", None),
    "spoiler_drag": ("", "Spoiler drag factor.", "nonnegative"),
    "moment_arm": ("m", "Lever of YASim's surface pitching moment.", "nonnegative"),
    "transonic": ("", "1: Prandtl-Glauert lift factor and wave drag.", "fraction"),
    "mcrit": ("", "Critical Mach number (with transonic).", "nonnegative"),
}
assert set(_TERM_DOCS) == set(YASIM_TERMS)

#: The propulsion controls a [[control_map.propulsion]] route can drive (the kernel's, and
#: YASim's governor lever ``advance``, which only the YASim tables read).
PROPULSION_CONTROLS = ("throttle", "prop_speed_target", "prop_feather", "mixture",
                       "condition", "boost", "wastegate", "magnetos", "starter",
                       "pitch_command", "reheat", "thrust_vector", "reverse_thrust", "advance")
PROPULSION_KINDS = ("propellers", "jets", "thrusters")
#: The default range of a surface's driven incidence (YASim's +-20 degrees).
INCIDENCE_RANGE = [-math.radians(20.0), math.radians(20.0)]
ENGINE_TABLES = ("engine", "yasim_piston", "yasim_turbine", "yasim_electric")
SCHEMA: dict[str, list[Field]] = {
    "": [
        F("aircraft", "table", REQUIRED, doc="General information."),
        F("mass", "tables", REQUIRED, doc="Point masses; at least one."),
        F("wing", "tables", [], doc="Wings, tails and fins as tapered panels (shorthand)."),
        F("surface", "tables", [], doc="Raw aerodynamic surfaces (docs/model.md, section 3)."),
        F("propeller", "tables", [], doc="Propellers, each with its engine."),
        F("control", "tables", [],
          doc="Control ties by surface name (alternative to ties inside a wing/surface)."),
        F("jet", "tables", [], doc="Jets (YASim's ``<jet>``; docs/model.md, section 4.8)."),
        F("thruster", "tables", [], doc="Plain thrusters (YASim's ``<thruster>``; 4.23)."),
        F("control_map", "table", OMIT,
          doc="How the controls move flaps, slats, spoilers, incidence and propulsion "
              "through mappings and outputs (YASim's ``<control-input>``; docs/model.md, "
              "section 3.9). Without it the controls act through the surfaces' ties."),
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
        F("inertia_offset", "matrix3", OMIT, "kg m^2",
          "Symmetric tensor added to the point masses' inertia about the CG (equation "
          "2.2a): an inertia that point masses do not give (a YASim aircraft's)."),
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
        F("slipstream", "float", OMIT, "",
          "Propeller slipstream coefficient of every segment: the fraction of the nearest "
          "propeller's far-wake velocity increase 2 v_i the panels' air gains along the "
          "propeller axis (docs/model.md, section 3.10; a flightjax extension, not in "
          "YASim). Absent: no slipstream (YASim's model); given, even as 0, the term is "
          "evaluated and can be fitted.", "nonnegative"),
        F("control_slipstream", "float", OMIT, "",
          "Control slipstream coefficient of every segment: the further fraction of the "
          "propeller's far-wake increase that the force of the segment's control "
          "deflection alone gains, beyond slipstream (docs/model.md, equation 3.16a; a "
          "flightjax extension). Absent: none; given, even as 0, the term is evaluated for "
          "these segments (two more evaluations of the force law each) and can be fitted.",
          "nonnegative"),
        F("rate_factor", "float", OMIT, "",
          "Rate factor of every segment: the scale of the air velocity the aircraft's "
          "rotation induces at the panels (docs/model.md, section 3.12; a flightjax "
          "extension, not in YASim). Absent: 1 and not evaluated (YASim's model); given, "
          "even as 1, the term is evaluated and can be fitted.", "nonnegative"),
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
        F("stall_peak", "floats2", [1.0, 1.0], "", "Stall peaks: forward, reverse (> 0 where "
          "a stall angle of the direction is nonzero).", "nonnegative"),
        F("control", "tables", [], doc="Control ties of this surface."),
        *[F(k, "float", OMIT, unit, doc + f" YASim's term; default {YASIM_TERMS[k]!r} "
            "(neutral).", check) for k, (unit, doc, check) in _TERM_DOCS.items()],
        F("extended", "bool", OMIT, "",
          "Evaluate YASim's terms even where all are neutral (default: where any is not)."),
        F("slipstream", "float", OMIT, "",
          "Propeller slipstream coefficient (see wing; docs/model.md, section 3.10). "
          "Absent: none; given, even as 0, the term is evaluated (for every surface of the "
          "aircraft).", "nonnegative"),
        F("control_slipstream", "float", OMIT, "",
          "Control slipstream coefficient (see wing; docs/model.md, equation 3.16a). "
          "Absent: none; given, even as 0, the term is evaluated for this surface.",
          "nonnegative"),
        F("rate_factor", "float", OMIT, "",
          "Rate factor (see wing; docs/model.md, section 3.12). Absent: 1, not evaluated; "
          "given, even as 1, the term is evaluated (for every surface of the aircraft).",
          "nonnegative"),
        *[F(f"{part}_output", "route", OMIT, "",
            f"[output, side] of [control_map] driving the {part} (side 0: the output's "
            "left value, 1: its right); default [-1, 0]: not driven.")
          for part in ("flap", "slat", "spoiler", "incidence")],
        F("incidence_range", "floats2", OMIT, "rad",
          "Limits of the driven incidence (with [control_map]); default +-20 deg."),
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
        F("spin", "int", 1, "", "+1: turns right-handed about the axis, -1: opposite, 0: a "
          "contra-rotating pair (no engine reaction or rotor momentum on the airframe).",
          "spin"),
        F("radius", "float", REQUIRED, "m", "Characteristic radius (about 0.75 tip radius).",
          "positive"),
        F("inertia", "float", REQUIRED, "kg m^2", "Rotor moment of inertia.", "positive"),
        F("law", "choice", "note", "", "The thrust law: note (equations 4.3-4.5) or yasim "
          "(4.11-4.13).", choices=("note", "yasim")),
        F("exponent", "int", None, "", "Efficiency exponent n, 2 to 32; default 8 (the "
          "note's law) or 4 (YASim's).", "exponent"),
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
        F("C_max", "float", OMIT, "", "Take-off cap of YASim's thrust coefficient (law = "
          "yasim; equation 4.11); default: no cap.", "positive"),
        F("gear_ratio", "float", 1.0, "", "Propeller speed / engine speed (equation 4.14).",
          "positive"),
        F("manual_pitch", "float", 0.0, "", "1: a manual-pitch propeller (equation 4.15); 0: "
          "not.", "binary"),
        F("engine", "table", OMIT, doc="The engine driving this propeller (flightjax's "
          "piston engine or electric motor). Every propeller has exactly one of [engine], "
          "[yasim_piston], [yasim_turbine], [yasim_electric], all of one kind."),
        F("yasim_piston", "table", OMIT, doc="YASim's piston engine (equations 4.16-4.17)."),
        F("yasim_turbine", "table", OMIT, doc="YASim's turbine engine (equation 4.18)."),
        F("yasim_electric", "table", OMIT, doc="YASim's electric engine (equation 4.19)."),
    ],
    "propeller.engine": [
        F("power_sl", "float", REQUIRED, "W", "Full-throttle power at sea level.", "positive"),
        F("omega_stall", "float", 60.0, "rad/s", "Below this the torque stops rising.",
          "positive"),
        F("idle_fraction", "float", 0.05, "", "Power fraction at closed throttle (below 0: "
          "no power up to the throttle -idle / (1 - idle)).", "below1"),
        F("friction", "float", 0.0, "N m s/rad", "Viscous friction.", "nonnegative"),
        F("density_lapse", "float", 1.0, "",
          "1: piston engine (power lapses with density, Gagg-Ferrar); 0: electric motor.",
          "fraction"),
    ],
    "propeller.yasim_piston": [
        F("power", "float", REQUIRED, "W", "Rated power (eng-power).", "positive"),
        F("omega_rated", "float", REQUIRED, "rad/s", "Rated engine speed (eng-rpm).",
          "positive"),
        F("min_throttle", "float", 0.1, "", "Manifold-pressure fraction at closed throttle "
          "(below 0: no torque up to the throttle -m / (1 - m)).", "below1"),
        F("turbo_mul", "float", OMIT, "", "Boost pressure ratio at rated speed; default 1 "
          "(none).", "positive"),
        F("wastegate_mp", "float", OMIT, "Pa", "Wastegate manifold-pressure limit; default "
          "none.", "positive"),
        F("rho_rated", "float", OMIT, "kg/m^3", "Manifold density at rated power; default "
          "from turbo_mul and wastegate_mp (equation 4.16).", "positive"),
        F("supercharger", "bool", False, "", "The charge follows at once."),
        F("turbo_lag", "float", 2.0, "s", "The charge's 90 % time.", "positive"),
        F("throttle_slopes", "floats", [1.0], "", "Relative slopes of the throttle law over "
          "equal throttle intervals, 1 to 16 (a flightjax extension, equation 4.27; [1]: "
          "YASim's straight line).", "positive"),
        F("friction", "float", 0.0, "N m s/rad", "Viscous friction torque friction * omega "
          "(a flightjax extension, equation 4.28; 0: YASim's engine).", "nonnegative"),
    ],
    "propeller.yasim_turbine": [
        F("power", "float", REQUIRED, "W", "Rated power (eng-power).", "positive"),
        F("omega_rated", "float", REQUIRED, "rad/s", "Rated speed (eng-rpm).", "positive"),
        F("flat_rating", "float", REQUIRED, "W", "Power limit (flat-rating).", "positive"),
        F("altitude_rated", "float", OMIT, "m", "Rating altitude (YASim's alt; or "
          "density_rated)."),
        F("density_rated", "float", OMIT, "kg/m^3", "Density of the rating (or "
          "altitude_rated).", "positive"),
        F("n2_low_idle", "float", 50.0, "%", "N2 at low idle."),
        F("n2_high_idle", "float", 70.0, "%", "N2 at high idle."),
        F("n2_max", "float", 100.0, "%", "Maximum N2."),
    ],
    "propeller.yasim_electric": [
        F("voltage", "float", REQUIRED, "V", "Supply voltage.", "positive"),
        F("kv", "float", REQUIRED, "rad/s/V", "Speed constant.", "positive"),
        F("resistance", "float", REQUIRED, "ohm", "Winding resistance (Rm).", "positive"),
    ],
    "jet": [
        F("name", "str", REQUIRED, doc="Unique name."),
        F("position", "vec3", REQUIRED, "m", "Where the force acts, body axes."),
        F("axis", "vec3", [1.0, 0.0, 0.0], "", "Thrust direction, body axes (unit).",
          "unit"),
        F("thrust", "float", REQUIRED, "N", "Dry sea-level static thrust.", "positive"),
        F("afterburner", "float", 0.0, "N", "Total thrust with full reheat (0: none).",
          "nonnegative"),
        F("rotate", "float", 0.0, "rad", "Maximum vectoring angle."),
        F("reverse_eff", "float", 0.2, "", "Reverser effectiveness."),
        F("exhaust_speed", "float", 800.0, "m/s", "Airspeed where the thrust is 0.",
          "positive"),
        F("n1_idle", "float", 55.0, "%", "N1 at idle."),
        F("n1_max", "float", 102.0, "%", "N1 at full throttle."),
        F("n2_idle", "float", 73.0, "%", "N2 at idle."),
        F("n2_max", "float", 103.0, "%", "N2 at full throttle."),
        F("epr", "float", 3.0, "", "Engine pressure ratio at full throttle (> 1)."),
        F("spool_time", "float", 4.0, "s", "Spool-up time (YASim's time step only).",
          "positive"),
    ],
    "thruster": [
        F("name", "str", REQUIRED, doc="Unique name."),
        F("position", "vec3", REQUIRED, "m", "Where the force acts, body axes."),
        F("axis", "vec3", [1.0, 0.0, 0.0], "", "Direction at positive throttle (unit).",
          "unit"),
        F("thrust", "float", REQUIRED, "N", "Force at throttle 1.", "nonnegative"),
    ],
    "control_map": [
        F("outputs", "int", REQUIRED, "", "Number of outputs the mappings feed.",
          "nonnegative"),
        F("mapping", "tables", [], doc="Mappings, each from one channel (or a held value) "
          "to one output (equation 3.13), in order."),
        F("propulsion", "tables", [],
          doc="Outputs driving a propulsion control of each propeller, jet or thruster."),
    ],
    "control_map.mapping": [
        F("channel", "choice", OMIT, "", "The control channel read; absent: a held value "
          "(value).", choices=MAP_CHANNELS),
        F("element", "int", -1, "", "The element of a per-engine channel (-1: one value "
          "for all)."),
        F("scale", "float", 1.0, "", "From the channel (pilot's signs, SI) to the value."),
        F("value", "float", 0.0, "", "The held value (without channel)."),
        F("active", "float", 1.0, "", "1: the value is set; 0: it contributes 0.",
          "binary"),
        F("src0", "float", 0.0, "", "Input range start."),
        F("src1", "float", 1.0, "", "Input range end (differs from src0)."),
        F("dst0", "float", 0.0, "", "Output at src0."),
        F("dst1", "float", 1.0, "", "Output at src1."),
        F("square", "bool", False, "", "Square the value (v |v|)."),
        F("invert", "bool", False, "", "Negate the value."),
        F("split", "bool", False, "", "The right side gets the negated value (ailerons)."),
        F("output", "int", REQUIRED, "", "The output fed (0 .. outputs - 1).",
          "nonnegative"),
    ],
    "control_map.propulsion": [
        F("kind", "choice", REQUIRED, "", "The elements driven.", choices=PROPULSION_KINDS),
        F("control", "choice", REQUIRED, "", "The control driven.",
          choices=PROPULSION_CONTROLS),
        F("outputs", "ints", REQUIRED, "", "The output driving each element of the kind "
          "(-1: none: the control's default)."),
        F("lo", "float", 0.0, "", "The value is clipped to [lo, hi]."),
        F("hi", "float", 1.0, "", "Upper clip."),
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
    if n is not None or kind == "floats":  # a fixed length, or any but none
        if not isinstance(x, list) or (len(x) != n if n else not x):
            return bad(f"a list of {n} numbers" if n else "a non-empty list of numbers")
        out = [_value("float", v, f"{path}[{i}]", problems) for i, v in enumerate(x)]
        return None if any(v is None for v in out) else out
    if kind == "route":
        if (not isinstance(x, list) or len(x) != 2
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in x)):
            return bad("[output, side]: two integers")
        if x[0] < -1 or x[1] not in (0, 1):
            problems.append(f"{path}: the output must be >= -1 (-1: not driven) and the side "
                            f"0 or 1, got {x!r}")
            return None
        return list(x)
    if kind == "ints":
        if (not isinstance(x, list)
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in x)):
            return bad("a list of integers")
        return list(x)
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
            "below1": None if v < 1 else "must be < 1",
            "eta": None if 0 < v <= 1 else "must be in (0, 1]",
            "spin": None if v in (1, 0, -1) else "must be +1, -1 or 0",
            "binary": None if v in (0, 1) else "must be 0 or 1",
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
        if f.kind == "choice":
            if x in f.choices:
                out[f.name] = x
            else:
                problems.append(f"{p}: expected one of {', '.join(f.choices)}, got {_fmt(x)}")
        elif f.kind == "table":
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
             "Generated from `flightjax/_io/config_schema.py` (the loader's schema) by",
             "`flightjax config-reference > docs/config-reference.md`; a test keeps the",
             "two in step. Files are TOML; units are SI except where a key ends in `_deg`",
             "(degrees) or `_rpm`. Unknown keys are errors.", "",
             "A hand-written config uses the `[[wing]]` shorthand and `[propeller.engine]`.",
             "`flightjax.save_aircraft` writes any aircraft as raw `[[surface]]`s with exact",
             "axes and coefficients; for an aircraft imported from YASim",
             "(`flightjax.yasim.load`) that includes YASim's surface terms (`cx` ..",
             "`mcrit`, docs/model.md 3.8), its propeller law and engines",
             "(`[propeller.yasim_piston]`, `..._turbine`, `..._electric`), `[[jet]]`s,",
             "`[[thruster]]`s, the inertia offset and the `[control_map]` (docs/model.md",
             "3.9), so that the file loads back to the same aircraft, leaf for leaf.", ""]
    for section, fields in SCHEMA.items():
        title = "top level" if not section else (
            f"[[{section}]]" if SECTION_KINDS.get(section) == "tables" else f"[{section}]")
        lines += [f"## {title}", "", "| key | type | unit | default | meaning |",
                  "|---|---|---|---|---|"]
        for f in fields:
            default = ("required" if f.default is REQUIRED else "optional"
                       if f.default is OMIT or f.default is None else f"`{f.default!r}`")
            doc = f.doc + (f" One of: {', '.join(f.choices)}." if f.choices else "")
            lines.append(f"| `{f.name}` | {f.kind} | {f.unit} | {default} | {doc} |")
        lines.append("")
    return "\n".join(lines)

