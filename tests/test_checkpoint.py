"""Checkpoints: atomic writes (a writer killed mid-write never corrupts the previous
checkpoint), verification on load, problem fingerprints, fit state round trips."""

import os
import signal
import subprocess
import sys
import time

import jax.numpy as jnp
import numpy as np
import pytest

from flightjax._identification.checkpoint import (
    CheckpointError,
    FitCheckpointer,
    fingerprint,
    load_checkpoint,
    restore_like,
    save_checkpoint,
)

from .helpers import record_count

PROBLEM = fingerprint(b"config", b"data", {"fit": ["wing*.c0"]})


def test_round_trip_is_exact(tmp_path):
    path = tmp_path / "ck.npz"
    rng = np.random.default_rng(0)
    tree = {"theta": jnp.asarray(rng.normal(size=5)), "opt": (jnp.int32(7),
                                                               jnp.zeros((2, 3), jnp.float32))}
    save_checkpoint(path, iteration=12, problem=PROBLEM, arrays={"x": np.arange(4.0)},
                    trees={"state": tree}, meta={"history": [0.1, 1 / 3, 1e-300]})
    ck = load_checkpoint(path, problem=PROBLEM)
    assert ck.iteration == 12 and ck.problem == PROBLEM
    assert ck.meta["history"] == [0.1, 1 / 3, 1e-300]  # floats exact through JSON
    np.testing.assert_array_equal(ck.arrays["x"], np.arange(4.0))
    back = restore_like(tree, ck.leaves("state"), "state")
    for a, b in zip(np.asarray(back["theta"]), np.asarray(tree["theta"]), strict=True):
        assert a == b
    assert back["opt"][0].dtype == jnp.int32 and back["opt"][1].dtype == jnp.float32
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_bad_checkpoints_are_clear_errors(tmp_path):
    path = tmp_path / "ck.npz"
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(path)
    path.write_bytes(b"garbage" * 100)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(path)
    save_checkpoint(path, iteration=1, problem=PROBLEM, arrays={"x": np.ones(1000)})
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])  # truncated
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(path)
    save_checkpoint(path, iteration=1, problem=PROBLEM, arrays={"x": np.ones(1000)})
    raw = bytearray(path.read_bytes())
    i = raw.index(np.ones(1, np.float64).tobytes())
    raw[i + 3] ^= 0xFF  # one flipped bit inside the array's data
    path.write_bytes(bytes(raw))
    with pytest.raises(CheckpointError, match="not a readable checkpoint|corrupt"):
        load_checkpoint(path)
    save_checkpoint(path, iteration=1, problem=PROBLEM, arrays={"x": np.ones(3)})
    with pytest.raises(CheckpointError, match="written for a different problem"):
        load_checkpoint(path, problem=fingerprint(b"config", b"other data",
                                                  {"fit": ["wing*.c0"]}))
    np.savez(path, __header__=np.array('{"format": "flightjax-checkpoint", "version": 99}'))
    with pytest.raises(CheckpointError, match="version 99"):
        load_checkpoint(path)
    np.savez(path, x=np.ones(3))
    with pytest.raises(CheckpointError, match="no valid checkpoint header"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match=r"theta\[0\] has shape \(3,\)"):
        restore_like((jnp.zeros(4),), [np.zeros(3)], "theta")
    with pytest.raises(CheckpointError, match="another precision"):
        restore_like((jnp.zeros(3, jnp.float32),), [np.zeros(3)], "theta")
    with pytest.raises(CheckpointError, match="has 2 arrays, expected 1"):
        restore_like((jnp.zeros(3),), [np.zeros(3), np.zeros(3)], "theta")


def test_fingerprint_separates_parts():
    assert fingerprint(b"ab", b"c") != fingerprint(b"a", b"bc")
    assert fingerprint({"a": 1, "b": 2}) == fingerprint({"b": 2, "a": 1})
    assert fingerprint("x") == fingerprint(b"x")


def test_fit_checkpointer_writes_every_n_and_loads_the_state(tmp_path):
    ck = FitCheckpointer(tmp_path / "fit.npz", PROBLEM, every=10)
    trees = {"theta": jnp.arange(3.0), "lam": jnp.asarray(1e-3)}
    for it in range(5, 40, 5):
        ck({"iteration": it, "history": [1.0, 0.5], "best_loss": 0.5, "trees": trees})
    assert ck.written == 4  # at 5, 15, 25, 35
    state = FitCheckpointer(tmp_path / "fit.npz", PROBLEM).load()
    assert state["iteration"] == 35 and state["history"] == [1.0, 0.5]
    assert [a.shape for a in state["trees"]["theta"]] == [(3,)]
    with pytest.raises(CheckpointError, match="different problem"):
        FitCheckpointer(tmp_path / "fit.npz", fingerprint(b"other")).load()


_WRITER = """
import sys, numpy as np
from flightjax._identification.checkpoint import save_checkpoint
path, problem = sys.argv[1], sys.argv[2]
i = 0
while True:
    i += 1
    x = np.full(2_500_000, float(i))  # 20 MB: the kill lands mid-write most of the time
    save_checkpoint(path, iteration=i, problem=problem, arrays={"x": x},
                    meta={"check": i})
    print(i, flush=True)
"""


def test_a_writer_killed_mid_write_never_corrupts_the_checkpoint(tmp_path):
    """Kill a process that writes a 20 MB checkpoint in a loop, at random moments and in
    the middle of writes; each time the checkpoint on disk loads, verifies, and is one
    complete earlier write."""
    path = tmp_path / "ck.npz"
    rng = np.random.default_rng(0)
    kills, mid_write, last = 0, 0, 0
    for _ in range(6):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(path), PROBLEM],
                                stdout=subprocess.PIPE, text=True)
        try:
            first = int(proc.stdout.readline())  # one complete write by this process
            assert first >= 1
            if kills % 2:  # at a random moment
                time.sleep(float(rng.uniform(0.0, 0.3)))
            else:  # while a temporary file is being written
                deadline = time.monotonic() + 60
                while not any(p.endswith(".tmp") for p in os.listdir(tmp_path)):
                    assert time.monotonic() < deadline
                    time.sleep(0.001)
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=60)
            proc.stdout.close()
        assert proc.returncode == -signal.SIGKILL
        kills += 1
        mid_write += any(p.endswith(".tmp") for p in os.listdir(tmp_path))
        ck = load_checkpoint(path, problem=PROBLEM)  # verifies every checksum
        assert ck.meta["check"] == ck.iteration >= 1
        np.testing.assert_array_equal(ck.arrays["x"][[0, -1]], float(ck.iteration))
        last = ck.iteration
    assert last >= 1 and mid_write >= 3
    record_count("checkpoint: writer kills survived", kills)
    record_count("checkpoint: writer kills mid-write", mid_write)
    save_checkpoint(path, iteration=0, problem=PROBLEM, arrays={"x": np.zeros(1)})
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]  # strays removed
