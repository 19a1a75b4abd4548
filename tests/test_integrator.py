"""RK4 order, quaternion norm and pytree genericity."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._rollout.integrator import rk4_step_looped

from .helpers import check_grads_compiled, principal_body


@pytest.mark.parametrize("step", [fj.rk4_step, rk4_step_looped,
                                  functools.partial(rk4_step_looped, remat=True)],
                         ids=["unrolled", "looped", "looped-remat"])
def test_rk4_generic_pytree_order_on_oscillator(step):
    # y'' = -y as a pytree {x, v}; exact solution cos, -sin.
    def f(y):
        return {"x": y["v"], "v": -y["x"]}

    def solve(dt, T=10.0):
        y = {"x": jnp.array(1.0), "v": jnp.array(0.0)}
        n = int(round(T / dt))
        y = jax.lax.fori_loop(0, n, lambda i, y: step(f, y, dt), y)
        return abs(float(y["x"]) - np.cos(T)) + abs(float(y["v"]) + np.sin(T))

    e1, e2 = solve(0.1), solve(0.05)
    assert 16 * 0.75 < e1 / e2 < 16 * 1.25


def test_looped_stages_equal_the_unrolled_step_and_their_gradients():
    """rk4_step_looped evaluates rk4_step's operations in the same order: equal to
    rounding, in value and in both AD modes (with and without per-stage remat, and with
    remat keeping a named intermediate)."""
    from jax.ad_checkpoint import checkpoint_name

    def f(y):  # a named intermediate, kept by the remat with saved_names
        s = checkpoint_name(jnp.sin(y["b"]), "s")
        return {"a": s * y["a"], "b": y["a"] ** 2 - jnp.tanh(y["b"])}

    y = {"a": jnp.array([0.3, -1.2, 2.0]), "b": jnp.array([1.0, 0.5, -0.7])}
    ref = fj.rk4_step(f, y, 0.1)
    for remat, names in ((False, ()), (True, ()), (True, ("s",))):
        step = functools.partial(rk4_step_looped, remat=remat, saved_names=names)
        got = step(f, y, 0.1)
        for k in y:
            # an eager step against a compiled loop (which may fuse y + a k into an FMA):
            # a few ulp; a wrong stage shows at O(dt) >= 1e-4
            np.testing.assert_allclose(got[k], ref[k], rtol=1e-13, atol=1e-13)

        def loss(y, step=step):
            out = step(f, y, 0.1)
            return jnp.sum(out["a"] * out["b"])

        g_ref = jax.grad(lambda y: jnp.sum(fj.rk4_step(f, y, 0.1)["a"]
                                           * fj.rk4_step(f, y, 0.1)["b"]))(y)
        for g in (jax.grad(loss)(y), jax.jacfwd(loss)(y)):
            for k in y:
                np.testing.assert_allclose(g[k], g_ref[k], rtol=1e-13, atol=1e-15)
        check_grads_compiled(loss, (y,), order=1, modes=("fwd", "rev"))


def test_simulate_global_error_order_symmetric_top():
    # Axisymmetric body (A, A, C): omega_x + i omega_y rotates at Omega = (C - A)/A omega_z.
    A, C = 2.0, 3.0
    ac = principal_body((A, A, C))
    w0 = np.array([0.4, 0.0, 2.0])
    T = 12.0
    Om = (C - A) / A * w0[2]
    exact = np.array([w0[0] * np.cos(Om * T), w0[0] * np.sin(Om * T), w0[2]])

    def err(dt):
        traj = fj.simulate(ac, fj.State.create(omega_b=w0), dt, int(round(T / dt)))
        return np.linalg.norm(np.asarray(traj.omega_b[-1]) - exact)

    e1, e2, e3 = err(0.2), err(0.1), err(0.05)
    assert 16 * 0.75 < e1 / e2 < 16 * 1.25
    assert 16 * 0.75 < e2 / e3 < 16 * 1.25


def test_quaternion_norm_over_1e5_steps():
    ac = principal_body()
    traj = fj.simulate(ac, fj.State.create(omega_b=[1.0, 3.0, -2.0]), 1e-3, 100_000)
    norms = np.linalg.norm(np.asarray(traj.q_wb), axis=1)
    assert np.max(np.abs(norms - 1.0)) < 1e-12
