"""flightjax speed and scale, measured side by side in one run.

    python benchmarks/run.py                 # ~8 min on 2 cores; writes its part of
                                             # docs/performance.md (between markers)
    python benchmarks/run.py --quick         # ~4 min, smaller sizes (a smoke run)

Every section runs in its own fresh interpreter (so that the device count can differ and
the peak memory of one does not spill into the next); the parent collects the JSON each
prints and writes the table, the plot (docs/performance.png) and the targets of issues 19
and 7 (`--from-json FILE` re-writes the report of a run saved with `--json FILE`).

Measured, all float32 on the bundled C172-like config trimmed at 55 m/s, 1000 m, dt = 1/120 s:

- forward rollouts with :func:`flightjax.simulate_batch` (the lanes-last kernel) at batch
  1 ... 16384, and the reference path ``jax.vmap(flightjax.simulate)`` next to it;
- JSBSim ``c172x`` (output off, same dt) stepped alone and 16 instances round-robin;
- the gradient of an output-error loss over a 1024-step rollout (time ratio to the forward
  pass; XLA's temporary-buffer size of the compiled gradient against the horizon, with and
  without segment-wise rematerialisation);
- a stall sweep (surface evaluations per second);
- XLA's FLOP count per aircraft-step and the fraction of the machine's peak it reaches;
- one device against two XLA host devices at batch 8192;
- a `jax.profiler` trace of the rollout (batch 1 and 4096) and of the loss gradient, on
  one device: kernels per step and kernel time by the physics code they came from;
- a fit on one device against its segments split over the host devices;
- the CLI's compile time, first run against a second run with the compilation cache.

Sections run with the library's defaults (one CPU device per core) unless they say
otherwise.

Times are the best of several repeats (the machines are noisy); compile times are the sums
of JAX's own compile-duration events (trace + lowering + XLA compile).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import pathlib
import platform
import re
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "c172.toml"
DT = 1 / 120

# --------------------------------------------------------------------------- worker side


def _compile_timer():
    """A listener summing JAX's compile-duration events; returns a callable reading it."""
    import jax

    total = {"s": 0.0}
    names = ("/jax/core/compile/jaxpr_trace_duration",
             "/jax/core/compile/jaxpr_to_mlir_module_duration",
             "/jax/core/compile/backend_compile_duration")

    def listen(event, duration, **_):
        if event in names:
            total["s"] += duration

    jax.monitoring.register_event_duration_secs_listener(listen)

    def read_and_reset():
        s = total["s"]
        total["s"] = 0.0
        return s

    return read_and_reset


def _best(fn, min_total=1.0, min_reps=3, max_reps=20):
    """Best wall time of repeated calls of `fn` (already compiled), in seconds."""
    times = []
    t_all = time.perf_counter()
    while len(times) < min_reps or (time.perf_counter() - t_all < min_total
                                    and len(times) < max_reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def _setup(batch):
    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import flightjax as fj

    ac = fj.load_aircraft(CONFIG).aircraft
    tr = fj.trim(ac, 55.0, 1000.0)
    s0 = jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), tr.state)
    # spread the batch a little (different sink rates), so no two lanes are identical
    dz = jnp.linspace(-1.0, 1.0, batch, dtype=s0.v_w.dtype)
    s0 = eqx.tree_at(lambda s: s.v_w, s0, s0.v_w.at[:, 2].add(dz))
    return ac, tr, s0


def work_forward(batches, aircraft_steps, reference_max_batch):
    """Throughput of simulate_batch and vmap(simulate) over batch sizes."""
    import jax

    import flightjax as fj

    read_compile = _compile_timer()
    rows = []
    for B in batches:
        n_steps = max(120, min(6000, int(aircraft_steps / B) // 10 * 10))
        ac, tr, s0 = _setup(B)
        row = {"batch": B, "n_steps": n_steps,
               "devices": fj._rollout.devices.batch_mesh(None, B).devices.size}

        def fast():
            return jax.block_until_ready(
                fj.simulate_batch(ac, s0, DT, n_steps, tr.controls, save_every=10))

        read_compile()
        t = time.perf_counter()
        fast()
        row["first_call_s"] = time.perf_counter() - t
        row["compile_s"] = read_compile()
        row["fast_s"] = _best(fast)
        row["fast_steps_per_s"] = B * n_steps / row["fast_s"]
        if B <= reference_max_batch:
            ref_steps = max(120, n_steps // 4 // 10 * 10)
            if B == 1:  # one aircraft: simulate itself (its own program), no vmap
                def sim(s):
                    return fj.simulate(ac, jax.tree.map(lambda x: x[0], s), DT, ref_steps,
                                       tr.controls)
            else:
                sim = jax.jit(jax.vmap(lambda s: fj.simulate(ac, s, DT, ref_steps,
                                                             tr.controls)))
            jax.block_until_ready(sim(s0))
            read_compile()
            row["ref_s"] = _best(lambda: jax.block_until_ready(sim(s0)))
            row["ref_steps_per_s"] = B * ref_steps / row["ref_s"]
        rows.append(row)
        print(f"  batch {B:6d}: {row['fast_steps_per_s']:.3e} aircraft-steps/s "
              f"(reference {row.get('ref_steps_per_s', float('nan')):.3e}), compile "
              f"{row['compile_s']:.2f} s", file=sys.stderr, flush=True)
    return {"rows": rows, "devices": len(jax.devices())}


def work_one_aircraft(n_steps, rounds, jsbsim_steps):
    """One aircraft as a user runs it, side by side with JSBSim in this interpreter:
    ``flightjax.simulate`` (its own compiled program, the aircraft an argument, every state
    recorded; per call, so its Python overhead counts), ``simulate_batch`` of a batch of 1
    (every 10th state), and a 10-step ``simulate`` call (a call's own cost); JSBSim c172x
    stepped alone. Each of `rounds` rounds times JSBSim (`jsbsim_steps` steps, the better
    of two runs) and then each call (its best over half a second), and takes each call's
    ratio to that round's JSBSim: the machine's speed drifts over seconds, so a ratio of
    two figures measured moments apart is what compares; the median of the rounds'
    ratios is reported, with their range."""
    import importlib.util

    import jax

    import flightjax as fj
    from flightjax import jsbsim

    ac, tr, s0 = _setup(1)
    state = jax.tree.map(lambda x: x[0], s0)

    def run(n):
        return lambda: jax.block_until_ready(fj.simulate(ac, state, DT, n, tr.controls).p_w)

    def batch1():
        return jax.block_until_ready(
            fj.simulate_batch(ac, s0, DT, n_steps, tr.controls, save_every=10).p_w)

    calls = {"simulate": run(n_steps), "batch1": batch1}
    short = run(10)
    for fn in (*calls.values(), short):
        fn()
    have_jsbsim = importlib.util.find_spec("jsbsim") is not None
    rates = {k: [] for k in calls}
    ratios = {k: [] for k in calls}
    jsb, short_s = [], float("inf")
    for _round in range(rounds):
        if have_jsbsim:
            jsb.append(max(jsbsim.steps_per_second("c172x", n_steps=jsbsim_steps,
                                                   dt=DT)["single_steps_per_s"]
                           for _ in range(2)))
        for k, fn in calls.items():
            rates[k].append(n_steps / _best(fn, min_total=0.5))
            if have_jsbsim:
                ratios[k].append(rates[k][-1] / jsb[-1])
        short_s = min(short_s, _best(short, min_total=0.2))
    return {"n_steps": n_steps, "rounds": rounds, "rates": rates, "ratios": ratios,
            "jsbsim_steps_per_s": jsb if have_jsbsim else None,
            "simulate_steps_per_s": max(rates["simulate"]),
            "batch1_steps_per_s": max(rates["batch1"]), "short_call_s": short_s}


def work_devices(batch, n_steps):
    """simulate_batch throughput on however many devices this process has."""
    import jax

    import flightjax as fj

    ac, tr, s0 = _setup(batch)

    def fast():
        return jax.block_until_ready(
            fj.simulate_batch(ac, s0, DT, n_steps, tr.controls, save_every=10))

    fast()
    t = _best(fast)
    return {"devices": len(jax.devices()), "batch": batch, "n_steps": n_steps, "s": t,
            "steps_per_s": batch * n_steps / t}


def work_split_threshold(batches, aircraft_steps):
    """Small batches on one device against split over all of them (one interpreter): the
    measurement behind ``MIN_AIRCRAFT_PER_DEVICE``."""
    import jax

    import flightjax as fj

    n_dev = len(jax.devices())
    rows = []
    for B in batches:
        ac, tr, s0 = _setup(B)
        n_steps = max(120, int(aircraft_steps / B) // 10 * 10)
        row = {"batch": B, "n_steps": n_steps}
        for d in (1, n_dev):
            def run(d=d):
                return jax.block_until_ready(fj.simulate_batch(
                    ac, s0, DT, n_steps, tr.controls, save_every=10, devices=d))

            run()
            row[f"steps_per_s_{d}"] = B * n_steps / _best(run)
        rows.append(row)
    return {"devices": n_dev, "rows": rows,
            "min_aircraft_per_device": fj._rollout.devices.MIN_AIRCRAFT_PER_DEVICE}


def _profile_one(run, dump_dir, n_steps):
    """Profile of one compiled call `run()` (which blocks until done), traced once after
    its compile and its untraced best time: kernels per step, the time inside kernels
    (the union of their intervals: kernels may run concurrently) and the span from the
    first kernel to the last, kernel time by physics source and by kind."""
    import collections
    import shutil

    import jax

    run()
    wall = _best(run)
    hlo = _hlo_sources(dump_dir)
    shutil.rmtree(dump_dir, ignore_errors=True)
    with tempfile.TemporaryDirectory() as tmp:
        with jax.profiler.trace(tmp, create_perfetto_trace=True):
            run()
        events = _thunk_events(tmp, set(hlo))
    leaf = [(n, ts, d) for n, ts, d in events if hlo[n][0] not in _CONTROL]
    span = (max(ts + d for _, ts, d in leaf) - min(ts for _, ts, _ in leaf)) * 1e-6
    by_src, by_kind = collections.Counter(), collections.Counter()
    for n, _, d in leaf:
        by_src[hlo[n][1]] += d * 1e-6
        by_kind[_kernel_kind(n, hlo[n][0])] += d * 1e-6
    return {"n_steps": n_steps, "wall_s": wall, "kernels_per_step": len(leaf) / n_steps,
            "kernel_s": _covered(leaf) * 1e-6, "loop_span_s": span,
            "top_sources": [[k, t] for k, t in by_src.most_common(8)],
            "top_kinds": [[k, t] for k, t in by_kind.most_common(6)]}


def _kernel_kind(name, opcode):
    """A kernel's kind: XLA names a fusion after its ops (``select_divide_fusion.3``)."""
    return re.sub(r"\.\d+$", "", name) if opcode == "fusion" else opcode


def work_profile_gradient(batch, n_steps, save_every, dump_dir):
    """The gradient's profile next to its forward pass (one device): the loss of
    :func:`work_gradient`, compiled without and with `jax.value_and_grad`."""
    import shutil

    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import flightjax as fj

    ac, tr, s0 = _setup(batch)
    ref = fj.simulate_batch(ac, s0, DT, n_steps, tr.controls, save_every=save_every)
    target = jax.tree.map(lambda x: x + 0.01, (ref.p_w, ref.v_w, ref.omega_b))

    def loss(scale):
        a = eqx.tree_at(lambda a: (a.surfaces.c0, a.surfaces.cz), ac,
                        (ac.surfaces.c0 * scale[0], ac.surfaces.cz * scale[1]))
        traj = fj.simulate_batch(a, s0, DT, n_steps, tr.controls, save_every=save_every)
        r = (traj.p_w - target[0], traj.v_w - target[1], traj.omega_b - target[2])
        return sum(jnp.mean(x**2) for x in r)

    x0 = jnp.ones(2, s0.v_w.dtype)
    out = {"batch": batch, "n_steps": n_steps}
    for name, fn in (("forward", jax.jit(loss)), ("gradient", jax.jit(jax.value_and_grad(loss)))):
        shutil.rmtree(dump_dir, ignore_errors=True)
        compiled = fn.lower(x0).compile()
        out[name] = _profile_one(lambda c=compiled: jax.block_until_ready(c(x0)), dump_dir,
                                 n_steps)
    print(f"  gradient profile: {out['gradient']['kernels_per_step']:.0f} kernels/step vs "
          f"{out['forward']['kernels_per_step']:.0f} forward, wall ratio "
          f"{out['gradient']['wall_s'] / out['forward']['wall_s']:.1f}", file=sys.stderr,
          flush=True)
    return out


def work_fit_devices(seconds, steps):
    """An output-error fit (float64) of a synthetic `seconds` flight on one device and
    split over all devices of this process: wall time of a first and a second call, and
    the compile time in each."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import flightjax as fj
    from flightjax import manoeuvres as mn
    from flightjax._identification.fit import make_problem
    from flightjax._identification.twin import synthetic_flight

    read_compile = _compile_timer()
    ac = fj.load_aircraft(CONFIG).aircraft
    tr = fj.trim(ac, 55.0, 1000.0)
    data = synthetic_flight(ac, tr.state, tr.controls,
                            mn.input_3211("elevator", 0.1, 1.0, 0.7), seconds, 0.02,
                            key=jax.random.PRNGKey(3))
    sel = ["wing*.c0", "wing*.cz", "htail*.c0"]
    out = {"seconds": seconds, "steps": steps, "devices": len(jax.devices()),
           "segments": make_problem(ac, data, sel).n_segments}
    for label, dev in (("one", None), ("all", len(jax.devices()))):
        for call in ("first", "second"):
            read_compile()
            t = time.perf_counter()
            fj.fit(ac, data, sel, steps=steps, devices=dev)
            out[f"{label}_{call}_s"] = time.perf_counter() - t
            out[f"{label}_{call}_compile_s"] = read_compile()
    return out


def _flops_of(fn, *args):
    import jax

    compiled = jax.jit(fn).lower(*args).compile()
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list | tuple) else cost
    return float(cost.get("flops", float("nan"))), float(cost.get("transcendentals", 0.0))


def work_flops(batch):
    """XLA's FLOP count per aircraft-step and a float32 matmul as the reachable peak.

    XLA's cost analysis counts a loop body once whatever its trip count, and
    :func:`flightjax.simulate_batch` runs loops over chunks, steps and RK4 stages, so the
    count is taken of a loop-free program: one RK4 step of `batch` lanes built from the
    same kernel functions (:mod:`flightjax.batched`), with the four stages unrolled."""
    import jax
    import jax.numpy as jnp

    from flightjax._physics import derivative as bk
    from flightjax._rollout.integrator import rk4_step

    ac, tr, s0 = _setup(batch)
    c = tr.controls
    y = jax.tree.map(lambda x: jnp.moveaxis(x, 0, -1), s0)   # lanes last: (k, B)
    dtype = y.v_w.dtype

    def one_step(y, one):
        prep = bk.prepare(ac, 1, False, one)
        inputs = bk.frames(prep, jax.tree.map(lambda v: jnp.asarray(v, dtype), c.channels()))

        def f(y):
            return bk.derivative(prep, y, inputs, jnp.zeros(3, dtype))

        return bk.renormalize(rk4_step(f, y, jnp.asarray(DT, dtype)))

    one = jnp.ones((), dtype)
    flops, trans = _flops_of(one_step, y, one)
    out = {"flops_per_aircraft_step": flops / batch,
           "transcendentals_per_aircraft_step": trans / batch}
    # the same count for twice the lanes: per-lane work, not a fixed overhead
    y2 = jax.tree.map(lambda x: jnp.concatenate([x, x], axis=-1), y)
    out["flops_per_aircraft_step_2x"] = _flops_of(one_step, y2, one)[0] / (2 * batch)
    n = 4096
    a = jnp.ones((n, n), jnp.float32)
    mm = jax.jit(lambda a: a @ a)
    jax.block_until_ready(mm(a))
    t = _best(lambda: jax.block_until_ready(mm(a)))
    out["matmul_gflops"] = 2 * n**3 / t / 1e9
    out["batch"] = batch
    out["n_surfaces"] = ac.n_surfaces
    return out


def work_gradient(batch, horizons, ratio_horizon, save_every, big_batch=None):
    """Output-error loss gradient: time ratio to the forward pass and XLA's temporary
    memory of the compiled programs against the horizon. The loss compares every
    `save_every`-th state (measurements at 120/`save_every` Hz), so that the trajectory
    the loss reads, and its cotangent, do not hide what the rematerialisation saves."""
    import math

    import equinox as eqx
    import jax
    import jax.numpy as jnp

    import flightjax as fj

    read_compile = _compile_timer()
    ac, tr, s0 = _setup(batch)
    out = {"batch": batch, "rows": [], "save_every": save_every}

    def make(n_steps, K, target):
        def loss(scale):
            a = eqx.tree_at(lambda a: (a.surfaces.c0, a.surfaces.cz), ac,
                            (ac.surfaces.c0 * scale[0], ac.surfaces.cz * scale[1]))
            traj = fj.simulate_batch(a, s0, DT, n_steps, tr.controls, save_every=save_every,
                                     checkpoint_every=K)
            r = (traj.p_w - target[0], traj.v_w - target[1], traj.omega_b - target[2])
            return sum(jnp.mean(x**2) for x in r)

        return loss

    x0 = jnp.ones(2, s0.v_w.dtype)
    for n_steps in horizons:
        ref = fj.simulate_batch(ac, s0, DT, n_steps, tr.controls, save_every=save_every)
        target = jax.tree.map(lambda x: x + 0.01, (ref.p_w, ref.v_w, ref.omega_b))
        K_sqrt = 2 ** round(math.log2(math.sqrt(n_steps)))
        for K in (None, K_sqrt):
            loss = make(n_steps, K, target)
            # each program compiled once: timed, then run and asked for its memory
            read_compile()
            fwd = jax.jit(loss).lower(x0).compile()
            c_fwd = read_compile()
            grad = jax.jit(jax.value_and_grad(loss)).lower(x0).compile()
            c_grad = read_compile()
            mem_f, mem_g = fwd.memory_analysis(), grad.memory_analysis()
            row = {"n_steps": n_steps, "checkpoint_every": K,
                   "fwd_compile_s": c_fwd, "grad_compile_s": c_grad,
                   "fwd_temp_bytes": int(mem_f.temp_size_in_bytes),
                   "grad_temp_bytes": int(mem_g.temp_size_in_bytes)}
            if n_steps == ratio_horizon:
                row["fwd_s"] = _best(lambda: jax.block_until_ready(fwd(x0)))
                row["grad_s"] = _best(lambda: jax.block_until_ready(grad(x0)))
                row["ratio"] = row["grad_s"] / row["fwd_s"]
            g = grad(x0)[1]
            row["grad_finite"] = bool(jnp.all(jnp.isfinite(g)))
            out["rows"].append(row)
            print(f"  gradient n={n_steps} K={K}: temp {row['grad_temp_bytes'] / 1e6:.1f} MB"
                  + (f", ratio {row['ratio']:.2f}" if "ratio" in row else ""),
                  file=sys.stderr, flush=True)
    # the rollout's own memory: a loss on the last state only (the output-error loss above
    # also keeps the trajectory it reads, n / save_every states, linear in the horizon)
    out["last_rows"] = []
    for n_steps in horizons:
        K_sqrt = 2 ** round(math.log2(math.sqrt(n_steps)))
        for K in (None, K_sqrt):
            def last(scale, n_steps=n_steps, K=K):
                a = eqx.tree_at(lambda a: (a.surfaces.c0, a.surfaces.cz), ac,
                                (ac.surfaces.c0 * scale[0], ac.surfaces.cz * scale[1]))
                traj = fj.simulate_batch(a, s0, DT, n_steps, tr.controls, save_every=n_steps,
                                         checkpoint_every=K)
                return jnp.mean(traj.p_w[:, -1] ** 2) + jnp.mean(traj.v_w[:, -1] ** 2)

            grad = jax.jit(jax.value_and_grad(last)).lower(x0).compile()
            out["last_rows"].append({"n_steps": n_steps, "checkpoint_every": K,
                                     "grad_temp_bytes": int(
                                         grad.memory_analysis().temp_size_in_bytes)})
    # the same ratio for a larger batch (no remat): does the ratio come from launch overhead?
    if big_batch:
        ac, tr, s0 = _setup(big_batch)
        ref = fj.simulate_batch(ac, s0, DT, ratio_horizon, tr.controls, save_every=save_every)
        target = jax.tree.map(lambda x: x + 0.01, (ref.p_w, ref.v_w, ref.omega_b))
        loss = make(ratio_horizon, None, target)
        x0 = jnp.ones(2, s0.v_w.dtype)
        fwd = jax.jit(loss).lower(x0).compile()
        grad = jax.jit(jax.value_and_grad(loss)).lower(x0).compile()
        t_f = _best(lambda: jax.block_until_ready(fwd(x0)), min_reps=2)
        t_g = _best(lambda: jax.block_until_ready(grad(x0)), min_reps=2)
        out["big_batch"] = {"batch": big_batch, "n_steps": ratio_horizon, "fwd_s": t_f,
                            "grad_s": t_g, "ratio": t_g / t_f}
        print(f"  gradient batch {big_batch}: ratio {t_g / t_f:.2f}", file=sys.stderr,
              flush=True)
    return out


def work_sweep(n_configs, n_alpha):
    """One compiled polar of `n_configs` coefficient sets of the aircraft's surfaces."""
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np

    import flightjax as fj

    ac = fj.load_aircraft(CONFIG).aircraft
    s = ac.surfaces
    rng = np.random.default_rng(0)
    scale = jnp.asarray(rng.uniform(0.5, 1.5, (n_configs, 1)), s.cz.dtype)
    # a family of stall peaks (every surface's, scaled by one factor per set)
    batch = jax.vmap(lambda k: eqx.tree_at(lambda t: t.stall_peak, s, s.stall_peak * k)
                     )(scale)
    alpha = jnp.linspace(-np.pi, np.pi, n_alpha, dtype=s.cz.dtype)
    f = jax.jit(lambda b: fj.polar(b, alpha, batch_ndim=1))
    jax.block_until_ready(f(batch))
    t = _best(lambda: jax.block_until_ready(f(batch)))
    evals = n_configs * ac.n_surfaces * n_alpha
    out = {"n_configs": n_configs, "n_surfaces": ac.n_surfaces, "n_alpha": n_alpha,
           "s": t, "surface_evals_per_s": evals / t, "devices": len(jax.devices()),
           "split": []}
    # polar_batch on one device and split over all of them, for a small and a large set
    for n in (n_configs, 16 * n_configs):
        b = jax.tree.map(lambda x: jnp.concatenate([x] * (n // n_configs)), batch)
        row = {"n_configs": n}
        for d in (1, len(jax.devices())):
            def run(d=d):
                return jax.block_until_ready(fj.polar_batch(b, alpha, devices=d).CL)

            run()
            row[f"s_{d}"] = _best(run)
        out["split"].append(row)
    return out


def work_jsbsim(n_steps, n_instances):
    from flightjax import jsbsim

    try:
        import jsbsim as _  # noqa: F401
    except ImportError:
        return {"available": False}
    r = jsbsim.steps_per_second("c172x", n_steps=n_steps, n_instances=n_instances, dt=DT)
    r["available"] = True
    return r


_HLO_LINE = re.compile(r"^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=\s*(.*)$")
_TABLE_ROW = re.compile(r"^(\d+)\s+(.*)$")
_CONTROL = ("while", "call", "conditional")


def _hlo_sources(dump_dir):
    """``{instruction name: (opcode, "module.py:function")}`` for the largest optimised
    module XLA dumped (the rollout), read from its text dump: each instruction's
    ``stack_frame_id`` points into the module's tables of stack frames, file locations,
    file and function names; the innermost frame is the physics code that made the op."""
    files = sorted(pathlib.Path(dump_dir).glob("*after_optimizations.txt"),
                   key=lambda p: p.stat().st_size)
    tables = {"FileNames": {}, "FunctionNames": {}, "FileLocations": {}, "StackFrames": {}}
    table, instructions = None, {}
    for line in files[-1].read_text().splitlines():
        if line.strip() in tables:
            table = tables[line.strip()]
            continue
        row = _TABLE_ROW.match(line) if table is not None else None
        if row:
            table[int(row.group(1))] = row.group(2)
            continue
        table = None
        m = _HLO_LINE.match(line)
        if m:
            name, rhs = m.groups()
            op = re.search(r"\b([a-z][\w\-]*)\(", rhs)
            frame = re.search(r"stack_frame_id=(\d+)", rhs)
            instructions[name] = (op.group(1) if op else "?",
                                  int(frame.group(1)) if frame else None)

    def field(text, key):
        return int(re.search(key + r"=(\d+)", text).group(1))

    def where(frame_id):
        if frame_id is None or frame_id not in tables["StackFrames"]:
            return "?"
        loc = tables["FileLocations"][field(tables["StackFrames"][frame_id],
                                            "file_location_id")]
        path = tables["FileNames"][field(loc, "file_name_id")].strip('"')
        func = tables["FunctionNames"][field(loc, "function_name_id")].strip('"')
        return f"{pathlib.Path(path).name}:{func}"

    return {name: (op, where(frame)) for name, (op, frame) in instructions.items()}


def _thunk_events(trace_dir, names):
    """The XLA:CPU thunk executions in a perfetto trace written by :mod:`jax.profiler`:
    ``[(name, start_us, duration_us)]`` of the events named after HLO instructions."""
    import gzip

    path = next(pathlib.Path(trace_dir).rglob("perfetto_trace.json.gz"))
    data = json.loads(gzip.open(path).read())
    events = data["traceEvents"] if isinstance(data, dict) else data
    return [(e["name"], e["ts"], e.get("dur", 0.0)) for e in events
            if e.get("ph") == "X" and e.get("name") in names]


def _covered(events):
    """Length of the union of the intervals ``[ts, ts + dur)`` of `events` (microseconds)."""
    total, end = 0.0, -float("inf")
    for _, ts, d in sorted(events, key=lambda e: e[1]):
        if ts + d > end:
            total += ts + d - max(ts, end)
            end = ts + d
    return total


def work_profile(batches, n_steps, dump_dir):
    """A :mod:`jax.profiler` trace of one compiled ``simulate_batch`` call per batch size
    (:func:`_profile_one`): where the time goes, by XLA:CPU kernel and by the physics each
    kernel came from, and how much of the loop lies between kernels."""
    import shutil

    import jax

    import flightjax as fj

    rows = []
    for B in batches:
        shutil.rmtree(dump_dir, ignore_errors=True)
        ac, tr, s0 = _setup(B)
        steps = n_steps if B > 1 else n_steps * 20

        def run():
            return jax.block_until_ready(
                fj.simulate_batch(ac, s0, DT, steps, tr.controls, save_every=10))

        r = {"batch": B, "chunk": fj._rollout.batch.DEFAULT_CHUNK,
             **_profile_one(run, dump_dir, steps)}
        rows.append(r)
        print(f"  profile batch {B}: {r['kernels_per_step']:.0f} kernels/step, "
              f"{100 * r['kernel_s'] / r['loop_span_s']:.0f} % of the loop inside kernels",
              file=sys.stderr, flush=True)
    return {"rows": rows}


WORKERS = {"forward": work_forward, "devices": work_devices, "flops": work_flops,
           "one_aircraft": work_one_aircraft,
           "gradient": work_gradient, "sweep": work_sweep, "jsbsim": work_jsbsim,
           "profile": work_profile, "fit_devices": work_fit_devices,
           "profile_gradient": work_profile_gradient, "split_threshold": work_split_threshold}

# --------------------------------------------------------------------------- parent side


def _spawn(name, kwargs, *, devices=None, xla_flags=""):
    """Run one section in a fresh interpreter. `devices`: None for flightjax's default
    (one CPU device per core), else that many XLA host devices."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", FLIGHTJAX_NO_CACHE="1")
    env.pop("FLIGHTJAX_CPU_DEVICES", None)
    if devices is not None:
        xla_flags += f" --xla_force_host_platform_device_count={devices}"
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " " + xla_flags).strip()
    t = time.perf_counter()
    out = subprocess.run([sys.executable, __file__, "--worker", name, json.dumps(kwargs)],
                         capture_output=True, text=True, env=env, cwd=ROOT)
    sys.stderr.write(out.stderr[-4000:] if out.returncode else
                     "".join(l + "\n" for l in out.stderr.splitlines() if l.startswith("  ")))
    if out.returncode:
        raise SystemExit(f"benchmark section {name!r} failed (exit {out.returncode})")
    label = "default devices" if devices is None else f"{devices} device(s)"
    print(f"[{name} ({label}): {time.perf_counter() - t:.0f} s]", file=sys.stderr, flush=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _cli_compile(cache_dir, out_csv):
    """Summed XLA compile (or cache-load) time of one CLI simulate run, and its wall time."""
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_LOG_COMPILES="1")
    env.pop("FLIGHTJAX_NO_CACHE", None)
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "flightjax", "--cache-dir", str(cache_dir),
                          "simulate", str(CONFIG), "--seconds", "10", "--no-plot",
                          "--out", str(out_csv)], capture_output=True, text=True, env=env,
                         cwd=ROOT)
    wall = time.perf_counter() - t
    if out.returncode:
        raise SystemExit("CLI run failed:\n" + out.stderr[-3000:])
    times = [float(x) for x in
             re.findall(r"Finished XLA compilation of .* in ([0-9.e-]+) sec", out.stderr)]
    return {"compile_s": sum(times), "programs": len(times), "wall_s": wall}


def _plot(forward, two_dev, jsb, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = forward["rows"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=110)
    ax.loglog([r["batch"] for r in rows], [r["fast_steps_per_s"] for r in rows], "o-",
              label=f"simulate_batch (lanes-last kernel), default devices "
                    f"({forward['devices']})")
    ref = [r for r in rows if "ref_steps_per_s" in r]
    ax.loglog([r["batch"] for r in ref], [r["ref_steps_per_s"] for r in ref], "s--",
              label="jax.vmap(simulate) (reference kernel)")
    if two_dev:
        ax.loglog([two_dev["batch"]], [two_dev["steps_per_s"]], "D", ms=8,
                  label=f"simulate_batch, {two_dev['devices']} host devices")
    if jsb.get("available"):
        ax.axhline(jsb["single_steps_per_s"], color="k", lw=1, ls=":",
                   label="JSBSim c172x, one instance")
        ax.axhline(1e7, color="r", lw=1, ls="-.", label="target at batch 4096")
    ax.set_xlabel("batch size (aircraft)")
    ax.set_ylabel("aircraft-steps per second")
    ax.set_title("flightjax forward rollouts, C172-like, float32, RK4, 2 vCPU")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def _median(xs):
    xs = sorted(xs)
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def _floor2(x):
    """`x` to two decimals, rounded down (a ratio just below a target shows below it)."""
    return f"{math.floor(x * 100) / 100:.2f}"


def _fmt(x, p=3):
    return f"{x:.{p}g}" if isinstance(x, float) else str(x)


def _report(res):
    fw, jsb, fl, gr, sw, dev, cli = (res[k] for k in ("forward", "jsbsim", "flops",
                                                       "gradient", "sweep", "devices",
                                                       "cli"))
    by_b = {r["batch"]: r for r in fw["rows"]}
    single = jsb.get("single_steps_per_s", float("nan"))
    rr = jsb.get("round_robin_steps_per_s", float("nan"))
    # nominal peak: AVX-512, 2 FMA units per core, 16 float32 lanes, 2 FLOP per FMA
    ghz = res["machine"]["ghz"]
    nominal = res["machine"]["cpus"] * 2 * 16 * 2 * ghz
    b_fl = fl["batch"]
    achieved = fl["flops_per_aircraft_step"] * by_b[b_fl]["fast_steps_per_s"] / 1e9
    mem = {}
    for r in gr["rows"]:
        mem.setdefault(r["n_steps"], {})[r["checkpoint_every"]] = r
    last = {}  # the last-state loss's gradient memory: {n_steps: {K: bytes}}
    for r in gr.get("last_rows", []):
        last.setdefault(r["n_steps"], {})[r["checkpoint_every"]] = r["grad_temp_bytes"]
    one, two = dev
    speedup = two["steps_per_s"] / one["steps_per_s"]
    lines = []
    w = lines.append
    w(f"Measured {res['date']} with `python benchmarks/run.py"
      f"{' --quick' if res['quick'] else ''}` ({res['wall_s'] / 60:.1f} min) "
      f"on {res['machine']['cpus']} vCPU "
      f"({res['machine']['cpu']}, {ghz:.1f} GHz, AVX-512), no GPU; "
      f"Python {res['machine']['python']}, jax {res['machine']['jax']}, "
      f"jsbsim {jsb.get('jsbsim_version', 'absent')}. Everything below comes from that one "
      "run; the machine is shared and noisy, so compare ratios within the run rather than "
      "absolute figures across runs. Times are the best of repeated calls; every section "
      "runs in a fresh interpreter.")
    w("")
    w(f"Workload: the bundled C172-like config (`configs/c172.toml`: {fl['n_surfaces']} "
      "surfaces, one propeller with its engine), trimmed at 55 m/s and 1000 m, float32, RK4 at "
      "dt = 1/120 s, every 10th state recorded. JSBSim: `c172x`, output off, the same dt.")
    w("")
    w("![throughput against batch size](performance.png)")
    w("")
    w("## Forward rollouts")
    w("")
    w(f"`simulate_batch` with its defaults: one CPU device per core ({fw['devices']} here), "
      "a batch split over as many of them as keep `MIN_AIRCRAFT_PER_DEVICE` aircraft on "
      "each (column 'devices'). `jax.vmap(flightjax.simulate)` (the reference path, one "
      "device) next to it.")
    w("")
    w("| batch | steps | devices | simulate_batch, aircraft-steps/s | vmap(simulate), "
      "aircraft-steps/s | x JSBSim (1 instance) | compile, s |")
    w("|---:|---:|---:|---:|---:|---:|---:|")
    for r in fw["rows"]:
        w(f"| {r['batch']} | {r['n_steps']} | {r['devices']} | {r['fast_steps_per_s']:.3g} | "
          f"{_fmt(r.get('ref_steps_per_s', '-'))} | {r['fast_steps_per_s'] / single:.1f} | "
          f"{r['compile_s']:.2f} |")
    w("")
    w(f"JSBSim c172x: {single:.3g} steps/s one instance, {rr:.3g} steps/s with "
      f"{jsb.get('n_instances')} instances stepped round-robin (the way a Python loop drives a "
      "batch).")
    w("")
    oa = res.get("one_aircraft")
    if oa and oa.get("ratios"):
        js = oa["jsbsim_steps_per_s"]
        w(f"One aircraft, side by side with JSBSim c172x in one interpreter: {oa['rounds']} "
          "rounds, each timing JSBSim alone and then each call (its best over half a "
          "second); the ratio is each round's, the median of the rounds and their range "
          f"(JSBSim {min(js):.3g} to {max(js):.3g} steps/s over the rounds: the machine's "
          "speed drifts):")
        w("")
        w("| call | steps/s, best round | x JSBSim, median of rounds | range |")
        w("|---|---:|---:|---|")
        for k, label in (("simulate", f"`flightjax.simulate`, {oa['n_steps']} steps, every "
                                      "state recorded, per call"),
                         ("batch1", f"`simulate_batch`, a batch of 1, {oa['n_steps']} "
                                    "steps, every 10th state")):
            r = sorted(oa["ratios"][k])
            w(f"| {label} | {max(oa['rates'][k]):.3g} | {_floor2(_median(r))} | "
              f"{r[0]:.2f}-{r[-1]:.2f} |")
        w("")
        w(f"A call of `flightjax.simulate` with 10 steps takes {1e3 * oa['short_call_s']:.2f} "
          "ms: the call's own cost (input checks, the compiled program's dispatch and "
          "transfers) beside the steps.")
        w("")
    w(f"Two devices (`--xla_force_host_platform_device_count=2`, fresh interpreter each) at "
      f"batch {one['batch']}: {one['steps_per_s']:.3g} aircraft-steps/s on one device, "
      f"{two['steps_per_s']:.3g} on two: x{speedup:.2f}.")
    w("")
    sp = res["split"]
    nd = sp["devices"]
    w(f"Where splitting starts to pay (`MIN_AIRCRAFT_PER_DEVICE = "
      f"{sp['min_aircraft_per_device']}`: `devices=None` splits a batch only over as many "
      "devices as keep that many aircraft on each), small batches on one device and split "
      f"over {nd}, in one interpreter:")
    w("")
    w(f"| batch | aircraft per device | one device, aircraft-steps/s | {nd} devices | speed-up |")
    w("|---:|---:|---:|---:|---:|")
    for r in sp["rows"]:
        w(f"| {r['batch']} | {r['batch'] / nd:g} | {r['steps_per_s_1']:.3g} | "
          f"{r[f'steps_per_s_{nd}']:.3g} | x{r[f'steps_per_s_{nd}'] / r['steps_per_s_1']:.2f} |")
    w("")
    w("## Profile")
    w("")
    w("A `jax.profiler` trace of one compiled `simulate_batch` call on one device "
      "(`--xla_force_host_platform_device_count=1`), its kernels (XLA:CPU thunks: fused "
      "loops, matrix products, copies) attributed to the physics code that produced them "
      "through the optimised HLO's stack frames. The trace itself slows every kernel "
      "launch, so times inside it are inflated for short kernels; the kernels are counted "
      "in the trace, and 'untraced per kernel' is the untraced wall time divided by that "
      "count.")
    w("")
    w("| batch | steps | kernels per step | untraced wall per step, us | untraced per kernel, "
      "us | share of the traced loop inside kernels |")
    w("|---:|---:|---:|---:|---:|---:|")
    for r in res["profile"]["rows"]:
        w(f"| {r['batch']} | {r['n_steps']} | {r['kernels_per_step']:.0f} | "
          f"{1e6 * r['wall_s'] / r['n_steps']:.1f} | "
          f"{1e6 * r['wall_s'] / (r['n_steps'] * r['kernels_per_step']):.3f} | "
          f"{100 * r['kernel_s'] / r['loop_span_s']:.0f} % |")
    w("")
    for r in res["profile"]["rows"]:
        w(f"Batch {r['batch']}, kernel time by source (share of the traced kernel time): "
          + ", ".join(f"`{src}` {100 * t / r['kernel_s']:.0f} %"
                      for src, t in r["top_sources"][:8]) + ".")
        w("")
    pg = res["profile_gradient"]
    f_, g_ = pg["forward"], pg["gradient"]
    w(f"The gradient of the output-error loss of the next section ({pg['batch']} aircraft, "
      f"{pg['n_steps']} steps, one device) next to its forward pass: "
      f"{g_['kernels_per_step']:.0f} kernels per step against {f_['kernels_per_step']:.0f}, "
      f"untraced wall {1e3 * g_['wall_s']:.0f} ms against {1e3 * f_['wall_s']:.0f} ms "
      f"(x{g_['wall_s'] / f_['wall_s']:.1f}); gradient kernel time by source: "
      + ", ".join(f"`{src}` {100 * t / g_['kernel_s']:.0f} %"
                  for src, t in g_["top_sources"][:6]) + "; by kernel: "
      + ", ".join(f"`{k}` {100 * t / g_['kernel_s']:.0f} %" for k, t in g_["top_kinds"])
      + " (forward: " + ", ".join(f"`{k}` {100 * t / f_['kernel_s']:.0f} %"
                                  for k, t in f_["top_kinds"][:4]) + ").")
    w("")
    w("`layout.py:keep` marks a value materialised once instead of recomputed in every "
      "consumer (the stage inputs, the surface air velocities and loads: the kernel that "
      "computes it is attributed to it); `surface.py:_surface_matrix` and "
      "`surface_air_loads` hold the surface matrix products ``u = K w`` and ``K^T F`` (XLA "
      "runs them as dot kernels); `surface_force_s` and `stall_factor_s` the surface force "
      "and stall arithmetic; `?` kernels without a source frame (copies, loop bookkeeping).")
    w("")
    w("## Cost per aircraft-step")
    w("")
    w(f"XLA's cost analysis of one compiled RK4 step of {b_fl} lanes (a loop-free program "
      "built from the same kernel functions; XLA counts a loop body once, so the rollout "
      "itself cannot be counted): "
      f"{fl['flops_per_aircraft_step']:.0f} FLOP and "
      f"{fl['transcendentals_per_aircraft_step']:.0f} transcendental operations per "
      f"aircraft-step ({fl['flops_per_aircraft_step_2x']:.0f} with twice the lanes). "
      "At the measured batch-{b} rate that is {a:.1f} GFLOP/s: "
      "{p:.1f} % of the nominal peak ({nom:.0f} GFLOP/s = {c} vCPU x 2 FMA units x 16 "
      "float32 lanes x 2 x {g:.1f} GHz; if the two vCPUs are hyperthreads of one core the "
      "peak is half that) and {m:.1f} % of a float32 4096x4096 matmul measured in the same "
      "run ({mm:.0f} GFLOP/s)."
      .format(b=b_fl, a=achieved, p=100 * achieved / nominal, nom=nominal,
              c=res["machine"]["cpus"], g=ghz, m=100 * achieved / fl["matmul_gflops"],
              mm=fl["matmul_gflops"]))
    w("")
    w("## Gradients")
    w("")
    w(f"Output-error loss (mean squared error of position, velocity and rates against a "
      f"reference trajectory, sampled every {gr['save_every']} steps, "
      f"{120 / gr['save_every']:.1f} Hz) of {gr['batch']} aircraft, gradient w.r.t. two "
      "coefficient scales (every surface's `c0` and `cz`), `jax.value_and_grad` of "
      "`simulate_batch(..., checkpoint_every=K)`.")
    w("")
    w("| steps | K (remat segment) | forward, s | value and gradient, s | ratio | "
      "forward temp, MB | gradient temp, MB | compile fwd / grad, s |")
    w("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in gr["rows"]:
        w(f"| {r['n_steps']} | {r['checkpoint_every'] or 'none'} | "
          f"{_fmt(r.get('fwd_s', '-'))} | {_fmt(r.get('grad_s', '-'))} | "
          f"{_fmt(r.get('ratio', '-'))} | {r['fwd_temp_bytes'] / 1e6:.2f} | "
          f"{r['grad_temp_bytes'] / 1e6:.2f} | {r['fwd_compile_s']:.2f} / "
          f"{r['grad_compile_s']:.2f} |")
    w("")
    w("Memory is XLA's temporary-buffer size of the compiled program "
      "(`compiled.memory_analysis().temp_size_in_bytes`), which is what grows with the "
      "horizon; with K = 2^round(log2(sqrt(n))) it grows like n/K + K. The output-error "
      "loss also keeps the trajectory it reads (n / "
      f"{gr['save_every']} states of every aircraft, linear in the horizon by its "
      "definition); the rollout's own memory is that of a loss on the last state "
      "(`save_every=n`, the segments inside the interval), gradient temp in MB:")
    w("")
    if last:
        w("| steps | " + " | ".join(str(n) for n in sorted(last)) + " |")
        w("|---|" + "---:|" * len(last))
        w("| no segments | " + " | ".join(f"{last[n][None] / 1e6:.2f}" for n in sorted(last))
          + " |")
        seg = {n: max(k for k in last[n] if k) for n in last}
        w("| K ~ sqrt(n) | " + " | ".join(f"{last[n][seg[n]] / 1e6:.2f} (K {seg[n]})"
                                          for n in sorted(last)) + " |")
    w("")
    ft = res["fit"]
    w("## Fits")
    w("")
    w(f"`flightjax.fit`, output error, float64, 3 coefficient groups, {ft['steps']} "
      f"Levenberg-Marquardt iterations on a synthetic {ft['seconds']:.0f} s flight "
      f"({ft['segments']} segments), called twice (the second fit of the same model "
      "reuses the compiled solver):")
    w("")
    w("| devices | first fit, s (compile) | second fit, s (compile) |")
    w("|---|---:|---:|")
    for label, name in (("one (the default)", "one"), (f"{ft['devices']}, segments split "
                                                       "(`devices=`)", "all")):
        w(f"| {label} | {ft[name + '_first_s']:.2f} ({ft[name + '_first_compile_s']:.2f}) | "
          f"{ft[name + '_second_s']:.2f} ({ft[name + '_second_compile_s']:.2f}) |")
    w("")
    w("Splitting a fit pays once compiled (the sharded solver compiles about twice as "
      "long), so `fit` stays on one device unless `devices=` asks for more.")
    w("")
    w("## Stall sweep")
    w("")
    w(f"`flightjax.polar` of {sw['n_configs']} coefficient sets x {sw['n_surfaces']} "
      f"surfaces x {sw['n_alpha']} angles of attack in one compiled call: "
      f"{sw['surface_evals_per_s']:.3g} surface evaluations/s ({sw['s'] * 1e3:.1f} ms).")
    w("")
    nd = sw["devices"]
    w(f"`flightjax.polar_batch` on one device and split over {nd} (the call includes its "
      "input checks and the transfer to the devices):")
    w("")
    w(f"| sets | one device, ms | {nd} devices, ms | speed-up |")
    w("|---:|---:|---:|---:|")
    for r in sw["split"]:
        w(f"| {r['n_configs']} | {1e3 * r['s_1']:.1f} | {1e3 * r[f's_{nd}']:.1f} | "
          f"x{r['s_1'] / r[f's_{nd}']:.2f} |")
    w("")
    w("XLA already runs a sweep's large fused loops on every core of one device, so "
      "splitting the sets gains little; `polar_batch` uses one device on a CPU host "
      "unless `devices=` asks for more (every device on accelerators and across hosts).")
    w("")
    w("## Compilation cache")
    w("")
    w(f"`flightjax simulate configs/c172.toml --seconds 10` twice with a fresh "
      f"`--cache-dir`: compile {cli[0]['compile_s']:.2f} s ({cli[0]['programs']} programs, "
      f"run {cli[0]['wall_s']:.1f} s wall) the first time, {cli[1]['compile_s']:.2f} s "
      f"(loaded from the cache, run {cli[1]['wall_s']:.1f} s wall) the second.")
    w("")
    w("## Against the targets")
    w("")
    w("Issue 19's targets (one aircraft, the gradient, batch 4096), then issue 7's. "
      "JSBSim is `c172x` stepped alone in the same run.")
    w("")
    b4 = by_b.get(4096)
    b1 = by_b.get(1)
    ns = sorted(mem)
    gsq = [mem[n][max(k for k in mem[n] if k)]["grad_temp_bytes"] for n in ns]
    gfull = [mem[n][None]["grad_temp_bytes"] for n in ns]
    fwd_compile = max(r["compile_s"] for r in fw["rows"])
    grad_compile = max(r["grad_compile_s"] for r in gr["rows"])

    def met(ok):
        return "met" if ok else "**missed**"

    targets = []
    oa = res.get("one_aircraft")
    if oa and oa.get("ratios"):
        r1 = _median(oa["ratios"]["simulate"])
        targets.append(("one aircraft, `flightjax.simulate` (issue 19)",
                        ">= 2x JSBSim single (moonshot and issue 7: 3x)",
                        f"{_floor2(r1)}x (median of {oa['rounds']} rounds side by side; "
                        f"{max(oa['rates']['simulate']):.3g} steps/s)", met(r1 >= 2)))
        rb = _median(oa["ratios"]["batch1"])
        targets.append(("one aircraft, `simulate_batch` batch 1", ">= 2x JSBSim single",
                        f"{_floor2(rb)}x (the same rounds)", met(rb >= 2)))
    elif b1:
        r1 = b1["fast_steps_per_s"] / single
        targets.append(("one aircraft, batch 1 (issue 19)",
                        ">= 2x JSBSim single (moonshot and issue 7: 3x)",
                        f"{r1:.2f}x ({b1['fast_steps_per_s']:.3g} steps/s)", met(r1 >= 2)))
    for r in sorted((r for r in gr["rows"] if "ratio" in r and r["checkpoint_every"] is None),
                    key=lambda r: r["n_steps"])[:1]:
        targets.append((f"gradient, batch {gr['batch']}, {r['n_steps']} steps (issue 19)",
                        "<= 3x forward", f"{r['ratio']:.2f}x", met(r["ratio"] <= 3)))
    bb = gr.get("big_batch")
    if bb:
        targets.append((f"gradient, batch {bb['batch']}, {bb['n_steps']} steps (issue 19)",
                        "<= 3x forward", f"{bb['ratio']:.2f}x", met(bb["ratio"] <= 3)))
    if b4:
        r4 = b4["fast_steps_per_s"] / single
        targets.append(("batch 4096 (issue 19)", ">= 100x JSBSim single (issue 7: 1e7/s)",
                        f"{r4:.0f}x ({b4['fast_steps_per_s']:.3g} aircraft-steps/s)",
                        met(r4 >= 100)))
    targets.append(("share of FLOP peak", ">= 15 %", f"{100 * achieved / nominal:.1f} %",
                    met(achieved / nominal >= 0.15)))
    growth = gsq[-1] / gsq[0]
    horizon = ns[-1] / ns[0]
    if last:  # the rollout's own memory (a loss on the last state)
        ln = sorted(last)
        lsq = [max(v for k, v in last[n].items() if k) for n in ln]
        lgrowth, lhorizon = lsq[-1] / lsq[0], ln[-1] / ln[0]
        targets.append(("gradient memory, loss on the last state",
                        f"grows <= sqrt(horizon) (x{lhorizon ** 0.5:.0f} over "
                        f"{ln[0]}..{ln[-1]} steps)",
                        f"x{lgrowth:.2f} with K~sqrt(n) "
                        f"(x{last[ln[-1]][None] / last[ln[0]][None]:.1f} without)",
                        met(lgrowth <= 1.05 * lhorizon ** 0.5)))
    targets.append(("gradient memory, output-error loss (keeps its n/"
                    f"{gr['save_every']} recorded states)",
                    f"grows <= sqrt(horizon) (x{horizon ** 0.5:.0f} over "
                    f"{ns[0]}..{ns[-1]} steps)",
                    f"x{growth:.2f} with K~sqrt(n) (x{gfull[-1] / gfull[0]:.1f} without)",
                    met(growth <= 1.05 * horizon ** 0.5)))
    targets.append(("compile, forward", "< 5 s", f"{fwd_compile:.2f} s (largest batch)",
                    met(fwd_compile < 5)))
    targets.append(("compile, gradient", "< 10 s", f"{grad_compile:.2f} s (longest)",
                    met(grad_compile < 10)))
    targets.append(("second CLI run", "< 1 s of compile", f"{cli[1]['compile_s']:.2f} s",
                    met(cli[1]["compile_s"] < 1)))
    targets.append((f"two devices, batch {one['batch']}", ">= 1.8x one device",
                    f"x{speedup:.2f}", met(speedup >= 1.8)))
    w("| figure | target | measured | |")
    w("|---|---|---|---|")
    for t in targets:
        w("| " + " | ".join(t) + " |")
    w("")
    w(LIMITS.format(ratio=fl["flops_per_aircraft_step"] / 4700,
                    need=fl["flops_per_aircraft_step"] * 1e7 / 1e9,
                    need_pct=100 * fl["flops_per_aircraft_step"] * 1e7 / 1e9 / nominal,
                    fpas=fl["flops_per_aircraft_step"],
                    tpas=fl["transcendentals_per_aircraft_step"],
                    **_profile_figures(res, single)))
    w(SCALING_OUT)
    return "\n".join(lines) + "\n", targets


def _profile_figures(res, single):
    pg = res["profile_gradient"]
    grad = {"gk": pg["gradient"]["kernels_per_step"], "fk": pg["forward"]["kernels_per_step"],
            "gr": pg["gradient"]["wall_s"] / pg["forward"]["wall_s"], "big": ""}
    bb = res["gradient"].get("big_batch")
    if bb:
        small = [r for r in res["gradient"]["rows"] if "ratio" in r and
                 r["checkpoint_every"] is None][0]["ratio"]
        grad["big"] = (f"At {bb['batch']} aircraft the ratio is {bb['ratio']:.1f}x (against "
                       f"{small:.1f}x at {res['gradient']['batch']}): "
                       + ("it does not shrink with the batch, so it is the work of the "
                          "reverse pass, not launch overhead. " if bb["ratio"] >= 0.8 * small
                          else "it shrinks with the batch: partly launch overhead. "))
    p1, p4 = res["profile"]["rows"][0], res["profile"]["rows"][-1]
    us1 = 1e6 * p1["wall_s"] / p1["n_steps"]
    pk1 = us1 / p1["kernels_per_step"]
    need1 = 1e6 / (2 * single)

    def shares(row, n):
        return ", ".join(f"`{src}` {100 * t / row['kernel_s']:.0f} %"
                         for src, t in row["top_sources"][:n])
    n_chunks = max(1, p4["batch"] // p4["chunk"])
    return {"k1": p1["kernels_per_step"], "pk1": pk1, "us1": us1, "ns1": 1e6 / us1,
            "js": single,
            "need1": need1, "nk": need1 / pk1, "b4": p4["batch"],
            "k4": p4["kernels_per_step"], "kc": p4["kernels_per_step"] / n_chunks,
            "chunk": p4["chunk"], "share4": 100 * p4["kernel_s"] / p4["loop_span_s"],
            "top4": shares(p4, 4), "topg": shares(pg["gradient"], 4), **grad}


LIMITS = """\
## What limits it

- **Work per aircraft-step.** The bundled C172-like config has 20 surfaces (each wing is
  split into segments) and a propeller with its engine: XLA counts {fpas:.0f} FLOP and
  {tpas:.0f} transcendental operations (exp, log, atan2, sqrt) per aircraft-step of RK4,
  {ratio:.1f} times the 4,700 FLOP of the 10-surface minimal model the issue's reference
  figures come from. At a fixed FLOP rate the aircraft-step rate is inversely
  proportional to that count: 1e7 aircraft-steps/s of this config would be
  {need:.0f} GFLOP/s, {need_pct:.0f} % of the nominal peak.
- **Transcendentals and branches.** The stall function's smoothed four cases, the
  propeller's advance-ratio regimes and the atmosphere's power law are evaluated for
  every lane (`where`, no branches), and the transcendental functions are polynomial
  approximations on the CPU costing tens of FLOP-equivalents each that XLA does not count
  as FLOP: the counted FLOP rate understates the work done.
- **One aircraft (batch 1): the number of kernels.** The profile above: one RK4 step of
  one aircraft is {k1:.0f} kernel launches of {pk1:.2f} us each on average (untraced),
  {us1:.1f} us a step ({ns1:.3g} steps/s in that run). The 20 surfaces are the only vector lanes, so
  each kernel does a few dozen FLOP and the launch, not the arithmetic, is the cost. 2x
  JSBSim (issue 19; {js:.3g} steps/s alone) would need {need1:.1f} us a step, i.e. about
  {nk:.0f} kernels at that cost: the step would have to be fused into a few kernels,
  which XLA:CPU's fusion (no multi-output fusion, reductions and matrix products as
  separate kernels) does not do for this graph.
- **Many aircraft (batch {b4}): kernel time.** {k4:.0f} kernels per step ({kc:.0f} per
  chunk of {chunk} lanes), {share4:.0f} % of the traced loop inside them, the rest launch
  gaps; the largest shares by source: {top4}. No single kernel dominates: the time is spread
  over hundreds of fused elementwise loops, each streaming a few 512-lane rows in and
  out for a few FLOP per element. Whether those loops are bound by memory traffic or by
  the polynomial code of the transcendentals, this profile does not resolve.
- **Gradients.** The profile: the value and gradient run {gk:.0f} kernels per step
  against the forward pass's {fk:.0f}, and take {gr:.1f}x its time on one device. The
  gradient's kernel time by source: {topg}; the surface arithmetic's share is the
  transposed stall cases and slices (under reverse mode each `where` of the stall cases
  becomes a select of cotangents and each slice of a stacked value a pad).
  {big}With
  `checkpoint_every` the forward is recomputed once more (the K column). Before the RK4
  stages became one loop the ratio was 2.9x, but the gradient took 22-35 s to compile;
  switching off the per-stage `jax.checkpoint` of that loop changed neither time nor
  memory (an A/B run of this section).
"""

SCALING_OUT = """\
## Scaling out

`simulate_batch` splits its batch over the devices JAX sees, with a one-axis mesh named
`"batch"` (over as many as keep `MIN_AIRCRAFT_PER_DEVICE` aircraft on each; `devices=`
picks a number or a list); `polar_batch` does the same on accelerators and across hosts
(one device on a CPU host, see "Stall sweep"); `fit` splits an output-error fit's
segments when `devices=` asks for it. Importing flightjax changes nothing in JAX: a CPU
host has JAX's one CPU device unless you ask for more, once, before JAX runs anything:

    import flightjax as fj; fj.configure_cpu_devices()   # one per usable core (or N)
    FLIGHTJAX_CPU_DEVICES=4 python my_script.py            # the same from the environment

Across hosts, start the same script in every process with JAX's own runtime; the mesh then
spans every process's devices and each process passes the same (host) inputs:

    import jax, flightjax as fj
    jax.config.update("jax_cpu_collectives_implementation", "gloo")   # CPU hosts only
    jax.distributed.initialize(coordinator_address="host0:1234", num_processes=N,
                               process_id=RANK)            # before anything else touches JAX
    traj = fj.simulate_batch(aircraft, states, dt, n_steps, controls)   # a global array
    from jax.experimental import multihost_utils
    local = multihost_utils.process_allgather(traj)       # every process gets the whole batch

The same code runs on GPU or TPU hosts (one device per accelerator). The tests run the
sharded paths on 4 XLA host devices (`tests/test_parallel.py`) and check them against one
device: bitwise for a shared aircraft, to 1e-12 relative otherwise, and the fit to rounding;
and they start two processes with `jax.distributed` on this host (one device each, CPU
collectives over gloo, exactly the code above) whose gathered rollout and stall sweep
equal the one-process results to 1e-12, and whose fit with its segments split across the
two processes (`devices=2`) equals the one-process fit to 1e-10.
"""


#: The markers of this script's part of its output file: a run rewrites what lies between
#: them and keeps the rest (the hand-written sections of docs/performance.md).
BEGIN = "<!-- benchmarks/run.py: from here to the end marker, written by each run -->"
END = "<!-- benchmarks/run.py: end -->"


def splice(old: str | None, generated: str, path="the output") -> str:
    """The output file's text with `generated` between :data:`BEGIN` and :data:`END`: a new
    file is a title and the block; an existing one keeps everything outside its markers,
    and one without them is refused (rather than overwriting what someone wrote)."""
    block = f"{BEGIN}\n\n{generated.strip()}\n\n{END}"
    if old is None:
        return f"# Performance\n\n{block}\n"
    i, j = old.find(BEGIN), old.find(END)
    if i < 0 or j < i:
        raise SystemExit(f"{path}: no '{BEGIN}' ... '{END}' markers; add them around the "
                         "part this script may rewrite, or pass --out to another file")
    return old[:i] + block + old[j + len(END):]


def _write_report(res: dict, path) -> tuple[pathlib.Path, str]:
    """Write the report of the results `res` into its part of `path` (:func:`splice`) and
    the plot beside it; returns the path and the report's text."""
    out = pathlib.Path(path)
    text, _ = _report(res)
    out.write_text(splice(out.read_text() if out.exists() else None, text, out))
    _plot(res["forward"], res["devices"][1], res["jsbsim"], out.with_suffix(".png"))
    return out, text


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="smaller sizes (a smoke run)")
    p.add_argument("--out", default=str(ROOT / "docs" / "performance.md"))
    p.add_argument("--json", default=None, help="also write the raw results here")
    p.add_argument("--from-json", default=None, metavar="FILE",
                   help="write the report of a run saved with --json (measures nothing)")
    p.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.from_json:
        res = json.loads(pathlib.Path(args.from_json).read_text())
        res.setdefault("quick", False)  # (runs saved before the flag was recorded)
        out, _ = _write_report(res, args.out)
        print(f"wrote {out} from {args.from_json}", file=sys.stderr)
        return
    if args.worker:
        name, kw = args.worker
        if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
            import flightjax as fj  # the default of _spawn: one CPU device per core (import
            fj.configure_cpu_devices()  # no longer configures devices: ask for them)
        print(json.dumps(WORKERS[name](**json.loads(kw))))
        return
    q = args.quick
    t0 = time.perf_counter()
    import jax

    res = {"date": datetime.date.today().isoformat(), "quick": q,
           "machine": {"cpus": os.cpu_count(), "cpu": platform.processor() or
                       _cpu_name(), "ghz": _ghz(), "python": platform.python_version(),
                       "jax": jax.__version__}}
    batches = [1, 64, 1024, 4096] if q else [1, 64, 1024, 4096, 16384]
    res["jsbsim"] = _spawn("jsbsim", {"n_steps": 2000 if q else 10000, "n_instances": 16})
    res["forward"] = _spawn("forward", {"batches": batches,
                                        "aircraft_steps": 5e5 if q else 4e6,
                                        "reference_max_batch": 1024 if q else 4096})
    res["one_aircraft"] = _spawn("one_aircraft", {"n_steps": 6000, "rounds": 4 if q else 12,
                                                  "jsbsim_steps": 10000})
    res["flops"] = _spawn("flops", {"batch": 4096})
    res["devices"] = [_spawn("devices", {"batch": 8192, "n_steps": 60 if q else 240},
                             devices=d) for d in (1, 2)]
    res["split"] = _spawn("split_threshold", {"batches": [16, 24, 32, 64],
                                              "aircraft_steps": 2e5})
    res["gradient"] = _spawn("gradient", {"batch": 64,
                                          "horizons": [256, 1024] if q else [256, 1024, 4096],
                                          "ratio_horizon": 1024, "save_every": 16,
                                          "big_batch": None if q else 1024})
    res["sweep"] = _spawn("sweep", {"n_configs": 64, "n_alpha": 361})
    with tempfile.TemporaryDirectory() as dump:
        res["profile_gradient"] = _spawn(
            "profile_gradient", {"batch": 64, "n_steps": 1024, "save_every": 16,
                                 "dump_dir": dump}, devices=1,
            xla_flags=f"--xla_dump_to={dump} --xla_dump_hlo_module_re=loss")
    res["fit"] = _spawn("fit_devices", {"seconds": 10.0 if q else 20.0, "steps": 10})
    with tempfile.TemporaryDirectory() as dump:
        res["profile"] = _spawn("profile", {"batches": [1, 4096], "n_steps": 120,
                                            "dump_dir": dump}, devices=1,
                                xla_flags=f"--xla_dump_to={dump} "
                                          "--xla_dump_hlo_module_re=per_device")
    with tempfile.TemporaryDirectory() as tmp:
        res["cli"] = [_cli_compile(pathlib.Path(tmp) / "cache", pathlib.Path(tmp) / "o.csv")
                      for _ in range(2)]
    res["wall_s"] = time.perf_counter() - t0
    out, text = _write_report(res, args.out)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(res, indent=1))
    print(text)
    print(f"wrote {out} and {out.with_suffix('.png')}", file=sys.stderr)


def _cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def _ghz():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("cpu MHz"):
                return float(line.split(":", 1)[1]) / 1000
    except OSError:
        pass
    return float("nan")


if __name__ == "__main__":
    main()
