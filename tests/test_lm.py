"""The shared Levenberg-Marquardt iteration and its convergence test (flightjax._lm)."""

import jax
import jax.numpy as jnp
import numpy as np

from flightjax._solvers import levenberg_marquardt as _lm


def _dense(residuals):
    def evaluate(x):
        r = residuals(x)
        J = jax.jacfwd(residuals)(x)
        return 0.5 * r @ r, (J.T @ J, J.T @ r)

    return evaluate


def _run(residuals, x0, n, rtol=1e-10):
    evaluate = _dense(residuals)
    lin = _lm.DenseNormalEquations()
    k = x0.shape[0]
    carry = _lm.start(x0, 1e-3, (jnp.eye(k), jnp.zeros(k)))

    @jax.jit
    def scan(carry):
        def body(c, _):
            c = _lm.iterate(c, evaluate, lin, rtol, rtol)
            return c, (c.loss, c.converged, c.x)

        return jax.lax.scan(body, carry, None, length=n + 1)

    carry, (losses, conv, xs) = scan(carry)
    return carry, np.asarray(losses)[1:], np.asarray(conv)[1:], np.asarray(xs)[1:]


def test_linear_least_squares_converges_where_the_damped_steps_say():
    """A linear problem: every step is accepted, and the damped steps ``(H + lam D) d = -g``
    (lam = 1e-3, divided by 3 per step) can be followed in closed form, so the iteration at
    which the gradient cosine, or the proposed step, first falls below 1e-10 is known. The
    test holds there (both quantities are off the threshold by over 5x on either side, far
    beyond rounding), the point is the least-squares solution, and the carry is frozen
    after it."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(30, 3)) * np.array([1.0, 3.0, 0.3])
    b = rng.normal(size=30)
    x_star = np.linalg.lstsq(A, b, rcond=None)[0]
    H = A.T @ A
    D = np.diag(np.diag(H) + 1e-12)
    x, lam, measure = np.zeros(3), 1e-3, []
    for _ in range(12):
        d = -np.linalg.solve(H + lam * D, A.T @ (A @ x - b))
        step = np.max(np.abs(d)) / (1 + np.max(np.abs(x)))
        x, lam = x + d, lam / 3
        r = A @ x - b
        cosine = np.max(np.abs(A.T @ r) / np.sqrt(np.diag(H) * (r @ r)))
        measure.append(min(step, cosine))  # the test holds when either is below 1e-10
    measure = np.array(measure)
    expected = int(np.argmax(measure <= 1e-10)) + 1
    assert 2 <= expected < 8
    assert measure[expected - 1] < 0.2e-10 and measure[expected - 2] > 5e-10, measure
    carry, losses, conv, xs = _run(lambda x: jnp.asarray(A) @ x - jnp.asarray(b),
                                   jnp.zeros(3), 12)
    first = int(np.argmax(conv)) + 1
    assert conv.any() and first == expected, (conv, expected, measure)
    np.testing.assert_allclose(np.asarray(carry.x), x_star, rtol=0, atol=1e-9)
    # frozen from the converged iteration on: the same point and loss, bit for bit
    assert np.all(xs[first - 1:] == xs[first - 1]) and np.all(losses[first - 1:] == losses[-1])


def test_rejected_steps_are_not_a_stall_and_a_nonlinear_problem_converges():
    """Rosenbrock residuals from far away: LM rejects steps on the way (lam grows), and a
    rejected step, whose point and loss do not change, is not mistaken for convergence; the
    test holds only near the minimum (1, 1)."""
    def residuals(x):
        return jnp.stack([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])

    carry, losses, conv, xs = _run(residuals, jnp.array([-1.2, 1.0]), 200)
    assert conv.any()
    first = int(np.argmax(conv))
    rejected = np.flatnonzero(np.diff(losses) == 0)  # the point did not move
    assert np.any(rejected < first)  # there were rejected steps before convergence
    assert np.all(np.abs(xs[: max(first - 3, 0)] - 1.0).max(axis=1) > 1e-6)
    np.testing.assert_allclose(np.asarray(carry.x), [1.0, 1.0], atol=1e-9)


def test_gradient_test_and_defaults():
    """A problem with a nonzero residual at its solution converges by the stall test; the
    gradient cosine is scale free (scaling the residuals changes nothing); the default
    tolerances follow the float width."""
    A = jnp.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    b = jnp.array([1.0, -1.0, 3.0])
    runs = [_run(lambda x, s=s: s * (A @ x - b), jnp.zeros(2), 20) for s in (1.0, 1e6)]
    (c1, _, v1, _), (c2, _, v2, _) = runs
    assert v1.any() and v2.any()
    np.testing.assert_allclose(np.asarray(c1.x), np.asarray(c2.x), rtol=1e-9)
    H, g = _dense(lambda x: A @ x - b)(c1.x)[1]
    loss = _dense(lambda x: A @ x - b)(c1.x)[0]
    assert float(_lm.DenseNormalEquations().cosine((H, g), loss)) < 1e-9
    assert _lm.default_tolerance(jnp.float64) == 1e-10
    assert _lm.default_tolerance(jnp.float32) == 1e-5
