"""A YASim file's propellers (with their engines), jets and thrusters as flightjax elements
(docs/yasim.md, section 8; the physics: docs/model.md, sections 4.6-4.10).

Built from the parsed file's numbers (SI, YASim's axes) in YASim's thruster order (file
order within each kind). The propulsion coefficients are computed from concrete numbers
(the cruise calibration, equation 4.2): they are array leaves of the aircraft, so a fit
differentiates with respect to them, but not traced back to the file's numbers.
"""

from __future__ import annotations

import math

import jax
import numpy as np

from .._physics.atmosphere import yasim_atmosphere
from .._physics.engine import (
    YasimElectricEngine,
    YasimPistonEngine,
    YasimTurbineEngine,
    stack_engines,
)
from .._physics.jet import Jet
from .._physics.propeller import Propeller, takeoff_thrust_cap
from .._physics.thruster import Thruster
from .._validation import InputError
from ._geometry import YASIM_TO_FRD
from ._model import YasimModel

__all__ = ["Propulsion", "propulsion"]


class Propulsion:
    """The stacks of one file (each None where the file has none) and their names
    (``propeller[0]``, ``jet[1]``, ``thruster[0]``): `propellers`, `engines`, `jets`,
    `thrusters`, `propeller_names`, `jet_names`, `thruster_names`."""

    def __init__(self, propellers, engines, jets, thrusters, propeller_names, jet_names,
                 thruster_names):
        self.propellers, self.engines = propellers, engines
        self.jets, self.thrusters = jets, thrusters
        self.propeller_names, self.jet_names = propeller_names, jet_names
        self.thruster_names = thruster_names


def _row(table: dict, i: int) -> dict:
    return {k: float(np.asarray(v)[i]) for k, v in table.items()}


def _frd(x, y, z):
    return YASIM_TO_FRD * np.array([x, y, z], float)


def _unit(v):
    return v / np.linalg.norm(v)


def _piston(a: dict, flags, legacy: bool, given=()) -> YasimPistonEngine:
    if legacy:  # a propeller's own eng-power: no min-throttle, turbo lag or supercharger
        kw = ({"turbo_mul": a["turbo-mul"], "wastegate_mp": a["wastegate-mp"]}
              if "turbo-mul" in given else {})
    else:
        kw = dict(min_throttle=a["min-throttle"], supercharger="supercharger" in flags,
                  turbo_mul=a["turbo-mul"], wastegate_mp=a["wastegate-mp"],
                  turbo_lag=a["turbo-lag"])
    return YasimPistonEngine(a["eng-power"], a["eng-rpm"], **kw)


def _engine(model: YasimModel, kind: str, row: int, flags, legacy_row: dict, given):
    n = model.numbers
    if kind == "legacy":
        return _piston(legacy_row, flags, legacy=True, given=given)
    if kind == "piston-engine":
        return _piston(_row(n.piston_engines, row), flags, legacy=False)
    if kind == "turbine-engine":
        a = _row(n.turbine_engines, row)
        return YasimTurbineEngine(a["eng-power"], a["eng-rpm"], a["flat-rating"],
                                  altitude_rated=a["alt"], n2_low_idle=a["n2-low-idle"],
                                  n2_high_idle=a["n2-high-idle"], n2_max=a["n2-max"])
    a = _row(n.electric_engines, row)
    return YasimElectricEngine(a["voltage"], a["Kv"], a["Rm"])


def _propeller(model: YasimModel, t, a: dict) -> tuple[Propeller, object]:
    gear, moment = a["gear-ratio"], a["moment"]
    pos = _frd(a["actionpt.x"], a["actionpt.y"], a["actionpt.z"]) if t.actionpt else \
        np.zeros(3)
    axis = _unit(_frd(a["dir.x"], a["dir.y"], a["dir.z"]))
    rho_c = float(yasim_atmosphere(a["cruise-alt"]).density)
    base = dict(power_cruise=a["cruise-power"], radius=a["radius"], density_cruise=rho_c,
                inertia=abs(moment) / gear, law="yasim")
    p0 = Propeller.from_cruise(a["cruise-speed"], a["cruise-rpm"], **base)
    kw = dict(position_b=pos, axis_b=axis, gear_ratio=gear,
              spin=0.0 if "contra" in t.flags else math.copysign(1.0, moment),
              J0_fine=a["fine-stop"] * p0.J0, J0_coarse=a["coarse-stop"] * p0.J0,
              J0_feather=max(100.0, a["coarse-stop"] * float(p0.J0)),
              manual_pitch=1.0 if "manual-pitch" in t.flags else 0.0)
    if "max-rpm" in t.given:
        kw.update(governor_gain=2.0, omega_target=a["max-rpm"])
    if "takeoff-power" in t.given:
        kw["C_max"] = float(takeoff_thrust_cap(p0, a["takeoff-power"], a["takeoff-rpm"]))
    prop = Propeller.from_cruise(a["cruise-speed"], a["cruise-rpm"], **base, **kw)
    if t.engine is None:
        raise InputError(f"{t.owner} (line {t.line}): a propeller needs an engine "
                         "(<piston-engine>, <turbine-engine>, <electric-engine> or eng-power)")
    return prop, _engine(model, t.engine[0], t.engine[1], t.flags, a, t.given)


def _jet(t, a: dict) -> Jet:
    pos = _frd(a["actionpt.x"], a["actionpt.y"], a["actionpt.z"]) if t.actionpt else \
        _frd(a["x"], a["y"], a["z"])
    kw = dict(afterburner=a["afterburner"], rotate=a["rotate"], reverse_eff=a["reverse"],
              n1_idle=a["n1-idle"], n1_max=a["n1-max"], n2_idle=a["n2-idle"],
              n2_max=a["n2-max"], epr=a["epr"] if "epr" in t.given else 3.0,
              spool_time=a["spool-time"],
              exhaust_speed=a["exhaust-speed"] if "exhaust-speed" in t.given else 800.0)
    return Jet(a["thrust"], position_b=pos, axis_b=_unit(_frd(a["dir.x"], a["dir.y"],
                                                              a["dir.z"])), **kw)


def _thruster(t, a: dict) -> Thruster:
    pos = _frd(a["actionpt.x"], a["actionpt.y"], a["actionpt.z"]) if t.actionpt else \
        _frd(a["x"], a["y"], a["z"])
    d = (a["dir.x"], a["dir.y"], a["dir.z"]) if t.dir else (a["vx"], a["vy"], a["vz"])
    return Thruster(a["thrust"], position_b=pos, axis_b=_unit(_frd(*d)))


def propulsion(model: YasimModel) -> Propulsion:
    """The file's propulsion elements (see the module docstring), built once per model from
    its concrete numbers (also where called inside a trace: ``jit`` of the solver)."""
    cached = model.__dict__.get("_propulsion")
    if cached is None:
        with jax.ensure_compile_time_eval():
            cached = _propulsion(model)
        object.__setattr__(model, "_propulsion", cached)
    return cached


def _propulsion(model: YasimModel) -> Propulsion:
    n = model.numbers
    props, engines, jets, thrusters = [], [], [], []
    names = {"propeller": [], "jet": [], "thruster": []}
    for t in model.structure.thrusters:
        if t.kind == "propeller":
            p, e = _propeller(model, t, _row(n.propellers, t.row))
            props.append(p)
            engines.append(e)
        elif t.kind == "jet":
            jets.append(_jet(t, _row(n.jets, t.row)))
        else:
            thrusters.append(_thruster(t, _row(n.thrusters, t.row)))
        names[t.kind].append(f"{t.kind}[{len(names[t.kind])}]")
    kinds = {type(e).__name__ for e in engines}
    if len(kinds) > 1:
        raise InputError(f"propellers with engines of different kinds "
                         f"({', '.join(sorted(kinds))}); flightjax runs one engine kind per "
                         "aircraft")
    return Propulsion(
        propellers=Propeller.stack(props) if props else None,
        engines=stack_engines(engines) if engines else None,
        jets=Jet.stack(jets) if jets else None,
        thrusters=Thruster.stack(thrusters) if thrusters else None,
        propeller_names=tuple(names["propeller"]), jet_names=tuple(names["jet"]),
        thruster_names=tuple(names["thruster"]))
