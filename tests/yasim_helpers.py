"""Shared by the YASim import tests: where the corpus is, reading the tool's stored outputs,
and a small synthetic aircraft written for these tests (not a FlightGear file)."""

import os
import pathlib
import re
import shutil
import warnings

import numpy as np
import pytest

import flightjax.yasim as fy

#: The corpus of real YASim files and the outputs of FlightGear 2020.3.16's `yasim` tool:
#: a folder `shared/yasim` beside the clone (FLIGHTJAX_YASIM_CORPUS overrides it). The
#: aircraft files are GPL and are never copied into the project.
CORPUS = pathlib.Path(os.environ.get(
    "FLIGHTJAX_YASIM_CORPUS",
    pathlib.Path(__file__).resolve().parents[2] / "shared" / "yasim"))
AIRCRAFT = sorted((CORPUS / "aircraft").glob("*.xml")) if CORPUS.is_dir() else []
NAMES = [p.stem for p in AIRCRAFT]

needs_corpus = pytest.mark.skipif(
    not AIRCRAFT, reason=f"the YASim corpus is not at {CORPUS} (set FLIGHTJAX_YASIM_CORPUS)")


def yasim_tool():
    """The real `yasim` executable, or None (FLIGHTJAX_YASIM_TOOL, or get-yasim.sh's cache)."""
    for cand in (os.environ.get("FLIGHTJAX_YASIM_TOOL"),
                 os.path.expanduser("~/.cache/yasim-tool/usr/games/yasim"),
                 shutil.which("yasim")):
        if cand and os.access(cand, os.X_OK):
            return cand
    return None


def load(path, **kw):
    """Parse a file; every warning must be a YasimWarning (they are expected)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = fy.parse(path, **kw)
    others = [w for w in caught if not issubclass(w.category, fy.YasimWarning)]
    assert not others, [str(w.message) for w in others]
    return model


def load_text(text, source="synthetic.xml"):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = fy.parse_text(text, source)
    others = [w for w in caught if not issubclass(w.category, fy.YasimWarning)]
    assert not others, [str(w.message) for w in others]
    return model


def stored(name, mode):
    """The tool's stored stdout, e.g. stored("pa28-161__pa28-161", "test")."""
    return (CORPUS / "out" / f"{name}.{mode}.txt").read_text()


def m_rows(text):
    """The rows of a `yasim -m` table: (n, 4) x, y, z, mass, and the printed total."""
    rows = [[float(v) for v in line.split("\t")[1:]]
            for line in text.splitlines() if re.match(r"^\d+\t", line)]
    total = re.search(r"Total mass: (\S+)", text)
    return np.array(rows).reshape(-1, 4), (float(total.group(1)) if total else None)


def report_numbers(text):
    """The geometry and mass numbers of a `yasim -test` report, as printed (strings)."""
    def one(pattern, n=1):
        m = re.search(pattern, text)
        return m.groups() if n > 1 else m.group(1)

    d = {"failure": (re.search(r"SOLUTION FAILURE: (.*)", text) or [None, None])[1]}
    d["cg"] = one(r"CG\s+: x:(\S+), y:(\S+), z:(\S+)\n", 3)
    d["mac"] = one(r"Wing MAC\s+: \(x:(\S+), y:(\S+)\), length:(\S+)", 3)
    hard = re.findall(r"hard limit CG-x\s+: (\S+) m", text)
    soft = re.findall(r"soft limit CG-x\s+: (\S+) m", text)
    d["hard"], d["soft"] = hard, soft
    d["cg_rel_mac"] = one(r"CG-x rel\. MAC\s+:\s+(\S+)%")
    d["wing_lever"] = one(r"wing lever\s+: (\S+) m")
    d["tail_lever"] = one(r"tail lever\s+: (\S+) m")
    d["span"] = one(r"wing span\s+: (\S+) m")
    d["sweep"] = one(r"sweep lead\. edge\s+: (\S+) \.\. (\S+) deg", 2)
    d["area"] = one(r"wing area\s+: (\S+) m\^2")
    d["load_empty"] = one(r"wing load empty\s+: (\S+) kg/m\^2 \(Empty (\S+) kg\)", 2)
    d["tail_span"] = one(r"tail span\s+: (\S+) m")
    d["tail_area"] = one(r"tail area\s+: (\S+) m\^2")
    d["sections"] = re.findall(r'Section \d+ base point: x="(\S+)" y="(\S+)" z="(\S+)" '
                               r'chord="(\S+)" incidence="(\S+)"', text)
    m = re.search(r"origo at CG:\s*\n\s*\n(.*?)\n(.*?)\n(.*?)\n", text)
    d["inertia"] = np.array([[float(v) for v in m.group(i).split(",")] for i in (1, 2, 3)])
    return d


def configuration_of(report):
    """The mass state YASim's report is in: approach after a converged solve, cruise after
    the failures that end in a cruise run (dragFactor/liftFactor < 0, tail out of bounds)."""
    f = report["failure"]
    if f and (f.startswith(("dragFactor", "liftFactor", "Tail incidence out of bounds"))):
        return "cruise"
    return "approach"


#: A small aircraft exercising most of what the importer reads (written for these tests).
SYNTHETIC = """<?xml version="1.0"?>
<airplane mass="2200" version="YASIM_VERSION_CURRENT" cg-min="0.2" cg-max="0.35">
  <approach speed="55" aoa="6" fuel="0.3">
    <control-setting axis="/controls/flight/flaps" value="1"/>
    <control-setting axis="/controls/engines/engine[0]/throttle" value="0.3"/>
    <solve-weight idx="0" weight="180"/>
  </approach>
  <cruise speed="120" alt="6000" fuel="0.6">
    <control-setting axis="/controls/engines/engine[0]/throttle" value="0.9"/>
    <solve-weight idx="0" weight="150"/>
    <solve-weight idx="1" weight-kg="40"/>
  </cruise>
  <wing x="-1.0" y="0.6" z="-0.3" chord="1.8" length="4.2" taper="0.6" sweep="4"
        dihedral="5" incidence="2" twist="-3" camber="0.04" idrag="0.9">
    <stall aoa="15" width="4" peak="1.5"/>
    <flap0 start="0" end="0.45" lift="1.6" drag="1.8"/>
    <flap1 start="0.55" end="0.95" lift="1.3" drag="1.2"/>
    <spoiler start="0.2" end="0.6" lift="0.5" drag="2"/>
    <control-input axis="/controls/flight/flaps" control="FLAP0"/>
    <control-input axis="/controls/flight/aileron" control="FLAP1" split="true"/>
    <control-input axis="/controls/flight/spoilers" control="SPOILER"/>
  </wing>
  <wing append="1" length="1.3" taper="0.7" sweep="12" dihedral="8" twist="-1">
    <stall aoa="14" width="3" peak="1.4"/>
  </wing>
  <hstab x="-6.0" y="0" z="0.1" chord="1.1" length="1.9" taper="0.75" sweep="8"
         effectiveness="1.3">
    <stall aoa="16" width="2" peak="1.5"/>
    <flap0 start="0" end="1" lift="1.5" drag="1.3"/>
    <control-input axis="/controls/flight/elevator" control="FLAP0"/>
    <control-input axis="/controls/flight/elevator-trim" control="FLAP0"/>
  </hstab>
  <vstab x="-5.8" y="0" z="0.3" chord="1.3" length="1.5" taper="0.5" sweep="25">
    <stall aoa="16" width="4" peak="1.5"/>
    <flap0 start="0" end="1" lift="1.4" drag="1.3"/>
    <control-input axis="/controls/flight/rudder" control="FLAP0" invert="1"/>
  </vstab>
  <mstab x="-6.2" y="0.3" z="0.6" chord="0.5" length="0.4" dihedral="-20"/>
  <fuselage ax="1.8" ay="0" az="0" bx="-6.3" by="0" bz="0.15" width="1.25" taper="0.35"
            midpoint="0.35" cx="1.1" cy="0.9" cz="0.8" idrag="0.5"/>
  <ballast x="1.2" y="0" z="-0.2" mass="-60"/>
  <weight x="-0.4" y="0.3" z="0.1" mass-prop="/sim/weight[0]/weight-lb" size="0.3"/>
  <weight x="-1.8" y="-0.3" z="0.1" mass-prop="/sim/weight[1]/weight-lb"/>
  <ballast x="-3" y="0.1" z="0" mass-kg="25"/>
  <tank x="-1.2" y="1.4" z="-0.2" capacity="250"/>
  <tank x="-1.2" y="-1.4" z="-0.2" capacity-kg="110"/>
  <propeller x="1.6" y="0" z="0" mass="420" moment="6" radius="0.95" cruise-speed="130"
             cruise-rpm="2300" cruise-power="210" cruise-alt="6000" max-rpm="2700"
             min-rpm="1200">
    <piston-engine eng-power="250" eng-rpm="2700"/>
    <actionpt x="2.1" y="0" z="0.05"/>
    <control-input axis="/controls/engines/engine[0]/throttle" control="THROTTLE"/>
    <control-input axis="/controls/engines/engine[0]/propeller-pitch" control="ADVANCE"/>
  </propeller>
  <thruster x="-6.5" y="0" z="0.2" vx="-1" vy="0" vz="0" thrust="50">
    <control-input axis="/controls/engines/engine[1]/throttle" control="THROTTLE"
                   src0="0" src1="1" dst0="0" dst1="0.5"/>
  </thruster>
  <gear x="0.8" y="0" z="-1.1" compression="0.3">
    <control-input axis="/controls/gear/gear-down" control="EXTEND"/>
  </gear>
  <gear x="-1.5" y="1.2" z="-1.1" compression="0.25" upx="0.1" upy="0" upz="1"/>
  <gear x="-1.5" y="-1.2" z="-1.1" compression="0.25"/>
</airplane>
"""
