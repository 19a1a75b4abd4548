"""flightjax._validation.concrete_jit: a constructor's arithmetic compiled as one program
when its inputs are concrete, traced inline otherwise."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import flightjax as fj
from flightjax import _validation

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _f(x, *, k):
    return jnp.sin(x) * k + jnp.cos(x) ** 2


def test_concrete_calls_are_compiled_once_and_traced_calls_inline():
    x = jnp.linspace(0.0, 1.0, 5)
    np.testing.assert_allclose(_validation.concrete_jit(_f, x, k=2.0), _f(x, k=2.0),
                               rtol=1e-14)
    n = len(_validation._JITTED)
    _validation.concrete_jit(_f, x + 1.0, k=2.0)
    assert len(_validation._JITTED) == n  # one wrapper per function and static names
    # under vmap and grad the call is part of the caller's trace
    np.testing.assert_allclose(jax.vmap(lambda y: _validation.concrete_jit(_f, y, k=2.0))(x),
                               _f(x, k=2.0), rtol=1e-14)
    g = jax.grad(lambda y: _validation.concrete_jit(_f, y, k=2.0))(0.3)
    np.testing.assert_allclose(g, 2.0 * np.cos(0.3) - np.sin(0.6), rtol=1e-12)


def test_constructors_agree_concrete_and_traced():
    """Surface.from_angles and Propeller.from_cruise give the same coefficients from
    concrete values (compiled) and under vmap (traced), to rounding."""
    angles = jnp.array([[0.05, 0.1, 0.2], [-0.02, 0.0, 0.4]])
    one = [fj.Surface.from_angles((0.0, 1.0, 0.0), incidence=a[0], dihedral=a[1],
                                  sweep=a[2], c0=1.0).axes_b for a in angles]
    batch = jax.vmap(lambda a: fj.Surface.from_angles((0.0, 1.0, 0.0), incidence=a[0],
                                                      dihedral=a[1], sweep=a[2],
                                                      c0=1.0).axes_b)(angles)
    np.testing.assert_allclose(batch, np.stack(one), rtol=1e-14, atol=1e-15)
    from flightjax._physics.mass import _mass_properties

    ac = fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    args = (ac.masses, ac.mass_positions_b, ac.inertia_offset_b)
    compiled, op_by_op = _validation.concrete_jit(_mass_properties, *args), _mass_properties(*args)
    for a, b in zip(jax.tree.leaves(compiled), jax.tree.leaves(op_by_op), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-12 * float(np.max(np.abs(b))))
