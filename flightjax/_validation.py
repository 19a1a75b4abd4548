"""Input checks that run before any JAX trace.

Every public constructor and entry point of flightjax validates its concrete inputs here and
raises :class:`InputError` with the *path* of the offending field and the offending value,
e.g. ``masses[2]: must be > 0, got -1.0``. Values that are JAX tracers (an aircraft built
inside ``jit`` or ``vmap``) cannot be inspected; their checks are skipped, and their shapes,
which are static, are still checked.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["InputError"]


class InputError(ValueError):
    """Invalid input to flightjax: the message starts with the field's path."""


def is_concrete(x) -> bool:
    """True when ``x`` holds values we can look at (not a tracer)."""
    return not isinstance(x, jax.core.Tracer)


_JITTED: dict = {}


def concrete_jit(fn, *args, **static):
    """``fn(*args, **static)``: compiled as one program when every array argument is
    concrete (a constructor's arithmetic, op by op, would compile one small program per
    operation: loading the C172 config compiled 76), else traced inline (under ``jit``,
    ``vmap`` or a gradient). `static` are hashable keyword arguments."""
    if not all(is_concrete(x) for x in jax.tree.leaves(args)):
        return fn(*args, **static)
    key = (fn, tuple(sorted(static)))
    if key not in _JITTED:
        _JITTED[key] = jax.jit(fn, static_argnames=tuple(sorted(static)))
    return _JITTED[key](*args, **static)


def host_or_traced(x, dtype):
    """`x` as an array of `dtype`: a NumPy array when concrete (for arguments passed
    straight to a compiled program, which transfers them in one go: an eager ``jnp``
    operation costs a dispatch of its own, tens of microseconds each, and one
    aircraft's call of :func:`flightjax.simulate` made about 36), a ``jnp`` array
    under a trace."""
    if is_concrete(x):
        return np.asarray(x, dtype)
    return jnp.asarray(x, dtype)


def float_dtype():
    """The default float dtype: float32, or float64 when JAX's x64 mode is on (JAX's
    canonical dtype of float64; ``jnp.result_type(float)`` is the same, 15 times slower:
    every input check asks)."""
    return jax.dtypes.canonicalize_dtype(np.float64)


def _fmt(value) -> str:
    a = np.asarray(value)
    if a.ndim == 0:
        return repr(a.item())
    return np.array2string(a, precision=6, threshold=12)


def _where_bad(name: str, bad: np.ndarray) -> str:
    """Name the first offending element: ``name[2]`` or ``name[1, 0]``."""
    if bad.ndim == 0:
        return name
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{name}[{', '.join(map(str, idx))}]"


def as_array(name: str, x, shape: Sequence[int | None] | None = None, *, finite: bool = True,
             host: bool = False):
    """Convert ``x`` to a float array of the default dtype, checking shape and finiteness.

    **Arguments:**

    - `name`: the field's path, used in error messages.
    - `x`: array-like.
    - `shape`: expected shape; ``None`` entries match any length.
    - `finite`: reject NaN and inf.
    - `host`: return a concrete value as a NumPy array (no device transfer: for arguments
      passed straight to a compiled function, which transfers them in one go).
    """
    if isinstance(x, str | bytes):
        raise InputError(f"{name}: must be a number or array of numbers, got {x!r}")
    if is_concrete(x):
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{name}: must be a number or array of numbers, got {x!r}") from None
        a_in = _in_range(name, a, float_dtype())
        out = (np.asarray(a_in, dtype=float_dtype()) if host
               else jnp.asarray(a_in, dtype=float_dtype()))
    else:
        out = jnp.asarray(x)
        if not jnp.issubdtype(out.dtype, jnp.floating):
            out = out.astype(float_dtype())
        a = None
    if shape is not None:
        ok = len(out.shape) == len(shape) and all(
            s is None or s == t for s, t in zip(shape, out.shape, strict=True)
        )
        if not ok:
            want = str(tuple("N" if s is None else s for s in shape)).replace("'", "")
            raise InputError(f"{name}: expected shape {want}, got {tuple(out.shape)}")
    if finite and a is not None:
        bad = ~np.isfinite(a)
        if bad.any():
            raise InputError(
                f"{_where_bad(name, bad)}: must be finite, got {_fmt(a[bad].flat[0])}"
            )
    return out


def _in_range(name: str, a: np.ndarray, dtype) -> np.ndarray:
    """`a` (float64) converted to `dtype`, raising InputError where a finite value would
    overflow to inf (float32: beyond 3.4e38)."""
    big = np.isfinite(a) & (np.abs(a) > np.finfo(dtype).max)
    if big.any():
        raise InputError(f"{_where_bad(name, big)}: {_fmt(a[big].flat[0])} is beyond the "
                         f"{np.dtype(dtype).name} range (|x| <= {np.finfo(dtype).max:.3g}); "
                         "enable float64 with jax.config.update('jax_enable_x64', True)")
    return a


def _check(name: str, x, bad_fn, what: str) -> None:
    if not is_concrete(x):
        return
    a = np.asarray(x, dtype=float)
    bad = bad_fn(a)
    if np.any(bad):
        bad = np.broadcast_to(bad, a.shape)
        raise InputError(f"{_where_bad(name, bad)}: must be {what}, got {_fmt(a[bad].flat[0])}")


def require_positive(name: str, x) -> None:
    """Every element of ``x`` > 0."""
    _check(name, x, lambda a: ~(a > 0), "> 0")


def require_nonnegative(name: str, x) -> None:
    """Every element of ``x`` >= 0."""
    _check(name, x, lambda a: ~(a >= 0), ">= 0")


def require_below(name: str, x, hi: float) -> None:
    """Every element of ``x`` < ``hi``."""
    _check(name, x, lambda a: ~(a < hi), f"< {hi}")


def require_range(
    name: str, x, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False
) -> None:
    """Every element of ``x`` in the interval ``lo .. hi`` (open or closed at each end)."""

    def bad(a):
        above = a > lo if lo_open else a >= lo
        below = a < hi if hi_open else a <= hi
        return ~(above & below)

    interval = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
    _check(name, x, bad, f"in {interval}")


def require_orthonormal(name: str, R, atol: float = 1e-6) -> None:
    """``R`` (3, 3) is a proper rotation matrix: ``R^T R = 1`` and ``det R = +1``."""
    if not is_concrete(R):
        return
    a = np.asarray(R, dtype=float)
    err = np.max(np.abs(a.T @ a - np.eye(3)))
    if err > atol:
        raise InputError(
            f"{name}: must be orthonormal (R^T R = I), got max |R^T R - I| = {err:.3g}"
        )
    det = np.linalg.det(a)
    if det < 0:
        raise InputError(f"{name}: must be a proper rotation (det = +1), got det = {det:.6g}")


def require_unit_vector(name: str, x, atol: float = 1e-6) -> None:
    """``x`` (3,) has unit norm to ``atol`` (an axis: a thrust line, a rotor axis)."""
    if not is_concrete(x):
        return
    norm = float(np.linalg.norm(np.asarray(x, dtype=float)))
    if abs(norm - 1.0) > atol:
        raise InputError(f"{name}: must be a unit vector, got norm {norm:.6g}")


def stack_modules(cls, items, what: str, noun: str):
    """Stack modules of class `cls` into one whose leaves have a leading ``(n,)`` axis;
    `what` names the list in errors (``"jets"``), `noun` one of its items (``"jet"``).
    Raises :class:`InputError` for an empty list or an item of another class."""
    items = list(items)
    if not items:
        raise InputError(f"{what}: need at least one {noun} to stack")
    if not all(isinstance(x, cls) for x in items):
        kinds = sorted({type(x).__name__ for x in items})
        raise InputError(f"{what}: all must be {cls.__name__}, got {kinds}")
    return jax.tree.map(lambda *xs: jnp.stack(xs), *items)


def require_unit_quaternion(name: str, q, atol: float = 1e-6) -> None:
    """``q`` (..., 4) has unit norm to ``atol``."""
    if not is_concrete(q):
        return
    a = np.asarray(q, dtype=float)
    n = np.linalg.norm(a, axis=-1)
    bad = np.abs(n - 1.0) > atol
    if np.any(bad):
        raise InputError(f"{name}: must be a unit quaternion, got norm {_fmt(n[bad].flat[0])}")
