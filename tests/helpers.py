"""Shared test helpers: tolerances by dtype, small reference bodies, and `check_grads` of a
compiled function."""

import jax
import jax.numpy as jnp
import jax.test_util
import numpy as np

import flightjax as fj

#: Relative tolerances for comparisons against closed forms, by dtype.
RTOL = {jnp.float32: 1e-5, jnp.float64: 1e-12}


def check_grads_compiled(f, args, **kwargs):
    """:func:`jax.test_util.check_grads` of ``jax.jit(f)``: the same derivatives (a JVP or VJP
    of a compiled function is the compiled JVP or VJP of the function), checked against
    the same finite differences, but each evaluation runs one compiled program instead of
    the function's operations dispatched one by one. For a whole kernel (the state
    derivative, the mass properties, a propulsion kernel): in float64 the control
    slipstream's check took 28 s eagerly and 8 s compiled; for a small function (a
    rotation, one engine's torque) compiling its derivative programs costs more than
    dispatching them, and the tests call check_grads itself. `args` are arrays or
    numbers, as for check_grads."""
    jax.test_util.check_grads(jax.jit(f), args, **kwargs)


def principal_body(moments=(1.0, 2.0, 3.0)):
    """Point masses whose inertia about the CG is diag(moments) exactly.

    Three pairs of equal masses m at +-a e_x, +-b e_y, +-c e_z: I_xx = 2 m (b^2 + c^2) etc.
    """
    I1, I2, I3 = moments
    s = (I1 + I2 + I3) / 4.0  # = m (a^2 + b^2 + c^2) with m = 1
    a2, b2, c2 = s - I1 / 2, s - I2 / 2, s - I3 / 2
    assert min(a2, b2, c2) >= 0, "moments violate the triangle inequality"
    a, b, c = np.sqrt([a2, b2, c2])
    pos = np.array([[a, 0, 0], [-a, 0, 0], [0, b, 0], [0, -b, 0], [0, 0, c], [0, 0, -c]])
    return fj.Aircraft.from_masses(np.ones(6), pos)


def assert_identical_trees(a, b):
    """`a` and `b` (e.g. an aircraft and the same one saved and loaded back) have the same
    pytree structure and bit-identical leaves: a config writes every float as its shortest
    exact repr, and reading it back is not a computation (no compiled program)."""
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


#: Counts recorded by the reliability tests (states tried, corruptions tried, kills
#: survived); ``conftest.py`` prints them in the terminal summary.
RELIABILITY_COUNTS: dict[str, int] = {}


def record_count(name: str, n: int) -> None:
    """Add `n` to the reliability count `name` (printed at the end of the test run)."""
    RELIABILITY_COUNTS[name] = RELIABILITY_COUNTS.get(name, 0) + int(n)
