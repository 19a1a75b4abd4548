"""Rollouts: fixed-step RK4 under ``lax.scan``, compiled once per shape."""

from __future__ import annotations

import collections

import jax
import jax.numpy as jnp
import numpy as np

from ._validation import InputError, as_array, is_concrete
from .aircraft import Aircraft
from .controls import Controls
from .dynamics import state_derivative
from .integrator import renormalize, rk4_step, rk4_step_looped
from .state import State

__all__ = ["simulate", "step"]

#: How many times each compiled entry point has been traced (for recompile tests).
TRACE_COUNTS: collections.Counter = collections.Counter()


def _step(aircraft, mp, state, controls, wind_w, dt, *, looped=False):
    def f(y):
        return state_derivative(aircraft, mp, y, controls, wind_w)

    return renormalize((rk4_step_looped if looped else rk4_step)(f, state, dt))


def step(aircraft: Aircraft, state: State, dt, controls: Controls | None = None,
         wind_w=None) -> State:
    """One RK4 step of one aircraft, quaternion renormalised (not compiled: use inside
    your own ``jit``; :func:`simulate` is the compiled rollout).

    **Arguments:** as for :func:`simulate`, with scalar controls and a ``(3,)`` wind.

    **Returns:** the :class:`State` after `dt` seconds.
    """
    controls = Controls() if controls is None else controls
    wind_w = jnp.zeros(3, state.v_w.dtype) if wind_w is None else jnp.asarray(wind_w)
    return _step(aircraft, aircraft.mass_properties(), state, controls, wind_w, dt)


def _rollout_impl(aircraft, state0, dt, controls, wind_w, n_steps):
    TRACE_COUNTS["simulate"] += 1
    mp = aircraft.mass_properties()  # once per rollout; depends only on the masses
    ctrl_series = jax.tree.map(lambda x: x.ndim > 0, controls)
    wind_series = wind_w.ndim == 2

    def body(state, k):
        c = jax.tree.map(lambda x, s: x[k] if s else x, controls, ctrl_series)
        w = wind_w[k] if wind_series else wind_w
        new = _step(aircraft, mp, state, c, w, dt, looped=True)
        return new, new

    _, traj = jax.lax.scan(body, state0, jnp.arange(n_steps))
    return jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), state0, traj)


_rollout = jax.jit(_rollout_impl, static_argnames=("n_steps",))


def simulate(aircraft: Aircraft, state0: State, dt, n_steps: int,
             controls: Controls | None = None, wind_w=None) -> State:
    """Roll one aircraft forward with fixed-step RK4.

    **Arguments:**

    - `aircraft`: the :class:`Aircraft` parameters.
    - `state0`: the initial :class:`State`.
    - `dt`: step, s (a traced value: changing it does not recompile).
    - `n_steps`: number of steps (static: one compilation per value).
    - `controls`: a :class:`Controls` whose fields are scalars (constant) or have shape
      ``(n_steps,)`` (one value per step); default: all zero.
    - `wind_w`: wind, m/s, world axes: ``(3,)`` constant or ``(n_steps, 3)`` per step;
      default still air.

    **Returns:** a :class:`State` whose leaves have a leading time axis of length
    ``n_steps + 1`` (the initial state first), sampled every `dt`.

    Compiled with ``jax.jit`` on first use for each shape; works under ``vmap`` (over
    states, aircraft, controls), ``grad`` and an outer ``jit``. Concrete inputs are
    validated first and raise :class:`flightjax.InputError` naming the field.
    """
    if not isinstance(n_steps, int) or isinstance(n_steps, bool) or n_steps < 1:
        raise InputError(f"n_steps: must be a positive integer, got {n_steps!r}")
    state0.validate(aircraft.n_propellers)
    dt = as_array("dt", dt, ())
    if is_concrete(dt) and not float(dt) > 0:
        raise InputError(f"dt: must be > 0, got {float(dt)!r}")
    controls = Controls() if controls is None else controls
    controls = controls.validated(n_steps)
    dtype = state0.v_w.dtype
    if wind_w is None:
        wind_w = jnp.zeros(3, dtype)
    else:
        shape = (3,) if np.ndim(wind_w) == 1 else (n_steps, 3)
        wind_w = as_array("wind_w", wind_w, shape)
    return _rollout(aircraft, state0, dt, controls, wind_w, n_steps=n_steps)
