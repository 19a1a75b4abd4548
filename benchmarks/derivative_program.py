"""simulate's derivative program: its custom JVP rule (the looped rollout) against
differentiating the unrolled rollout directly, side by side in one process.

Both compute ``jax.grad`` of the mean final altitude of a batch of C172-like aircraft
(``jax.vmap`` of one-aircraft rollouts, float32, dt = 1/120 s) with respect to a scale of
every surface's ``c0``. Printed: each program's first call (trace, lower, compile, run),
its best run time over alternating repeats, and the ratios.

    python benchmarks/derivative_program.py [--batch 64] [--steps 1024] [--repeats 5]
"""

from __future__ import annotations

import argparse
import pathlib
import time

import equinox as eqx
import jax
import jax.numpy as jnp

import flightjax as fj
from flightjax._rollout import simulate as sim

ROOT = pathlib.Path(__file__).resolve().parents[1]
DT = 1.0 / 120.0


def gradients(batch: int, n_steps: int):
    """``{name: jitted grad}`` for the rule and for the unrolled rollout, and their input."""
    ac = fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    r = fj.trim(ac, 55.0, 1000.0)
    s0 = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), r.state)
    dt, ctrl, wind = sim.rollout_inputs(ac, r.state, DT, n_steps, r.controls, None)
    one = jnp.ones((), r.state.v_w.dtype)

    def make(with_rule: bool):
        def loss(k):
            a = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * k)

            def rollout(s):
                if with_rule:  # what fj.simulate runs
                    return sim._rollout_unrolled(a, s, dt, ctrl, wind, one, None, n_steps)
                return sim._rollout_one(a, s, dt, ctrl, wind, one, n_steps, None, True)

            return jnp.mean(jax.vmap(rollout)(s0).p_w[:, -1, 2])
        return jax.jit(jax.grad(loss))

    k = jnp.ones(ac.surfaces.c0.shape, r.state.v_w.dtype)
    return {"rule (looped stages)": make(True), "unrolled stages": make(False)}, k


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=1024)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    fns, k = gradients(args.batch, args.steps)
    first, best = {}, {}
    for name, f in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(f(k))
        first[name] = time.perf_counter() - t0
        best[name] = float("inf")
    a, b = (jax.device_get(f(k)) for f in fns.values())
    for _ in range(args.repeats):  # alternating: the machine's drift hits both
        for name, f in fns.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(k))
            best[name] = min(best[name], time.perf_counter() - t0)
    print(f"grad of a {args.steps}-step loss, batch {args.batch} (vmap of simulate), "
          f"{jax.devices()[0].platform}, float32")
    for name in fns:
        print(f"  {name:22s} first call {first[name]:7.1f} s   run {best[name]:.3f} s")
    rule, plain = fns
    print(f"  first call: unrolled / rule = {first[plain] / first[rule]:.2f}; "
          f"run: unrolled / rule = {best[plain] / best[rule]:.2f}; "
          f"max |difference| / max |grad| = "
          f"{float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b))):.1e}")


if __name__ == "__main__":
    main()
