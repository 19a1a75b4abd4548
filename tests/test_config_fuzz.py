"""Property-based tests and fuzzing of the config loader and the flight-data reader.

Random valid configs (built from the schema's ranges) load and round-trip exactly through
``format_aircraft``; random corruptions of valid text give a :class:`ConfigError` or an
aircraft, never another exception and never a hang (a per-example deadline and a SIGALRM
time limit). The slow set fuzzes 10^4 config corruptions in float64, 1000 in float32 (the
library default, in a subprocess), and 2000 corrupted flight-data files read by path.
Machinery: ``tests/config_fuzz.py``; counts: docs/reliability.md.
"""

import json
import pathlib
import subprocess
import sys
import warnings

import jax
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import flightjax as fj
from flightjax._io.config import ConfigError, format_aircraft, parse_aircraft, parse_config

from . import config_fuzz as cf
from .helpers import record_count

ROOT = pathlib.Path(__file__).resolve().parents[1]
N_FUZZ_SLOW = 10_000


def _same_aircraft(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@settings(max_examples=25, deadline=5000, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_random_valid_configs_load_and_round_trip(data):
    doc = cf.valid_config(cf.Draw(data))
    text = cf.to_toml(doc)
    with cf.time_limit(60):
        cfg = parse_aircraft(text)
        desc = parse_config(text)
        assert [m["mass"] for m in desc["mass"]] == [m["mass"] for m in doc["mass"]]
        assert cfg.aircraft.n_masses == len(doc["mass"])
        assert cfg.aircraft.n_propellers == len(doc.get("propeller", []))
        saved = format_aircraft(cfg)
        back = parse_aircraft(saved)
        _same_aircraft(cfg.aircraft, back.aircraft)
        assert format_aircraft(back) == saved  # save(load(save(a))) == save(a)
        assert back.name == cfg.name and back.cruise_speed == cfg.cruise_speed
    record_count("config fuzz: valid configs round-tripped", 1)


_EDITS = st.lists(st.tuples(st.sampled_from(cf.KINDS), st.integers(0, 1 << 30),
                            st.integers(0, 1 << 30), st.integers(0, 1 << 30)),
                  min_size=1, max_size=3)
_LOADER = cf.Loader()


@settings(max_examples=300, deadline=5000, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(sorted(cf.BASES)), _EDITS)
def test_random_corruptions_give_config_errors_only(base, edits):
    text = cf.corrupt(cf.BASES[base], edits)
    with cf.time_limit(30):
        assert _LOADER(text) in ("ok", "ConfigError")
    record_count("config fuzz: corruptions tried", 1)


@settings(max_examples=60, deadline=5000, suppress_health_check=[HealthCheck.too_slow])
@given(st.data(), _EDITS)
def test_corruptions_of_random_valid_configs(data, edits):
    text = cf.corrupt(cf.to_toml(cf.valid_config(cf.Draw(data))).encode(), edits)
    with cf.time_limit(30):
        assert _LOADER(text) in ("ok", "ConfigError")
    record_count("config fuzz: corruptions tried", 1)


C172 = cf.BASES["c172"].decode()
UAV = cf.BASES["uav"].decode()

# Inputs that gave another exception, or hung, before the fixes (regressions).
HOSTILE = {
    "deeply nested array (RecursionError)": (UAV + "\nx = " + "[" * 5000 + "]" * 5000,
                                            "nested too deeply"),
    "deeply nested inline table": (UAV + "\nx = " + "{a=" * 3000 + "1" + "}" * 3000,
                                   "nested too deeply"),
    "10^12 wing segments (MemoryError)": (UAV.replace("segments = 3", "segments = 10**12"
                                                      .replace("10**12", str(10**12))),
                                          r"wing\[0\]\.segments: must be in 1 \.\. 100"),
    "a 47-digit segment count (ValueError)": (UAV.replace("segments = 3", "segments = "
                                                          + "9" * 47), "must be in 1 .. 100"),
    "propeller exponent 10^5 (a hang at every trace)": (
        UAV.replace("spin = 1\n", "spin = 1\nexponent = 100000\n"),
        r"propeller\[0\]\.exponent: must be in 2 \.\. 32"),
    "mass 1e308 (LinAlgError in float64, overflow in float32)": (
        UAV.replace("mass = 0.7", "mass = 1e308"),
        "inertia tensor is (not finite|singular)|beyond the"),
    "position 1e200": (UAV.replace("position = [0.12, 0.0, 0.03]", "position = [1e200, 0.0, "
                                   "0.03]"), "inertia tensor is (not finite|singular)|beyond the"),
    "semispan 1e300 (OverflowError)": (UAV.replace("semispan = 0.9", "semispan = 1e300"),
                                       "cannot build the aircraft|beyond the|finite"),
    "cd0 5e-324 (numpy overflow warning)": (UAV.replace("cd0 = 0.012", "cd0 = 5e-324"),
                                            "cannot build|finite"),
    "x_axis without z_axis (KeyError)": (UAV.replace("z_axis = [1.0, 0.0, 0.0]\n", ""),
                                         r"surface\[0\]\.z_axis: required with x_axis"),
    "axes and x_axis": (UAV.replace("z_axis = [1.0, 0.0, 0.0]\n", "z_axis = [1.0, 0.0, 0.0]\n"
                                    "axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, "
                                    "1.0]]\n"), "give axes or x_axis/z_axis, not both"),
}


@pytest.mark.parametrize("case", list(HOSTILE), ids=list(HOSTILE))
def test_hostile_inputs_are_config_errors(case):
    text, pattern = HOSTILE[case]
    with cf.time_limit(30), pytest.raises(ConfigError, match=pattern):
        parse_aircraft(text)


def test_names_with_control_characters_and_quotes_round_trip():
    text = C172.replace('name = "pilot"', 'name = "pi\\tlo\\u0001t \\"x\\" \\\\ é\\u007f"')
    cfg = parse_aircraft(text)
    assert cfg.aircraft.mass_names[2] == 'pi\tlo\x01t "x" \\ é\x7f'
    back = parse_aircraft(format_aircraft(cfg))  # the writer escapes what TOML forbids raw
    assert back.aircraft.mass_names == cfg.aircraft.mass_names


@pytest.mark.slow
def test_fuzz_10k_config_corruptions():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = cf.fuzz(N_FUZZ_SLOW, seed=2026)
    record_count("config fuzz: corruptions tried", out["cases"])
    assert out["cases"] == N_FUZZ_SLOW and out["ok"] + out["ConfigError"] == N_FUZZ_SLOW


@pytest.mark.slow
def test_fuzz_config_corruptions_in_float32_subprocess():
    n = 1000
    proc = subprocess.run([sys.executable, "-W", "error", "-m", "tests.config_fuzz", str(n),
                           "7"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.splitlines()[-1])
    record_count("config fuzz: corruptions tried (float32)", out["cases"])
    assert out["ok"] + out["ConfigError"] == n


@pytest.mark.slow
def test_fuzz_2000_corrupted_flight_data_files(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = cf.fuzz_data(2000, seed=9, directory=tmp_path)
    record_count("data fuzz: corrupted files read", out["cases"])
    assert out["ok"] + out["InputError"] == 2000 and out["ok"] > 0


def test_fuzz_of_the_data_reader_smoke(tmp_path):
    out = cf.fuzz_data(200, seed=1, directory=tmp_path)
    record_count("data fuzz: corrupted files read", out["cases"])
    assert out["ok"] + out["InputError"] == 200


def test_a_fitted_config_string_survives(tmp_path):
    """The writer's output for every bundled config loads back to the same aircraft."""
    for name, text in cf.BASES.items():
        cfg = parse_aircraft(text, name)
        _same_aircraft(parse_aircraft(format_aircraft(cfg)).aircraft, cfg.aircraft)
    assert isinstance(fj.ConfigError(["x"]), fj.InputError)
