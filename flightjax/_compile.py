"""How flightjax compiles its programs: :func:`jit`, ``jax.jit`` with
:data:`COMPILER_OPTIONS` (docs/performance.md, "Compiler options").

XLA:CPU's fast-math mode with every IEEE guarantee that changes *what* is computed kept:
NaNs and infinities are honoured (a NaN still propagates, ``inf`` compares as it should),
divisions are exact (no approximate reciprocals), and ``exp``, ``log``, ``tanh``, ...
are the accurate ones. What remains is the freedom to reassociate and contract
(``a * b + c`` as one fused multiply-add) and to ignore the sign of zero: results differ
from strict evaluation at the level of rounding, and are the same on every run of the
same program. On the kernels of flightjax it halves the time of a batched rollout and
shortens compiles by a quarter (measured in docs/performance.md).

The options are per program: nothing of JAX's global configuration changes. They apply
to flightjax's own entry points (``simulate``, ``simulate_batch``, ``trim``, ``fit``,
``polar``, the YASim solver and tables) when they are called directly. Called inside a
user's own ``jax.jit`` (or ``vmap``, ``grad``, ...) they run as part of that program,
under its options: pass ``compiler_options=flightjax.COMPILER_OPTIONS`` to the outer
``jax.jit`` to get the same. Set ``FLIGHTJAX_STRICT_IEEE=1`` before importing flightjax
to compile everything strictly.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable

import jax

__all__ = ["COMPILER_OPTIONS", "jit"]

#: XLA:CPU options of flightjax's programs (empty with ``FLIGHTJAX_STRICT_IEEE=1``).
COMPILER_OPTIONS: dict[str, bool] = {} if os.environ.get(
    "FLIGHTJAX_STRICT_IEEE", "").strip() not in ("", "0") else {
    "xla_cpu_enable_fast_math": True,
    "xla_cpu_fast_math_honor_nans": True,
    "xla_cpu_fast_math_honor_infs": True,
    "xla_cpu_fast_math_honor_division": True,
    "xla_cpu_fast_math_honor_functions": True,
}


def jit(fun: Callable | None = None, **kwargs):
    """``jax.jit(fun, **kwargs)`` that compiles with :data:`COMPILER_OPTIONS` where it is the
    top-level program; usable as a decorator with or without arguments.

    JAX accepts compiler options only on a top-level ``jit``: called with traced arguments
    (inside a user's ``jax.jit``, ``vmap``, ``grad``, ...) the function runs as a plain
    ``jax.jit``, whose code the enclosing program compiles with its own options. Both are
    the same traced function, so they trace alike and give the same results to rounding.
    """
    if fun is None:
        return lambda f: jit(f, **kwargs)
    plain = jax.jit(fun, **kwargs)
    if not COMPILER_OPTIONS:
        return plain
    fast = jax.jit(fun, compiler_options=dict(COMPILER_OPTIONS), **kwargs)

    @functools.wraps(fun)
    def call(*args, **kw):
        traced = any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves((args, kw)))
        return (plain if traced else fast)(*args, **kw)

    call.plain, call.fast = plain, fast
    call.lower = fast.lower
    return call
