"""Small-vector algebra in the kernel layout (components first, any lanes after them;
docs/model.md, section 9).

A "vector" is anything indexable by 0, 1, 2 whose entries broadcast together: a
``(3, *L)`` array or a 3-tuple of ``L``-shaped arrays; a "matrix" is indexable as
``M[i][j]``. The results are tuples, so that XLA sees elementwise sums of products (which
it fuses into one loop over the lanes) rather than small ``dot`` operations. Stack a
result with ``jnp.stack`` where an array is needed.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["components", "cross", "dot", "matvec", "transpose"]


def components(v) -> tuple:
    """The entries of a vector (or the rows of a matrix) along its first axis, as a tuple:
    an array is split once (one ``unstack``; indexing ``v[i]`` at each use would trace a
    ``slice`` and a ``squeeze`` every time, which inflates trace and compile time); a tuple
    or list is returned as it is. (docs/model.md, section 9)"""
    if isinstance(v, (tuple, list)):
        return tuple(v)
    return tuple(jnp.unstack(v))


def cross(a, b):
    """``a x b`` as a 3-tuple. (docs/model.md, section 9)"""
    a, b = components(a), components(b)
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dot(a, b):
    """``a . b``. (docs/model.md, section 9)"""
    a, b = components(a), components(b)
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def matvec(M, v):
    """``M @ v`` as a 3-tuple (``M[i][j]``, ``v[j]``). (docs/model.md, section 9)"""
    M, v = [components(row) for row in components(M)], components(v)
    return tuple(M[i][0] * v[0] + M[i][1] * v[1] + M[i][2] * v[2] for i in range(3))


def transpose(M):
    """``M^T`` as nested tuples. (docs/model.md, section 9)"""
    M = [components(row) for row in components(M)]
    return tuple(tuple(M[j][i] for j in range(3)) for i in range(3))
