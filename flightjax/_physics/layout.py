"""The kernels' array layout: components first, lanes last (docs/model.md, "Layout").

Every physics kernel of flightjax works on one layout, for one aircraft and for a batch:

- a per-aircraft quantity has the *lane shape* ``L``: ``()`` for one aircraft, ``(B,)`` for
  a batch of ``B`` aircraft;
- a vector or matrix puts its components first: a velocity is ``(3, *L)``, a quaternion
  ``(4, *L)``, an inertia tensor ``(3, 3, *L)``;
- a per-element quantity (surfaces, propellers) is ``(n, *L)``, a per-element vector
  ``(3, n, *L)``;
- a coefficient shared by every aircraft of a batch has size-1 lane axes and broadcasts.

With the lanes last every operation of a batch is an elementwise loop over ``B``
contiguous values (the CPU's vector registers hold 8 or 16 of them); for one aircraft the
surfaces are the lanes. ``jax.vmap`` of a kernel written for one aircraft would put the
batch first and leave the tiny component axes as the inner loops.

The public pytrees (:class:`flightjax.Aircraft`, :class:`flightjax.State`) keep their
natural layout (components last, ``(n_surfaces, 3)``); :func:`to_kernel` converts a leaf.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

__all__ = ["to_kernel", "keep", "total", "where"]


def to_kernel(x, n_comp: int, n_lanes: int, batched: bool, *, reverse: bool = False):
    """One public leaf in the kernel layout. (docs/model.md, section 9)

    **Arguments:**

    - `x`: an array ``(*B, *E, *C)``: ``B`` the batch axis (one, if `batched`), ``E`` the
      element axes (none, or ``(n,)`` for a stack of surfaces or propellers), ``C`` the
      last `n_comp` component axes.
    - `n_comp`: number of trailing component axes (0 scalar, 1 vector, 2 matrix).
    - `n_lanes`: 1 for a batch layout (lane shape ``(B,)``), 0 for one aircraft (``()``).
    - `batched`: whether `x` has the leading batch axis (else it is shared by the lanes
      and gets size-1 lane axes).
    - `reverse`: reverse the order of the component axes (a matrix ``[i, j]`` becomes
      ``[j, i]``, e.g. a surface frame whose columns are its axes becomes axis-first).

    **Returns:** ``(*C, *E, *L)`` (``C`` reversed with `reverse`).
    """
    x = jnp.asarray(x)
    nd = x.ndim
    comp = list(range(nd - n_comp, nd))
    if reverse:
        comp = comp[::-1]
    lead = list(range(1 if batched else 0))
    elems = [a for a in range(nd) if a not in comp and a not in lead]
    x = jnp.transpose(x, comp + elems + lead)
    if batched and not n_lanes:
        return x[..., 0]
    if not batched and n_lanes:
        return x.reshape(x.shape + (1,) * n_lanes)
    return x


def keep(x, one):
    """`x` unchanged, materialised in memory when `one` is a runtime 1.0 (else None: `x`).
    (docs/model.md, section 9)

    XLA:CPU has no multi-output fusion: a cheap value with several consumers is fused
    into (recomputed by) each of them, and the recomputation compounds through the RK
    stages (``lax.optimization_barrier`` is removed before fusion on CPU). XLA does not
    duplicate an *expensive* op, and ``x / one`` is one: exact (division by 1 is exact in
    IEEE arithmetic, and so are both of its derivatives) and about one vector instruction.
    """
    return x if one is None else x / one


def total(x):
    """Sum over the leading (element) axis as a chain of adds: it fuses into one
    vectorised elementwise loop over the lanes (an XLA:CPU ``reduce`` over the major axis
    runs several times slower). ``(n, ...) -> (...)``; 0 for ``n = 0``. Without lanes
    (``(n,) -> ()``, one aircraft) it is one reduce.
    (docs/model.md, section 9)"""
    if x.shape[0] == 0:
        return jnp.zeros(x.shape[1:], x.dtype)
    if x.ndim == 1:  # one aircraft: no lanes to vectorise over; one reduce, not n - 1 ops
        return jnp.sum(x)
    out = x[0]
    for k in range(1, x.shape[0]):
        out = out + x[k]
    return out


def where(condition, x, y):
    """``jnp.where(condition, x, y)``, traced inline: one ``select_n`` in the caller's
    program. (``jnp.where`` traces a nested program of its own; one RK4 step of the kernel
    had some 250 of them, which cost trace and lowering time and nothing at run time.) The
    same broadcasting and result dtype as ``jnp.where``; where that result would be weakly
    typed (both branches Python scalars or weak arrays) it is ``jnp.where`` itself.
    (docs/model.md, section 9)"""
    dtype, weak = jax.dtypes.result_type(x, y, return_weak_type_flag=True)
    if weak:
        return jnp.where(condition, x, y)
    condition = jnp.asarray(condition)
    if condition.dtype != jnp.bool_:
        condition = condition != 0
    shape = jnp.broadcast_shapes(condition.shape, jnp.shape(x), jnp.shape(y))
    x, y = (jnp.broadcast_to(lax.convert_element_type(v, dtype), shape) for v in (x, y))
    return lax.select(jnp.broadcast_to(condition, shape), x, y)
