"""Resumable fits: fit(..., checkpoint=, resume=) continues bit for bit, and
``flightjax fit --checkpoint --resume`` survives being killed (SIGKILL) mid-run."""

import os
import pathlib
import signal
import subprocess
import sys

import equinox as eqx
import jax
import numpy as np
import pytest

import flightjax as fj
from flightjax import manoeuvres as mn
from flightjax._identification.checkpoint import CheckpointError, FitCheckpointer, load_checkpoint
from flightjax._identification.twin import synthetic_flight

from .helpers import record_count

ROOT = pathlib.Path(__file__).resolve().parents[1]
SELECT = ["wing*.c0", "htail*.cz"]


@pytest.fixture(scope="module")
def glider_flight():
    ac = fj.load_aircraft(ROOT / "configs" / "glider.toml").aircraft
    r = fj.trim(ac, airspeed=27.0, altitude=1000.0, climb_angle=None)
    m = mn.input_3211("elevator", 0.1, 1.0, 0.7) + mn.doublet("aileron", 0.2, 5.0, 1.0)
    data = synthetic_flight(ac, r.state, r.controls, m, 30.0, 0.01, key=jax.random.PRNGKey(3))
    start = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * 1.3)
    return start, data


class _Stop(Exception):
    pass


def test_resumed_fit_is_bit_identical(glider_flight, tmp_path):
    start, data = glider_flight
    kw = dict(method="equation_error", steps=30, iterations_per_call=2)
    full = fj.fit(start, [data], SELECT, **kw)
    ck = FitCheckpointer(tmp_path / "fit.npz", "problem", every=2)

    assert len(full.loss_history) > 3  # the fit goes on after the interruption below

    def stop_at_2(state):
        ck(state)
        if state["iteration"] >= 2:
            raise _Stop

    with pytest.raises(_Stop):
        fj.fit(start, [data], SELECT, checkpoint=stop_at_2, **kw)
    state = ck.load()
    assert state["iteration"] == 2
    resumed = fj.fit(start, [data], SELECT, resume=state, **kw)
    assert resumed.loss_history == full.loss_history
    np.testing.assert_array_equal(resumed.theta, full.theta)
    np.testing.assert_array_equal(resumed.std_errors, full.std_errors)
    assert resumed.status == full.status
    with pytest.raises(CheckpointError, match="another optimizer"):
        fj.fit(start, [data], SELECT, resume=state, method="equation_error",
               optimizer="adam", steps=10)


# run as ``python -c _KILL_AFTER_CHECKPOINT TARGET fit ...``: the flightjax CLI, whose
# checkpoint writer SIGKILLs the process once it has saved an iteration >= TARGET
_KILL_AFTER_CHECKPOINT = """
import os, signal, sys
from flightjax._identification import checkpoint
from flightjax._cli import main
target = int(sys.argv.pop(1))
write = checkpoint.FitCheckpointer.__call__
def write_then_kill(self, state):
    write(self, state)
    if os.path.exists(self.path) and checkpoint.load_checkpoint(self.path).iteration >= target:
        os.kill(os.getpid(), signal.SIGKILL)
checkpoint.FitCheckpointer.__call__ = write_then_kill
sys.exit(main(sys.argv[1:]))
"""


def _iteration(path):
    try:
        return load_checkpoint(path).iteration
    except CheckpointError:
        return None


@pytest.mark.slow
def test_cli_fit_survives_kills_and_reaches_the_uninterrupted_result(glider_flight,
                                                                     tmp_path):
    """Run ``flightjax fit`` (Adam, 400 iterations, a checkpoint every 50) three times:
    killed with SIGKILL after the checkpoints at >= 100 and >= 250 iterations, resumed each
    time; the fitted aircraft file and the printed table equal an uninterrupted run's."""
    start, data = glider_flight
    fj.save_aircraft(start, tmp_path / "start.toml", name="glider-start")
    fj.write_csv(data, tmp_path / "flight.csv")
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jax-cache"),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0")
    env.pop("JAX_ENABLE_X64", None)

    # --tol 0: the fit runs its 400 steps (it must outlast two kills; the convergence
    # test would stop Adam earlier, at a point that depends on rounding)
    def command(ck, out):
        return [sys.executable, "-m", "flightjax", "fit", "start.toml", "flight.csv",
                "--fit", SELECT[0], "--fit", SELECT[1], "--method", "equation_error",
                "--optimizer", "adam", "--steps", "400", "--tol", "0", "--checkpoint", ck,
                "--checkpoint-every", "50", "--resume", "--out", out]

    ref = subprocess.run(command("ref.npz", "ref.toml"), cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert ref.returncode == 0, ref.stderr
    kills = 0
    for target in (100, 250):
        # SIGKILL right after the first checkpoint at or past the target: the child kills
        # itself from inside the checkpoint writer, so the kill lands mid-run on any
        # machine, however fast (polling the file from here raced a fast fit to its end)
        proc = subprocess.run([sys.executable, "-c", _KILL_AFTER_CHECKPOINT, str(target)]
                              + command("ck.npz", "out.toml")[3:], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == -signal.SIGKILL, proc.stderr
        kills += 1
        it = _iteration(tmp_path / "ck.npz")
        assert target <= it < 400
        assert not (tmp_path / "out.toml").exists()
    final = subprocess.run(command("ck.npz", "out.toml"), cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=600)
    assert final.returncode == 0, final.stderr
    assert "fit: resuming from ck.npz at iteration" in final.stderr
    assert (tmp_path / "out.toml").read_bytes() == (tmp_path / "ref.toml").read_bytes()
    table = [line for line in ref.stdout.splitlines() if "wrote" not in line]
    assert [line for line in final.stdout.splitlines() if "wrote" not in line] == table
    record_count("fit resume: kills survived", kills)
    # the checkpoint refuses another problem: the same flight, one second shorter
    fj.write_csv(data.crop(0.0, 29.0), tmp_path / "other.csv")
    wrong = subprocess.run(
        [sys.executable, "-m", "flightjax", "fit", "start.toml", "other.csv", "--fit",
         SELECT[0], "--fit", SELECT[1], "--method", "equation_error", "--optimizer", "adam",
         "--steps", "400", "--tol", "0", "--checkpoint", "ck.npz", "--resume"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert wrong.returncode == 2 and "written for a different problem" in wrong.stderr


def test_cli_resume_needs_a_checkpoint_path(tmp_path):
    out = subprocess.run([sys.executable, "-m", "flightjax", "fit",
                          str(ROOT / "configs" / "glider.toml"), "x.csv", "--fit", "wing*.c0",
                          "--resume"], cwd=tmp_path, capture_output=True, text=True,
                         timeout=600, env=dict(os.environ, JAX_PLATFORMS="cpu"))
    assert out.returncode == 2 and "--resume: needs --checkpoint PATH" in out.stderr
