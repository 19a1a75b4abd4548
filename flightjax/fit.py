"""Parameter identification: fit an aircraft's coefficients to recorded flights.

Two estimators, both compiled and batched over flights and segments:

- **output error** (``method="output_error"``): simulate each segment of each flight from
  its measured initial state with its recorded controls and minimise the weighted state
  error. Multiple shooting: flights are cut into segments of `segment_seconds` that restart
  from the measured state, so long or unstable flights don't make the loss chaotic, and
  reverse-mode memory is bounded by the segment length.
- **equation error** (``method="equation_error"``): match the model's accelerations at the
  measured states to measured accelerations (the accelerometer's specific force, or the
  smoothed derivative of the velocity) and to the smoothed derivative of the body rates.
  Nearly linear in the force coefficients: fast, and a good first guess.

Both are weighted least squares ``0.5 |r(theta)|^2`` with residuals divided by each
channel's noise level, solved by Levenberg-Marquardt with exact Jacobians (``jacfwd``:
the parameter count is small), or by any optax optimizer. Standard errors and correlations
come from the Gauss-Newton Fisher information ``J^T J`` scaled by the residual variance; a
parameter whose relative standard error is large is reported as not identifiable.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _lm
from ._validation import InputError
from .aircraft import Aircraft
from .atmosphere import G0
from .controls import Controls
from .data import FlightData
from .dataset import FlightDataSet
from .dynamics import state_derivative
from .parameters import Param, ParameterSpace
from .rotations import quat_multiply, quat_to_matrix
from .simulate import simulate
from .state import State

__all__ = ["FitResult", "Problem", "IdentifiabilityWarning", "make_problem", "fit",
           "lm_solve", "covariance", "DEFAULT_WEIGHTS", "DEFAULT_STEPS"]

#: Iterations of :func:`fit` when `steps` is not given, per optimizer (an optax
#: transformation counts as ``"adam"``).
DEFAULT_STEPS = {"lm": 40, "adam": 2000}

#: Noise levels (1 sigma) used to weight each channel's residuals by default.
DEFAULT_WEIGHTS = {
    "p_w": 0.5,  # m
    "v_w": 0.1,  # m/s
    "q_wb": 0.002,  # quaternion components (~0.2 deg)
    "omega_b": 0.005,  # rad/s
    "prop_omega": 1.0,  # rad/s
    "accel_b": 0.05,  # m/s^2 (specific force)
    "omega_dot_b": 0.05,  # rad/s^2
}


class IdentifiabilityWarning(UserWarning):
    """A fitted parameter is not determined by the data."""


class FitResult(NamedTuple):
    """The outcome of :func:`fit`.

    - `aircraft`: the fitted :class:`Aircraft`.
    - `theta`: ``(p,)`` the fitted parameters (log scale factors, offsets, logits).
    - `names`: the parameters' names (patterns for shared groups).
    - `initial`, `values`: ``(p,)`` representative coefficient values before and after.
    - `std_errors`: ``(p,)`` standard errors of `values` (delta method).
    - `correlation`: ``(p, p)`` parameter correlation matrix.
    - `identifiable`: ``(p,)`` bool, relative standard error below the threshold.
    - `loss_history`: losses ``0.5 |r|^2 / n`` per iteration.
    - `status`: ``"converged"``, ``"max_iterations"`` or ``"diverged"``.
    - `message`: what happened, in words; `warnings`: identifiability warnings.
    """

    aircraft: Aircraft
    theta: np.ndarray
    names: list[str]
    initial: np.ndarray
    values: np.ndarray
    std_errors: np.ndarray
    correlation: np.ndarray
    identifiable: np.ndarray
    loss_history: list[float]
    status: str
    message: str
    warnings: list[str]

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
            if not self.identifiable[i]:
                row += "  (not identifiable)"
            lines.append(row)
        return "\n".join(lines)


def _window_filter(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Apply the centred window `w` (2 h + 1 weights) along axis 0; the first and last
    h samples are NaN (callers drop them)."""
    half = (len(w) - 1) // 2
    n = y.shape[0]
    out = np.full(y.shape, np.nan)
    acc = np.zeros((n - 2 * half,) + y.shape[1:])
    for j, wj in enumerate(w):
        acc += wj * y[j:n - 2 * half + j]
    out[half:n - half] = acc
    return out


def _savgol_derivative(y: np.ndarray, dt: float, half: int) -> np.ndarray:
    """Smoothed first derivative along axis 0 (local linear fit over 2 half + 1 samples)."""
    k = np.arange(-half, half + 1, dtype=float)
    return _window_filter(y, k / (dt * np.sum(k * k)))


def _savgol_smooth(y: np.ndarray, half: int) -> np.ndarray:
    """Local quadratic least-squares smoothing along axis 0 over 2 half + 1 samples (the
    Savitzky-Golay filter)."""
    k = np.arange(-half, half + 1, dtype=float)
    m = 2 * half + 1
    s2, s4 = np.sum(k**2), np.sum(k**4)
    return _window_filter(y, (s4 - s2 * k**2) / (m * s4 - s2**2))


def _flights(data) -> list[FlightData]:
    if isinstance(data, FlightData):
        return [data]
    if isinstance(data, FlightDataSet):
        return [data[i] for i in range(len(data))]
    if isinstance(data, Sequence) and data and all(isinstance(d, FlightData) for d in data):
        return list(data)
    raise InputError("data: expected a FlightData, a list of them or a FlightDataSet, got "
                     f"{type(data).__name__}")


def _require(flight: FlightData, channels, what: str, i: int) -> None:
    missing = [c for c in channels if getattr(flight, c) is None]
    if missing:
        raise InputError(f"data[{i}]: {what} needs the channels {', '.join(missing)}, "
                         f"which this flight does not have")


class Problem(NamedTuple):
    """A least-squares identification problem.

    - `space`: maps the global parameters ``theta`` (p,) to the aircraft.
    - `residuals(theta, locals, arrays)`: all weighted residuals (pure: jit, vmap, grad).
    - `arrays`: the data; `method`; `n_residuals`.
    - `n_local`: nuisance parameters per segment (output error: the segment's initial
      state offsets; 0 for equation error); `n_segments`.
    - `segment_residuals(theta, local, segment)`: residuals of one segment (output error).
    - `sharding`: None, or the :class:`jax.sharding.Mesh` over whose ``"batch"`` axis
      :func:`fit` splits the segments.
    """

    space: ParameterSpace
    residuals: Callable
    arrays: Any
    method: str
    n_residuals: int
    n_local: int = 0
    n_segments: int = 0
    segment_residuals: Callable | None = None
    sharding: Any = None

    def initial_locals(self):
        """Zero nuisance parameters, ``(n_segments, n_local)``."""
        return jnp.zeros((self.n_segments, self.n_local), dtype=jnp.result_type(float))


#: Recorded control channels, in the order of the ``u`` columns (flaps may be absent: 0).
_CONTROLS = ("throttle", "elevator", "aileron", "rudder", "flaps")


def _controls_at(arr) -> Controls:
    return Controls(throttle=arr[..., 0], elevator=arr[..., 1], aileron=arr[..., 2],
                    rudder=arr[..., 3], flaps=arr[..., 4])


def _flight_arrays(flights, aircraft, dt, method, smooth_seconds=0.2):
    n_prop = aircraft.n_propellers
    out = []
    for i, f in enumerate(flights):
        _require(f, ("p_w", "v_w", "q_wb", "omega_b"), "identification", i)
        ctrl = [c for c in _CONTROLS[:4] if getattr(f, c) is None]  # flaps may be absent
        if ctrl:
            raise InputError(f"data[{i}]: missing controls {', '.join(ctrl)}: the "
                             "recorded inputs are needed to simulate the flight")
        if n_prop and f.prop_omega is None:
            raise InputError(f"data[{i}].prop_omega: the aircraft has {n_prop} propeller(s); "
                             "their measured speed is needed")
        if n_prop and f.n_propellers != n_prop:
            raise InputError(f"data[{i}].prop_omega: {f.n_propellers} propeller columns for "
                             f"an aircraft with {n_prop}")
        g = f.resample(dt) if dt is not None else f
        t = np.asarray(g.t)
        if dt is not None and not np.allclose(np.diff(t), dt, rtol=1e-6):
            raise InputError(f"data[{i}].t: resampling to dt = {dt} failed")
        u = np.stack([np.asarray(getattr(g, c)) if getattr(g, c) is not None
                      else np.zeros_like(t) for c in _CONTROLS], axis=-1)
        prop = (np.asarray(g.prop_omega) if n_prop else np.zeros((t.shape[0], 0)))
        arr = {"p_w": np.asarray(g.p_w), "v_w": np.asarray(g.v_w), "q_wb": np.asarray(g.q_wb),
               "omega_b": np.asarray(g.omega_b), "prop_omega": prop, "u": u}
        if method == "equation_error":
            dtt = float(np.mean(np.diff(t)))
            half = max(2, int(round(0.04 / dtt)))
            wdot = _savgol_derivative(arr["omega_b"], dtt, half)
            if g.accel_b is not None:
                acc = np.asarray(g.accel_b)
            else:
                vdot = _savgol_derivative(arr["v_w"], dtt, half)
                R = np.asarray(jax.vmap(quat_to_matrix)(jnp.asarray(arr["q_wb"])))
                acc = np.einsum("nji,nj->ni", R, vdot - np.array([0.0, 0.0, G0]))
            # errors in the regressors bias equation error: smooth the measured states
            # (quadratic, over `smooth_seconds`) before evaluating the model at them
            sm = max(1, int(round(smooth_seconds / 2 / dtt)))
            for key in ("v_w", "q_wb", "omega_b", "prop_omega"):
                arr[key] = _savgol_smooth(arr[key], sm)
            arr["q_wb"] = arr["q_wb"] / np.linalg.norm(arr["q_wb"], axis=1, keepdims=True)
            keep = slice(max(half, sm), t.shape[0] - max(half, sm))
            arr = {k: v[keep] for k, v in arr.items()}
            arr["accel_b"], arr["omega_dot_b"] = acc[keep], wdot[keep]
        out.append(arr)
    n = min(a["p_w"].shape[0] for a in out)
    return [{k: v[:n] for k, v in a.items()} for a in out], dt if dt is not None else float(
        np.mean(np.diff(np.asarray(flights[0].t))))


def make_problem(aircraft: Aircraft, data, fit: Sequence[str | Param], *,
                 method: str = "output_error", dt: float | None = None,
                 segment_seconds: float = 2.0, weights: dict | None = None) -> Problem:
    """Build the least-squares problem of :func:`fit` (see there for the arguments)."""
    if method not in ("output_error", "equation_error"):
        raise InputError(f"method: must be 'output_error' or 'equation_error', got {method!r}")
    w = {**DEFAULT_WEIGHTS, **(weights or {})}
    for k, v in w.items():
        if not (isinstance(v, int | float) and v > 0 and math.isfinite(v)):
            raise InputError(f"weights.{k}: must be a positive number, got {v!r}")
    flights = _flights(data)
    arrays, dt = _flight_arrays(flights, aircraft, dt, method)
    stacked = jax.tree.map(lambda *x: jnp.asarray(np.stack(x)), *arrays)
    F, n = stacked["p_w"].shape[:2]
    sig = {k: float(v) for k, v in w.items()}
    L = max(1, int(round(segment_seconds / dt)))
    # The residual functions close over everything but the data; made once per aircraft
    # (by value), selection, method, dt, segment length and weights, so that a second fit
    # of the same model to other data runs the programs compiled for the first.
    key = _model_key(aircraft, fit, method, dt, L, sig)
    made = _RESIDUAL_FUNCTIONS.get(key) if key is not None else None
    if made is None:
        made = _residual_functions(ParameterSpace(aircraft, fit), method, dt, L, sig)
        if key is not None:
            _RESIDUAL_FUNCTIONS[key] = made
            while len(_RESIDUAL_FUNCTIONS) > _MAX_CACHED_MODELS:
                _RESIDUAL_FUNCTIONS.popitem(last=False)
    else:
        _RESIDUAL_FUNCTIONS.move_to_end(key)
    space, residuals, segment_residuals = made

    if method == "output_error":
        S = (n - 1) // L
        if S < 1:
            raise InputError(f"data: {n} samples at dt = {dt:g} s is shorter than one "
                             f"segment of {segment_seconds:g} s")

        def seg(x):  # (F, n, ...) -> (F * S, L + 1, ...)
            idx = np.arange(S)[:, None] * L + np.arange(L + 1)[None, :]
            y = x[:, idx]
            return y.reshape((y.shape[0] * y.shape[1],) + y.shape[2:])  # works for 0 columns

        arrays = {k: seg(v) for k, v in stacked.items()}
        n_local = 12 + aircraft.n_propellers
        n_seg = F * S
        locals0 = jnp.zeros((n_seg, n_local))
        n_res = int(jax.eval_shape(residuals, space.initial(), locals0, arrays).shape[0])
        return Problem(space, residuals, arrays, method, n_res, n_local, n_seg,
                       segment_residuals)
    arrays = stacked
    locals0 = jnp.zeros((0, 0))
    n_res = int(jax.eval_shape(residuals, space.initial(), locals0, arrays).shape[0])
    return Problem(space, residuals, arrays, method, n_res)


#: Residual functions of the models fitted recently (:func:`make_problem`), by
#: :func:`_model_key`; at most this many are kept.
_MAX_CACHED_MODELS = 16
_RESIDUAL_FUNCTIONS: collections.OrderedDict = collections.OrderedDict()
#: How many times :func:`lm_solve` has been traced (for recompile tests).
TRACE_COUNTS: collections.Counter = collections.Counter()


def _model_key(aircraft, fit, method, dt, L, sig):
    """A hashable key of everything the residual functions capture: the aircraft's
    structure and every leaf's bytes, the selections, method, dt, segment length,
    weights and the float width. None if the aircraft holds tracers (no caching)."""
    leaves, treedef = jax.tree.flatten(aircraft)
    h = hashlib.sha256()
    for x in leaves:
        try:
            a = np.asarray(x)
        except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
            return None  # make_problem under a transformation: nothing to reuse
        h.update(f"{a.shape}{a.dtype.str}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    sels = tuple(repr(Param(x) if isinstance(x, str) else x) for x in fit)
    return (treedef, h.hexdigest(), sels, method, float(dt), L, tuple(sorted(sig.items())),
            bool(jax.config.jax_enable_x64))


def _residual_functions(space: ParameterSpace, method, dt, L, sig):
    """``(space, residuals, segment_residuals)`` of :func:`make_problem` (the second is
    None for equation error)."""
    n_prop = space.aircraft.n_propellers
    if method == "output_error":
        init_sigma = jnp.asarray([sig["p_w"]] * 3 + [sig["v_w"]] * 3 + [2 * sig["q_wb"]] * 3
                                 + [sig["omega_b"]] * 3 + [sig["prop_omega"]] * n_prop)

        def segment_residuals(theta, local, a):
            """Residuals of one segment; `local` offsets its initial state from the
            measurement (position, velocity, small rotation, rates, propeller speeds), and
            is itself measured: the first block of residuals is ``local / sigma``."""
            ac = space.apply(theta)
            half = 0.5 * local[6:9]
            dq = jnp.concatenate([jnp.sqrt(jnp.maximum(1.0 - jnp.sum(half**2), 0.0))[None],
                                  half])
            q0 = quat_multiply(a["q_wb"][0], dq)
            s0 = State(a["p_w"][0] + local[0:3], a["v_w"][0] + local[3:6],
                       q0 / jnp.linalg.norm(q0), a["omega_b"][0] + local[9:12],
                       a["prop_omega"][0] + local[12:], jnp.zeros(n_prop, local.dtype))
            traj = simulate(ac, s0, dt, L, controls=_controls_at(a["u"][:-1]))
            q_meas, q_sim = a["q_wb"][1:], traj.q_wb[1:]
            sign = jnp.sign(jnp.sum(q_sim * q_meas, axis=-1, keepdims=True))
            parts = [local / init_sigma,
                     (traj.p_w[1:] - a["p_w"][1:]) / sig["p_w"],
                     (traj.v_w[1:] - a["v_w"][1:]) / sig["v_w"],
                     (q_sim - sign * q_meas) / sig["q_wb"],
                     (traj.omega_b[1:] - a["omega_b"][1:]) / sig["omega_b"],
                     (traj.prop_omega[1:] - a["prop_omega"][1:]) / sig["prop_omega"]]
            return jnp.concatenate([p.reshape(-1) for p in parts])

        def residuals(theta, local, arr):
            r = jax.vmap(segment_residuals, in_axes=(None, 0, 0))(theta, local, arr)
            return jnp.concatenate([r.reshape(-1), space.prior_residuals(theta)])

        return space, residuals, segment_residuals

    def residuals(theta, local, arr):
        del local  # equation error has no nuisance parameters
        ac = space.apply(theta)
        mp = ac.mass_properties()

        def one(p, v, q, w, pw, u, acc, wdot):
            s = State(p, v, q, w, pw, jnp.zeros(n_prop, p.dtype))
            d = state_derivative(ac, mp, s, _controls_at(u), jnp.zeros(3, p.dtype))
            R = quat_to_matrix(q)
            f_b = R.T @ (d.v_w - jnp.array([0.0, 0.0, G0], p.dtype))
            return jnp.concatenate([(f_b - acc) / sig["accel_b"],
                                    (d.omega_b - wdot) / sig["omega_dot_b"]])

        r = jax.vmap(jax.vmap(one))(arr["p_w"], arr["v_w"], arr["q_wb"], arr["omega_b"],
                                    arr["prop_omega"], arr["u"], arr["accel_b"],
                                    arr["omega_dot_b"])
        return jnp.concatenate([r.reshape(-1), space.prior_residuals(theta)])

    return space, residuals, None


def _normal_equations(problem: Problem, theta, local, arrays):
    """Residuals and the Gauss-Newton normal equations, using the block structure of the
    per-segment nuisance parameters (each segment's Jacobian is computed on its own).

    **Returns** ``(r, Hgg (p, p), gg (p,), Hgl (S, p, k), Hll (S, k, k), gl (S, k))``.
    """
    space = problem.space
    local, arrays = _constrain(problem.sharding, local, arrays)
    prior_r = space.prior_residuals(theta)
    prior_J = jax.jacfwd(space.prior_residuals)(theta)
    if problem.n_local == 0:
        r = problem.residuals(theta, local, arrays)
        J = jax.jacfwd(problem.residuals)(theta, local, arrays)
        S = 0
        empty = jnp.zeros((S, theta.shape[0], 0)), jnp.zeros((S, 0, 0)), jnp.zeros((S, 0))
        return r, J.T @ J, J.T @ r, *empty
    seg = problem.segment_residuals

    def one(loc, a):
        r = seg(theta, loc, a)
        Jg, Jl = jax.jacfwd(seg, argnums=(0, 1))(theta, loc, a)
        return r, Jg.T @ Jg, Jg.T @ r, Jg.T @ Jl, Jl.T @ Jl, Jl.T @ r

    r, Hgg, gg, Hgl, Hll, gl = jax.vmap(one)(local, arrays)
    r_all = jnp.concatenate([r.reshape(-1), prior_r])
    return (r_all, Hgg.sum(0) + prior_J.T @ prior_J, gg.sum(0) + prior_J.T @ prior_r,
            Hgl, Hll, gl)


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


def lm_solve(problem: Problem, theta0, local0, arrays, n_iter: int, lam0: float = 1e-3,
             tol: float | None = None):
    """Levenberg-Marquardt iterations on ``0.5 |r|^2`` over the global parameters and the
    per-segment nuisance parameters (pure: jit or vmap it, e.g. over noise realisations).

    The iteration and its convergence test are :func:`flightjax._lm.iterate`'s: the loss
    and the step of `theta` stalled to `tol` (relative), or the gradient cosine below it
    (default :func:`flightjax._lm.default_tolerance`). A converged iteration leaves the
    point unchanged, so the result is the point where the test first held.

    **Returns** ``(theta, local, lam, losses (n_iter,), info)``: losses are ``0.5 |r|^2``
    after each iteration; `info` is a dict with the marginal Fisher information of `theta`
    at the result (``"information"``, ``(p, p)``, unscaled), the residual sum of squares
    (``"rss"``), the starting loss (``"loss0"``), the gradient norm at the result
    (``"grad_norm"``) and ``"converged"``, ``(n_iter,)`` bool: whether the test held after
    each iteration.
    """

    TRACE_COUNTS["lm_solve"] += 1
    # The carry holds the normal equations at the current point, and each iteration
    # evaluates them once, at the candidate (residuals and Jacobian together), so the
    # compiled program holds a single copy of the Jacobian. The first iteration's "step"
    # is zero (zero normal equations): it evaluates the starting point.
    def evaluate(x):
        r, Hgg, gg, Hgl, Hll, gl = _normal_equations(problem, x[0], x[1], arrays)
        return 0.5 * jnp.sum(r**2), (Hgg, gg, Hgl, Hll, gl)

    dtype = theta0.dtype
    tol = _lm.default_tolerance(dtype) if tol is None else tol
    linear = _BlockNormalEquations(problem.n_local)

    def body(carry, _):
        carry = _lm.iterate(carry, evaluate, linear, tol, tol, measured=lambda x: x[0])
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

    trees = resume.get("trees", {})
    if set(trees) != set(templates):
        raise CheckpointError(f"resume: the saved fit has {sorted(trees)}, this fit needs "
                              f"{sorted(templates)} (another optimizer?)")
    return {k: restore_like(t, trees[k], k) for k, t in templates.items()}


def _sharded(problem: Problem, devices) -> Problem:
    """`problem` with its data split over `devices` inside every compiled call.

    Output error: the residual functions constrain the per-segment data and nuisance
    parameters to a ``"batch"`` mesh along the segment axis with
    :func:`jax.lax.with_sharding_constraint`; XLA's partitioner then runs each device's
    segments where they lie and sums the normal equations across devices (uneven splits
    are padded by the partitioner). Equation error, or one device: unchanged. (Splitting
    equation error's samples the same way, the partitioner gathers them back before the
    Jacobian product: no gain, so it is not done.)
    """
    from jax.sharding import PartitionSpec as P

    from .parallel import _put, batch_mesh

    mesh = batch_mesh(devices)
    if mesh.devices.size == 1 or not problem.n_local:
        return problem
    residuals = _sharded_residuals(problem.residuals, mesh)
    arrays = jax.tree.map(lambda x: _put(x, mesh, P()), problem.arrays)
    return problem._replace(residuals=residuals, arrays=arrays, sharding=mesh)


@functools.lru_cache(maxsize=_MAX_CACHED_MODELS)
def _sharded_residuals(inner, mesh):
    """`inner` with its segments constrained to `mesh` (one function per pair, so that
    the compiled sharded solver is reused)."""
    def residuals(theta, local, arr):
        return inner(theta, *_constrain(mesh, local, arr))

    return residuals


# The compiled programs of fit, one per model (the problem without its data: its space
# and residual functions are shared by the fits of one model, see make_problem) and
# static setting; new data of the same shapes reuse them.


@functools.lru_cache(maxsize=_MAX_CACHED_MODELS)
def _lm_program(model: Problem, n_iter: int, tol: float | None = None):
    return jax.jit(lambda th, loc, lam, arr: lm_solve(model, th, loc, arr, n_iter, lam, tol))


@functools.lru_cache(maxsize=_MAX_CACHED_MODELS)
def _loss_program(model: Problem):
    return jax.jit(lambda th, loc, arr: 0.5 * jnp.sum(model.residuals(th, loc, arr) ** 2)
                   / model.n_residuals)


@functools.lru_cache(maxsize=_MAX_CACHED_MODELS)
def _adam_program(model: Problem, opt, chunk: int, tol: float | None = None):
    """`chunk` iterations of an optax optimizer: ``(params, opt_state, prev, g0, best,
    arr) -> (params, opt_state, best, losses, grad_norms, converged)``.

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
    def run(params, st, prev, g0, best, arr):
        rtol = _lm.default_tolerance(params[0].dtype) if tol is None else tol

        def body(c, _):
            params, st, prev, g0, best, done = c
            value, g = jax.value_and_grad(lambda pr: loss(*pr, arr))(params)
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


def _constrain(mesh, local, arrays):
    """The nuisance parameters ``(S, k)`` and every per-segment data array ``(S, ...)``
    split along the segment axis over `mesh` (:func:`_sharded`); unchanged for None."""
    if mesh is None:
        return local, arrays
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    split = NamedSharding(mesh, P("batch"))
    return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, split), (local, arrays))


def fit(aircraft: Aircraft, data, fit: Sequence[str | Param], *,
        method: str = "output_error", optimizer: str | Any = "lm", steps: int | None = None,
        dt: float | None = None, segment_seconds: float = 2.0, weights: dict | None = None,
        tol: float | None = None, identifiability_threshold: float = 0.3,
        callback: Callable | None = None, chunk: int = 5, theta0=None,
        checkpoint: Callable | None = None, resume: dict | None = None,
        devices=None) -> FitResult:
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
    - `callback`: called as ``callback(iteration, loss, grad_norm)`` after each chunk.
    - `checkpoint`: called as ``checkpoint(state)`` after each chunk that neither ends nor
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
    :class:`IdentifiabilityWarning` and are flagged in the result.
    """
    problem = make_problem(aircraft, data, fit, method=method, dt=dt,
                           segment_seconds=segment_seconds, weights=weights)
    if devices is not None:
        problem = _sharded(problem, devices)
    space = problem.space
    model = problem._replace(arrays=None)  # hashable: the key of the compiled programs
    theta = space.initial() if theta0 is None else jnp.asarray(theta0)
    local = problem.initial_locals()
    n_res = problem.n_residuals
    status, message = "max_iterations", ""
    info = None  # information matrix and residual sum of squares at `best`
    history: list[float] = []
    if optimizer == "lm":
        steps = DEFAULT_STEPS["lm"] if steps is None else steps
        run = _lm_program(model, chunk, tol)
        lam = jnp.asarray(1e-3, theta.dtype)
        done = 0
        if resume is not None:  # --- resume (flightjax.checkpoint) ---
            r = _restored(resume, theta=theta, local=local, lam=lam, best_theta=theta,
                          best_local=local)
            theta, local, lam = r["theta"], r["local"], r["lam"]
            done, history = int(resume["iteration"]), list(resume["history"])
            best = (float(resume["best_loss"]), r["best_theta"], r["best_local"])
        while done < steps:
            theta_new, local_new, lam, losses, info = run(theta, local, lam, problem.arrays)
            if not history:
                history.append(float(info["loss0"]) / n_res)
                best = (history[0], theta, local)
                if not math.isfinite(history[0]):
                    raise InputError("fit: the loss is not finite at the starting point; "
                                     "check the data against the aircraft (units, frames, "
                                     "controls)")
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
            clipped = space.clip(theta_new)
            info = info if bool(jnp.all(clipped == theta_new)) else None
            theta, local = clipped, local_new
            history += losses
            if history[-1] < best[0]:
                best = (history[-1], theta, local)
            if callback is not None:
                callback(done, history[-1], float(info["grad_norm"]) / n_res
                         if info is not None else float("nan"))
            if flags.any() and info is not None:
                status = "converged"
                break
            if checkpoint is not None and done < steps:  # --- checkpoint ---
                checkpoint({"iteration": done, "history": history, "best_loss": best[0],
                            "trees": {"theta": theta, "local": local, "lam": lam,
                                      "best_theta": best[1], "best_local": best[2]}})
    else:
        steps = DEFAULT_STEPS["adam"] if steps is None else steps
        opt = _default_adam() if optimizer == "adam" else optimizer
        params = (theta, local)
        state = opt.init(params)
        try:
            run = _adam_program(model, opt, chunk, tol)
        except TypeError:  # an optimizer that cannot be hashed: compiled for this fit only
            run = _adam_program.__wrapped__(model, opt, chunk, tol)
        dtype = theta.dtype
        g0 = jnp.asarray(jnp.inf, dtype)
        best_tree = (jnp.asarray(jnp.inf, dtype), params)
        done = 0  # updates applied; history[k] is the loss after k of them
        if resume is not None:  # --- resume (flightjax.checkpoint) ---
            r = _restored(resume, params=params, opt_state=state, best=best_tree, g0=g0)
            params, state, g0, best_tree = r["params"], r["opt_state"], r["g0"], r["best"]
            done, history = int(resume["iteration"]), list(resume["history"])
        while done < steps:
            prev = jnp.asarray(history[-1] if history else jnp.inf, dtype)
            params_new, state, best_tree, losses, gn, flags = run(params, state, prev, g0,
                                                                  best_tree, problem.arrays)
            flags = np.asarray(flags)
            n_new = int(np.argmax(flags)) + 1 if flags.any() else chunk
            losses = [float(x) for x in np.asarray(losses)[:n_new]]
            if not history:
                if not math.isfinite(losses[0]):
                    raise InputError("fit: the loss is not finite at the starting point; "
                                     "check the data against the aircraft (units, frames, "
                                     "controls)")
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
            if checkpoint is not None and done < steps:  # --- checkpoint ---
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
        best = (float(best_tree[0]), *best_tree[1])
    _, theta, local = best
    if status == "diverged":
        message += "; keeping the best parameters so far"
    elif status == "converged":
        message = f"converged after {len(history) - 1} iterations"
    else:
        message = f"stopped after {len(history) - 1} iterations (steps limit)"
    if info is None:  # a zero-iteration call gives the information matrix at the result
        _, _, _, _, info = _lm_program(model, 0, tol)(theta, local, jnp.asarray(1e-3, theta.dtype),
                                                 problem.arrays)
    cov = covariance(problem, **info)
    se_theta = np.sqrt(np.maximum(np.diag(cov), 0.0))
    corr = cov / np.outer(se_theta, se_theta)
    ident = se_theta < identifiability_threshold
    values = space.values(theta)
    se_values = np.abs(space.value_jacobian(theta)) * se_theta
    notes = []
    for i, name in enumerate(space.names):
        if not ident[i]:
            notes.append(f"{name} is not identifiable from this data (standard error of the "
                         f"fitted parameter {se_theta[i]:.3g} > {identifiability_threshold})")
    for n in notes:
        warnings.warn(n, IdentifiabilityWarning, stacklevel=2)
    return FitResult(space.apply(theta), np.asarray(theta), list(space.names),
                     space.values(space.initial()), values, se_values, corr, ident,
                     history, status, message, notes)
