"""Speed of two revisions of flightjax in one interpreter, their calls interleaved.

    python benchmarks/compare_in_process.py OLD_REV [NEW_REV] [--calls 20]
        [--only gradient fit ...]

benchmarks/compare_revisions.py runs each measurement in a fresh interpreter per revision;
on a shared 2-core machine the speed of consecutive processes drifts by more than the
differences it looks for (the same program measured 1.00 s and 1.47 s a few minutes
apart). Here both revisions' packages are imported into one process (each worktree's
``flightjax/`` copied under another name: flightjax imports itself only relatively), each
measurement is compiled for both, and then the two compiled calls alternate, ``--calls``
times each, so that the machine's drift hits both alike. It prints each revision's best
and median time and the ratios (old / new: above 1 is faster).

The measurements (the C172-like config trimmed at 55 m/s, 1000 m, float32, public API
only, so older revisions run unchanged):

- ``gradient``: ``jax.grad`` of the final altitude of 64 aircraft after 1024 steps of
  ``jax.vmap(flightjax.simulate)`` with respect to every surface's ``c0``;
- ``fit``: a second output-error fit (its programs compiled) of a 4 s 3-2-1-1 flight,
  ``["wing*.c0"]`` from 1.3 times the truth, at most 10 iterations;
- ``single``: ``flightjax.simulate`` of one aircraft, 2000 steps;
- ``batch``: ``flightjax.simulate_batch`` of 4096 aircraft (one shared aircraft, the trim
  state), 240 steps, every 10th state recorded (the workload of benchmarks/run.py's batch
  4096; one device here);
- ``trim``: ``flightjax.trim`` at 50 m/s and 1500 m (compiled);
- ``call``, ``status``: a 10-step call of ``flightjax.simulate`` and of
  ``flightjax.simulate_with_status`` (a call's own cost: its checks and its dispatch).

Both packages share one JAX: a revision that configures JAX when imported (revisions
before the one-kernel change set one CPU device per core) does it for both; every
measurement above runs on one device.
"""

from __future__ import annotations

import argparse
import pathlib
import shutil
import subprocess
import sys
import tempfile

from compare_revisions import CASES, _worktree

ROOT = pathlib.Path(__file__).resolve().parents[1]
MEASUREMENTS = ("gradient", "fit", "single", "batch", "trim", "call", "status")

_WORKER = r'''
import importlib, json, sys, time, warnings
sys.path.insert(0, sys.argv[1])
names, what, calls, cfg = sys.argv[2].split(","), sys.argv[3], int(sys.argv[4]), sys.argv[5]
mods = [importlib.import_module(n) for n in names]
import jax, jax.numpy as jnp, numpy as np, equinox as eqx
''' + CASES + r'''
warnings.simplefilter("ignore")
DT = 1 / 120


def make(fj):
    ac = fj.load_aircraft(cfg).aircraft
    r = fj.trim(ac, 55.0, 1000.0)
    if what == "gradient":
        g = jax.jit(jax.grad(gradient_loss(fj, ac, r, DT)))
        return lambda: g(ac.surfaces.c0)
    if what == "fit":
        guess, data = fit_case(fj, ac, r)
        return lambda: fj.fit(guess, data, ["wing*.c0"], steps=10).theta
    if what == "single":
        return lambda: fj.simulate(ac, r.state, DT, 2000, controls=r.controls).p_w
    if what == "call":
        return lambda: fj.simulate(ac, r.state, DT, 10, controls=r.controls).p_w
    if what == "status":
        return lambda: fj.simulate_with_status(ac, r.state, DT, 10, controls=r.controls)
    if what == "batch":
        states = jax.tree.map(lambda x: jnp.broadcast_to(x, (4096,) + jnp.shape(x)), r.state)
        return lambda: fj.simulate_batch(ac, states, DT, 240, controls=r.controls,
                                         save_every=10).p_w
    if what == "trim":
        return lambda: fj.trim(ac, 50.0, 1500.0).state.v_w
    raise SystemExit(f"unknown measurement {what!r}")


fns = [make(m) for m in mods]
first = []
for f in fns:
    t = time.perf_counter()
    jax.block_until_ready(f())
    first.append(time.perf_counter() - t)
times = [[] for _ in fns]
for i in range(calls):
    order = range(len(fns)) if i % 2 == 0 else reversed(range(len(fns)))
    for k in order:
        t = time.perf_counter()
        jax.block_until_ready(fns[k]())
        times[k].append(time.perf_counter() - t)
print(json.dumps({"first": first, "times": times}))
'''


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old")
    p.add_argument("new", nargs="?", default="HEAD")
    p.add_argument("--calls", type=int, default=20, help="alternating calls per revision")
    p.add_argument("--only", nargs="*", default=None,
                   help="a subset of " + ", ".join(MEASUREMENTS))
    args = p.parse_args(argv)
    which = args.only or MEASUREMENTS
    import json

    import numpy as np

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        pkgs = tmp / "packages"
        pkgs.mkdir()
        names, trees = [], []
        try:
            for i, rev in enumerate((args.old, args.new)):
                tree = _worktree(rev, tmp)
                trees.append(tree)
                name = f"flightjax_rev{i}"
                shutil.copytree(tree / "flightjax", pkgs / name)
                names.append(name)
            cfg = str(ROOT / "configs" / "c172.toml")
            rows = []
            for w in which:
                out = subprocess.run(
                    [sys.executable, "-c", _WORKER, str(pkgs), ",".join(names), w,
                     str(args.calls), cfg], capture_output=True, text=True, timeout=3600,
                    env={**__import__("os").environ, "FLIGHTJAX_NO_CACHE": "1",
                         "JAX_PLATFORMS": "cpu"})
                if out.returncode:
                    raise RuntimeError(f"{w}: {out.stderr[-3000:]}")
                res = json.loads(out.stdout.strip().splitlines()[-1])
                best = [min(t) for t in res["times"]]
                med = [float(np.median(t)) for t in res["times"]]
                rows.append((w, best, med, res["first"]))
                print(f"{w}: {args.old} best {best[0]:.4g} s median {med[0]:.4g} s; "
                      f"{args.new} best {best[1]:.4g} s median {med[1]:.4g} s",
                      file=sys.stderr, flush=True)
        finally:
            for tree in trees:
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
    print(f"{'measurement':12s} {'old best':>10s} {'new best':>10s} {'old median':>11s} "
          f"{'new median':>11s}  speed-up (old/new): best, median; first call old -> new")
    for w, best, med, first in rows:
        print(f"{w:12s} {best[0]:10.4g} {best[1]:10.4g} {med[0]:11.4g} {med[1]:11.4g}  "
              f"x{best[0] / best[1]:.2f}, x{med[0] / med[1]:.2f}; "
              f"{first[0]:.1f} s -> {first[1]:.1f} s")


if __name__ == "__main__":
    main()
