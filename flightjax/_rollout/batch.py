"""Batched rollouts and sweeps, sharded over devices (and hosts) with ``jax.sharding``.

:func:`simulate_batch` rolls out a batch of aircraft on the one kernel
(:mod:`flightjax._physics.derivative`) with the batch as its lanes, the rollout loop of
:func:`flightjax.simulate` (:func:`flightjax._rollout.rollout.rollout`), split

1. over **devices**: a one-axis :class:`jax.sharding.Mesh` named ``"batch"``; every leaf
   with a batch axis is sharded along it (``PartitionSpec("batch")``), parameters shared
   by the batch are replicated; each device runs its own rollout (``jax.shard_map``, no
   communication);
2. on each device, into **chunks** of `aircraft_per_chunk` aircraft (default 512) rolled
   out one after the other, so that a chunk's working set stays in the core's L2 cache.

The same code runs across hosts: start every process with :func:`jax.distributed.initialize`
(see ``docs/performance.md``, "Scaling out"); :func:`jax.devices` then lists every
process's devices, the mesh spans them, inputs are assembled from the (identical) host
arrays that every process passes, and the result is a global array, which
:func:`jax.experimental.multihost_utils.process_allgather` brings back to each host.

Devices: flightjax uses the devices JAX has; on a CPU, one host device per core runs
batches about 3x faster than one (:func:`flightjax.configure_cpu_devices`, which must be
called before JAX starts: importing flightjax changes nothing). ``devices=None`` takes as
many devices as keep :data:`MIN_AIRCRAFT_PER_DEVICE` aircraft on each (smaller batches
lose more to the split than they gain).
"""

from __future__ import annotations

import functools
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from .._physics import derivative as dk
from .._physics.aircraft import Aircraft
from .._physics.controls import ENGINE_DEFAULTS, Controls, control_values
from .._physics.state import State
from .._validation import (
    InputError,
    as_array,
    host_or_traced,
    is_concrete,
    require_unit_quaternion,
)
from .devices import MIN_AIRCRAFT_PER_DEVICE, batch_mesh
from .rollout import CONTROL_FIELDS, rollout

__all__ = ["simulate_batch", "polar_batch", "DEFAULT_CHUNK", "MIN_AIRCRAFT_PER_DEVICE"]

#: Aircraft per chunk on one device (the lanes of one compiled rollout).
DEFAULT_CHUNK = 512

_CONTROL_FIELDS = CONTROL_FIELDS
_STATE_FIELDS = ("p_w", "v_w", "q_wb", "omega_b", "prop_omega", "prop_pitch")


# --------------------------------------------------------------------------- inputs


def _batched_aircraft(aircraft: Aircraft) -> bool:
    return jnp.ndim(aircraft.masses) == 2


def _check_states(states: State, n_props: int) -> int:
    if not isinstance(states, State):
        raise InputError(f"states: expected a State with a leading batch axis, got "
                         f"{type(states).__name__}")
    B = jnp.shape(states.p_w)[0] if jnp.ndim(states.p_w) == 2 else None
    if B is None or B < 1:
        raise InputError(f"states.p_w: expected shape (B, 3) (a batch of states), got "
                         f"{jnp.shape(states.p_w)}")
    for name, k in zip(_STATE_FIELDS, (3, 3, 4, 3, n_props, n_props), strict=True):
        value = getattr(states, name)
        if jnp.shape(value) != (B, k):
            extra = " (one entry per propeller)" if name.startswith("prop_") else ""
            raise InputError(f"states.{name}: expected shape ({B}, {k}){extra}, got "
                             f"{jnp.shape(value)}")
        as_array(f"states.{name}", value, (B, k), host=True)
    require_unit_quaternion("states.q_wb", states.q_wb)
    return int(B)


def _controls_2d(controls: Controls | None, B: int, n_steps: int, dtype):
    """Each control field as ``(b, t)``, ``b`` in {1, B}, ``t`` in {1, n_steps} (NumPy
    arrays for concrete values: the compiled program transfers them)."""
    values = control_values(controls)
    out = []
    for name in _CONTROL_FIELDS:
        x = values[name]
        if x is None:  # one of YASim's controls, left at its default
            x = ENGINE_DEFAULTS[name]
        shape = jnp.shape(x)
        if len(shape) == 0:
            x2 = host_or_traced(x, dtype).reshape((1, 1))
        elif len(shape) == 1 and shape[0] == n_steps:
            x2 = host_or_traced(x, dtype).reshape((1, n_steps))
        elif len(shape) == 2 and shape[0] in (1, B) and shape[1] in (1, n_steps):
            x2 = host_or_traced(x, dtype)
        else:
            raise InputError(
                f"controls.{name}: expected shape () (constant), ({n_steps},) (one series for "
                f"the batch), ({B}, 1) (one constant per aircraft) or ({B}, {n_steps}), got "
                f"{shape}")
        as_array(f"controls.{name}", x2, x2.shape, host=True)
        out.append(x2)
    return tuple(out)


def _wind_3d(wind_w, B: int, n_steps: int, dtype):
    """Wind as ``(b, t, 3)``, ``b`` in {1, B}, ``t`` in {1, n_steps}."""
    if wind_w is None:
        return np.zeros((1, 1, 3), dtype)
    shape = np.shape(wind_w)
    if shape == (3,):
        w = host_or_traced(wind_w, dtype).reshape((1, 1, 3))
    elif shape == (n_steps, 3):
        w = host_or_traced(wind_w, dtype).reshape((1, n_steps, 3))
    elif len(shape) == 3 and shape[0] in (1, B) and shape[1] in (1, n_steps) and shape[2] == 3:
        w = host_or_traced(wind_w, dtype)
    else:
        raise InputError(f"wind_w: expected shape (3,), ({n_steps}, 3), ({B}, 1, 3) or "
                         f"({B}, {n_steps}, 3), got {shape}")
    as_array("wind_w", w, w.shape, host=True)
    return w


# --------------------------------------------------------------------------- the rollout


@functools.lru_cache(maxsize=64)
def _compiled(mesh_devices, n_lanes, n_chunks, chunk, batched_ac, ctrl_batched, wind_batched,
              n_steps, save_every, checkpoint_every):
    """The jitted, sharded rollout for one combination of static choices."""
    mesh = Mesh(np.array(mesh_devices), ("batch",))
    opts = dict(n_lanes=n_lanes, n_steps=n_steps, save_every=save_every,
                checkpoint_every=checkpoint_every)

    def per_device(aircraft, states, dt, ctrl, wind, one):
        if not n_lanes:  # one aircraft: the surfaces are the lanes
            ac = jax.tree.map(lambda x: x[0], aircraft) if batched_ac else aircraft
            y0 = jax.tree.map(lambda x: x[0], states)
            traj = rollout(dk.prepare(ac, 0, False, one), y0, dt, ctrl, wind, **opts)
            return jax.tree.map(lambda x: x[None], traj)

        def split(x):  # (n_chunks * chunk, ...) -> (n_chunks, chunk, ...)
            return x.reshape((n_chunks, chunk) + x.shape[1:])

        xs = {"y0": jax.tree.map(lambda x: jnp.moveaxis(split(x), 1, -1), states)}
        if batched_ac:
            xs["ac"] = jax.tree.map(split, aircraft)
        xs["ctrl"] = tuple(split(x) if b else None for x, b in zip(ctrl, ctrl_batched,
                                                                     strict=True))
        if wind_batched:
            xs["wind"] = split(wind)

        def one_chunk(x):
            ac = x["ac"] if batched_ac else aircraft
            c = tuple(xc if b else xs_shared for xc, b, xs_shared in
                      zip(x["ctrl"], ctrl_batched, ctrl, strict=True))
            w = x["wind"] if wind_batched else wind
            return rollout(dk.prepare(ac, 1, batched_ac, one), x["y0"], dt, c, w, **opts)

        traj = jax.lax.map(one_chunk, xs)   # leaves (n_chunks, T, k, chunk)
        return jax.tree.map(
            lambda a: jnp.moveaxis(a, -1, 1).reshape((n_chunks * chunk,) + a.shape[1:-1]),
            traj)

    b = P("batch")
    specs = (b if batched_ac else P(), b, P(),
             tuple(b if cb else P() for cb in ctrl_batched), b if wind_batched else P(), P())
    fn = jax.shard_map(per_device, mesh=mesh, in_specs=specs, out_specs=b, check_vma=False)
    return jax.jit(fn), mesh, specs


def _layout(B: int, n_dev: int, chunk: int):
    """``(n_lanes, n_chunks, chunk, B_padded)``: the batch split over devices and chunks."""
    if B == 1 and n_dev == 1:
        return 0, 1, 1, 1
    per_dev = math.ceil(B / n_dev)
    n_chunks = math.ceil(per_dev / chunk)
    c = math.ceil(per_dev / n_chunks)
    c = min(chunk, 16 * math.ceil(c / 16)) if c > 16 else c   # whole vector registers
    n_chunks = math.ceil(per_dev / c)
    return 1, n_chunks, c, n_dev * n_chunks * c


def _pad(x, B: int, B_pad: int):
    """Pad the leading axis from B to B_pad with copies of the first entry (valid inputs,
    so the padding lanes compute finite values); their results are dropped."""
    if B_pad == B:
        return x
    return jnp.concatenate([x, jnp.broadcast_to(x[:1], (B_pad - B,) + x.shape[1:])])


def _put(x, mesh: Mesh, spec):
    """Place `x` with `spec` on `mesh`; in a multi-process run every process passes the
    same host value and contributes its own shards."""
    sharding = NamedSharding(mesh, spec)
    if is_concrete(x) and not sharding.is_fully_addressable:
        host = np.asarray(x)
        return jax.make_array_from_callback(host.shape, sharding, lambda idx: host[idx])
    return jax.device_put(x, sharding) if is_concrete(x) else x


def _put_tree(tree, mesh: Mesh, specs):
    """The leaves of `tree` placed on `mesh` with their specs (`specs` is a prefix of
    `tree`: one spec per subtree), where the compiled program would not place them itself:
    host values (NumPy arrays) and uncommitted arrays on a process's own devices are left
    to its call, which transfers them in one go (a ``jax.device_put`` per leaf cost about
    40 us each, 86 leaves for one aircraft); committed arrays placed otherwise are moved in
    one ``jax.device_put``; in a multi-process run every process passes the same host value
    and contributes its own shards. Traced leaves pass through."""
    flat_specs = jax.tree.leaves(jax.tree.map(
        lambda spec, sub: jax.tree.map(lambda _: spec, sub), specs, tree,
        is_leaf=lambda x: isinstance(x, P)), is_leaf=lambda x: isinstance(x, P))
    leaves, treedef = jax.tree.flatten(tree)
    out = list(leaves)
    moved, shardings = [], []
    for i, (x, spec) in enumerate(zip(leaves, flat_specs, strict=True)):
        if not is_concrete(x):
            continue
        sharding = NamedSharding(mesh, spec)
        if not sharding.is_fully_addressable:
            out[i] = _put(x, mesh, spec)
        elif (isinstance(x, jax.Array) and x.committed
              and not x.sharding.is_equivalent_to(sharding, x.ndim)):
            moved.append(i)
            shardings.append(sharding)
    if moved:
        for i, y in zip(moved, jax.device_put([leaves[i] for i in moved], shardings),
                        strict=True):
            out[i] = y
    return jax.tree.unflatten(treedef, out)


def simulate_batch(aircraft: Aircraft, states: State, dt, n_steps: int,
                   controls: Controls | None = None, wind_w=None, *, devices=None,
                   aircraft_per_chunk: int | None = None, save_every: int = 1,
                   checkpoint_every: int | None = None, chunk: int | None = None) -> State:
    """Roll out a batch of aircraft with fixed-step RK4, sharded over devices.

    Same physics and integrator as :func:`flightjax.simulate` (for each aircraft the two
    agree to rounding: ``tests/test_parallel.py``), about an order of magnitude faster per
    aircraft on a CPU (``docs/performance.md``).

    **Arguments:**

    - `aircraft`: one :class:`Aircraft` shared by the batch, or a batch of them (every
      array leaf with a leading ``(B,)`` axis, e.g. from ``jax.vmap`` of a constructor or
      :func:`equinox.tree_at` on stacked leaves).
    - `states`: a :class:`State` whose leaves have a leading ``(B,)`` axis.
    - `dt`: step, s (scalar; traced: changing it does not recompile).
    - `n_steps`: number of steps (static).
    - `controls`: a :class:`Controls` whose fields broadcast to ``(B, n_steps)``: ``()``
      constant, ``(n_steps,)`` one series for the whole batch, ``(B, 1)`` one constant per
      aircraft, ``(B, n_steps)`` per aircraft and step; default all zero.
    - `wind_w`: m/s, world axes, broadcastable to ``(B, n_steps, 3)``: ``(3,)``,
      ``(n_steps, 3)``, ``(B, 1, 3)`` or ``(B, n_steps, 3)``; default still air.
    - `devices`: an int (the first that many of :func:`jax.devices`) or a sequence of
      devices; the batch is sharded over them. None: every device under
      :mod:`jax.distributed`; on one process as many devices as keep
      :data:`MIN_AIRCRAFT_PER_DEVICE` aircraft on each (see
      :func:`flightjax._rollout.devices.batch_mesh`; for one CPU device per core call
      :func:`flightjax.configure_cpu_devices` before JAX starts).
    - `aircraft_per_chunk`: aircraft per chunk on each device (default
      :data:`DEFAULT_CHUNK`); `chunk` is its old name (deprecated).
    - `save_every`: record every `save_every`-th state (must divide `n_steps`).
    - `checkpoint_every`: for reverse-mode gradients over long rollouts: rematerialise in
      segments of this many steps (dividing `n_steps`, and a multiple of `save_every` or a
      divisor of it: ``save_every=n_steps`` for a loss on the last state); the
      backward pass keeps the states at segment boundaries plus one segment's intermediates,
      so memory grows like ``n_steps / K + K`` (pick ``K ~ sqrt(n_steps)``) instead of
      ``n_steps``. None: keep everything (fastest when it fits).

    **Returns:** a :class:`State` with leaves ``(B, T, ...)``, ``T = n_steps // save_every
    + 1`` (the initial state first). Differentiable (reverse and forward mode) in the
    aircraft, the states, `dt`, the controls and the wind. Under several processes
    (``jax.distributed``) the leaves are global arrays sharded over the batch.

    Raises :class:`flightjax.InputError` naming the field for invalid inputs.
    """
    for name, v in (("n_steps", n_steps), ("save_every", save_every)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise InputError(f"{name}: must be a positive integer, got {v!r}")
    if n_steps % save_every:
        raise InputError(f"save_every: must divide n_steps ({n_steps}), got {save_every}")
    if checkpoint_every is not None:
        if (not isinstance(checkpoint_every, int) or isinstance(checkpoint_every, bool)
                or checkpoint_every < 1 or n_steps % checkpoint_every
                or (checkpoint_every % save_every and save_every % checkpoint_every)):
            raise InputError(f"checkpoint_every: must divide n_steps ({n_steps}) and be a "
                             f"multiple or a divisor of save_every ({save_every}), got "
                             f"{checkpoint_every!r}")
    if chunk is not None:
        warnings.warn("simulate_batch(chunk=...) is deprecated: use aircraft_per_chunk=",
                      DeprecationWarning, stacklevel=2)
        aircraft_per_chunk = chunk if aircraft_per_chunk is None else aircraft_per_chunk
    chunk = DEFAULT_CHUNK if aircraft_per_chunk is None else aircraft_per_chunk
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise InputError(f"aircraft_per_chunk: must be a positive integer, got {chunk!r}")
    if not isinstance(aircraft, Aircraft):
        raise InputError(f"aircraft: expected an Aircraft, got {type(aircraft).__name__}")
    batched_ac = _batched_aircraft(aircraft)
    n_props = 0 if aircraft.propellers is None else jnp.shape(aircraft.propellers.J0)[-1]
    B = _check_states(states, n_props)
    if batched_ac and jnp.shape(aircraft.masses)[0] != B:
        raise InputError(f"aircraft: a batch of {jnp.shape(aircraft.masses)[0]} aircraft for "
                         f"{B} states")
    dtype = jnp.result_type(states.v_w)
    dt = as_array("dt", dt, ())
    if is_concrete(dt) and not float(dt) > 0:
        raise InputError(f"dt: must be > 0, got {float(dt)!r}")
    ctrl = _controls_2d(controls, B, n_steps, dtype)
    wind = _wind_3d(wind_w, B, n_steps, dtype)

    mesh = batch_mesh(devices, B)
    n_dev = mesh.devices.size
    n_lanes, n_chunks, c, B_pad = _layout(B, n_dev, chunk)
    ctrl_batched = tuple(x.shape[0] == B and B > 1 for x in ctrl)
    wind_batched = wind.shape[0] == B and B > 1
    fn, mesh, specs = _compiled(tuple(mesh.devices.flat), n_lanes, n_chunks, c,
                                   batched_ac, ctrl_batched, wind_batched, n_steps, save_every,
                                   checkpoint_every)

    def pad(x):
        return _pad(x, B, B_pad)

    args = (jax.tree.map(pad, aircraft) if batched_ac else aircraft,
            jax.tree.map(pad, states), dt,
            tuple(pad(x) if b else x for x, b in zip(ctrl, ctrl_batched, strict=True)),
            pad(wind) if wind_batched else wind, np.ones((), dtype))
    args = _put_tree(args, mesh, specs)
    out = fn(*args)
    return out if B_pad == B else jax.tree.map(lambda x: x[:B], out)


# --------------------------------------------------------------------------- sweeps


def polar_batch(surfaces, alpha, beta=0.0, *, batch_ndim: int = 1, devices=None, **kwargs):
    """:func:`flightjax.polar` of a batch of coefficient sets, the first batch axis sharded
    over devices (padded to a multiple of the device count).

    **Arguments:** as :func:`flightjax.polar` (`batch_ndim` >= 1), plus `devices`: an int
    (the first that many of :func:`jax.devices`) or a sequence of devices. None: every
    device on accelerators and under :mod:`jax.distributed`, but one on a single CPU
    host, where XLA already spreads a sweep's large fused loops over the cores (splitting
    1024 sets over two host devices gained 1.1x, and lost at 64 sets:
    ``docs/performance.md``). `cg_b` and `control_inputs` may be per configuration
    (``(*batch, 3)``, ``(*batch, 4)``) or shared.

    Compiled once per device set, shapes and `batch_ndim`: new values do not retrace.

    **Returns:** the :class:`flightjax.Polar` of :func:`flightjax.polar`.
    """
    from .._analysis import sweep

    if not isinstance(batch_ndim, int) or isinstance(batch_ndim, bool) or batch_ndim < 1:
        raise InputError(f"batch_ndim: must be >= 1 for a sharded sweep, got {batch_ndim!r}")
    alpha, beta, cg_b, controls, refs = sweep.polar_inputs(surfaces, alpha, beta,
                                                           batch_ndim=batch_ndim, **kwargs)
    if devices is None and jax.process_count() == 1 and jax.devices()[0].platform == "cpu":
        devices = 1
    mesh = batch_mesh(devices)
    n_dev = mesh.devices.size
    n = surfaces.batch_shape[0]
    n_pad = n_dev * math.ceil(n / n_dev)

    def pad(x):
        return _pad(x, n, n_pad)

    cg_batched, ctl_batched = cg_b.ndim > 1, controls.ndim > 1
    fn = _compiled_polar(tuple(mesh.devices.flat), batch_ndim, cg_batched, ctl_batched)
    args = (jax.tree.map(pad, surfaces), alpha, beta, pad(cg_b) if cg_batched else cg_b,
            pad(controls) if ctl_batched else controls, refs)
    specs = (P("batch"), P(), P(), P("batch") if cg_batched else P(),
             P("batch") if ctl_batched else P(), P())
    args = _put_tree(args, mesh, specs)
    curves = fn(*args)
    return sweep.Polar(alpha, beta, *(v[:n] for v in curves))


@functools.lru_cache(maxsize=32)
def _compiled_polar(mesh_devices, batch_ndim, cg_batched, ctl_batched):
    """The compiled sharded sweep: compiled once per mesh, shapes and `batch_ndim`; new
    values of the angles, coefficients and references do not retrace."""
    from .._analysis import sweep

    mesh = Mesh(np.array(mesh_devices), ("batch",))

    def local(s, alpha, beta, cg_b, controls, refs):
        return sweep._polar_jit(s, alpha, beta, cg_b, controls, refs, batch_ndim=batch_ndim)

    batch = P("batch")
    f = jax.shard_map(local, mesh=mesh, out_specs=batch,
                      in_specs=(batch, P(), P(), batch if cg_batched else P(),
                                batch if ctl_batched else P(), P()))
    return jax.jit(f)
