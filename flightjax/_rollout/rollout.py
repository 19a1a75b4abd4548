"""The rollout loop: fixed-step RK4 of the kernel under ``lax.scan`` (docs/model.md, section 6).

One loop serves every rollout of flightjax: :func:`flightjax.simulate` (one aircraft, lane
shape ``()``), :func:`flightjax.simulate_batch` (each chunk of a batch, ``(B,)``),
:func:`flightjax.simulate_with_status` (with the health status), and the fits' segments.

Inputs are in the kernel layout (:mod:`flightjax._physics.layout`); the controls are the
arrays ``(b, t)`` of :data:`CONTROL_FIELDS` (throttle, elevator, aileron, rudder, flaps,
prop_speed_target, prop_feather, then the controls of YASim's engines and jets) and the
wind ``(b, t, 3)``, with ``b`` 1 (shared by the lanes) or the lane count and ``t`` 1
(constant) or ``n_steps`` (one value per step, held over the step).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics import derivative as dk
from .._physics.control_map import CHANNELS
from .._physics.layout import keep
from .._physics.state import State
from .._physics.surface import AIR_VELOCITY, LOADS
from .health import Envelope, SimStatus, masked
from .integrator import rk4_step, rk4_step_looped

__all__ = ["rollout", "CONTROL_FIELDS"]

#: The order of the control arrays of :func:`rollout`: every channel of
#: :class:`flightjax.Controls` (YASim's engine and jet controls may be None: their
#: defaults, :data:`flightjax._physics.controls.ENGINE_DEFAULTS`).
CONTROL_FIELDS = CHANNELS


def _finite_lanes(tree, n_lanes: int):
    """Whether every component of each lane is finite: shape ``L``."""
    oks = []
    for x in jax.tree.leaves(tree):
        ok = jnp.isfinite(x)
        axes = tuple(range(ok.ndim - n_lanes))
        oks.append(jnp.all(ok, axis=axes) if axes else ok)
    out = oks[0]
    for ok in oks[1:]:
        out = out & ok
    return out


def _pack(y: State) -> jax.Array:
    """The state's leaves ``(k, *L)`` stacked along their first axis, ``(sum k, *L)``: a
    recorded state is then one write per step into the trajectory, not one per field (for
    one aircraft, 6 of a step's 66 kernels were those writes: 2-3 % of its time). The
    batch layout keeps its per-field writes: at 4096 aircraft the stacking measured
    x0.95-1.02 in three A/Bs, nothing to gain (docs/performance.md, "Fewer kernels per
    step")."""
    return jnp.concatenate(jax.tree.leaves(y), axis=0)


def _unpack(packed: jax.Array, like: State) -> State:
    """``(T, sum k, *L)`` back to a state whose leaves are ``(T, k, *L)`` (the fields of
    `like`, a state in the same layout)."""
    leaves, tree = jax.tree.flatten(like)
    edges = np.cumsum([x.shape[0] for x in leaves])[:-1]
    return jax.tree.unflatten(tree, [p.astype(x.dtype) for p, x in
                                     zip(jnp.split(packed, edges, axis=1), leaves, strict=True)])


@eqx.debug.assert_max_traces(max_traces=None)  # counts traces: eqx.debug.get_num_traces
def rollout(prep: dk.Prepared, y0: State, dt, ctrl, wind, *, n_lanes: int, n_steps: int,
            save_every: int = 1, checkpoint_every: int | None = None,
            envelope: Envelope | None = None, unroll_stages: bool = True):
    """Roll `y0` forward `n_steps` RK4 steps of `dt`, renormalising the attitude each step.

    **Arguments:**

    - `prep`: :func:`flightjax._physics.derivative.prepare` of the aircraft (its `one`, if
      set, materialises the stage values).
    - `y0`: the initial state in the kernel layout (leaves ``(k, *L)``).
    - `dt`: () s.
    - `ctrl`: one array ``(b, t)`` per :data:`CONTROL_FIELDS` (the engine controls may be
      None: their defaults); `wind`: ``(b, t, 3)`` m/s.
    - `n_lanes`: 0 (one aircraft) or 1; `n_steps`, `save_every`: static; the trajectory
      holds every `save_every`-th state.
    - `checkpoint_every`: None, or rematerialise the reverse pass in segments of this many
      steps (memory ``n_steps / K + K`` instead of ``n_steps``): a multiple of `save_every`
      (segments of whole recording intervals) or a divisor of it (segments inside each).
    - `unroll_stages`: static; one aircraft (`n_lanes` 0) writes out RK4's four stages
      (the faster forward rollout), False loops over them (a program about 4 times
      smaller: the fits, whose Jacobians otherwise compile 2.6 times longer).
    - `envelope`: None, or an :class:`Envelope`: then each step's tangents are masked where
      its output is not finite, a lane that diverges is held at its last finite state,
      and a :class:`SimStatus` (lane-shaped leaves) is returned too.

    **Returns:** the trajectory, leaves ``(T, k, *L)`` with ``T = n_steps // save_every +
    1`` (the initial state first), or ``(trajectory, status)`` with an `envelope`.
    """
    if envelope is not None and n_lanes:
        raise ValueError("rollout: the health status is computed for one aircraft "
                         "(n_lanes 0); vmap it over a batch")

    def at(x, k):  # (b, t) -> this step's value: () if shared by the lanes, else (b,)
        x = x[:, k] if x.shape[1] > 1 else x[:, 0]
        return x[0] if (x.shape[0] == 1 or not n_lanes) else x

    def wind_at(wind, k):
        w = wind[:, k] if wind.shape[1] > 1 else wind[:, 0]   # (b, 3)
        return w[0] if (w.shape[0] == 1 or not n_lanes) else w.T

    series = any(x is not None and x.shape[1] > 1 for x in ctrl)

    def step_inputs(prep, ctrl, k):
        # this step's controls, materialised: a dynamic slice fused into the kernel's
        # loops would keep them from being vectorised
        c = [None if x is None else at(x, k) if x.shape[1] == 1 else keep(at(x, k), prep.one)
             for x in ctrl]
        return dk.frames(prep, dict(zip(CONTROL_FIELDS, c, strict=True)))

    # controls constant over the rollout: what they do is computed once
    fixed = None if series or envelope is not None else step_inputs(prep, ctrl, 0)

    def one_step(args, y, k):
        prep, ctrl, wind, dt = args
        one = prep.one
        inputs = fixed if fixed is not None else step_inputs(prep, ctrl, k)
        w = wind_at(wind, k) if wind.shape[1] == 1 else keep(wind_at(wind, k), one)

        def f(y):
            return dk.derivative(prep, y, inputs, w)

        if not n_lanes and unroll_stages:
            # one aircraft (its surfaces are the only lanes): the unrolled stages ran
            # faster than a loop over them (1.05e5 vs 8.6e4 steps/s, benchmarks/run.py
            # forward section at batch 1, A/B on 2026-12-13), but compile longer: a fit's
            # jacfwd of 4 s segments compiled in 39 s unrolled, 15 s looped (its solve
            # ran 0.25 s and 0.22 s; benchmarks/compare_revisions.py, 2026-12-16)
            return dk.renormalize(rk4_step(f, y, dt))
        # the stages rematerialised under reverse mode (nothing changes in forward mode):
        # for one aircraft under vmap (jax.grad of vmap(simulate), 64 x 1024 steps) the
        # reverse pass stored every stage's intermediates, and with the stage inputs only
        # it compiled in 16 s instead of 25 s and ran 1.26 s instead of 1.29 s (best of 10,
        # medians 1.63 and 1.90; in-process A/B, 2026-12-17). The surfaces' air velocities
        # and loads are kept too: recomputed, they were fused into the surface law's
        # transposed kernels (docs/performance.md, "The gradient's largest kernels"); kept,
        # the gradient of 64 x 1024 steps ran 1.57 times faster, with 4.5 times the
        # temporary memory (in-process A/B, 2026-12-24)
        return dk.renormalize(rk4_step_looped(f, y, dt, remat=True,
                                              saved_names=(AIR_VELOCITY, LOADS)))

    args = (prep, ctrl, wind, dt)
    if envelope is None:
        def step(y, k):
            return one_step(args, y, k)

        carry0 = y0
    else:
        masked_step = masked(one_step)
        i32 = jnp.int32
        flags0 = envelope.violations(y0, wind_at(wind, 0))
        ok0 = _finite_lanes(y0, n_lanes)
        first_bad0 = jnp.where(ok0, i32(-1), i32(0))
        first_env0 = jnp.where(ok0 & (flags0 != 0), i32(0), i32(-1))
        carry0 = (y0, first_bad0, first_env0, jnp.where(first_env0 == 0, flags0, i32(0)))

        def step(carry, k):
            y, first_bad, first_env, env_flags = carry
            new = masked_step(args, y, k)
            diverged = first_bad >= 0
            ok = _finite_lanes(new, n_lanes)
            hold = diverged | ~ok
            y = jax.tree.map(lambda a, b: jnp.where(hold, a, b), y, new)
            first_bad = jnp.where(~diverged & ~ok, (k + 1).astype(i32), first_bad)
            flags = envelope.violations(y, wind_at(wind, k))
            leaves = (first_env < 0) & ok & ~diverged & (flags != 0)
            first_env = jnp.where(leaves, (k + 1).astype(i32), first_env)
            env_flags = jnp.where(leaves, flags, env_flags)
            return (y, first_bad, first_env, env_flags)

    def state_of(carry):
        return carry if envelope is None else carry[0]

    def steps(carry, k0, n):  # n steps from step k0
        if n == 1:
            return step(carry, k0)
        carry, _ = jax.lax.scan(lambda c, k: (step(c, k), None), carry, k0 + jnp.arange(n))
        return carry

    # segments shorter than a recording interval (a loss on the last state, say) are
    # rematerialised inside it; longer ones are groups of recordings (below)
    inner = (checkpoint_every if checkpoint_every is not None and checkpoint_every < save_every
             else None)

    def record(carry, k0):
        if inner is None:
            carry = steps(carry, k0, save_every)
        else:
            segment = jax.checkpoint(lambda c, k: (steps(c, k, inner), None),
                                     prevent_cse=False)
            carry, _ = jax.lax.scan(segment, carry, k0 + inner * jnp.arange(save_every // inner))
        y = state_of(carry)
        return carry, (y if n_lanes else _pack(y))

    n_rec = n_steps // save_every
    per_group = (n_rec if checkpoint_every is None or inner is not None
                 else checkpoint_every // save_every)

    def group(carry, g):
        return jax.lax.scan(record, carry, (g * per_group + jnp.arange(per_group)) * save_every)

    if checkpoint_every is not None and inner is None:
        group = jax.checkpoint(group, prevent_cse=False)
    carry, traj = jax.lax.scan(group, carry0, jnp.arange(n_rec // per_group))
    traj = jax.tree.map(lambda a: a.reshape((n_rec,) + a.shape[2:]), traj)
    if not n_lanes:
        traj = _unpack(traj, y0)
    traj = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), y0, traj)
    if envelope is None:
        return traj
    _, first_bad, first_env, env_flags = carry
    return traj, SimStatus(finite=first_bad < 0, first_bad_step=first_bad,
                           envelope_ok=first_env < 0, first_out_of_envelope_step=first_env,
                           envelope_flags=env_flags)
