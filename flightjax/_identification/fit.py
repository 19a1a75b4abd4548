"""Parameter identification: fit an aircraft's coefficients to recorded flights.

The problem (:mod:`.problem`: output or equation error, weighted least squares) is solved by
the shared Levenberg-Marquardt iteration (:mod:`flightjax._solvers`) with exact Jacobians
(``jacfwd``: the parameter count is small) and the Schur complement over the per-segment
nuisance parameters, or by any optax optimizer. Standard errors and correlations come from
the Gauss-Newton Fisher information ``J^T J`` scaled by the residual variance; a parameter
whose relative standard error is large is reported as not identifiable.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._solvers import levenberg_marquardt as _lm
from .._validation import InputError
from .parameters import Param
from .problem import _MAX_CACHED_MODELS, Problem, make_problem, normal_equations, sharded

__all__ = ["FitResult", "IdentifiabilityWarning", "fit", "lm_solve", "covariance",
           "DEFAULT_STEPS"]

#: Iterations of :func:`fit` when `steps` is not given, per optimizer (an optax
#: transformation counts as ``"adam"``).
DEFAULT_STEPS = {"lm": 40, "adam": 2000}


class IdentifiabilityWarning(UserWarning):
    """A fitted parameter is not determined by the data."""


class FitResult(eqx.Module):
    """The outcome of :func:`fit`.

    - `aircraft`: the fitted :class:`Aircraft`.
    - `theta`: ``(p,)`` the fitted parameters (log scale factors, offsets, logits).
    - `names`: the parameters' names (patterns for shared groups).
    - `initial`, `values`: ``(p,)`` representative coefficient values before and after.
    - `std_errors`: ``(p,)`` standard errors of `values` (delta method).
    - `correlation`: ``(p, p)`` parameter correlation matrix.
    - `identifiable`: ``(p,)`` bool, relative standard error below the threshold.
    - `loss_history`: tuple of the losses ``0.5 |r|^2 / n``, the start's first, then one
      per iteration (a refit after holding a parameter at its prior starts with the loss
      there; an undone hold adds the loss before it, where the fit goes on).
    - `status`: ``"converged"``, ``"max_iterations"`` or ``"diverged"``.
    - `message`: what happened, in words; `warnings`: tuple of identifiability warnings.
    - `fixed`: names of the parameters held at their prior because the data could not
      determine them (``fit(unidentifiable="fix")``); their `std_errors` are those they had
      when last free, their rows of `correlation` NaN.
    - `kept`: names of the parameters whose standard error was above the threshold but
      whose hold at the prior raised the loss (they are determined together with
      others, so they stay free; flagged as not identifiable, with their correlations).
    - `at_bound`: ``((name, "lower" or "upper"), ...)``: the free parameters that end on one
      of their bounds (:class:`Param`'s `bounds`, or a coefficient's valid range): the data
      pull them further, so their standard errors (from the curvature, as if they were
      free) do not say how well the data determine them.
    """

    aircraft: Aircraft
    theta: np.ndarray
    names: tuple[str, ...] = eqx.field(static=True, converter=tuple)
    initial: np.ndarray = None
    values: np.ndarray = None
    std_errors: np.ndarray = None
    correlation: np.ndarray = None
    identifiable: np.ndarray = None
    loss_history: tuple[float, ...] = eqx.field(static=True, converter=tuple, default=())
    status: str = eqx.field(static=True, default="")
    message: str = eqx.field(static=True, default="")
    warnings: tuple[str, ...] = eqx.field(static=True, converter=tuple, default=())
    fixed: tuple[str, ...] = eqx.field(static=True, converter=tuple, default=())
    kept: tuple[str, ...] = eqx.field(static=True, converter=tuple, default=())
    at_bound: tuple[tuple[str, str], ...] = eqx.field(static=True, converter=tuple,
                                                      default=())

    def table(self, true_values: dict | None = None) -> str:
        """A text report: initial, fitted, standard error (and true value if known)."""
        head = f"{'parameter':28s} {'initial':>12s} {'fitted':>12s} {'std error':>11s}"
        if true_values:
            head += f" {'true':>12s}"
        lines = [head, "-" * len(head)]
        for i, n in enumerate(self.names):
            row = (f"{n:28s} {self.initial[i]:12.6g} {self.values[i]:12.6g} "
                   f"{self.std_errors[i]:11.3g}")
            if true_values:
                t = true_values.get(n)
                row += f" {t:12.6g}" if t is not None else f" {'':12s}"
            if n in self.fixed:
                row += "  (not identifiable: held at its prior)"
            elif n in self.kept:
                row += "  (not identifiable alone: kept, its hold cost the fit)"
            elif not self.identifiable[i]:
                row += "  (not identifiable)"
            side = dict(self.at_bound).get(n)
            if side:
                row += f"  (on its {side} bound)"
            lines.append(row)
        return "\n".join(lines)


def _damped_step(Hgg, gg, Hgl, Hll, gl, lam):
    """Levenberg-Marquardt step by the Schur complement over the nuisance blocks."""
    p = Hgg.shape[0]
    Agg = Hgg + lam * jnp.diag(jnp.diag(Hgg)) + 1e-12 * jnp.eye(p)
    if Hll.shape[0] == 0:
        return -jnp.linalg.solve(Agg, gg), jnp.zeros((0, 0), gg.dtype)
    k = Hll.shape[-1]
    All = Hll + lam * jax.vmap(jnp.diag)(jax.vmap(jnp.diag)(Hll)) + 1e-12 * jnp.eye(k)
    X = jnp.linalg.solve(All, jnp.swapaxes(Hgl, 1, 2))  # (S, k, p)
    y = jnp.linalg.solve(All, gl[..., None])[..., 0]  # (S, k)
    reduced = Agg - jnp.einsum("spk,skq->pq", Hgl, X)
    rhs = gg - jnp.einsum("spk,sk->p", Hgl, y)
    d_g = -jnp.linalg.solve(reduced, rhs)
    d_l = -(y + jnp.einsum("skp,p->sk", X, d_g))
    return d_g, d_l


class _BlockNormalEquations:
    """:class:`flightjax._lm.NormalEquations` of a fit: ``x = (theta (p,), local (S, k))``,
    ``ne = (Hgg, gg, Hgl, Hll, gl)`` (global block, per-segment coupling and nuisance
    blocks), damped with ``D = diag(H)``."""

    def __init__(self, n_local: int):
        self.n_local = n_local

    def solve(self, ne, lam):
        d_g, d_l = _damped_step(*ne, lam)
        return d_g, (d_l if self.n_local else jnp.zeros((0, 0), d_g.dtype))

    def quad(self, ne, d):
        Hgg, _, Hgl, Hll, _ = ne
        d_g, d_l = d
        q = d_g @ Hgg @ d_g
        if self.n_local:
            q = (q + 2 * jnp.einsum("p,spk,sk->", d_g, Hgl, d_l)
                 + jnp.einsum("sk,skl,sl->", d_l, Hll, d_l))
        return q

    def damp_quad(self, ne, d):
        Hgg, _, _, Hll, _ = ne
        d_g, d_l = d
        q = jnp.sum(jnp.diag(Hgg) * d_g**2)
        if self.n_local:
            q = q + jnp.sum(jnp.diagonal(Hll, axis1=1, axis2=2) * d_l**2)
        return q

    def cosine(self, ne, loss):
        Hgg, gg, _, Hll, gl = ne
        g, h = gg, jnp.diag(Hgg)
        if self.n_local:
            g = jnp.concatenate([g, gl.reshape(-1)])
            h = jnp.concatenate([h, jnp.diagonal(Hll, axis1=1, axis2=2).reshape(-1)])
        return _lm._max_cosine(g, h, loss)


@eqx.debug.assert_max_traces(max_traces=None)
def lm_solve(problem: Problem, theta0, local0, arrays, n_iter: int, lam0: float = 1e-3,
             tol: float | None = None, free=None, bounds=None):
    """Levenberg-Marquardt iterations on ``0.5 |r|^2`` over the global parameters and the
    per-segment nuisance parameters (pure: jit or vmap it, e.g. over noise realisations).

    The iteration and its convergence test are :func:`flightjax._lm.iterate`'s: the loss
    and the step of `theta` stalled to `tol` (relative), or the gradient cosine below it
    (default :func:`flightjax._lm.default_tolerance`). A converged iteration leaves the
    point unchanged, so the result is the point where the test first held.

    `free`: ``(p,)`` 1 for the parameters that move, 0 for those held at their value in
    `theta0` (their rows and columns of the normal equations are replaced by the identity,
    so the information returned is that of the free parameters given the held ones); None:
    all free. A runtime array: changing it does not recompile.

    `bounds`: None or ``(lo, hi)``, each ``(p,)`` (in `theta`, infinite where unbounded;
    :meth:`ParameterSpace.theta_bounds`): every candidate is projected into them before it
    is evaluated, so a step that leaves them is cut back and kept only if the projected
    point is better (runtime arrays too).

    **Returns** ``(theta, local, lam, losses (n_iter,), info)``: losses are ``0.5 |r|^2``
    after each iteration; `info` is a dict with the marginal Fisher information of `theta`
    at the result (``"information"``, ``(p, p)``, unscaled), the residual sum of squares
    (``"rss"``), the starting loss (``"loss0"``), the gradient norm at the result
    (``"grad_norm"``) and ``"converged"``, ``(n_iter,)`` bool: whether the test held after
    each iteration.
    """

    # The carry holds the normal equations at the current point, and each iteration
    # evaluates them once, at the candidate (residuals and Jacobian together), so the
    # compiled program holds a single copy of the Jacobian. The first iteration's "step"
    # is zero (zero normal equations): it evaluates the starting point.
    dtype = theta0.dtype
    free = jnp.ones(theta0.shape[0], dtype) if free is None else jnp.asarray(free, dtype)

    def evaluate(x):
        r, Hgg, gg, Hgl, Hll, gl = normal_equations(problem, x[0], x[1], arrays)
        Hgg = Hgg * free[:, None] * free[None, :] + jnp.diag(1.0 - free)
        return 0.5 * jnp.sum(r**2), (Hgg, gg * free, Hgl * free[None, :, None], Hll, gl)

    tol = _lm.default_tolerance(dtype) if tol is None else tol
    linear = _BlockNormalEquations(problem.n_local)

    if bounds is None:
        project = None
    else:
        lo, hi = (jnp.asarray(b, dtype) for b in bounds)
        theta0 = jnp.clip(theta0, lo, hi)

        def project(x):
            return (jnp.clip(x[0], lo, hi), x[1])

    def step(carry):
        return _lm.iterate(carry, evaluate, linear, tol, tol, project=project,
                           measured=lambda x: x[0])

    def body(carry, _):
        # once converged the iteration is the identity: skip its evaluation (under vmap
        # the cond becomes a select and iterate's own test keeps the carry unchanged)
        carry = jax.lax.cond(carry.converged, lambda c: c, step, carry)
        return carry, (carry.loss, carry.converged)

    p, k, S = theta0.shape[0], problem.n_local, problem.n_segments
    zero_ne = (jnp.eye(p, dtype=dtype), jnp.zeros(p, dtype), jnp.zeros((S, p, k), dtype),
               jnp.broadcast_to(jnp.eye(k, dtype=dtype), (S, k, k)), jnp.zeros((S, k), dtype))
    carry = _lm.start((theta0, local0), lam0, zero_ne)
    carry, (losses, converged) = jax.lax.scan(body, carry, None, length=n_iter + 1)
    (theta, local), lam, loss, ne = carry.x, carry.lam, carry.loss, carry.ne
    Hgg, gg, Hgl, Hll, gl = ne
    grad_norm = jnp.sqrt(jnp.sum(gg**2) + jnp.sum(gl**2))
    if problem.n_local:  # marginal information of theta: the Schur complement
        X = jnp.linalg.solve(Hll + 1e-12 * jnp.eye(k), jnp.swapaxes(Hgl, 1, 2))
        Hgg = Hgg - jnp.einsum("spk,skq->pq", Hgl, X)
    info = {"information": 0.5 * (Hgg + Hgg.T), "rss": 2 * loss, "loss0": losses[0],
            "grad_norm": grad_norm, "converged": converged[1:]}
    return theta, local, lam, losses[1:], info


def covariance(problem: Problem, information, rss, **_):
    """Covariance of the global parameters from :func:`lm_solve`'s `info` (pass it as
    ``covariance(problem, **info)``):
    ``sigma^2 F^-1`` with ``sigma^2 = rss / (n - n_parameters)``.

    The inverse goes through the eigen-decomposition: a direction that the data do not see
    (eigenvalue ~ 0) gets a huge variance, not the zero a pseudo-inverse would give; that is
    what flags a parameter as not identifiable.
    """
    F = np.asarray(information, dtype=float)
    n_par = F.shape[0] + problem.n_local * problem.n_segments
    sigma2 = float(rss) / max(problem.n_residuals - n_par, 1)
    lam, V = np.linalg.eigh(F)
    floor = max(float(lam[-1]), 1e-300) * 1e-16
    return (V / np.maximum(lam, floor)) @ V.T * sigma2


def _restored(resume: dict, **templates) -> dict:
    """The trees of a resumed fit state, rebuilt like `templates` (checked)."""
    from .checkpoint import CheckpointError, restore_like

    trees = {k: v for k, v in resume.get("trees", {}).items() if k != "phase"}  # fit's own
    if set(trees) != set(templates):
        raise CheckpointError(f"resume: the saved fit has {sorted(trees)}, this fit needs "
                              f"{sorted(templates)} (another optimizer?)")
    return {k: restore_like(t, trees[k], k) for k, t in templates.items()}


# The compiled programs of fit, one per model (the problem without its data: its space
# and residual functions are shared by the fits of one model, see make_problem) and
# static setting; new data of the same shapes reuse them.


@functools.lru_cache(maxsize=_MAX_CACHED_MODELS)
def _lm_program(model: Problem, n_iter: int, tol: float | None = None):
    return jax.jit(lambda th, loc, lam, arr, free, lo, hi: lm_solve(
        model, th, loc, arr, n_iter, lam, tol, free, (lo, hi)))


@functools.lru_cache(maxsize=_MAX_CACHED_MODELS)
def _loss_program(model: Problem):
    return jax.jit(lambda th, loc, arr: 0.5 * jnp.sum(model.residuals(th, loc, arr) ** 2)
                   / model.n_residuals)


@functools.lru_cache(maxsize=_MAX_CACHED_MODELS)
def _adam_program(model: Problem, opt, chunk: int, tol: float | None = None):
    """`chunk` iterations of an optax optimizer: ``(params, opt_state, prev, g0, best,
    arr, free) -> (params, opt_state, best, losses, grad_norms, converged)``.

    Iteration ``i`` evaluates the loss and gradient at its `params` (``losses[i]``,
    ``grad_norms[i]``), and has converged when the loss and the update of `theta` have
    stalled to `tol` (``|loss - prev| <= tol |prev|`` against the previous iteration's loss
    and ``|update| <= tol (1 + |theta|)``, infinity norms), or the gradient norm is at most
    `tol` times `g0`, the first iteration's (pass inf to start). From the first converged
    iteration on, the parameters are left unchanged: they are the ones whose loss
    ``losses[i]`` is. `best` is ``(loss, params)`` of the lowest loss evaluated so far."""
    import optax

    loss = _loss_program(model)

    @jax.jit
    def run(params, st, prev, g0, best, arr, free):
        rtol = _lm.default_tolerance(params[0].dtype) if tol is None else tol

        def body(c, _):
            params, st, prev, g0, best, done = c
            value, g = jax.value_and_grad(lambda pr: loss(*pr, arr))(params)
            g = (g[0] * free, g[1])
            upd, st_new = opt.update(g, st, params)
            gn = jnp.sqrt(sum(jnp.sum(x**2) for x in jax.tree.leaves(g)))
            g0 = jnp.where(jnp.isfinite(g0), g0, gn)
            step = jnp.max(jnp.abs(upd[0]), initial=0.0)
            size = jnp.max(jnp.abs(params[0]), initial=0.0)
            stalled = ((jnp.abs(prev - value) <= rtol * jnp.abs(prev))
                       & (step <= rtol * (1.0 + size)))
            converged = jnp.isfinite(value) & (stalled | (gn <= rtol * g0))
            lower = value < best[0]
            best = jax.tree.map(lambda a, b: jnp.where(lower, a, b), (value, params), best)
            new = (optax.apply_updates(params, upd), st_new, value, g0, best, converged)
            c = jax.tree.map(lambda a, b: jnp.where(done, a, b), c, new)
            return c, (value, gn, done | converged)

        init = (params, st, prev, g0, best, jnp.asarray(False))
        (params, st, _, _, best, _), (losses, gn, conv) = jax.lax.scan(body, init, None,
                                                                      length=chunk)
        return params, st, best, losses, gn, conv

    return run


@functools.lru_cache(maxsize=1)
def _default_adam():
    import optax

    return optax.adam(1e-2)


def fit(aircraft: Aircraft, data, fit: Sequence[str | Param], *,
        method: str = "output_error", optimizer: str | Any = "lm", steps: int | None = None,
        dt: float | None = None, segment_seconds: float = 2.0, weights: dict | None = None,
        tol: float | None = None, identifiability_threshold: float = 0.3,
        unidentifiable: str = "fix", callback: Callable | None = None,
        iterations_per_call: int = 5, theta0=None,
        checkpoint: Callable | None = None, resume: dict | None = None,
        devices=None, steady_start: bool = False, chunk: int | None = None) -> FitResult:
    """Fit coefficients of `aircraft` to flight data.

    **Arguments:**

    - `aircraft`: the starting :class:`Aircraft` (its values are the initial guess).
    - `data`: a :class:`FlightData`, a list of them, or a :class:`FlightDataSet`; each
      needs ``p_w, v_w, q_wb, omega_b`` and the controls (``prop_omega`` with propellers).
    - `fit`: what to fit, e.g. ``["wing*.c0", "wing*.stall_peak", "prop.J0"]`` or
      :class:`Param` entries (individual parameters, bounds, priors).
    - `method`: ``"output_error"`` or ``"equation_error"``.
    - `optimizer`: ``"lm"`` (Levenberg-Marquardt, default), ``"adam"``, or an optax
      ``GradientTransformation``.
    - `steps`: iterations (default 40 for LM, 2000 for Adam).
    - `dt`: simulation step, s (data are resampled to it; default: the data's step).
    - `segment_seconds`: multiple-shooting segment length (output error).
    - `weights`: noise level per channel (see :data:`DEFAULT_WEIGHTS`).
    - `steady_start`: every flight begins in steady flight (a trimmed recording, such as
      :func:`flightjax.jsbsim.record`'s, or a flight test's trim shot before its input):
      the model's accelerations at each flight's first sample are residuals too, the
      body-axis velocity's rate of change over ``weights["accel_b"]`` and the body rates'
      over ``weights["omega_dot_b"]`` (six per flight, at the recorded state and controls:
      :func:`flightjax._identification.problem.steady_residuals`). Output error sees a
      trim that is off only through the slow drift it starts; this weighs the trim
      itself (docs/identification.md, "Steady starts").
    - `tol`: relative tolerance of the convergence test (default ``1e-10`` in float64,
      ``1e-5`` in float32). The fit has converged when the loss and the step of the fitted
      parameters have stalled to it (Levenberg-Marquardt: the larger of the actual and the
      predicted decrease at most ``tol * loss``, the proposed step at most
      ``tol * (1 + |theta|)``; an optax optimizer: the change of the loss and the update),
      or the gradient is below it (Levenberg-Marquardt: the largest cosine between a
      Jacobian column and the residual; optax: ``tol`` times the first gradient norm).
      The test runs after every iteration; the result is the point where it first held.
    - `identifiability_threshold`: largest standard error of ``theta`` (for log-scaled
      coefficients: the relative error) at which a parameter counts as identified.
    - `unidentifiable`: ``"fix"`` (default), ``"fix-if-free"`` or ``"report"``. With
      ``"fix"``, a parameter the data cannot determine is held at its prior value (the
      prior's mean if its :class:`Param` has one, else the starting aircraft's value) and
      the others are fitted again: after each fit the worst-determined parameter above the
      threshold is fixed, one at a time, until every free parameter is identified; each
      refit gets up to `steps` iterations more. The fixed ones are in the result's
      `fixed`, with the standard error they had when last free. ``"fix-if-free"`` holds
      only where the hold is free: when the refit's loss ends above the loss before the
      hold by more than :func:`_hold_margin` (0.1 %, or the likelihood-ratio test's margin
      for small data), the hold is undone (the fit goes on from the point before it) and
      the parameter stays free, in the result's `kept` (its standard error is large
      because it trades off with others, not because the data cannot see it; without a
      prior or tight bounds it may then go where the others let it: docs/identification.md,
      "Holds that cost the fit"). With ``"report"`` they are only flagged (they may then
      drift to values with no physical meaning).
    - `callback`: called as ``callback(iteration, loss, grad_norm)`` after each compiled
      call.
    - `iterations_per_call`: iterations run by one compiled call (between callbacks and
      checkpoints; `chunk` is its old name, deprecated).
    - `checkpoint`: called as ``checkpoint(state)`` after each call that neither ends nor
      stops the fit, with everything needed to continue it: ``{"iteration", "history",
      "best_loss", "trees": {name: pytree}}`` (see
      :class:`flightjax.checkpoint.FitCheckpointer`, which writes it to disk atomically).
    - `resume`: such a state (its trees as lists of leaves, as
      :meth:`~flightjax.checkpoint.FitCheckpointer.load` returns it) to continue from; the
      continued fit gives bit for bit the result of an uninterrupted one.
    - `devices`: None (one device), an int (the first that many of :func:`jax.devices`)
      or a sequence of devices; None is one device, because a fit has few segments
      (split over host devices, a first fit compiles twice as long for a faster run:
      ``docs/performance.md``, "Fits"). With more than one, an output-error fit splits
      its segments over them inside the compiled solver: each segment's rollout,
      Jacobian and normal equations are computed where its data lie, and only the
      ``(p, p)`` sums travel. Same result as one device to rounding. (Equation error,
      one derivative evaluation per sample, runs on one device.)

    **Returns:** a :class:`FitResult`. A diverging fit (non-finite loss) stops and keeps
    the best parameters so far; parameters not identifiable from the data raise an
    :class:`IdentifiabilityWarning` and are flagged in the result (and fixed, see
    `unidentifiable`).
    """
    if chunk is not None:
        warnings.warn("fit(chunk=...) is deprecated: use iterations_per_call=",
                      DeprecationWarning, stacklevel=2)
        iterations_per_call = chunk
    chunk = iterations_per_call
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise InputError(f"iterations_per_call: must be a positive integer, got {chunk!r}")
    if unidentifiable not in ("fix", "fix-if-free", "report"):
        raise InputError("unidentifiable: must be 'fix', 'fix-if-free' or 'report', got "
                         f"{unidentifiable!r}")
    undo_costly = unidentifiable == "fix-if-free"
    problem = make_problem(aircraft, data, fit, method=method, dt=dt,
                           segment_seconds=segment_seconds, weights=weights,
                           steady_start=steady_start)
    if devices is not None:
        problem = sharded(problem, devices)
    space = problem.space
    model = problem._replace(arrays=None)  # hashable: the key of the compiled programs
    theta = space.initial() if theta0 is None else jnp.asarray(theta0)
    local = problem.initial_locals()
    dtype = theta.dtype
    n_par = space.size
    lm = optimizer == "lm"
    steps = DEFAULT_STEPS["lm" if lm else "adam"] if steps is None else steps
    # The fit runs in phases: a phase fits the free parameters (`free` = 1) for up to
    # `steps` iterations; with unidentifiable="fix", the worst-determined parameter is then
    # held at its prior and the next phase starts where the last one ended.
    prior = _prior_theta(space)
    free = np.ones(n_par)
    se_fixed = np.full(n_par, np.nan)  # the standard error a fixed parameter had when free
    kept = np.zeros(n_par)  # 1: holding it at its prior cost the fit (kept free; fix-if-free)
    # the point before the hold under test: (index, theta, local, loss, converged)
    undo: tuple | None = None
    history: list[float] = []
    done = phase_start = 0
    state = None  # the optimizer's own state within the phase
    if resume is not None:  # --- resume (flightjax.checkpoint) ---
        trees = resume.get("trees", {})
        from .checkpoint import restore_like

        if "phase" not in trees:
            from .checkpoint import CheckpointError

            raise CheckpointError(f"resume: the saved fit has {sorted(trees)}, this fit "
                                  "needs its phase (saved by another flightjax version?)")
        ph = restore_like(_phase_tree(free, se_fixed, 0, kept, None, theta, local, dtype),
                          trees["phase"], "phase")
        # copies: the phase's arrays change in place (a held or kept parameter)
        free, se_fixed = np.array(ph["free"], float), np.array(ph["se_fixed"], float)
        kept = np.array(ph["kept"], float)
        phase_start = int(ph["start"])
        if int(ph["undo_index"]) >= 0:
            undo = (int(ph["undo_index"]), ph["undo_theta"], ph["undo_local"],
                    float(ph["undo_loss"]), bool(ph["undo_converged"]))
        done, history = int(resume["iteration"]), list(resume["history"])
        state = resume
    theta = space.clip(jnp.where(jnp.asarray(free) > 0, theta, prior))
    while True:
        phase = _phase_tree(free, se_fixed, phase_start, kept, undo, theta, local, dtype)

        def save(st, phase=phase):
            st["trees"]["phase"] = phase
            checkpoint(st)

        run_phase = _lm_phase if lm else _adam_phase
        out = run_phase(problem, model, theta, local, history, done, phase_start + steps,
                        free, chunk=chunk, tol=tol, optimizer=optimizer,
                        callback=callback, checkpoint=save if checkpoint is not None else None,
                        resume=state)
        state = None
        theta, local, history, done = out["theta"], out["local"], out["history"], out["done"]
        status, message, info = out["status"], out["message"], out["info"]
        if undo is not None:  # was the last hold free? (fix-if-free: see the docstring)
            i_u, theta_u, local_u, loss_u, converged_u = undo
            undo = None
            loss_now = float(_loss_program(model)(theta, local, problem.arrays))
            if not loss_now <= loss_u * (1.0 + _hold_margin(problem.n_residuals)):
                # the data determine it (with the others): undo the hold, keep it free
                theta, local = theta_u, local_u
                free[i_u], se_fixed[i_u], kept[i_u] = 1.0, np.nan, 1.0
                status, message, info = ("converged" if converged_u else "max_iterations",
                                         "", None)
                history.append(loss_u)  # the fit goes on from the point before the hold
        if info is None:  # a zero-iteration call gives the information matrix at the result
            _, _, _, _, info = _lm_program(model, 0, tol)(
                theta, local, jnp.asarray(1e-3, dtype), problem.arrays,
                jnp.asarray(free, dtype), *space.theta_bounds())
        cov = covariance(problem, **info)
        se_theta = np.sqrt(np.maximum(np.diag(cov), 0.0))
        se_theta = np.where(free > 0, se_theta, se_fixed)
        worst = [i for i in np.argsort(-se_theta) if free[i] > 0 and not kept[i] > 0
                 and not se_theta[i] < identifiability_threshold]
        if (unidentifiable == "report" or not worst or status == "diverged"
                or np.sum(free) <= 1):
            break
        i = int(worst[0])  # hold the worst-determined parameter at its prior; fit again
        if undo_costly:  # the point to go back to if the hold costs the fit
            undo = (i, theta, local,
                    float(_loss_program(model)(theta, local, problem.arrays)),
                    status == "converged")
        free[i], se_fixed[i] = 0.0, se_theta[i]
        theta = theta.at[i].set(prior[i])
        phase_start = done
    if status == "diverged":
        message += "; keeping the best parameters so far"
    elif status == "converged":
        message = f"converged after {len(history) - 1} iterations"
    else:  # say how far from converged: the loss's fall over the last iterations
        message = f"stopped after {len(history) - 1} iterations (steps limit"
        k = min(10, len(history) - 1)
        if k > 0 and history[-1] > 0:
            message += (f"; the loss fell by {(history[-1 - k] - history[-1]) / history[-1]:.2g}"
                        f" of itself over the last {k})")
        else:
            message += ")"
    fixed = [space.names[i] for i in range(n_par) if free[i] == 0]
    if fixed:
        message += f"; held at their prior (not identifiable): {', '.join(fixed)}"
    costly = [space.names[i] for i in range(n_par) if kept[i] > 0]
    if costly:
        message += ("; kept free, holding them at their prior cost the fit: "
                    + ", ".join(costly))
    lo, hi = space.theta_bounds()
    th = np.asarray(theta, dtype=float)
    # the iteration projects onto the bounds (a clip: the bound itself, to rounding of the
    # value's transform at most)
    near = 1e-9 * (1.0 + np.abs(th))
    at_bound = {space.names[i]: ("lower" if th[i] <= lo[i] + near[i] else "upper")
                for i in range(n_par) if free[i] > 0
                and (th[i] <= lo[i] + near[i] or th[i] >= hi[i] - near[i])}
    if at_bound:
        message += "; on a bound: " + ", ".join(f"{n} ({b})" for n, b in at_bound.items())
    free_idx = free > 0
    corr = np.full((n_par, n_par), np.nan)
    sub = cov[np.ix_(free_idx, free_idx)]
    d = np.sqrt(np.maximum(np.diag(sub), 0.0))
    corr[np.ix_(free_idx, free_idx)] = sub / np.outer(d, d)
    corr[~free_idx, ~free_idx] = 1.0  # a fixed parameter: NaN but its own diagonal
    ident = se_theta < identifiability_threshold
    values = space.values(theta)
    se_values = np.abs(space.value_jacobian(theta, values)) * se_theta
    notes = []
    for i, name in enumerate(space.names):
        if not ident[i]:
            notes.append(f"{name} is not identifiable from this data (standard error of the "
                         f"fitted parameter {se_theta[i]:.3g} > {identifiability_threshold})"
                         + ("; held at its prior value" if free[i] == 0 else "")
                         + ("; kept free: holding it at its prior raised the loss (it is "
                            "determined together with others)" if kept[i] > 0 else ""))
    for n in notes:
        warnings.warn(n, IdentifiabilityWarning, stacklevel=2)
    return FitResult(space.apply(theta), np.asarray(theta), list(space.names),
                     space.nominal_values, values, se_values, corr, ident,
                     history, status, message, notes, fixed, costly,
                     tuple(at_bound.items()))


#: A hold at the prior is free when the refitted loss is within this fraction of the loss
#: before it (or within the likelihood-ratio margin, see :func:`_hold_margin`).
HOLD_LOSS_TOLERANCE = 1e-3
_CHI2_1_95 = 3.841  # the 95 % point of chi-squared with one degree of freedom


def _hold_margin(n_residuals: int) -> float:
    """The relative rise of the loss (``0.5 |r|^2 / n``) that a hold may cost and still
    count as free: the likelihood-ratio test's 95 % point for one parameter, ``3.84 /
    n``, with the residual variance estimated by the loss, floored by
    :data:`HOLD_LOSS_TOLERANCE` (the optimiser's stopping noise; residuals of flight data
    are correlated in time, so ``n`` overstates the independent samples)."""
    return max(_CHI2_1_95 / max(n_residuals, 1), HOLD_LOSS_TOLERANCE)


def _phase_tree(free, se_fixed, start, kept, undo, theta, local, dtype) -> dict:
    """The fit's phase as arrays (the checkpoint's ``phase`` tree): which parameters are
    free, held or kept, where the phase started, and the point before a hold under test
    (`undo`; None: none, an index of -1 and the current point as placeholders)."""
    i, th, loc, loss, conv = (-1, theta, local, 0.0, False) if undo is None else undo
    return {"free": jnp.asarray(free, dtype), "se_fixed": jnp.asarray(se_fixed, dtype),
            "start": jnp.asarray(start), "kept": jnp.asarray(kept, dtype),
            "undo_index": jnp.asarray(i), "undo_theta": jnp.asarray(th, dtype),
            "undo_local": loc,
            "undo_loss": jnp.asarray(loss, dtype), "undo_converged": jnp.asarray(float(conv),
                                                                                   dtype)}


def _prior_theta(space) -> jax.Array:
    """``(p,)`` the `theta` of each parameter's prior value: its :class:`Param`'s prior mean,
    else 0 (the starting aircraft's value)."""
    nominal = space.nominal_values
    out = np.zeros(space.size)
    for i, p in enumerate(space.params):
        if p.prior is None:
            continue
        mean, tr = float(p.prior[0]), space.transforms[i]
        if tr == "log":
            out[i] = np.log(mean / nominal[i]) if mean > 0 and nominal[i] > 0 else 0.0
        elif tr == "offset":
            out[i] = mean - nominal[i]
        else:  # logit
            logit = lambda v: np.log(v / (1 - v))  # noqa: E731
            out[i] = logit(mean) - logit(nominal[i]) if 0 < mean < 1 else 0.0
    return jnp.asarray(out, dtype=jnp.result_type(float))


def _check_start(loss: float) -> None:
    if not math.isfinite(loss):
        raise InputError("fit: the loss is not finite at the starting point; check the "
                         "data against the aircraft (units, frames, controls)")


def _lm_phase(problem, model, theta, local, history, done, stop, free, *, chunk, tol,
              optimizer, callback, checkpoint, resume):
    """Levenberg-Marquardt iterations of :func:`fit` from iteration `done` to at most
    `stop` (its chunked loop, checkpoints and resume); the best point is returned."""
    del optimizer
    space, n_res = problem.space, problem.n_residuals
    run = _lm_program(model, chunk, tol)
    free = jnp.asarray(free, theta.dtype)
    lo, hi = space.theta_bounds()
    lam = jnp.asarray(1e-3, theta.dtype)
    history = list(history)
    status, message, info = "max_iterations", "", None
    best = None  # (loss, theta, local) of the lowest loss of this phase
    if resume is not None:
        r = _restored(resume, theta=theta, local=local, lam=lam, best_theta=theta,
                      best_local=local)
        theta, local, lam = r["theta"], r["local"], r["lam"]
        best = (float(resume["best_loss"]), r["best_theta"], r["best_local"])
    while done < stop:
        theta_new, local_new, lam, losses, info = run(theta, local, lam, problem.arrays, free,
                                                      lo, hi)
        if best is None:  # a phase's start: its loss opens the phase's history
            history.append(float(info["loss0"]) / n_res)
            _check_start(history[-1])
            best = (history[-1], theta, local)
        flags = np.asarray(info["converged"])
        # iterations up to the first where the convergence test held (the compiled
        # iteration leaves the point unchanged after it)
        n_new = int(np.argmax(flags)) + 1 if flags.any() else chunk
        losses = [float(x) / n_res for x in np.asarray(losses)[:n_new]]
        done += n_new
        if not all(math.isfinite(x) for x in losses):
            status, message = "diverged", f"loss became non-finite at iteration {done}"
            info = None
            break
        theta, local = theta_new, local_new  # inside the bounds (projected candidates)
        history += losses
        if history[-1] < best[0]:
            best = (history[-1], theta, local)
        if callback is not None:
            callback(done, history[-1], float(info["grad_norm"]) / n_res)
        if flags.any():
            status = "converged"
            break
        if checkpoint is not None and done < stop:  # --- checkpoint ---
            checkpoint({"iteration": done, "history": history, "best_loss": best[0],
                        "trees": {"theta": theta, "local": local, "lam": lam,
                                  "best_theta": best[1], "best_local": best[2]}})
    if best is not None and best[1] is not theta:
        info = None  # the information matrix is evaluated at the best point
    _, theta, local = best if best is not None else (None, theta, local)
    return {"theta": theta, "local": local, "history": history, "done": done,
            "status": status, "message": message, "info": info}


def _adam_phase(problem, model, theta, local, history, done, stop, free, *, chunk, tol,
                optimizer, callback, checkpoint, resume):
    """Optax iterations of :func:`fit` from iteration `done` to at most `stop`."""
    space = problem.space
    opt = _default_adam() if optimizer == "adam" else optimizer
    params = (theta, local)
    state = opt.init(params)
    try:
        run = _adam_program(model, opt, chunk, tol)
    except TypeError:  # an optimizer that cannot be hashed: compiled for this fit only
        run = _adam_program.__wrapped__(model, opt, chunk, tol)
    dtype = theta.dtype
    free = jnp.asarray(free, dtype)
    g0 = jnp.asarray(jnp.inf, dtype)
    history = list(history)
    best_tree = (jnp.asarray(jnp.inf, dtype), params)
    status, message = "max_iterations", ""
    if resume is not None:  # --- resume (flightjax.checkpoint) ---
        r = _restored(resume, params=params, opt_state=state, best=best_tree, g0=g0)
        params, state, g0, best_tree = r["params"], r["opt_state"], r["g0"], r["best"]
    first = resume is None  # a phase's first call: its first loss is the phase's start
    while done < stop:
        prev = jnp.asarray(jnp.inf if first else history[-1], dtype)
        params_new, state, best_tree, losses, gn, flags = run(params, state, prev, g0,
                                                              best_tree, problem.arrays, free)
        flags = np.asarray(flags)
        n_new = int(np.argmax(flags)) + 1 if flags.any() else chunk
        losses = [float(x) for x in np.asarray(losses)[:n_new]]
        if first:
            _check_start(losses[0])
            first = False
        if not jnp.isfinite(g0):
            g0 = jnp.asarray(np.asarray(gn)[0], dtype)
        finite = [math.isfinite(x) for x in losses]
        history += [x for x, ok in zip(losses, finite, strict=True) if ok]
        if not all(finite) or not all(np.all(np.isfinite(np.asarray(x)))
                                      for x in jax.tree.leaves(params_new)):
            done += n_new
            status, message = "diverged", f"loss became non-finite at iteration {done}"
            break
        params = (space.clip(params_new[0]), params_new[1])
        done += n_new - 1 if flags.any() else n_new
        if callback is not None:
            callback(done, history[-1], float(np.asarray(gn)[n_new - 1]))
        if flags.any():  # the parameters are those of history[-1]
            status = "converged"
            break
        if checkpoint is not None and done < stop:  # --- checkpoint ---
            checkpoint({"iteration": done, "history": history,
                        "best_loss": float(best_tree[0]),
                        "trees": {"params": params, "opt_state": state, "g0": g0,
                                  "best": best_tree}})
    if status == "max_iterations":  # the loss after the last update
        last = float(_loss_program(model)(*params, problem.arrays))
        if math.isfinite(last):
            history.append(last)
            if last < float(best_tree[0]):
                best_tree = (jnp.asarray(last, dtype), params)
    theta, local = best_tree[1]
    return {"theta": theta, "local": local, "history": history, "done": done,
            "status": status, "message": message, "info": None}
