"""Fixed-step classical Runge-Kutta integration, generic over pytrees (docs/model.md,
section 6)."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

__all__ = ["rk4_step", "rk4_step_looped"]


def _axpy(a, x, y):
    """``y + a * x`` leafwise."""
    return jax.tree.map(lambda xi, yi: yi + a * xi, x, y)


def rk4_step(f: Callable, y, dt):
    """One classical fourth-order Runge-Kutta step of ``dy/dt = f(y)``.

    **Arguments:**

    - `f`: the derivative, a pytree -> pytree of the same structure.
    - `y`: the current value, any pytree of arrays.
    - `dt`: the step, scalar.

    **Returns:** ``y(t + dt)``, with a local error of ``O(dt^5)`` (global ``O(dt^4)``).
    Time-dependent inputs are held constant over the step by closing over them in `f`.
    """
    k1 = f(y)
    k2 = f(_axpy(dt / 2, k1, y))
    k3 = f(_axpy(dt / 2, k2, y))
    k4 = f(_axpy(dt, k3, y))
    incr = jax.tree.map(lambda a, b, c, d: (a + 2 * b + 2 * c + d) / 6, k1, k2, k3, k4)
    return _axpy(dt, incr, y)


def rk4_step_looped(f: Callable, y, dt, *, remat: bool = False, saved_names=()):
    """:func:`rk4_step` with the four stages as one ``lax.scan`` over the stage index.

    The derivative `f` is traced and compiled once instead of four times: a quarter of
    the program and of its compile time (the rollouts of :func:`flightjax.simulate` and
    :func:`flightjax.simulate_batch` use it). Stage input ``y + a_i k_(i-1)`` with
    ``a = (0, dt/2, dt/2, dt)`` and sum ``((k1 + 2 k2) + 2 k3) + k4``: the operations of
    :func:`rk4_step` in the same order, so the two agree to rounding (XLA may fuse them
    differently). The stage coefficients are computed from the loop counter, not sliced
    from an array: a dynamic slice fused into a kernel's loops keeps XLA:CPU from
    vectorising them.

    **Arguments:** as :func:`rk4_step`; `remat`: rematerialise each stage under reverse
    mode (``jax.checkpoint``): the backward pass keeps the stage inputs, not every
    intermediate of `f`; `saved_names`: with `remat`, the intermediates of `f` named
    with ``jax.ad_checkpoint.checkpoint_name`` that the backward pass keeps as well
    (``save_only_these_names``) instead of recomputing them.

    **Returns:** ``y(t + dt)``.
    """
    zero = jax.tree.map(jnp.zeros_like, y)
    dtype = jnp.result_type(*jax.tree.leaves(y))
    dt = jnp.asarray(dt, dtype)
    half = 0.5 * dt
    if remat:
        policy = (jax.checkpoint_policies.save_only_these_names(*saved_names)
                  if saved_names else None)
        f = jax.checkpoint(f, prevent_cse=False, policy=policy)

    def stage(carry, _):
        i, k_prev, acc = carry
        a = jnp.where(i == 0, jnp.zeros((), dtype), jnp.where(i == 3, dt, half))
        w = jnp.where((i == 0) | (i == 3), jnp.ones((), dtype), jnp.full((), 2.0, dtype))
        k = f(_axpy(a, k_prev, y))
        return (i + 1, k, jax.tree.map(lambda s, ki: s + w * ki, acc, k)), None

    (_, _, acc), _ = jax.lax.scan(stage, (jnp.int32(0), zero, zero), None, length=4)
    return _axpy(dt, jax.tree.map(lambda s: s / 6, acc), y)
