"""Aircraft config files: TOML text -> validated description -> :class:`Aircraft`.

Two stages, never inside ``jit`` and never executing anything from the file:

1. :func:`parse_config` reads TOML (``tomllib``: data only) and checks it against the
   schema in :mod:`flightjax.config_schema`: every key known, every type and range right.
   All problems are collected and raised together in one :class:`ConfigError`, each with
   its path (``surface[3].stall_peak[0]: must be > 0, got -1``).
2. :func:`build_aircraft` turns the validated description into the pytree, expanding the
   ``wing`` shorthand into mirrored surface segments.

:func:`save_aircraft` writes any :class:`Aircraft` (a fitted one, say) back as raw masses,
surfaces and propellers with every coefficient exact, so ``load(save(a)) == a``.
The format is documented key by key in ``docs/config-reference.md``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._physics.control_map import ControlMap
from .._physics.controls import SURFACE_CHANNELS
from .._physics.engine import (
    PistonEngine,
    YasimElectricEngine,
    YasimPistonEngine,
    YasimTurbineEngine,
    stack_engines,
)
from .._physics.jet import Jet
from .._physics.propeller import Propeller
from .._physics.surface import YASIM_TERMS, Surface
from .._physics.thruster import Thruster
from .._validation import InputError
from .config_schema import (
    ENGINE_TABLES,
    INCIDENCE_RANGE,
    SCHEMA,
    SECTION_KINDS,
    Field,
    validate_document,
)

__all__ = ["ConfigError", "AircraftConfig", "load_aircraft", "parse_aircraft",
           "save_aircraft", "format_aircraft", "parse_config", "build_aircraft"]

MAX_CONFIG_BYTES = 4 * 1024 * 1024


class ConfigError(InputError):
    """A config file with problems; `problems` lists every one, each starting with its path."""

    def __init__(self, problems: list[str], source: str = "<config>"):
        self.problems = list(problems)
        self.source = source
        head = f"{source}: {len(problems)} problem{'s' if len(problems) != 1 else ''}"
        super().__init__(head + "\n  " + "\n  ".join(problems))


@dataclass(frozen=True)
class AircraftConfig:
    """An aircraft built from a config, with the file's extra information.

    - `aircraft`: the :class:`Aircraft` pytree.
    - `name`: the aircraft's name.
    - `cruise_speed`: m/s (or None), `cruise_altitude`: m: the design cruise point (the
      defaults of trims and demos).
    - `stall_alpha`: rad, the configured forward stall angle of the main wing (or None).
    - `description`: the validated plain description (dicts and lists).
    """

    aircraft: Aircraft
    name: str
    cruise_speed: float | None
    cruise_altitude: float
    stall_alpha: float | None
    description: dict


def parse_config(text: str | bytes, source: str = "<config>") -> dict:
    """Parse and validate config text; returns the plain description with defaults filled.

    Raises :class:`ConfigError` listing every problem with its path.
    """
    if isinstance(text, bytes):
        if len(text) > MAX_CONFIG_BYTES:
            raise ConfigError([f"file is {len(text)} bytes; configs are limited to "
                               f"{MAX_CONFIG_BYTES} bytes"], source)
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError as e:
            raise ConfigError([f"not UTF-8 text (byte {e.start}): a config is a TOML text "
                               "file"], source) from None
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError([f"text is {len(text)} characters; configs are limited to "
                           f"{MAX_CONFIG_BYTES}"], source)
    try:
        doc = tomllib.loads(text)
        problems: list[str] = []
        desc = validate_document(doc, problems)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError([f"not valid TOML: {e}"], source) from None
    except RecursionError:  # tomllib parses nested arrays and tables recursively
        raise ConfigError(["not a usable config: arrays or inline tables nested too deeply"],
                          source) from None
    if not problems:
        _check_cross_references(desc, problems)
    if problems:
        raise ConfigError(problems, source)
    return desc


def _unique_names(desc: dict, kinds: tuple[str, ...], problems: list[str]) -> None:
    """Names are unique within masses, within surfaces (wings and raw surfaces share one
    namespace) and within propellers."""
    names: dict[str, str] = {}
    for kind in kinds:
        for i, item in enumerate(desc.get(kind, [])):
            path = f"{kind}[{i}].name"
            if item["name"] in names:
                problems.append(f"{path}: duplicated name {item['name']!r} "
                                f"(also {names[item['name']]})")
            else:
                names[item["name"]] = path


_ROUTES = ("flap_output", "slat_output", "spoiler_output", "incidence_output")


def _check_propulsion(desc: dict, problems: list[str]) -> None:
    """One engine table per propeller, all of one kind; the turbine's rating given once."""
    kinds = set()
    for i, p in enumerate(desc.get("propeller", [])):
        given = [k for k in ENGINE_TABLES if k in p]
        if not given:
            problems.append(f"propeller[{i}].engine: missing (required: [propeller.engine], "
                            "or YASim's [propeller.yasim_piston], [propeller.yasim_turbine] "
                            "or [propeller.yasim_electric])")
        elif len(given) > 1:
            problems.append(f"propeller[{i}]: give exactly one of [propeller.engine], "
                            "[propeller.yasim_piston], [propeller.yasim_turbine], "
                            f"[propeller.yasim_electric]; got {len(given)}")
        kinds.update(given)
        t = p.get("yasim_turbine")
        if t is not None and ("altitude_rated" in t) == ("density_rated" in t):
            problems.append(f"propeller[{i}].yasim_turbine.density_rated: give exactly one "
                            "of altitude_rated and density_rated")
    if len(kinds) > 1:
        problems.append("propeller: all propellers of an aircraft use one kind of engine; "
                        f"got {', '.join(sorted(kinds))}")


def _check_control_map(desc: dict, problems: list[str]) -> None:
    """Routes name outputs that exist; propulsion routes cover every element of a kind."""
    cm = desc.get("control_map")
    surfaces = desc.get("surface", [])
    if cm is None:
        for i, s in enumerate(surfaces):
            for key in (*_ROUTES, "incidence_range"):
                if key in s:
                    problems.append(f"surface[{i}].{key}: needs a [control_map]")
        return
    n_out = cm["outputs"]
    for j, m in enumerate(cm["mapping"]):
        if m["output"] >= n_out:
            problems.append(f"control_map.mapping[{j}].output: {m['output']} is not an "
                            f"output (0 .. {n_out - 1})")
        if m["src0"] == m["src1"]:
            problems.append(f"control_map.mapping[{j}].src1: must differ from src0 "
                            f"({m['src0']!r})")
    for i, s in enumerate(surfaces):
        for key in _ROUTES:
            if key in s and s[key][0] >= n_out:
                problems.append(f"surface[{i}].{key}: {s[key][0]} is not an output "
                                f"(-1 .. {n_out - 1})")
    counts = {"propellers": len(desc.get("propeller", [])), "jets": len(desc.get("jet", [])),
              "thrusters": len(desc.get("thruster", []))}
    seen = set()
    for j, r in enumerate(cm["propulsion"]):
        path = f"control_map.propulsion[{j}]"
        if (r["kind"], r["control"]) in seen:
            problems.append(f"{path}: {r['kind']} / {r['control']} routed twice")
        seen.add((r["kind"], r["control"]))
        if len(r["outputs"]) != counts[r["kind"]]:
            problems.append(f"{path}.outputs: one output per element of {r['kind']} "
                            f"({counts[r['kind']]}), got {len(r['outputs'])}")
        bad = [o for o in r["outputs"] if not -1 <= o < n_out]
        if bad:
            problems.append(f"{path}.outputs: {bad[0]} is not an output (-1 .. {n_out - 1})")


def _check_cross_references(desc: dict, problems: list[str]) -> None:
    for group in (("mass",), ("wing", "surface"), ("propeller",), ("jet",), ("thruster",)):
        _unique_names(desc, group, problems)
    _check_propulsion(desc, problems)
    _check_control_map(desc, problems)
    offset = desc["aircraft"].get("inertia_offset")
    if offset is not None and not np.allclose(offset, np.transpose(offset), rtol=1e-12,
                                              atol=0.0):
        problems.append(f"aircraft.inertia_offset: must be symmetric, got {offset!r}")
    if not desc.get("mass"):
        problems.append("mass: at least one [[mass]] is required")
    for i, item in enumerate(desc.get("surface", [])):
        if ("x_axis" in item) != ("z_axis" in item):
            missing = "z_axis" if "x_axis" in item else "x_axis"
            problems.append(f"surface[{i}].{missing}: required with "
                            f"{'x_axis' if missing == 'z_axis' else 'z_axis'}")
        if "axes" in item and "x_axis" in item:
            problems.append(f"surface[{i}].axes: give axes or x_axis/z_axis, not both")
        for j, c in enumerate(item.get("control", [])):
            if ("gain" in c) == ("gain_deg" in c):
                problems.append(f"surface[{i}].control[{j}].gain_deg: give exactly one of "
                                "gain_deg and gain")
        for key in ("stall_alpha", "stall_width"):
            if key in item and item[f"{key}_deg"] != [0.0] * 4:
                problems.append(f"surface[{i}].{key}: give {key} or {key}_deg, not both")
    for kind in ("wing", "surface"):
        for i, item in enumerate(desc.get(kind, [])):
            for j, c in enumerate(item.get("control", [])):
                if kind == "wing" and not 0 <= c["span_start"] < c["span_end"] <= 1:
                    problems.append(
                        f"{kind}[{i}].control[{j}].span_end: need 0 <= span_start < span_end"
                        f" <= 1, got {c['span_start']!r} .. {c['span_end']!r}")
    known = [w["name"] for w in desc.get("wing", [])] + [s["name"] for s in
                                                           desc.get("surface", [])]
    for i, tie in enumerate(desc.get("control", [])):
        if tie["surface"] not in known:
            problems.append(f"control[{i}].surface: unknown surface {tie['surface']!r}; "
                            f"known: {', '.join(known) or 'none'}")
    for i, p in enumerate(desc.get("propeller", [])):
        direct = "J0" in p
        cruise = "cruise_speed" in p
        if direct == cruise:
            problems.append(f"propeller[{i}]: give either the cruise figures (cruise_speed, "
                            "cruise_rpm, cruise_power, cruise_altitude or cruise_density) "
                            "or the model coefficients (J0, F0)")
        elif cruise:
            for key in ("cruise_rpm", "cruise_power"):
                if key not in p:
                    problems.append(f"propeller[{i}].{key}: required with cruise_speed")
            if ("cruise_altitude" in p) == ("cruise_density" in p):
                problems.append(f"propeller[{i}].cruise_altitude: give exactly one of "
                                "cruise_altitude and cruise_density")
        elif "F0" not in p:
            problems.append(f"propeller[{i}].F0: required with J0")


def _deg(x):
    return np.deg2rad(np.asarray(x, dtype=float))


def _surface_coefficients(item: dict) -> dict:
    """Stall coefficients in radians (`stall_alpha` / `stall_width` given in radians win
    over the `_deg` keys: files written by :func:`save_aircraft` use them)."""
    return dict(
        stall_alpha=np.asarray(item["stall_alpha"], dtype=float) if "stall_alpha" in item
        else _deg(item["stall_alpha_deg"]),
        stall_width=np.asarray(item["stall_width"], dtype=float) if "stall_width" in item
        else _deg(item["stall_width_deg"]),
        stall_peak=np.asarray(item["stall_peak"], dtype=float),
    )


def _control_gain(controls: list[dict]) -> np.ndarray:
    gain = np.zeros(len(SURFACE_CHANNELS))
    for c in controls:
        g = c["gain"] if "gain" in c else np.deg2rad(c["gain_deg"])
        gain[SURFACE_CHANNELS.index(c["channel"])] += g
    return gain


def _ties(desc: dict, name: str) -> list[dict]:
    """Top-level [[control]] ties of the wing or surface `name` (whole span)."""
    return [dict(t, span_start=0.0, span_end=1.0) for t in desc.get("control", [])
            if t["surface"] == name]


def _expand_wing(i: int, w: dict) -> tuple[list[Surface], list[str]]:
    """Segments of a wing (right half, then the mirrored left half)."""
    n = w["segments"]
    edges = sorted({0.0, 1.0, *np.linspace(0.0, 1.0, n + 1).tolist(),
                    *[c["span_start"] for c in w["control"]],
                    *[c["span_end"] for c in w["control"]]})
    sweep, dihedral = math.radians(w["sweep_deg"]), math.radians(w["dihedral_deg"])
    # Unit vector along the quarter-chord line of the right half, body axes.
    span_dir = np.array([-math.sin(sweep), math.cos(sweep) * math.cos(dihedral),
                         -math.cos(sweep) * math.sin(dihedral)])
    # Chord perpendicular to the span, in the plane of body x and the span (YASim's swept
    # panels); "up" completes the frame: s x c, which is -z_b for a flat right wing and -y_b
    # for a vertical fin.
    chord_dir = np.array([1.0, 0.0, 0.0]) - span_dir[0] * span_dir
    chord_dir /= np.linalg.norm(chord_dir)
    up_dir = np.cross(span_dir, chord_dir)
    root_qc = np.asarray(w["root"], dtype=float) - np.array([w["root_chord"] / 4, 0.0, 0.0])
    full_span = 2 * w["semispan"] if w["mirror"] else w["semispan"]
    area_total = (2 if w["mirror"] else 1) * w["semispan"] * (w["root_chord"] + w["tip_chord"]) / 2
    aspect = full_span**2 / area_total
    lift_slope = w["lift_slope"] if w["lift_slope"] is not None else (
        2 * math.pi * aspect / (aspect + 2))
    coeff = _surface_coefficients(w)
    a_p = coeff["stall_alpha"][0] if coeff["stall_alpha"][0] > 0 else 1.0
    boost = coeff["stall_peak"][0] / (2 * a_p) if coeff["stall_alpha"][0] > 0 else 1.0
    # Pre-stall lift per unit area and dynamic pressure: c0 cz boost / area = lift_slope;
    # zero-angle drag: c0 / area = cd0; zero-angle lift: c0 cz0 / area = cl0.
    cz = lift_slope / (w["cd0"] * boost)
    cz0 = w["cl0"] / w["cd0"]
    right, names = [], []
    for k in range(len(edges) - 1):
        s0, s1 = edges[k], edges[k + 1]
        sm = 0.5 * (s0 + s1)
        chord = w["root_chord"] + (w["tip_chord"] - w["root_chord"]) * sm
        area = w["semispan"] * (s1 - s0) * chord
        pos = root_qc + span_dir * w["semispan"] * sm
        gain = _control_gain([c for c in w["control"] if c["span_start"] <= sm <= c["span_end"]])
        name = f"{w['name']}[{k}]"
        inc = math.radians(w["incidence_deg"] + w["twist_deg"] * sm)
        x_s = math.cos(inc) * chord_dir + math.sin(inc) * up_dir  # leading edge up
        z_s = math.cos(inc) * up_dir - math.sin(inc) * chord_dir
        right.append(Surface.from_axes(pos, x_s, z_s, c0=w["cd0"] * area, cz=cz, cz0=cz0,
                                       control_gain=gain, name=f"wing[{i}] ({name})",
                                       slipstream=w.get("slipstream"),
                                       control_slipstream=w.get("control_slipstream"),
                                       rate_factor=w.get("rate_factor"), **coeff))
        names.append(name)
    if not w["mirror"]:
        return right, names
    left = [s.mirror() for s in right]
    return right + left, [f"{n}.right" for n in names] + [f"{n}.left" for n in names]


def _raw_surface(i: int, s: dict) -> Surface:
    path = f"surface[{i}]"
    coeff = dict(c0=s["c0"], cz=s["cz"], cz0=s["cz0"], control_gain=_control_gain(s["control"]),
                 name=f"{path} ({s['name']})", extended=s.get("extended"),
                 slipstream=s.get("slipstream"), rate_factor=s.get("rate_factor"),
                 control_slipstream=s.get("control_slipstream"),
                 **_surface_coefficients(s), **{k: s[k] for k in YASIM_TERMS if k in s})
    if s.get("axes") is not None:
        return Surface(s["position"], np.asarray(s["axes"], dtype=float), **coeff)
    if s.get("x_axis") is not None:
        return Surface.from_axes(s["position"], s["x_axis"], s["z_axis"], **coeff)
    return Surface.from_angles(s["position"], incidence=math.radians(s["incidence_deg"]),
                               dihedral=math.radians(s["dihedral_deg"]),
                               sweep=math.radians(s["sweep_deg"]), **coeff)


def _propeller(i: int, p: dict) -> Propeller:
    kw = dict(position_b=p["position"], axis_b=p["axis"], spin=p["spin"], inertia=p["inertia"],
              n=p["exponent"], governor_gain=p["governor_gain"], law=p["law"],
              gear_ratio=p["gear_ratio"], manual_pitch=p["manual_pitch"],
              name=f"propeller[{i}] ({p['name']})")
    for key in ("J0_fine", "J0_coarse", "J0_feather", "C_max"):
        if p.get(key) is not None:
            kw[key] = p[key]
    if "J0" in p:
        return Propeller(J0=p["J0"], F0=p["F0"], radius=p["radius"], eta_c=p["eta_cruise"],
                         omega_target=p.get("omega_target", 0.0), **kw)
    omega_c = p["cruise_rpm"] * 2 * math.pi / 60
    if p.get("omega_target") is not None:
        kw["omega_target"] = p["omega_target"]
    return Propeller.from_cruise(p["cruise_speed"], omega_c, power_cruise=p["cruise_power"],
                                 radius=p["radius"], density_cruise=p.get("cruise_density"),
                                 altitude_cruise=p.get("cruise_altitude"),
                                 eta_cruise=p["eta_cruise"], **kw)


def _engine(i: int, p: dict):
    """The engine of propeller `i`: flightjax's piston engine or one of YASim's."""
    name = f"propeller[{i}].engine ({p['name']})"
    if "engine" in p:
        return PistonEngine(name=name, **p["engine"])
    if "yasim_piston" in p:
        e = p["yasim_piston"]
        engine = YasimPistonEngine(e["power"], e["omega_rated"], min_throttle=e["min_throttle"],
                                   turbo_mul=e.get("turbo_mul"),
                                   wastegate_mp=e.get("wastegate_mp"),
                                   turbo_lag=e["turbo_lag"], supercharger=e["supercharger"],
                                   throttle_slopes=e["throttle_slopes"],
                                   friction=e["friction"], name=name)
        if "rho_rated" in e:  # the file's value exactly (save_aircraft writes it)
            engine = eqx.tree_at(lambda x: x.rho_rated, engine,
                                 jnp.asarray(e["rho_rated"], engine.rho_rated.dtype))
        if "wastegate_mp" in e and "turbo_mul" not in e:  # read without a turbo too
            engine = eqx.tree_at(lambda x: x.wastegate_mp, engine,
                                 jnp.asarray(e["wastegate_mp"], engine.wastegate_mp.dtype))
        return engine
    if "yasim_turbine" in p:
        e = dict(p["yasim_turbine"])
        return YasimTurbineEngine(e.pop("power"), e.pop("omega_rated"), e.pop("flat_rating"),
                                  name=name, **e)
    return YasimElectricEngine(name=name, **p["yasim_electric"])


def _jet(i: int, j: dict) -> Jet:
    kw = {k: v for k, v in j.items() if k not in ("name", "position", "axis")}
    return Jet(position_b=j["position"], axis_b=j["axis"], name=f"jet[{i}] ({j['name']})",
               **kw)


def _thruster(i: int, t: dict) -> Thruster:
    return Thruster(t["thrust"], position_b=t["position"], axis_b=t["axis"],
                    name=f"thruster[{i}] ({t['name']})")


def _control_map(desc: dict, n_wing_surfaces: int) -> ControlMap | None:
    """The [control_map]; the wings' segments (first in the stack) are not driven."""
    cm = desc.get("control_map")
    if cm is None:
        return None
    maps = cm["mapping"]
    surfaces = [{}] * n_wing_surfaces + desc.get("surface", [])

    def col(key):
        return np.array([float(m[key]) for m in maps], dtype=float)

    routes = {part: tuple(tuple(s.get(f"{part}_output", [-1, 0])) for s in surfaces)
              for part in ("flap", "slat", "spoiler", "incidence")}
    inc = np.array([s.get("incidence_range", INCIDENCE_RANGE) for s in surfaces],
                   dtype=float).reshape(len(surfaces), 2)
    parts = {(r["kind"], r["control"]): (tuple(r["outputs"]), float(r["lo"]), float(r["hi"]))
             for r in cm["propulsion"]}
    return ControlMap(
        channel=tuple((m.get("channel", ""), m["element"]) for m in maps),
        scale=col("scale"), value=col("value"), active=col("active"), src0=col("src0"),
        src1=col("src1"), dst0=col("dst0"), dst1=col("dst1"),
        square=tuple(m["square"] for m in maps), invert=tuple(m["invert"] for m in maps),
        split=tuple(m["split"] for m in maps), output=tuple(m["output"] for m in maps),
        n_outputs=cm["outputs"], surface_parts=routes, incidence_range=inc,
        thruster_parts=parts)


def build_aircraft(desc: dict, source: str = "<config>") -> AircraftConfig:
    """Build the :class:`Aircraft` from a validated description (see :func:`parse_config`).

    Physical problems found while building (a singular inertia, a propeller whose thrust
    stalls at cruise) are raised as :class:`ConfigError` with the item's path; so are
    floating-point overflows (numpy's warnings are errors here).
    """
    with np.errstate(over="raise", divide="raise", invalid="raise"):
        return _build_aircraft(desc, source)


def _build_aircraft(desc: dict, source: str) -> AircraftConfig:
    try:
        masses = np.array([m["mass"] for m in desc["mass"]], dtype=float)
        positions = np.array([m["position"] for m in desc["mass"]], dtype=float)
        surfaces, surface_names = [], []
        for i, w in enumerate(desc.get("wing", [])):
            w = dict(w, control=w["control"] + _ties(desc, w["name"]))
            segs, names = _expand_wing(i, w)
            surfaces += segs
            surface_names += names
        for i, s in enumerate(desc.get("surface", [])):
            s = dict(s, control=s["control"] + _ties(desc, s["name"]))
            surfaces.append(_raw_surface(i, s))
            surface_names.append(s["name"])
        props = [_propeller(i, p) for i, p in enumerate(desc.get("propeller", []))]
        engines = [_engine(i, p) for i, p in enumerate(desc.get("propeller", []))]
        jets = [_jet(i, j) for i, j in enumerate(desc.get("jet", []))]
        thrusters = [_thruster(i, t) for i, t in enumerate(desc.get("thruster", []))]
        info = desc["aircraft"]
        main_wing = desc["wing"][0] if desc.get("wing") else None
        halves = (2 if main_wing["mirror"] else 1) if main_wing else 0
        ref_area = info["reference_area"] or (
            halves * main_wing["semispan"] * (main_wing["root_chord"] + main_wing["tip_chord"])
            / 2 if main_wing else 1.0)
        ref_span = info["reference_span"] or (
            halves * main_wing["semispan"] if main_wing else 1.0)
        ref_chord = info["reference_chord"] or (ref_area / ref_span)
        aircraft = Aircraft.from_masses(
            masses, positions, names=[m["name"] for m in desc["mass"]],
            surfaces=Surface.stack(surfaces) if surfaces else None,
            propellers=Propeller.stack(props) if props else None,
            engines=stack_engines(engines) if engines else None,
            jets=Jet.stack(jets) if jets else None,
            thrusters=Thruster.stack(thrusters) if thrusters else None,
            jet_names=tuple(j["name"] for j in desc.get("jet", [])),
            thruster_names=tuple(t["name"] for t in desc.get("thruster", [])),
            control_map=_control_map(desc, len(surfaces) - len(desc.get("surface", []))),
            inertia_offset_b=(None if info.get("inertia_offset") is None
                              else np.asarray(info["inertia_offset"], dtype=float)),
            # float64 arrays, not Python floats: not weakly typed (a weak leaf would make a
            # loaded aircraft a different jit signature from the same one built in Python)
            reference_area=np.float64(ref_area), reference_chord=np.float64(ref_chord),
            reference_span=np.float64(ref_span),
            surface_names=tuple(surface_names),
            propeller_names=tuple(p["name"] for p in desc.get("propeller", [])),
        )
    except InputError as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError([str(e)], source) from None
    except (ArithmeticError, np.linalg.LinAlgError) as e:  # values beyond float range
        raise ConfigError([f"cannot build the aircraft: {e} (values too large or too "
                           "small for the floating-point type?)"], source) from None
    stall = math.radians(main_wing["stall_alpha_deg"][0]) if main_wing else None
    return AircraftConfig(aircraft=aircraft, name=info["name"],
                          cruise_speed=info["cruise_speed"],
                          cruise_altitude=info["cruise_altitude"], stall_alpha=stall,
                          description=desc)


def parse_aircraft(text: str | bytes, source: str = "<config>") -> AircraftConfig:
    """Load an aircraft from config text. See :func:`load_aircraft`."""
    return build_aircraft(parse_config(text, source), source)


def load_aircraft(path: str | os.PathLike) -> AircraftConfig:
    """Load an aircraft config file (TOML; see ``docs/config-reference.md``).

    **Returns:** an :class:`AircraftConfig` (``.aircraft`` is the pytree).

    Raises :class:`ConfigError` listing every problem with its path; nothing in the file
    is ever executed.
    """
    path = os.fspath(path)
    try:
        size = os.path.getsize(path)
        if size > MAX_CONFIG_BYTES:
            raise ConfigError([f"file is {size} bytes; configs are limited to "
                               f"{MAX_CONFIG_BYTES} bytes"], path)
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise ConfigError([f"cannot read: {e.strerror}"], path) from None
    return parse_aircraft(data, path)


# --------------------------------------------------------------------------------- writing

def _toml_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, float | np.floating):
        x = float(x)
        if not math.isfinite(x):
            raise InputError(f"cannot save a non-finite value {x!r}")
        return repr(x)
    if isinstance(x, str):  # a TOML basic string: escape \\, " and control characters
        return '"' + "".join(
            "\\" + c if c in '"\\' else f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F
            else c for c in x) + '"'
    if isinstance(x, list | tuple | np.ndarray):
        return "[" + ", ".join(_toml_value(v) for v in np.asarray(x).tolist()) + "]"
    raise TypeError(f"cannot write {type(x).__name__} to TOML")


def _leaf(x) -> Any:
    a = np.asarray(x, dtype=float)
    return a.tolist() if a.ndim else float(a)


def format_aircraft(aircraft, name: str = "aircraft", cruise_speed: float | None = None,
                    cruise_altitude: float | None = None) -> str:
    """Config text for an aircraft: raw masses, surfaces (exact axes, coefficients in the
    file's units, YASim's terms), propellers (model coefficients) with their engines, jets,
    thrusters and the control map, so that loading it gives back the same pytree exactly.
    Pure: no file is touched.

    `aircraft`: an :class:`Aircraft`, an :class:`AircraftConfig` (its name and cruise point
    are written) or a loaded YASim aircraft (:class:`flightjax.yasim.YasimAircraft`: its
    :meth:`~flightjax.yasim.YasimAircraft.as_config`, the file's cruise point)."""
    if not isinstance(aircraft, Aircraft | AircraftConfig) and hasattr(aircraft, "as_config"):
        aircraft = aircraft.as_config(name)
    if isinstance(aircraft, AircraftConfig):
        name = aircraft.name
        cruise_speed = aircraft.cruise_speed if cruise_speed is None else cruise_speed
        cruise_altitude = (aircraft.cruise_altitude if cruise_altitude is None
                           else cruise_altitude)
        aircraft = aircraft.aircraft
    if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(aircraft)):
        raise InputError("aircraft: cannot save a traced aircraft (call outside jit)")
    lines = ["# Written by flightjax.save_aircraft: raw surfaces and propeller coefficients.",
             "", "[aircraft]", f"name = {_toml_value(name)}"]
    for key in ("reference_area", "reference_chord", "reference_span"):
        lines.append(f"{key} = {_toml_value(_leaf(getattr(aircraft, key)))}")
    if cruise_speed is not None:
        lines.append(f"cruise_speed = {_toml_value(float(cruise_speed))}")
    if cruise_altitude is not None:
        lines.append(f"cruise_altitude = {_toml_value(float(cruise_altitude))}")
    if aircraft.inertia_offset_b is not None:
        lines.append(f"inertia_offset = {_toml_value(_leaf(aircraft.inertia_offset_b))}")
    host = jax.tree.map(np.asarray, aircraft)  # index numpy arrays, not device arrays
    cm = host.control_map
    for k in range(aircraft.n_masses):
        lines += ["", "[[mass]]", f"name = {_toml_value(aircraft.mass_names[k])}",
                  f"mass = {_toml_value(_leaf(aircraft.masses[k]))}",
                  f"position = {_toml_value(_leaf(aircraft.mass_positions_b[k]))}"]
    for k in range(aircraft.n_surfaces):
        s = jax.tree.map(lambda x, k=k: x[k], host.surfaces)
        lines += ["", "[[surface]]", f"name = {_toml_value(aircraft.surface_names[k])}",
                  f"position = {_toml_value(_leaf(s.position_b))}",
                  f"axes = {_toml_value(_leaf(s.axes_b))}"]
        for key in ("c0", "cz", "cz0"):
            lines.append(f"{key} = {_toml_value(_leaf(getattr(s, key)))}")
        lines.append(f"stall_alpha = {_toml_value(_leaf(s.stall_alpha))}")
        lines.append(f"stall_width = {_toml_value(_leaf(s.stall_width))}")
        lines.append(f"stall_peak = {_toml_value(_leaf(s.stall_peak))}")
        for term, neutral in YASIM_TERMS.items():
            value = _leaf(getattr(s, term))
            if value != neutral:
                lines.append(f"{term} = {_toml_value(value)}")
        if s.extended:
            lines.append("extended = true")
        if s.slipstream_term:  # every surface: the term is evaluated for the whole stack
            lines.append(f"slipstream = {_toml_value(_leaf(s.slipstream))}")
        if s.rate_term:  # the same: evaluated for the whole stack
            lines.append(f"rate_factor = {_toml_value(_leaf(s.rate_factor))}")
        if k in aircraft.surfaces.control_slipstream_term:  # evaluated per surface
            lines.append(f"control_slipstream = {_toml_value(_leaf(s.control_slipstream))}")
        if cm is not None:
            for part in ("flap", "slat", "spoiler", "incidence"):
                route = list(cm.surface_parts.get(part, ((-1, 0),) * aircraft.n_surfaces)[k])
                if route != [-1, 0]:
                    lines.append(f"{part}_output = {_toml_value(route)}")
            rng = _leaf(cm.incidence_range[k])
            if rng != INCIDENCE_RANGE:
                lines.append(f"incidence_range = {_toml_value(rng)}")
        for ch, g in zip(SURFACE_CHANNELS, _leaf(s.control_gain), strict=True):
            if g != 0.0:
                lines += ["[[surface.control]]", f"channel = {_toml_value(ch)}",
                          f"gain = {_toml_value(g)}"]
    engine_table = {PistonEngine: "engine", YasimPistonEngine: "yasim_piston",
                    YasimTurbineEngine: "yasim_turbine", YasimElectricEngine: "yasim_electric"}
    for k in range(aircraft.n_propellers):
        p = jax.tree.map(lambda x, k=k: x[k], host.propellers)
        lines += ["", "[[propeller]]", f"name = {_toml_value(aircraft.propeller_names[k])}",
                  f"position = {_toml_value(_leaf(p.position_b))}",
                  f"axis = {_toml_value(_leaf(p.axis_b))}",
                  f"spin = {_toml_value(int(round(_leaf(p.spin))))}",
                  f"law = {_toml_value(p.law)}", f"exponent = {p.n}"]
        for key, attr in (("radius", "radius"), ("inertia", "inertia"), ("J0", "J0"),
                          ("F0", "F0"), ("eta_cruise", "eta_c"), ("J0_fine", "J0_fine"),
                          ("J0_coarse", "J0_coarse"), ("J0_feather", "J0_feather"),
                          ("governor_gain", "governor_gain"), ("omega_target", "omega_target"),
                          ("gear_ratio", "gear_ratio"), ("manual_pitch", "manual_pitch")):
            lines.append(f"{key} = {_toml_value(_leaf(getattr(p, attr)))}")
        if math.isfinite(_leaf(p.C_max)):
            lines.append(f"C_max = {_toml_value(_leaf(p.C_max))}")
        if aircraft.engines is not None:
            e = jax.tree.map(lambda x, k=k: x[k], host.engines)
            lines.append(f"[propeller.{engine_table[type(e)]}]")
            for f in dataclasses.fields(e):
                value = _leaf(getattr(e, f.name))
                if f.name == "supercharger":
                    value = bool(value)
                if isinstance(e, YasimPistonEngine) and (
                        (f.name, value) in (("throttle_slopes", [1.0]), ("friction", 0.0))):
                    continue  # YASim's engine, the defaults: files stay as YASim's numbers
                lines.append(f"{f.name} = {_toml_value(value)}")
    for k in range(aircraft.n_jets):
        j = jax.tree.map(lambda x, k=k: x[k], host.jets)
        lines += ["", "[[jet]]", f"name = {_toml_value(aircraft.jet_names[k])}",
                  f"position = {_toml_value(_leaf(j.position_b))}",
                  f"axis = {_toml_value(_leaf(j.axis_b))}"]
        lines += [f"{f.name} = {_toml_value(_leaf(getattr(j, f.name)))}"
                  for f in dataclasses.fields(j) if f.name not in ("position_b", "axis_b")]
    for k in range(aircraft.n_thrusters):
        t = jax.tree.map(lambda x, k=k: x[k], host.thrusters)
        lines += ["", "[[thruster]]", f"name = {_toml_value(aircraft.thruster_names[k])}",
                  f"position = {_toml_value(_leaf(t.position_b))}",
                  f"axis = {_toml_value(_leaf(t.axis_b))}",
                  f"thrust = {_toml_value(_leaf(t.thrust))}"]
    if cm is not None:
        lines += ["", "[control_map]", f"outputs = {cm.n_outputs}"]
        for m, (channel, element) in enumerate(cm.channel):
            lines.append("[[control_map.mapping]]")
            if channel:
                lines += [f"channel = {_toml_value(channel)}", f"element = {int(element)}"]
            for key in ("scale", "value", "active", "src0", "src1", "dst0", "dst1"):
                lines.append(f"{key} = {_toml_value(_leaf(getattr(cm, key)[m]))}")
            lines += [f"square = {_toml_value(bool(cm.square[m]))}",
                      f"invert = {_toml_value(bool(cm.invert[m]))}",
                      f"split = {_toml_value(bool(cm.split[m]))}",
                      f"output = {int(cm.output[m])}"]
        for (kind, control), (routed, lo, hi) in cm.thruster_parts.items():
            lines += ["[[control_map.propulsion]]", f"kind = {_toml_value(kind)}",
                      f"control = {_toml_value(control)}",
                      f"outputs = {_toml_value([int(o) for o in routed])}",
                      f"lo = {_toml_value(float(lo))}", f"hi = {_toml_value(float(hi))}"]
    return "\n".join(lines) + "\n"


def save_aircraft(aircraft, path: str | os.PathLike, **kwargs) -> None:
    """Write :func:`format_aircraft` to `path` (atomically: a temporary file is renamed)."""
    text = format_aircraft(aircraft, **kwargs)
    path = os.fspath(path)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
    os.replace(tmp, path)


__all__ += ["Field", "SCHEMA", "SECTION_KINDS"]
