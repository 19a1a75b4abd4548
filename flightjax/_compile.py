"""Compiler options for a user's own ``jax.jit`` of flightjax over a fixed aircraft
(docs/performance.md, "Compiler options").

:data:`COMPILER_OPTIONS` is XLA:CPU's fast-math mode with every IEEE guarantee that
changes *what* is computed kept: NaNs and infinities are honoured (a NaN still
propagates, ``inf`` compares as it should), divisions are exact (no approximate
reciprocals), and ``exp``, ``log``, ``tanh``, ... are the accurate ones. What remains is
the freedom to reassociate and contract (``a * b + c`` as one fused multiply-add) and to
ignore the sign of zero: results differ from a strict compile at the level of rounding,
and are the same on every run of the same program.

Pass it to the ``jax.jit`` of a program that closes over the aircraft (its coefficients
then are constants of the program)::

    run = jax.jit(lambda s: fj.simulate(ac, s, dt, n, controls=c),
                  compiler_options=fj.COMPILER_OPTIONS)

XLA then folds and merges the constant arithmetic of the surfaces and the propeller, and
one aircraft's rollout and a batch of 4096 run about 1.8 times as fast (measured in
docs/performance.md). With the aircraft as an argument of the program (flightjax's own
entry points, or a fit's parameters) it gains nothing measurable, which is why flightjax
does not apply it by default. It is a dict for ``jax.jit``; nothing of JAX's
configuration changes.
"""

from __future__ import annotations

__all__ = ["COMPILER_OPTIONS"]

#: XLA:CPU fast math with NaNs, infinities, division and functions honoured.
COMPILER_OPTIONS: dict[str, bool] = {
    "xla_cpu_enable_fast_math": True,
    "xla_cpu_fast_math_honor_nans": True,
    "xla_cpu_fast_math_honor_infs": True,
    "xla_cpu_fast_math_honor_division": True,
    "xla_cpu_fast_math_honor_functions": True,
}
