"""Everything downstream of the file's numbers is differentiable and batchable: jax.grad
through geometry, masses, summary, equivalent masses and the control map matches central
finite differences (float64), and jax.vmap over variants of one structure equals the
variants one by one (docs/yasim.md, section 3). One compiled program each."""

import jax
import jax.numpy as jnp
import numpy as np

import flightjax.yasim as fy
from tests.yasim_helpers import SYNTHETIC, load_text

VALUES = {"/controls/flight/aileron": 0.3, "/controls/flight/flaps": 0.45,
          "/controls/engines/engine[1]/throttle": 0.6}


def _objective(st, n):
    """A scalar mixing every kind of output (each term of order one)."""
    mm = fy.mass_model(st, n, "approach")
    s = fy.surfaces(st, n, "approach")
    w = fy._summary.wing_summary(st, n, st.wing_of("wing"))
    t = fy._summary.wing_summary(st, n, st.wing_of("hstab"))
    _, pos = fy.equivalent_point_masses(mm.total, mm.cg, mm.inertia)
    left, right = fy.evaluate(st.controls, n.mappings, VALUES)
    tf = fy.thruster_frames(st, n)
    terms = [
        mm.inertia.sum() * 1e-4, mm.inertia_true[0, 2] * 1e-3, mm.cg.sum(), mm.total * 1e-3,
        (s.c0 * s.position_b[:, 0]).sum() * 0.1, (s.axes_b[:, :, 2] * s.c0[:, None]).sum(),
        s.stall_alpha.sum(), (s.shear * s.c0).sum(), s.cz0.sum(), s.moment_arm.sum(),
        (s.flap_lift * s.c0).sum(), s.cx.sum() + s.cy.sum() + s.cz.sum(), s.induced.sum(),
        w.mac_x, w.mac_length, w.area * 0.1, w.span, w.sweep_max, t.mac_x, t.area,
        (pos * pos).sum() * 0.01, (left * left).sum() + right.sum(),
        tf.force_point_b.sum() + tf.mass.sum() * 1e-3,
    ]
    return sum(terms)


def _tree_dot(a, b):
    return sum(float(np.sum(np.asarray(x) * np.asarray(y)))
               for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True))


def test_grad_matches_central_differences():
    model = load_text(SYNTHETIC)
    st, n = model.structure, model.numbers
    grad = jax.jit(jax.grad(lambda x: _objective(st, x)))(n)
    leaves = jax.tree.leaves(grad)
    assert all(np.all(np.isfinite(np.asarray(g))) for g in leaves)
    assert sum(float(np.abs(np.asarray(g)).sum()) for g in leaves) > 0
    rng = np.random.default_rng(0)
    f = lambda x: float(_objective(st, x))  # noqa: E731  (numpy path: float64)
    # one random direction over all numbers, then one per table
    tables = ["*", "airplane", "approach", "sections", "fuselages", "ballast", "weights",
              "tanks", "gear", "propellers", "thrusters", "mappings"]
    for table in tables:
        def direction(path, x, table=table):
            key = path[0].name
            on = table == "*" or key == table
            scale = np.abs(np.asarray(x, dtype=float)) + 0.1
            return rng.standard_normal(np.shape(x)) * scale * on
        d = jax.tree_util.tree_map_with_path(direction, n)
        h = 1e-6
        plus = jax.tree.map(lambda x, y: np.asarray(x) + h * y, n, d)
        minus = jax.tree.map(lambda x, y: np.asarray(x) - h * y, n, d)
        fd = (f(plus) - f(minus)) / (2 * h)
        ad = _tree_dot(grad, d)
        assert abs(ad - fd) <= 1e-6 * max(1.0, abs(fd)), (table, ad, fd)


def test_vmap_over_two_variants_of_one_structure():
    model = load_text(SYNTHETIC)
    st, n = model.structure, model.numbers
    other = jax.tree.map(np.copy, n)
    other.sections["chord"][:] *= 1.1
    other.sections["sweep"][:] += 0.05
    other.ballast["mass"][:] -= 5.0
    other.fuselages["midpoint"][:] = 0.6
    other.sections["flap0.end"][:] = 0.4
    batch = jax.tree.map(lambda a, b: np.stack([a, b]), n, other)

    def outputs(x):
        mm = fy.mass_model(st, x)
        s = fy.surfaces(st, x)
        return mm.inertia, mm.cg, s.position_b, s.c0, s.axes_b

    got = jax.jit(jax.vmap(outputs))(batch)
    for k, variant in enumerate((n, other)):
        want = outputs(variant)  # numpy path
        for g, w in zip(got, want, strict=True):
            np.testing.assert_allclose(np.asarray(g)[k], np.asarray(w), rtol=1e-12,
                                       atol=1e-12)
    assert not np.allclose(np.asarray(got[0])[0], np.asarray(got[0])[1])


def test_concrete_numbers_are_evaluated_with_numpy_traced_with_jax():
    model = load_text(SYNTHETIC)
    s = model.surfaces()
    assert isinstance(s.c0, np.ndarray) and s.c0.dtype == np.float64
    c0 = jax.jit(lambda x: fy.surfaces(model.structure, x).c0)(model.numbers)
    assert isinstance(c0, jax.Array)
    np.testing.assert_allclose(np.asarray(c0), s.c0, rtol=1e-14)
    # jnp numbers that are concrete go the numpy way too
    as_jnp = model.numbers.astype(jnp.float64)
    np.testing.assert_allclose(fy.surfaces(model.structure, as_jnp).c0, s.c0, rtol=1e-15)
