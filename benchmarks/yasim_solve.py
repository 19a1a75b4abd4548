"""YASim's solver: flightjax's time per aircraft (after compiling), a vmapped batch of 256
variants of one aircraft, and FlightGear's own `yasim FILE -test` on the same machine, side
by side in one run (docs/performance.md, "YASim's solver").

    python benchmarks/yasim_solve.py [--tool PATH] [--names dhc2__dhc2W ...] [--batch 256]

The corpus is the folder shared/yasim beside the clone (FLIGHTJAX_YASIM_CORPUS overrides
it). The tool's `-test` also prints its tables (-g at 5000 m, the mass table): its time is
an upper bound of its solve; its solve alone is also timed with `-m`, which runs the
solver and prints only the mass table. float64, one CPU process.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import subprocess
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

import flightjax.yasim as fy  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
CORPUS = pathlib.Path(os.environ.get("FLIGHTJAX_YASIM_CORPUS", ROOT.parent / "shared" / "yasim"))
DEFAULT = ("dhc2__dhc2W", "Citation-Bravo__fdm-y", "pa28-161__pa28-161")


def _median(f, n):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tool", default=os.path.expanduser("~/.cache/yasim-tool/usr/games/yasim"))
    p.add_argument("--names", nargs="*", default=list(DEFAULT))
    p.add_argument("--batch", type=int, default=256)
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    have_tool = os.access(a.tool, os.X_OK)
    print(f"# {time.strftime('%Y-%m-%d')}, {os.cpu_count()} cores, jax {jax.__version__}, "
          f"float64; tool: {a.tool if have_tool else 'not found'}")
    print(f"{'aircraft':30s} {'compile s':>9s} {'solve ms':>9s} {'LM it':>5s} "
          f"{'batch ' + str(a.batch) + ' ms':>12s} {'ms/variant':>10s} {'tool -m ms':>10s} "
          f"{'tool -test ms':>13s} {'tool/solve':>10s}")
    for name in a.names:
        path = CORPUS / "aircraft" / f"{name}.xml"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            model = fy.parse(path)
        t0 = time.perf_counter()
        res = fy.solve(model)
        jax.block_until_ready(res.residuals)
        compile_s = time.perf_counter() - t0
        solve_s = _median(lambda: jax.block_until_ready(fy.solve(model).residuals), a.repeats)
        n0 = jax.tree.map(jnp.asarray, model.numbers)
        scale = jnp.linspace(0.9, 1.1, a.batch)

        def variant(s, n0=n0, model=model):
            import dataclasses

            n = dataclasses.replace(n0, cruise={**n0.cruise, "speed": n0.cruise["speed"] * s})
            return fy.solve(model, n).solution.drag

        batched = jax.jit(jax.vmap(variant))
        jax.block_until_ready(batched(scale))
        batch_s = _median(lambda: jax.block_until_ready(batched(scale)), max(2, a.repeats // 2))
        tool_m = tool_test = float("nan")
        if have_tool:
            def tool(mode, path=path):
                subprocess.run([a.tool, str(path), mode], capture_output=True, check=False)
            tool_m = _median(lambda: tool("-m"), a.repeats)
            tool_test = _median(lambda: tool("-test"), a.repeats)
        print(f"{name:30s} {compile_s:9.1f} {1e3 * solve_s:9.1f} {int(res.iterations):5d} "
              f"{1e3 * batch_s:12.1f} {1e3 * batch_s / a.batch:10.2f} {1e3 * tool_m:10.1f} "
              f"{1e3 * tool_test:13.1f} {tool_m / solve_s:10.1f}", flush=True)


if __name__ == "__main__":
    main()
