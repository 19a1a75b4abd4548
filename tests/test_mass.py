import pathlib

import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj

from .helpers import check_grads_compiled


def test_cube_of_eight_masses():
    m, a = 2.0, 0.5  # masses at (+-a, +-a, +-a)
    pos = np.array([[x, y, z] for x in (-a, a) for y in (-a, a) for z in (-a, a)])
    mp = fj.mass_properties(np.full(8, m), pos)
    assert float(mp.mass) == 16.0
    np.testing.assert_allclose(mp.cg_b, 0.0, atol=1e-15)
    # each mass contributes m (y^2 + z^2) = 2 m a^2 to I_xx; products vanish by symmetry
    np.testing.assert_allclose(mp.inertia_b, np.eye(3) * 8 * m * 2 * a**2, atol=1e-14)
    np.testing.assert_allclose(mp.inertia_inv_b @ mp.inertia_b, np.eye(3), atol=1e-14)


def test_dumbbell():
    # masses m1, m2 a distance d apart along x: I_yy = I_zz = mu d^2, I_xx = 0.
    m1, m2, d = 3.0, 1.0, 2.0
    mp = fj.mass_properties([m1, m2], [[0.0, 0, 0], [d, 0, 0]])
    mu = m1 * m2 / (m1 + m2)
    np.testing.assert_allclose(mp.cg_b, [m2 * d / (m1 + m2), 0, 0], atol=1e-15)
    np.testing.assert_allclose(mp.inertia_b, np.diag([0.0, mu * d**2, mu * d**2]),
                               atol=1e-14)


def test_asymmetric_cloud_direct_sum_and_reference_point_invariance():
    rng = np.random.default_rng(0)
    m = rng.uniform(0.1, 5.0, 17)
    p = rng.normal(size=(17, 3))
    mp = fj.mass_properties(m, p)
    c = (m[:, None] * p).sum(0) / m.sum()
    I = np.zeros((3, 3))
    for mi, pi in zip(m, p, strict=True):
        x, y, z = pi - c
        I += mi * np.array([[y * y + z * z, -x * y, -x * z],
                            [-x * y, x * x + z * z, -y * z],
                            [-x * z, -y * z, x * x + y * y]])
    np.testing.assert_allclose(mp.cg_b, c, rtol=1e-13)
    np.testing.assert_allclose(mp.inertia_b, I, rtol=1e-12, atol=1e-13)
    # Moving the reference point moves the CG with it and leaves the inertia unchanged.
    shift = np.array([3.0, -1.5, 0.25])
    mp2 = fj.mass_properties(m, p + shift)
    np.testing.assert_allclose(mp2.cg_b, c + shift, rtol=1e-13)
    np.testing.assert_allclose(mp2.inertia_b, I, rtol=1e-12, atol=1e-12)


def test_check_grads():
    rng = np.random.default_rng(1)
    m = jnp.asarray(rng.uniform(0.5, 2.0, 5))
    p = jnp.asarray(rng.normal(size=(5, 3)))

    def f(m, p):
        mp = fj.mass_properties(m, p)
        return mp.mass, mp.cg_b, mp.inertia_b, mp.inertia_inv_b

    check_grads_compiled(f, (m, p), order=2, modes=("fwd", "rev"))


@pytest.mark.parametrize("masses,positions,match", [
    ([1.0, -2.0], [[0, 0, 0], [1, 0, 0]], r"masses\[1\]: must be > 0, got -2.0"),
    ([1.0, 0.0], [[0, 0, 0], [1, 0, 0]], r"masses\[1\]: must be > 0, got 0.0"),
    ([1.0, 1.0], [[0, 0, 0], [np.nan, 0, 0]], r"positions_b\[1, 0\]: must be finite, got nan"),
    ([1.0, 1.0], [[0, 0, 0]], r"positions_b: expected shape \(2, 3\), got \(1, 3\)"),
    ([1.0, np.inf], [[0, 0, 0], [1, 0, 0]], r"masses\[1\]: must be finite"),
])
def test_bad_input(masses, positions, match):
    with pytest.raises(fj.InputError, match=match):
        fj.mass_properties(masses, positions)
    with pytest.raises(fj.InputError, match=match):
        fj.Aircraft.from_masses(masses, positions)


def test_singular_inertia_rejected_by_aircraft():
    with pytest.raises(fj.InputError, match="masses: the inertia tensor is singular"):
        fj.Aircraft.from_masses([1.0, 1.0], [[0, 0, 0], [1, 0, 0]])


def _c172():
    return fj.load_aircraft(pathlib.Path(__file__).parents[1] / "configs" / "c172.toml").aircraft


def test_with_mass_properties_sets_mass_and_inertia_and_keeps_the_cg():
    ac = _c172()
    before = ac.mass_properties()
    inertia = np.array([[2000.0, 4.5, 22.6], [4.5, 1900.0, 10.1], [22.6, 10.1, 3400.0]])
    out = ac.with_mass_properties(850.0, inertia)
    mp = out.mass_properties()
    np.testing.assert_allclose(mp.mass, 850.0, rtol=1e-12)
    np.testing.assert_allclose(mp.cg_b, before.cg_b, atol=1e-12)
    np.testing.assert_allclose(mp.inertia_b, inertia, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(np.sum(out.masses), 850.0, rtol=1e-12)
    np.testing.assert_allclose(out.masses / ac.masses, 850.0 / np.sum(ac.masses), rtol=1e-12)
    # the mass alone: every inertia entry scales with it (the CG's lever arms unchanged)
    scaled = ac.with_mass_properties(850.0).mass_properties()
    np.testing.assert_allclose(scaled.inertia_b, before.inertia_b * 850.0 / before.mass,
                               rtol=1e-12, atol=1e-9)
    # the inertia alone: the mass stays
    only = ac.with_mass_properties(inertia_b=inertia).mass_properties()
    np.testing.assert_allclose(only.mass, before.mass, rtol=1e-12)
    np.testing.assert_allclose(only.inertia_b, inertia, rtol=1e-12, atol=1e-9)


def test_with_mass_properties_is_differentiable():
    ac = _c172()
    inertia = jnp.diag(jnp.array([2000.0, 1900.0, 3400.0]))

    def f(m, i):  # (check_grads perturbs every entry: symmetrised, as a tensor must be)
        i = 0.5 * (i + i.T)
        return ac.with_mass_properties(m, i).mass_properties().inertia_inv_b[0, 0] * m

    check_grads_compiled(f, (jnp.asarray(850.0), inertia), order=1, modes=("fwd", "rev"))


@pytest.mark.parametrize("mass,inertia,match", [
    (-1.0, None, r"mass: must be > 0, got -1.0"),
    (np.nan, None, r"mass: must be finite, got nan"),
    (None, np.eye(2), r"inertia_b: expected shape \(3, 3\), got \(2, 2\)"),
    (None, [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], "inertia_b: must be symmetric"),
    (None, np.diag([1.0, -1.0, 1.0]), "inertia_b: principal moments must be > 0"),
])
def test_with_mass_properties_bad_input(mass, inertia, match):
    with pytest.raises(fj.InputError, match=match):
        _c172().with_mass_properties(mass, inertia)
