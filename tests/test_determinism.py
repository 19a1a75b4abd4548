"""Determinism (bit-identical results run to run, in fresh interpreters) and float32
safety (a 10-minute float32 flight within a stated tolerance of the float64 flight, the
quaternion normalised at every step). The runs: ``tests/reliability_run.py``."""

import json
import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj

from . import reliability_run
from .helpers import record_count

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: float32 vs float64 over the 10-minute flight (docs/reliability.md); measured maxima on
#: the reference machine in brackets.
F32_TOLERANCE = {
    "position_m": 10.0,  # (1.9 m, over a 31 km flight path)
    "altitude_m": 1.0,  # (0.03 m)
    "velocity_m_s": 0.5,  # (0.11 m/s)
    "attitude_deg": 0.5,  # (0.10 deg)
    "body_rate_rad_s": 1e-3,  # (1e-5 rad/s)
    "prop_speed_rad_s": 0.1,  # (0.0014 rad/s)
    # normalising and measuring the norm each round to ~1.25 eps: 4 eps (measured 1.5 eps)
    "quaternion_norm": 4.8e-7,  # float32 eps 1.19e-7; every one of 60001 states
}


def _runs(tmp_path, groups):
    """Run every ``(name, x64, trim, n)`` group's `n` runs at once, each in a fresh
    interpreter; returns their JSON outputs, grouped."""
    procs = []
    for name, x64, trim, n in groups:
        env = dict(os.environ, JAX_PLATFORMS="cpu", FLIGHTJAX_NO_CACHE="1")
        env.pop("JAX_COMPILATION_CACHE_DIR", None)   # compile afresh: that is checked too
        env.pop("JAX_ENABLE_X64", None)
        if x64:
            env["JAX_ENABLE_X64"] = "1"
        procs.append([subprocess.Popen(
            [sys.executable, "-m", "tests.reliability_run", str(tmp_path / f"{name}{i}.npz"),
             *([str(trim)] if trim else [])], cwd=ROOT, env=env, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True) for i in range(n)])
    outs = []
    for group in procs:
        outs.append([])
        for p in group:
            stdout, stderr = p.communicate(timeout=600)
            assert p.returncode == 0, stderr[-3000:]
            outs[-1].append(json.loads(stdout.splitlines()[-1]))
    return outs


def _angle_deg(q1, q2):
    """Rotation angle between unit quaternions, (n, 4) -> (n,), degrees."""
    d = np.abs(np.sum(q1 * q2, axis=1) / np.linalg.norm(q1, axis=1) / np.linalg.norm(q2, axis=1))
    return np.degrees(2 * np.arccos(np.clip(d, -1.0, 1.0)))


@pytest.mark.slow
def test_bit_identical_runs_and_float32_flight_within_tolerance(tmp_path):
    """One float64 run here (x64), then two fresh float32 interpreters at once, flying
    from its trim: they agree bit for bit, and stay within the tolerances of float64."""
    a0 = reliability_run.main(str(tmp_path / "f64_0.npz"))
    assert a0["dtype"] == "float64"
    ((b1, b2),) = _runs(tmp_path, [("f32_", False, tmp_path / "f64_0.npz", 2)])
    assert b1["dtype"] == "float32"
    assert b1["sha256"] == b2["sha256"]  # flight, final state, gradient: bit for bit
    record_count("determinism: runs compared bit for bit (fresh interpreters)", 2)
    for k, v in np.load(tmp_path / "f32_1.npz").items():  # the files, too
        np.testing.assert_array_equal(np.load(tmp_path / "f32_0.npz")[k], v)

    a = np.load(tmp_path / "f64_0.npz")
    b = {k: v.astype(np.float64) for k, v in np.load(tmp_path / "f32_0.npz").items()}
    err = {
        "position_m": np.linalg.norm(a["flight_p_w"] - b["flight_p_w"], axis=1).max(),
        "altitude_m": np.abs(a["flight_p_w"][:, 2] - b["flight_p_w"][:, 2]).max(),
        "velocity_m_s": np.linalg.norm(a["flight_v_w"] - b["flight_v_w"], axis=1).max(),
        "attitude_deg": _angle_deg(a["flight_q_wb"], b["flight_q_wb"]).max(),
        "body_rate_rad_s": np.abs(a["flight_omega_b"] - b["flight_omega_b"]).max(),
        "prop_speed_rad_s": np.abs(a["flight_prop_omega"] - b["flight_prop_omega"]).max(),
        "quaternion_norm": b1["qnorm_err"],
    }
    print("float32 vs float64 after 10 minutes:", {k: float(f"{v:.3g}") for k, v in err.items()})
    bad = {k: (float(v), F32_TOLERANCE[k]) for k, v in err.items() if not v <= F32_TOLERANCE[k]}
    assert not bad, bad
    assert a0["qnorm_err"] <= 8.9e-16  # float64: 4 eps, as for float32
    # the flight is not trivial: 60 s of turbulence started the spiral mode
    alt = -a["flight_p_w"][:, 2]
    assert alt.max() - alt.min() > 100.0


def test_same_process_repeats_are_bit_identical():
    """Within one process (x64): a rollout with PRNG-key gusts and a gradient with respect
    to every coefficient, twice (the trim is covered by the subprocess test)."""
    ac = fj.load_aircraft(ROOT / "configs" / "glider.toml").aircraft
    s0 = fj.State.create(p_w=[0.0, 0.0, -1000.0], v_w=[27.0, 0.0, 1.0])
    ctrl = fj.Controls(elevator=0.1)

    def run():
        gust = jax.random.normal(jax.random.PRNGKey(5), (200, 3)) * 0.5
        traj = fj.simulate(ac, s0, 0.02, 200, controls=ctrl, wind_w=gust)
        grad = jax.jit(jax.grad(lambda a: fj.state_derivative(
            a, a.mass_properties(), s0, ctrl, jnp.zeros(3)).v_w[2]))(ac)
        return [np.asarray(x) for x in jax.tree.leaves((traj, grad))]

    first, second = run(), run()
    assert len(first) >= 20
    for x, y in zip(first, second, strict=True):
        np.testing.assert_array_equal(x, y)
