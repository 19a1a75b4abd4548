"""The command line: each subcommand runs, writes what it says, and fails cleanly."""

import pathlib

import equinox as eqx
import numpy as np
import pytest

import flightjax as fj
from flightjax._cli import main

ROOT = pathlib.Path(__file__).resolve().parents[1]
C172 = str(ROOT / "configs" / "c172.toml")


def test_trim_and_modes(capsys):
    assert main(["--x64", "trim", C172, "--airspeed", "55", "--modes"]) == 0
    out = capsys.readouterr().out
    assert "trimmed at 55 m/s" in out and "mode phugoid" in out and "throttle" in out


def test_simulate_writes_trajectory_and_plot(tmp_path, capsys):
    out = tmp_path / "run.csv"
    assert main(["--x64", "simulate", C172, "--seconds", "2", "--chunk", "1",
                 "--out", str(out)]) == 0
    data = fj.read_csv(out)
    assert data.n_samples == 201
    np.testing.assert_allclose(np.diff(np.asarray(data.t)), 0.01, rtol=1e-9)
    assert (tmp_path / "run.png").stat().st_size > 10_000
    assert "100.0%" in capsys.readouterr().err


def test_polar_table_and_plot(tmp_path, capsys):
    png = tmp_path / "polar.png"
    assert main(["polar", C172, "--alpha-step", "2", "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "CL_max" in out and "alpha" in out
    assert len([ln for ln in out.splitlines() if ln[:1] in "- 0123456789"]) >= 20
    assert png.stat().st_size > 10_000


def test_info(capsys):
    assert main(["info", C172]) == 0
    out = capsys.readouterr().out
    assert "1043.000 kg" in out and "J0" in out and "wing[0].right" in out


def test_errors_are_messages_not_tracebacks(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "configs" / "c172.toml").read_text().replace(
        "mass = 140.0", "mass = -140.0"))
    assert main(["info", str(bad)]) == 2
    assert "mass[0].mass: must be > 0, got -140.0" in capsys.readouterr().err
    assert main(["trim", C172, "--airspeed", "95"]) == 2
    assert "not enough power" in capsys.readouterr().err


def test_help_explains_every_option(capsys):
    for cmd in ("simulate", "trim", "polar", "info"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = capsys.readouterr().out
        assert "config" in text


def test_fit_command_takes_several_flights_and_validates_on_held_out_ones(tmp_path, capsys):
    """`flightjax fit CONFIG A.csv B.csv --validate C.csv`: two training flights at two
    conditions, one held-out flight at a third, its prediction errors before and after;
    two `--fit` groups, the fitted config (`--out`) and the plot (`--plot`) written, the
    progress on stderr."""
    import jax

    from flightjax import manoeuvres as mn

    cfg = fj.load_aircraft(C172)
    truth = cfg.aircraft
    files = []
    for i, (v, m) in enumerate([(48.0, mn.input_3211("elevator", 0.1, 0.5, 0.5)),
                                (58.0, mn.doublet("elevator", -0.1, 0.5, 1.0)),
                                (53.0, mn.doublet("elevator", 0.08, 1.0, 1.0))]):
        r = fj.trim(truth, v, 1000.0)
        data = fj.synthetic_flight(truth, r.state, r.controls, m, 4.0, 0.02,
                                   key=jax.random.PRNGKey(10 + i))
        files.append(tmp_path / f"flight{i}.csv")
        fj.write_csv(data, files[-1])
    start = tmp_path / "start.toml"  # the wing's force scale 25 % high
    wrong = eqx.tree_at(lambda a: a.surfaces.c0, truth, truth.surfaces.c0 * np.where(
        [n.startswith("wing[") for n in truth.surface_names], 1.25, 1.0))
    fj.save_aircraft(wrong, start, name="c172-off", cruise_speed=55.0, cruise_altitude=1000.0)
    fitted, png = tmp_path / "fitted.toml", tmp_path / "fit.png"
    code = main(["--x64", "fit", str(start), str(files[0]), str(files[1]), "--fit",
                 "wing*.c0", "--fit", "prop.J0", "--steps", "15", "--validate", str(files[2]),
                 "--horizon", "2", "4", "--out", str(fitted), "--plot", str(png)])
    assert code == 0
    text = capsys.readouterr()
    out = text.out
    assert "wing*.c0" in out and "prop.J0" in out and "std error" in out and "status:" in out
    assert "loss" in text.err and "|grad|" in text.err
    assert fj.load_aircraft(fitted).aircraft.n_surfaces == truth.n_surfaces
    assert png.stat().st_size > 10_000
    assert "held-out prediction error" in out
    rows = [ln for ln in out.splitlines() if ln.startswith("flight2.csv")]
    assert [ln.split()[1] for ln in rows] == ["2s", "4s"]
    # before -> after for airspeed, altitude, pitch, roll: the fit brings the altitude and
    # pitch errors of the held-out flight down (the wrong wing climbs away from the truth)
    cells = rows[1].split()[2:]
    pairs = [(float(cells[i]), float(cells[i + 2])) for i in range(0, 12, 3)]
    assert pairs[1][1] < 0.5 * pairs[1][0] and pairs[2][1] < 0.5 * pairs[2][0], rows
    with pytest.raises(SystemExit):
        main(["fit", C172, str(files[0]), "--fit", "wing*.c0", "--validate"])


def test_fit_command_passes_weights_and_steady_starts(tmp_path, monkeypatch, capsys):
    """`--weight CHANNEL=SIGMA` (repeatable) and `--steady-start` reach fj.fit; a malformed
    or unknown weight is a clear error naming it (exit code 2, no traceback)."""
    import jax

    from flightjax._identification import fit as fit_module

    cfg = fj.load_aircraft(C172)
    r = fj.trim(cfg.aircraft, 50.0, 1000.0)
    data = fj.synthetic_flight(cfg.aircraft, r.state, r.controls, None, 1.0, 0.02,
                               key=jax.random.PRNGKey(0))
    path = tmp_path / "flight.csv"
    fj.write_csv(data, path)
    seen = {}

    class Called(Exception):
        pass

    def spy(*a, **kw):  # what the command asks of fj.fit (the fit itself: test_fit.py)
        seen.update(kw)
        raise Called

    monkeypatch.setattr(fit_module, "fit", spy)
    with pytest.raises(Called):
        main(["fit", C172, str(path), "--fit", "prop.J0", "--segment", "1",
              "--weight", "accel_b=0.01", "--weight", "omega_dot_b=0.02", "--steady-start"])
    assert seen["weights"] == {"accel_b": 0.01, "omega_dot_b": 0.02}
    assert seen["steady_start"] is True
    capsys.readouterr()
    monkeypatch.undo()  # the real fit: its problem is built before anything is compiled
    for bad, message in (("accel_b", "--weight: expected CHANNEL=SIGMA, got 'accel_b'"),
                         ("accel=0.1", "weights.accel: not a channel")):
        assert main(["fit", C172, str(path), "--fit", "prop.J0", "--weight", bad]) == 2
        assert message in capsys.readouterr().err


def test_the_console_script_entry_point_resolves():
    """pyproject's `flightjax` script names an importable function: the README's demo
    command runs through it (it named the old public `flightjax.cli` after the layout
    change, and the installed command failed with ModuleNotFoundError)."""
    import importlib
    import tomllib

    with open(ROOT / "pyproject.toml", "rb") as f:
        target = tomllib.load(f)["project"]["scripts"]["flightjax"]
    module, func = target.split(":")
    assert getattr(importlib.import_module(module), func) is main
