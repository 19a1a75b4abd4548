"""Speed of two revisions of flightjax, side by side on one machine.

    python benchmarks/compare_revisions.py OLD_REV [NEW_REV] [--repeats 3] [--out FILE]

Each revision is checked out into a temporary git worktree; every measurement runs in a
fresh interpreter with that worktree first on ``sys.path``, and the two revisions'
interpreters alternate, ``--repeats`` times, so that the machine's drift hits both alike.
It prints, per measurement, the best time of each revision and their ratio (new / old):

- forward rollouts with :func:`flightjax.simulate_batch` at batch 1 and 4096 (aircraft-steps
  per second), the C172-like config trimmed at 55 m/s, 1000 m, float32, dt = 1/120 s;
- one aircraft with ``jax.jit(flightjax.simulate)`` (steps per second);
- the gradient of a 1024-step loss (final altitude of 64 aircraft, with respect to every
  surface's ``c0``, through ``jax.vmap(flightjax.simulate)``, in the script's own
  ``jax.jit`` with ``flightjax.COMPILER_OPTIONS`` where the revision has them): its time
  and its ratio to the forward pass;
- a trim (after compiling) and a first and second output-error fit of a 4 s flight.

Only the public API is used, so older revisions run unchanged; both are given one CPU
device per core (the old default at import, the new explicit ``configure_cpu_devices``).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]

#: The cases this script and compare_in_process.py both measure: source run inside their
#: workers, after ``import jax, jax.numpy as jnp, numpy as np, equinox as eqx``; `fj` is one
#: revision's flightjax module, `ac` its aircraft and `r` its trim.
CASES = r'''
import importlib


def gradient_loss(fj, ac, r, dt, B=64, n=1024):
    """The final altitude of `B` aircraft after `n` steps of ``vmap(simulate)``, as a
    function of every surface's c0."""
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), r.state)

    def loss(c0):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, c0)
        tr = jax.vmap(lambda s: fj.simulate(a, s, dt, n, controls=r.controls))(states)
        return jnp.sum(tr.p_w[:, -1, 2])

    return loss


def fit_case(fj, ac, r):
    """``(guess, data)``: a 4 s 3-2-1-1 flight of the truth, and the truth with the wing's
    c0 scaled by 1.3."""
    mn = importlib.import_module(fj.__name__ + ".manoeuvres")
    data = fj.synthetic_flight(ac, r.state, r.controls, mn.input_3211("elevator", 0.1, 0.5, 0.5),
                               seconds=4.0, dt=0.02, key=jax.random.PRNGKey(0))
    wing = np.array([nm.startswith("wing[") for nm in ac.surface_names])
    guess = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * np.where(wing, 1.3, 1.0))
    return guess, data
'''

_WORKER = r'''
import json, sys, time
sys.path.insert(0, sys.argv[1])
import flightjax as fj
if hasattr(fj, "configure_cpu_devices"):
    try:
        fj.configure_cpu_devices()
    except Exception:
        pass
import jax, jax.numpy as jnp, numpy as np, equinox as eqx
''' + CASES + r'''
what = sys.argv[2]
cfg = sys.argv[3]
DT = 1 / 120


def best(fn, reps=5):
    fn()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t)
    return min(ts)


ac = fj.load_aircraft(cfg).aircraft
r = fj.trim(ac, 55.0, 1000.0)
out = {}
if what.startswith("batch"):
    B = int(what[5:])
    n = 2000 if B == 1 else 240
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), r.state)
    t = best(lambda: fj.simulate_batch(ac, states, DT, n, controls=r.controls).p_w)
    out["value"] = B * n / t
    out["unit"] = "aircraft-steps/s"
elif what == "single":
    n = 2000
    t = best(lambda: fj.simulate(ac, r.state, DT, n, controls=r.controls).p_w)
    out["value"] = n / t
    out["unit"] = "steps/s"
elif what == "gradient":
    loss = gradient_loss(fj, ac, r, DT)
    # a user's own jit, with the compiler options flightjax documents (none before them)
    opts = dict(getattr(fj, "COMPILER_OPTIONS", {}))
    f = jax.jit(loss, compiler_options=opts)
    g = jax.jit(jax.grad(loss), compiler_options=opts)
    tf = best(lambda: f(ac.surfaces.c0), 3)
    tg = best(lambda: g(ac.surfaces.c0), 3)
    out["value"] = tg
    out["unit"] = "s"
    out["ratio_to_forward"] = tg / tf
elif what == "trim":
    t = best(lambda: fj.trim(ac, 50.0, 1500.0).state.v_w, 5)
    out["value"] = t
    out["unit"] = "s"
elif what == "fit":
    guess, data = fit_case(fj, ac, r)
    import warnings
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    fj.fit(guess, data, ["wing*.c0"], steps=10)
    t1 = time.perf_counter()
    fj.fit(guess, data, ["wing*.c0"], steps=10)
    t2 = time.perf_counter()
    out["value"] = t2 - t1
    out["unit"] = "s"
    out["first"] = t1 - t0
print(json.dumps(out))
'''

MEASUREMENTS = ("batch1", "batch4096", "single", "gradient", "trim", "fit")


def _worktree(rev: str, where: pathlib.Path) -> pathlib.Path:
    path = where / rev.replace("/", "_")
    subprocess.run(["git", "worktree", "add", "--detach", "-q", str(path), rev], cwd=ROOT,
                   check=True)
    return path


def _run(tree: pathlib.Path, what: str) -> dict:
    cfg = str(ROOT / "configs" / "c172.toml")
    out = subprocess.run([sys.executable, "-c", _WORKER, str(tree), what, cfg],
                         capture_output=True, text=True, timeout=1800,
                         env={**__import__("os").environ, "FLIGHTJAX_NO_CACHE": "1",
                              "JAX_PLATFORMS": "cpu"})
    if out.returncode:
        raise RuntimeError(f"{tree.name} {what}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("old")
    p.add_argument("new", nargs="?", default="HEAD")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--only", nargs="*", default=None, help="a subset of " + ", ".join(MEASUREMENTS))
    p.add_argument("--out", default=None, help="also write the results as JSON")
    args = p.parse_args(argv)
    which = args.only or MEASUREMENTS
    with tempfile.TemporaryDirectory() as tmp:
        trees = {rev: _worktree(rev, pathlib.Path(tmp)) for rev in (args.old, args.new)}
        try:
            res = {rev: {w: [] for w in which} for rev in trees}
            for _ in range(args.repeats):
                for w in which:
                    for rev, tree in trees.items():  # alternate the revisions
                        res[rev][w].append(_run(tree, w))
                        print(f"{rev:>12s} {w:10s} {res[rev][w][-1]}", file=sys.stderr,
                              flush=True)
        finally:
            for tree in trees.values():
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
    rows = []
    for w in which:
        o, n = res[args.old][w], res[args.new][w]
        higher_better = o[0]["unit"] != "s"
        pick = max if higher_better else min
        bo, bn = pick(x["value"] for x in o), pick(x["value"] for x in n)
        ratio = bn / bo
        speedup = ratio if higher_better else 1 / ratio
        extra = ""
        if w == "gradient":
            extra = (f"; gradient/forward {min(x['ratio_to_forward'] for x in o):.2f} -> "
                     f"{min(x['ratio_to_forward'] for x in n):.2f}")
        if w == "fit":
            extra = (f"; first fit {min(x['first'] for x in o):.2f} s -> "
                     f"{min(x['first'] for x in n):.2f} s")
        rows.append((w, bo, bn, o[0]["unit"], speedup, extra))
    print(f"{'measurement':12s} {args.old:>14s} {args.new:>14s}  unit"
          "              speed-up (new vs old)")
    for w, bo, bn, unit, speedup, extra in rows:
        print(f"{w:12s} {bo:14.4g} {bn:14.4g}  {unit:16s}  x{speedup:.2f}{extra}")
    if args.out:
        pathlib.Path(args.out).write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
