"""fj.COMPILER_OPTIONS against a strict IEEE compile, side by side in one run.

    python benchmarks/compiler_options.py [--repeats 5]

The same programs compiled twice, with ``flightjax.COMPILER_OPTIONS`` (XLA:CPU fast math
with NaNs, infinities, division and functions honoured; flightjax/_compile.py) and with
none, on the bundled C172-like config trimmed at 55 m/s and 1000 m, float32, dt = 1/120 s,
each a ``jax.jit`` that closes over the aircraft (the use the options are for): one
aircraft's rollout (``fj.simulate``), a batch of 4096 (``fj.simulate_batch``), a trim,
the gradient of a 64-aircraft 1000-step loss; and one aircraft's rollout with the
aircraft as an argument of the program (as flightjax's own entry points take it).
Prints each one's best run time, its compile time, the ratio, and the largest difference
of the results (rounding). Run times alternate between the two compiles so that the
machine's drift hits both alike.
"""

from __future__ import annotations

import argparse
import pathlib
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import flightjax as fj
from flightjax._analysis.trim import trim_solve

ROOT = pathlib.Path(__file__).resolve().parents[1]
DT = 1 / 120


def _cases(ac, r):
    B = 4096
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), r.state)

    def one(s):
        return fj.simulate(ac, s, DT, 2000, controls=r.controls).p_w

    def batch(s):
        return fj.simulate_batch(ac, s, DT, 240, controls=r.controls).p_w

    def trim(a):
        return trim_solve(a, 50.0, 1500.0).state.v_w

    def grad(scale):
        def loss(scale):
            def final(s):
                a = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * s)
                return fj.simulate(a, r.state, DT, 1000, controls=r.controls).p_w[-1, 2]
            return jnp.sum(jax.vmap(final)(scale))
        return jax.grad(loss)(scale)

    def one_arg(a, s):
        return fj.simulate(a, s, DT, 2000, controls=r.controls).p_w

    return [("one aircraft, 2000 steps", one, (r.state,), 2000, "steps/s"),
            ("one aircraft, aircraft as an argument", one_arg, (ac, r.state), 2000,
             "steps/s"),
            ("batch 4096, 240 steps", batch, (states,), B * 240, "aircraft-steps/s"),
            ("trim", trim, (ac,), None, "ms"),
            ("gradient, 64 x 1000 steps", grad, (jnp.ones(64),), None, "ms")]


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args(argv)
    ac = fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    r = fj.trim(ac, 55.0, 1000.0)
    print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}, float32; "
          f"options: {fj.COMPILER_OPTIONS or 'none (FLIGHTJAX_STRICT_IEEE)'}")
    print("| program | strict: run | options: run | speed-up | strict: compile s | "
          "options: compile s | largest difference |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, fn, xs, work, unit in _cases(ac, r):
        compiled, ctime = {}, {}
        for key, opts in (("strict", {}), ("options", dict(fj.COMPILER_OPTIONS))):
            t = time.perf_counter()
            compiled[key] = jax.jit(fn, compiler_options=opts).lower(*xs).compile()
            ctime[key] = time.perf_counter() - t
        out = {k: jax.block_until_ready(c(*xs)) for k, c in compiled.items()}
        best = {k: np.inf for k in compiled}
        for _ in range(args.repeats):
            for k, c in compiled.items():
                t = time.perf_counter()
                jax.block_until_ready(c(*xs))
                best[k] = min(best[k], time.perf_counter() - t)
        diff = max(float(np.max(np.abs(np.asarray(a) - np.asarray(b))))
                   for a, b in zip(jax.tree.leaves(out["strict"]),
                                   jax.tree.leaves(out["options"]), strict=True))
        if work:
            fmt = {k: f"{work / v:.3g} {unit}" for k, v in best.items()}
        else:
            fmt = {k: f"{v * 1e3:.3g} {unit}" for k, v in best.items()}
        print(f"| {name} | {fmt['strict']} | {fmt['options']} | "
              f"{best['strict'] / best['options']:.2f}x | {ctime['strict']:.1f} | "
              f"{ctime['options']:.1f} | {diff:.2g} |", flush=True)


if __name__ == "__main__":
    main()
