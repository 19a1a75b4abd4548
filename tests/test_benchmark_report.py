"""benchmarks/run.py rewrites only its own part of docs/performance.md."""

import importlib.util
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _script(name: str):
    """benchmarks/NAME.py as a module (its functions; nothing runs on import)."""
    spec = importlib.util.spec_from_file_location(f"benchmarks_{name}",
                                                  ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def run():
    return _script("run")


def test_a_run_keeps_the_hand_written_sections(run):
    old = (f"# Performance\n\nintro by hand\n\n{run.BEGIN}\n\nold figures\n\n{run.END}\n\n"
           "## Measured by hand\n\nkept\n")
    new = run.splice(old, "## Forward rollouts\n\nnew figures\n")
    assert "old figures" not in new and "new figures" in new
    assert new.startswith("# Performance\n\nintro by hand\n\n")
    assert new.endswith(f"{run.END}\n\n## Measured by hand\n\nkept\n")
    assert run.splice(new, "## Forward rollouts\n\nnew figures\n") == new  # idempotent


def test_a_new_file_gets_a_title_and_a_file_without_markers_is_refused(run):
    assert run.splice(None, "figures").startswith(f"# Performance\n\n{run.BEGIN}")
    with pytest.raises(SystemExit, match="no .* markers"):
        run.splice("# Performance\n\nsomeone's notes\n", "figures", "docs/performance.md")


def test_the_repository_page_has_the_markers_once(run):
    text = (ROOT / "docs" / "performance.md").read_text()
    assert text.count(run.BEGIN) == 1 and text.count(run.END) == 1
    assert text.index(run.BEGIN) < text.index(run.END)
    # the hand-written sections lie outside the generated part
    tail = text[text.index(run.END):]
    assert "## Before and after the one-kernel change" in tail


def test_the_jsbsim_fits_thrust_oracle_flies_the_recorded_thrust():
    """benchmarks/fit_jsbsim.py --thrust-from-jsbsim: the throttle times THRUST_SCALE is the
    force on the propeller's line, and the pair's rolling moment is the arm times it."""
    import jax.numpy as jnp
    import numpy as np

    import flightjax as fj

    bench = _script("fit_jsbsim")
    config = fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    ac = bench.thrust_oracle(config, 0.27)
    assert ac.propellers is None and ac.n_thrusters == 3
    mp = ac.mass_properties()
    state = fj.State.create(p_w=(0.0, 0.0, -1000.0), v_w=(1e-9, 0.0, 0.0))
    loads = [fj.aircraft_loads(ac, mp, state, fj.Controls(throttle=t), jnp.zeros(3))
             for t in (0.0, 0.25)]
    force = np.asarray(loads[1].force_b - loads[0].force_b)
    torque = np.asarray(loads[1].torque_b - loads[0].torque_b)
    thrust = 0.25 * bench.THRUST_SCALE
    axis = np.asarray(config.propellers.axis_b[0])
    np.testing.assert_allclose(force, thrust * axis, rtol=1e-12, atol=1e-9)
    arm = np.asarray(config.propellers.position_b[0]) - np.asarray(mp.cg_b)
    expected = np.cross(arm, thrust * axis) + np.array([-0.27 * thrust, 0.0, 0.0])
    np.testing.assert_allclose(torque, expected, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("argv, message", [
    (["--bounds", "foo=1:2"], r"--bounds: 'foo' is not in the fitted groups"),
    (["--bounds", "prop.J0=2:1"], r"--bounds: expected PATTERN=LO:HI with LO < HI"),
    (["--bounds", "prop.J0"], r"--bounds: expected PATTERN=LO:HI"),
    (["--extra", "prop.engine.friction=0:1", "--bounds", "prop.engine.friction=0:2"],
     r"--bounds: 'prop.engine.friction' is an --extra pattern"),
])
def test_the_jsbsim_fits_bounds_option_names_what_is_wrong(argv, message, monkeypatch,
                                                          capsys):
    """benchmarks/fit_jsbsim.py --bounds: a pattern outside the groups, bounds out of order
    or a pattern that --extra bounds already stop the script before it records a flight."""
    import re

    bench = _script("fit_jsbsim")
    monkeypatch.setattr("sys.argv", ["fit_jsbsim.py", *argv])
    monkeypatch.setattr(bench, "record", lambda *a: pytest.fail("recorded a flight"))
    with pytest.raises(SystemExit):
        bench.main()
    assert re.search(message, capsys.readouterr().err)
