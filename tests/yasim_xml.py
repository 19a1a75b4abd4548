"""Test helper: the propulsion elements of a YASim aircraft file, as flightjax elements.

Reads only what the propulsion tests need (``<propeller>`` with its engine child or the
legacy ``eng-power`` attributes, ``<jet>``, ``<thruster>``, their ``<actionpt>`` and
``<dir>``) with xml.etree, in YASim's thruster order (document order), converting YASim's
units (kt, ft, lbf, lb, hp, rpm, inHg) and axes (x forward, y left, z up -> FRD) and
applying its defaults. Test code only: the importer (flightjax.yasim) is the real reader.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from flightjax._physics.atmosphere import yasim_atmosphere
from flightjax._physics.engine import (
    YasimElectricEngine,
    YasimPistonEngine,
    YasimTurbineEngine,
)
from flightjax._physics.jet import Jet
from flightjax._physics.propeller import Propeller, takeoff_thrust_cap
from flightjax._physics.thruster import Thruster

KT = 1852.0 / 3600.0
FT = 0.3048
LBF = 4.44822
HP = 745.7
RPM = math.pi / 30.0
INHG = 3386.389
DEG = math.pi / 180.0
YASIM_TO_FRD = np.diag([1.0, -1.0, -1.0])


@dataclass
class PropUnit:
    """A ``<propeller>`` with its engine; min/max-rpm as written (rad/s), None if not
    governed."""

    propeller: Propeller
    engine: object
    omega_min: float | None = None
    omega_max: float | None = None


@dataclass
class Thrusters:
    """Every thruster of a file, in YASim's order: ``kinds[i]`` and ``items[i]``."""

    kinds: list = field(default_factory=list)
    items: list = field(default_factory=list)


def _f(a, key, default=None):
    if key not in a:
        if default is None:
            raise KeyError(key)
        return default
    return float(a[key])


def _bool(a, key):
    s = a.get(key)
    if s is None:
        return False
    return s == "true" or (s.strip()[:1] in "+-0123456789" and int(float(s)) != 0)


def _frd(x, y, z):
    return YASIM_TO_FRD @ np.array([x, y, z], float)


def _unit(vec):
    return vec / np.linalg.norm(vec)


def _piston(a, legacy=False):
    kw = {}
    if not legacy:
        kw["min_throttle"] = _f(a, "min-throttle", 0.1)
        kw["supercharger"] = _bool(a, "supercharger")
    if "turbo-mul" in a:
        kw["turbo_mul"] = _f(a, "turbo-mul")
        kw["wastegate_mp"] = _f(a, "wastegate-mp", 1e6) * INHG
        if not legacy:
            kw["turbo_lag"] = _f(a, "turbo-lag", 2.0)
    return YasimPistonEngine(_f(a, "eng-power") * HP, _f(a, "eng-rpm") * RPM, **kw)


def _engine(tag, a):
    if tag == "piston-engine":
        return _piston(a)
    if tag == "turbine-engine":
        kw = {}
        if "n2-low-idle" in a:
            kw = dict(n2_low_idle=_f(a, "n2-low-idle"), n2_high_idle=_f(a, "n2-high-idle"),
                      n2_max=_f(a, "n2-max"))
        return YasimTurbineEngine(_f(a, "eng-power") * HP, _f(a, "eng-rpm") * RPM,
                                  _f(a, "flat-rating") * HP, altitude_rated=_f(a, "alt") * FT,
                                  **kw)
    return YasimElectricEngine(_f(a, "voltage"), _f(a, "Kv") * RPM, _f(a, "Rm"))


def _propeller(a, children):
    gear = _f(a, "gear-ratio", 1.0)
    moment = _f(a, "moment")
    governed = "max-rpm" in a
    actionpt = children.get("actionpt")
    pos = _frd(*(_f(actionpt, k) for k in "xyz")) if actionpt is not None else np.zeros(3)
    d = children.get("dir")
    axis = _unit(_frd(*(_f(d, k) for k in "xyz"))) if d is not None else np.array([1.0, 0, 0])
    vc, wc = _f(a, "cruise-speed") * KT, _f(a, "cruise-rpm") * RPM
    rho_c = float(yasim_atmosphere(_f(a, "cruise-alt") * FT).density)
    base = dict(power_cruise=_f(a, "cruise-power") * HP, radius=_f(a, "radius"),
                density_cruise=rho_c, inertia=abs(moment) / gear, law="yasim")
    p0 = Propeller.from_cruise(vc, wc, **base)
    fine, coarse = _f(a, "fine-stop", 0.25), _f(a, "coarse-stop", 4.0)
    kw = dict(position_b=pos, axis_b=axis, gear_ratio=gear,
              spin=0.0 if _bool(a, "contra") else math.copysign(1.0, moment),
              J0_fine=fine * p0.J0, J0_coarse=coarse * p0.J0,
              J0_feather=max(100.0, coarse * float(p0.J0)),
              manual_pitch=1.0 if "manual-pitch" in a else 0.0)
    w_min = w_max = None
    if governed:
        w_min, w_max = _f(a, "min-rpm") * RPM, _f(a, "max-rpm") * RPM
        kw.update(governor_gain=2.0, omega_target=w_max)
    if "takeoff-power" in a:
        kw["C_max"] = float(takeoff_thrust_cap(p0, _f(a, "takeoff-power") * HP,
                                               _f(a, "takeoff-rpm") * RPM))
    prop = Propeller.from_cruise(vc, wc, **base, **kw)
    engine = children.get("engine")
    if engine is None:
        engine = _piston(a, legacy=True)
    return PropUnit(prop, engine, w_min, w_max)


def _jet(a, children):
    actionpt = children.get("actionpt", a)
    d = children.get("dir")
    axis = _unit(_frd(*(_f(d, k) for k in "xyz"))) if d is not None else np.array([1.0, 0, 0])
    kw = dict(afterburner=_f(a, "afterburner", 0.0) * LBF, rotate=_f(a, "rotate", 0.0) * DEG,
              reverse_eff=_f(a, "reverse", 0.2), n1_idle=_f(a, "n1-idle", 55.0),
              n1_max=_f(a, "n1-max", 102.0), n2_idle=_f(a, "n2-idle", 73.0),
              n2_max=_f(a, "n2-max", 103.0), epr=_f(a, "epr", 3.0),
              spool_time=_f(a, "spool-time", 4.0))
    kw["exhaust_speed"] = _f(a, "exhaust-speed") * KT if "exhaust-speed" in a else 800.0
    return Jet(_f(a, "thrust") * LBF, position_b=_frd(*(_f(actionpt, k) for k in "xyz")),
               axis_b=axis, **kw)


def _thruster(a):
    return Thruster(_f(a, "thrust") * LBF, position_b=_frd(*(_f(a, k) for k in "xyz")),
                    axis_b=_unit(_frd(_f(a, "vx"), _f(a, "vy"), _f(a, "vz"))))


def read_thrusters(path) -> Thrusters:
    """The thrusters of a YASim file (see the module docstring)."""
    root = ET.parse(path).getroot()
    out = Thrusters()
    for el in root.iter():
        if el.tag not in ("propeller", "jet", "thruster"):
            continue
        children = {}
        for c in el:
            if c.tag in ("piston-engine", "turbine-engine", "electric-engine"):
                children["engine"] = _engine(c.tag, c.attrib)
            elif c.tag in ("actionpt", "dir"):
                children[c.tag] = c.attrib
        a = el.attrib
        out.kinds.append(el.tag)
        out.items.append(_propeller(a, children) if el.tag == "propeller"
                         else _jet(a, children) if el.tag == "jet" else _thruster(a))
    return out
