"""Levenberg-Marquardt iterations and their convergence test, shared by trim, fit and the
YASim solver (docs/model.md, section 8).

A least-squares problem ``min 0.5 |r(x)|^2`` over a pytree ``x`` is given to the iteration
as two pieces:

- ``evaluate(x) -> (loss, ne)``: the loss ``0.5 |r(x)|^2`` and the Gauss-Newton normal
  equations at ``x`` (``H = J^T J``, ``g = J^T r``) in whatever structure suits the
  problem;
- a :class:`NormalEquations` implementation that knows that structure: the damped step
  ``(H + lam D) d = -g`` with ``D = diag(H) + floor``, the quadratic forms ``d^T H d`` and
  ``d^T D d``, and the gradient.

:func:`iterate` is one iteration: propose the damped step, evaluate the candidate, keep it
if the loss fell (``lam / 3``) or keep the point (``lam * 4``; the factors are an argument),
and test convergence
(docs/model.md, "Solvers"):

- the loss and the step have **stalled**: the larger of the actual decrease and the
  decrease the Gauss-Newton model predicts for the proposed step,
  ``0.5 d^T H d + lam d^T D d``, is at most ``rtol * loss``, and the proposed step is at
  most ``rtol * (1 + |x|)`` (infinity norms; optionally over a part of ``x`` only); the
  proposed step, not the taken one, so that a rejected step does not count as a stall;
- or the **gradient** is below the tolerance: the largest cosine between a column of the
  Jacobian and the residual, ``|g_i| / sqrt(H_ii |r|^2)`` (MINPACK's scale-free test),
  is at most ``gtol``.

Once converged, the iteration leaves its carry unchanged, so a fixed-length ``lax.scan``
of it stops where it converged and the point returned is the converged one.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp

__all__ = ["LMCarry", "NormalEquations", "DenseNormalEquations", "iterate", "start",
           "default_tolerance", "residuals_and_jacobian", "LAM_MIN", "LAM_MAX"]

#: Bounds of the damping parameter.
LAM_MIN, LAM_MAX = 1e-9, 1e9


def residuals_and_jacobian(f, *args, argnums=0):
    """``(f(*args), jax.jacfwd(f, argnums)(*args))`` from one forward-mode pass: the
    Jacobian's own primal is the value (``has_aux``), so `f` is not evaluated a second
    time beside it (for a rollout, a second loop of its own)."""
    def f_and_value(*a):
        y = f(*a)
        return y, y

    J, r = jax.jacfwd(f_and_value, argnums=argnums, has_aux=True)(*args)
    return r, J


def default_tolerance(dtype) -> float:
    """The relative tolerance of the stall test by float width: ``1e-10`` in float64,
    ``1e-5`` in float32 (about 100 ulp: a float32 rollout's loss and Gauss-Newton step
    are noisy at a few ulp)."""
    return 1e-10 if jnp.dtype(dtype) == jnp.float64 else 1e-5


class NormalEquations(Protocol):
    """The linear algebra of one problem's normal equations ``ne``."""

    def solve(self, ne, lam) -> Any:
        """The damped step ``d`` (a pytree like ``x``): ``(H + lam D) d = -g``."""

    def quad(self, ne, d) -> jax.Array:
        """``d^T H d``."""

    def damp_quad(self, ne, d) -> jax.Array:
        """``d^T D d``."""

    def cosine(self, ne, loss) -> jax.Array:
        """``max_i |g_i| / sqrt(H_ii 2 loss)`` (0 where the column or the residual is 0)."""


class DenseNormalEquations(NamedTuple):
    """Dense normal equations ``ne = (H (n, n), g (n,), ...)`` of a flat ``x`` (n,) (any
    further entries ride along, e.g. the residuals), damped with ``D = diag(H) + floor``."""

    floor: float = 1e-12

    def solve(self, ne, lam):
        H, g = ne[0], ne[1]
        D = jnp.diag(H) + self.floor
        return -jnp.linalg.solve(H + lam * jnp.diag(D), g)

    def quad(self, ne, d):
        return d @ (ne[0] @ d)

    def damp_quad(self, ne, d):
        return jnp.sum((jnp.diag(ne[0]) + self.floor) * d * d)

    def cosine(self, ne, loss):
        return _max_cosine(ne[1], jnp.diag(ne[0]), loss)


def _max_cosine(g, h_diag, loss):
    den = jnp.sqrt(jnp.maximum(h_diag, 0.0) * 2.0 * loss)
    ok = den > 0
    return jnp.max(jnp.where(ok, jnp.abs(g) / jnp.where(ok, den, 1.0), 0.0), initial=0.0)


class LMCarry(NamedTuple):
    """The state of the iteration.

    - `x`: the current point (pytree).
    - `lam`: () the damping.
    - `loss`: () ``0.5 |r(x)|^2`` (inf before the first evaluation).
    - `ne`: the normal equations at `x`.
    - `converged`: () bool; once set, the iteration leaves the carry unchanged.
    """

    x: Any
    lam: jax.Array
    loss: jax.Array
    ne: Any
    converged: jax.Array


def start(x0, lam0, ne_zero) -> LMCarry:
    """The carry before the first evaluation: loss inf and zero normal equations
    (`ne_zero`, with ``g = 0`` so the first proposed step is zero). The first
    :func:`iterate` then only evaluates `x0`."""
    dtype = jax.tree.leaves(x0)[0].dtype
    return LMCarry(x0, jnp.asarray(lam0, dtype), jnp.asarray(jnp.inf, dtype), ne_zero,
                   jnp.asarray(False))


def _inf_norm(tree):
    return jnp.max(jnp.stack([jnp.max(jnp.abs(x), initial=0.0)
                              for x in jax.tree.leaves(tree)]))


def iterate(carry: LMCarry, evaluate, linear: NormalEquations, rtol, gtol,
            project=None, measured=None, prescribed=None,
            damping=(3.0, 4.0)) -> LMCarry:
    """One Levenberg-Marquardt iteration (see the module docstring).

    **Arguments:**

    - `carry`: the :class:`LMCarry`.
    - `evaluate`: ``x -> (loss, ne)``.
    - `linear`: the :class:`NormalEquations` of `ne`.
    - `rtol`: relative tolerance of the stall test; `gtol`: tolerance of the gradient
      cosine.
    - `project`: optional ``x -> x`` applied to every candidate (bounds).
    - `measured`: optional ``x -> part of x`` whose step the stall test measures (default
      all of it); e.g. the fitted parameters without the nuisance parameters, whose
      convergence the predicted decrease covers in the metric of ``H``.
    - `prescribed`: optional ``(use, x_new)``: where `use` (a () bool) is true, the
      candidate is `x_new` instead of the damped step's, and it is taken whatever its loss
      (a start-up phase of problem-specific steps, e.g. the YASim solver's factor
      corrections, sharing the one evaluation per iteration); no convergence is declared
      on such a step and the damping is left as it is.
    - `damping`: ``(down, up)``: the damping is divided by `down` after a step that lowered
      the loss and multiplied by `up` after one that did not (default ``(3, 4)``; a
      well-scaled root-finding problem such as the trim takes ``(10, 10)``: it reaches the
      Gauss-Newton steps, and their quadratic convergence, sooner).

    **Returns:** the next carry. An iteration from a converged carry returns it unchanged.
    """
    x, lam, loss, ne, done = carry
    d = linear.solve(ne, lam)
    cand = jax.tree.map(jnp.add, x, d)
    use = jnp.asarray(False)
    if prescribed is not None:
        use, x_new = prescribed
        cand = jax.tree.map(lambda a, b: jnp.where(use, b, a), cand, x_new)
    if project is not None:
        cand = project(cand)
    loss_new, ne_new = evaluate(cand)
    first = ~jnp.isfinite(loss) | use
    better = (jnp.isfinite(loss_new) & (loss_new < loss)) | use
    pick = lambda a, b: jnp.where(better, a, b)  # noqa: E731
    x_next = jax.tree.map(pick, cand, x)
    ne_next = jax.tree.map(pick, ne_new, ne)
    loss_next = pick(loss_new, loss)
    down, up = damping
    lam_next = jnp.where(first, lam, jnp.where(better, jnp.maximum(lam / down, LAM_MIN),
                                                jnp.minimum(lam * up, LAM_MAX)))
    # convergence (module docstring): predicted decrease of the proposed step, actual
    # decrease of the taken one, proposed step size, gradient cosine at the new point
    predicted = 0.5 * linear.quad(ne, d) + lam * linear.damp_quad(ne, d)
    actual = jnp.where(better, loss - loss_new, 0.0)
    decrease = jnp.maximum(jnp.maximum(predicted, actual), 0.0)
    part = (lambda t: t) if measured is None else measured
    stalled = ((decrease <= rtol * loss_next)
               & (_inf_norm(part(d)) <= rtol * (1.0 + _inf_norm(part(x)))))
    small_gradient = linear.cosine(ne_next, loss_next) <= gtol
    converged = ~first & jnp.isfinite(loss_next) & (stalled | small_gradient)
    # (a prescribed step counts as "first": it never converges and keeps the damping)
    new = LMCarry(x_next, lam_next, loss_next, ne_next, converged)
    return jax.tree.map(lambda old, nxt: jnp.where(done, old, nxt), carry, new)
