"""Config files: the bundled aircraft, round trips, and a suite of broken configs."""

import os
import pathlib

import jax
import numpy as np
import pytest

import flightjax as fj
from flightjax._io.config import ConfigError, format_aircraft, load_aircraft, parse_aircraft
from flightjax._io.config_schema import SCHEMA, reference_markdown

from .helpers import assert_identical_trees

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.toml"))
C172 = (ROOT / "configs" / "c172.toml").read_text()


def test_three_bundled_configs_load():
    names = {p.stem for p in CONFIGS}
    assert {"c172", "glider", "uav"} <= names
    c172 = load_aircraft(ROOT / "configs" / "c172.toml")
    mp = c172.aircraft.mass_properties()
    assert float(mp.mass) == pytest.approx(1043.0)
    assert c172.aircraft.n_propellers == 1 and c172.aircraft.n_surfaces == 20
    assert float(c172.aircraft.reference_area) == pytest.approx(16.2)
    glider = load_aircraft(ROOT / "configs" / "glider.toml")
    assert glider.aircraft.n_propellers == 0
    # the wing shorthand reproduces the declared area: sum of segment areas = c0 / cd0
    segs = [i for i, n in enumerate(c172.aircraft.surface_names) if n.startswith("wing[")]
    area = float(np.sum(np.asarray(c172.aircraft.surfaces.c0)[segs])) / 0.007
    assert area == pytest.approx(5.5 * (1.63 + 1.315), rel=1e-12)  # 2 halves, trapezoids
    assert area == pytest.approx(16.2, rel=1e-3)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_round_trip_is_exact(path, tmp_path):
    cfg = load_aircraft(path)
    text = format_aircraft(cfg)
    back = parse_aircraft(text)
    assert_identical_trees(cfg.aircraft, back.aircraft)
    assert back.name == cfg.name and back.cruise_speed == cfg.cruise_speed
    fj.save_aircraft(cfg, tmp_path / "x.toml")
    assert (tmp_path / "x.toml").read_text() == text
    assert not [p for p in os.listdir(tmp_path) if ".tmp" in p]


def _errors(text):
    with pytest.raises(ConfigError) as e:
        parse_aircraft(text)
    return e.value.problems


def _replace(old, new, text=C172):
    assert old in text
    return text.replace(old, new, 1)


BROKEN = {
    "missing key": (_replace('mass = 140.0\n', ''), r"^mass\[0\]\.mass: missing"),
    "missing section": ("[aircraft]\nname='x'\ncruise_speed=1.0\n", r"^mass: missing"),
    "wrong type": (_replace("mass = 140.0", 'mass = "heavy"'),
                   r"^mass\[0\]\.mass: expected a number, got 'heavy'"),
    "negative mass": (_replace("mass = 140.0", "mass = -140.0"),
                      r"^mass\[0\]\.mass: must be > 0, got -140\.0"),
    "NaN": (_replace("position = [1.55, 0.0, 0.15]", "position = [1.55, nan, 0.15]"),
            r"^mass\[0\]\.position\[1\]: must be finite, got nan"),
    "inf": (_replace("semispan = 5.5", "semispan = inf"),
            r"^wing\[0\]\.semispan: must be finite, got inf"),
    "vector length": (_replace("position = [1.55, 0.0, 0.15]", "position = [1.55, 0.0]"),
                      r"^mass\[0\]\.position: expected a list of 3 numbers"),
    "bool is not a number": (_replace("mass = 140.0", "mass = true"),
                             r"^mass\[0\]\.mass: expected a number, got True"),
    "unknown key": (_replace("semispan = 5.5", "semispan = 5.5\nsemi_span = 5.5"),
                    r"^wing\[0\]\.semi_span: unknown key \(did you mean 'semispan'\?\)"),
    "unknown top-level": (C172 + "\n[engine]\npower = 1\n", r"^engine: unknown key"),
    "unknown surface in a control tie": (
        C172 + '\n[[control]]\nsurface = "elevatr"\nchannel = "elevator"\ngain_deg = 1.0\n',
        r"^control\[0\]\.surface: unknown surface 'elevatr'; known: wing, htail, fin"),
    "unknown channel": (_replace('channel = "flaps"', 'channel = "spoiler"'),
                        r"^wing\[0\]\.control\[0\]\.channel: expected one of elevator"),
    "duplicated names": (_replace('name = "copilot"', 'name = "pilot"'),
                         r"^mass\[3\]\.name: duplicated name 'pilot' \(also mass\[2\]\.name\)"),
    "duplicated surface names": (_replace('name = "landing_gear"', 'name = "fin"'),
                                 r"^surface\[1\]\.name: duplicated name 'fin' "
                                 r"\(also wing\[2\]\.name\)"),
    "stall peak": (_replace("stall_peak = [1.5, 1.0]", "stall_peak = [-1.0, 1.0]"),
                   r"^wing\[0\]\.stall_peak\[0\]: must be > 0, got -1\.0"),
    "control span": (_replace("span_end = 0.55", "span_end = 1.5"),
                     r"^wing\[0\]\.control\[0\]\.span_end: must be in \[0, 1\], got 1\.5"),
    "eta": (_replace("eta_cruise = 0.85", "eta_cruise = 1.2"),
            r"^propeller\[0\]\.eta_cruise: must be in \(0, 1\], got 1\.2"),
    "cruise and coefficients": (_replace("eta_cruise = 0.85", "eta_cruise = 0.85\nJ0 = 0.3"),
                                r"^propeller\[0\]: give either the cruise figures"),
    "both altitude and density": (
        _replace("cruise_altitude = 1000.0     # m", "cruise_altitude = 1000.0\n"
                 "cruise_density = 1.1"),
        r"^propeller\[0\]\.cruise_altitude: give exactly one"),
    "missing engine": (C172.split("[propeller.engine]")[0],
                       r"^propeller\[0\]\.engine: missing"),
    "singular inertia": ('[aircraft]\nname="x"\ncruise_speed=1.0\n[[mass]]\nname="a"\n'
                         'mass=1.0\nposition=[0.0,0.0,0.0]\n',
                         r"masses: the inertia tensor is singular"),
    "thrust stall at cruise": (_replace("radius = 0.71 ", "radius = 0.2 "),
                               r"propeller\[0\] \(prop\)\.radius: thrust stall at cruise"),
    "not TOML": ("this is = = not toml [", r"^not valid TOML"),
    "code is only a string": (_replace('name = "c172-like"',
                                       'name = "c172"\ncruise_speed = __import__("os")'),
                              r"^not valid TOML"),
}


@pytest.mark.parametrize("case", list(BROKEN), ids=list(BROKEN))
def test_broken_config_gives_the_right_message(case):
    text, pattern = BROKEN[case]
    problems = _errors(text)
    import re

    assert any(re.search(pattern, p) for p in problems), problems


def test_every_problem_is_reported_at_once():
    text = _replace("mass = 140.0", "mass = -1.0")
    text = _replace("semispan = 5.5", "semispan = 5.5\nfoo = 1", text)
    text = _replace("eta_cruise = 0.85", "eta_cruise = 0.0", text)
    problems = _errors(text)
    assert len(problems) == 3, problems
    with pytest.raises(ConfigError, match="3 problems"):
        parse_aircraft(text)


def test_garbage_files(tmp_path):
    rng = np.random.default_rng(0)
    binary = rng.integers(0, 256, 1 << 20, dtype=np.uint8).tobytes()
    (tmp_path / "bin.toml").write_bytes(binary)
    with pytest.raises(ConfigError, match="not UTF-8 text|not valid TOML"):
        load_aircraft(tmp_path / "bin.toml")
    letters = np.array(list("abc =[]\"\n#.0123"))
    text = "".join(rng.choice(letters, 1 << 20))
    (tmp_path / "text.toml").write_text(text)
    with pytest.raises(ConfigError):
        load_aircraft(tmp_path / "text.toml")
    with pytest.raises(ConfigError, match="cannot read"):
        load_aircraft(tmp_path / "missing.toml")
    (tmp_path / "big.toml").write_bytes(b"#" * (5 << 20))
    with pytest.raises(ConfigError, match="limited to"):
        load_aircraft(tmp_path / "big.toml")


def test_config_reference_doc_lists_every_key():
    doc = (ROOT / "docs" / "config-reference.md").read_text()
    assert doc.strip() == reference_markdown().strip(), (
        "docs/config-reference.md is stale: run "
        "`flightjax config-reference > docs/config-reference.md`")
    for section, fields in SCHEMA.items():
        for f in fields:
            assert f"`{f.name}`" in doc


def test_round_trip_of_arbitrary_fitted_values_is_exact():
    """A fitted aircraft has coefficients no human wrote (e.g. a control gain of
    -0.31359454931797603 rad, which no decimal degree value reproduces bit for bit)."""
    import equinox as eqx

    ac = load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    rng = np.random.default_rng(7)

    def jiggle(x):
        return x * (1 + 0.1 * rng.standard_normal(np.shape(x)))

    fitted = eqx.tree_at(
        lambda a: (a.surfaces.control_gain, a.surfaces.stall_alpha, a.surfaces.stall_width,
                   a.surfaces.c0, a.propellers.J0, a.masses),
        ac, tuple(jiggle(np.asarray(x)) for x in (
            ac.surfaces.control_gain, ac.surfaces.stall_alpha, ac.surfaces.stall_width,
            ac.surfaces.c0, ac.propellers.J0, ac.masses)))
    back = parse_aircraft(format_aircraft(fitted)).aircraft
    for x, y in zip(jax.tree.leaves(fitted), jax.tree.leaves(back), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    gain = np.asarray(ac.surfaces.control_gain).copy()
    gain[0, 1] = -0.31359454931797603
    text = format_aircraft(eqx.tree_at(lambda a: a.surfaces.control_gain, ac, gain))
    assert float(np.asarray(parse_aircraft(text).aircraft.surfaces.control_gain)[0, 1]) == \
        -0.31359454931797603
