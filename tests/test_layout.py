"""The kernel layout's helpers (flightjax/_physics/layout.py, linalg.py): the inline
``where`` is ``jnp.where`` (values, dtypes, broadcasting, derivatives) without a nested
program; the small-vector algebra is numpy's on arrays and on tuples of components."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from flightjax._physics.layout import where
from flightjax._physics.linalg import components, cross, dot, matvec, transpose


def _nested_jits(f, *args):
    return sum(e.primitive.name in ("jit", "pjit") for e in jax.make_jaxpr(f)(*args).eqns)


@pytest.mark.parametrize("case", ["arrays", "scalar branch", "broadcast", "float32 array",
                                  "both scalars", "weak array", "integer condition"])
def test_where_is_jnp_where(case):
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.normal(size=(3, 4)))
    y = jnp.asarray(rng.normal(size=(3, 4)))
    c = x > 0
    args = {"arrays": (c, x, y), "scalar branch": (c, x, 0.0),
            "broadcast": (c[:, :1], x[:1], y), "float32 array": (c, x.astype(jnp.float32), 1.5),
            "both scalars": (c, 1.0, 0.0), "weak array": (c, jnp.asarray(2.0), 0.0),
            "integer condition": (jnp.arange(12).reshape(3, 4) % 3, x, y)}[case]
    got, want = where(*args), jnp.where(*args)
    assert got.shape == want.shape and got.dtype == want.dtype
    assert jax.dtypes.result_type(got, return_weak_type_flag=True)[1] == \
        jax.dtypes.result_type(want, return_weak_type_flag=True)[1]
    np.testing.assert_array_equal(got, want)


def test_where_traces_inline_and_differentiates_in_both_modes():
    x = jnp.linspace(-1.0, 1.0, 7)

    def f(x):
        return where(x > 0, x * x, jnp.sin(x))

    assert _nested_jits(f, x) == 0
    assert _nested_jits(lambda x: jnp.where(x > 0, x * x, jnp.sin(x)), x) == 1
    check_grads(f, (x + 0.05,), order=2, modes=("fwd", "rev"))
    np.testing.assert_allclose(jax.grad(lambda x: jnp.sum(f(x)))(x),
                               np.where(np.asarray(x) > 0, 2 * x, np.cos(x)), rtol=1e-14)


@pytest.mark.parametrize("as_tuple", [False, True])
def test_vector_algebra_is_numpy(as_tuple):
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(3, 5)), rng.normal(size=(3, 5))  # components first, 5 lanes
    M = rng.normal(size=(3, 3, 5))

    def arg(x):
        return tuple(jnp.asarray(x)) if as_tuple else jnp.asarray(x)

    want_cross = np.cross(a, b, axis=0)
    want_matvec = np.einsum("ijl,jl->il", M, a)
    np.testing.assert_allclose(np.stack(cross(arg(a), arg(b))), want_cross, rtol=1e-14)
    np.testing.assert_allclose(dot(arg(a), arg(b)), np.sum(a * b, axis=0), rtol=1e-14)
    Mt = M if not as_tuple else tuple(tuple(jnp.asarray(M[i, j]) for j in range(3))
                                      for i in range(3))
    np.testing.assert_allclose(np.stack(matvec(Mt, arg(a))), want_matvec, rtol=1e-14)
    np.testing.assert_allclose(np.stack([np.stack(r) for r in transpose(Mt)]),
                               np.swapaxes(M, 0, 1), rtol=0)
    assert len(components(arg(a))) == 3
    # each component is taken out once (M, its 3 rows and v: at most 15 slices, or 5
    # unstacks where jax has the primitive), not at each use (27)
    prims = [e.primitive.name for e in jax.make_jaxpr(lambda M, v: matvec(M, v))(
        jnp.asarray(M), jnp.asarray(a)).eqns]
    assert prims.count("slice") + prims.count("unstack") <= 15
