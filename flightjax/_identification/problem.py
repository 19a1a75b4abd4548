"""The least-squares problem of a fit: flight data, residual functions, normal equations.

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
channel's noise level (docs/identification.md).
"""

from __future__ import annotations

import collections
import functools
import hashlib
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._io.dataset import FlightDataSet
from .._io.flight_data import FlightData
from .._physics.aircraft import Aircraft
from .._physics.atmosphere import G0
from .._physics.controls import Controls
from .._physics.derivative import state_derivative
from .._physics.rotations import quat_multiply, quat_to_matrix
from .._physics.state import State
from .._rollout.simulate import simulate_looped
from .._solvers.levenberg_marquardt import residuals_and_jacobian
from .._validation import InputError
from .parameters import Param, ParameterSpace
from .preprocessing import savgol_derivative, savgol_smooth

__all__ = ["Problem", "make_problem", "DEFAULT_WEIGHTS", "normal_equations", "sharded"]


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
    - `translation_columns(n_rows, dtype)`: the exact Jacobian ``(n_rows, 2)`` of one
      segment's residuals with respect to its horizontal position offsets ``local[:2]``
      (output error; see :func:`normal_equations`).
    - `global_residuals(theta, steady)`: the residuals that depend on ``theta`` alone, the
      last of `residuals`: :func:`steady_residuals` at the flights' first samples
      (``arrays["steady"]``, or None: none) and the priors.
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
    translation_columns: Callable | None = None
    global_residuals: Callable | None = None

    def initial_locals(self):
        """Zero nuisance parameters, ``(n_segments, n_local)``."""
        return jnp.zeros((self.n_segments, self.n_local), dtype=jnp.result_type(float))


#: Recorded control channels, in the order of the ``u`` columns (flaps may be absent: 0).
_CONTROLS = ("throttle", "elevator", "aileron", "rudder", "flaps")


def _controls_at(arr) -> Controls:
    return Controls(throttle=arr[..., 0], elevator=arr[..., 1], aileron=arr[..., 2],
                    rudder=arr[..., 3], flaps=arr[..., 4])


def _flight_arrays(flights, aircraft, dt, method, smooth_seconds=0.2):
    """Each flight's arrays (resampled to `dt`; equation error: smoothed, with the measured
    accelerations), each flight's first sample as recorded, and `dt`."""
    n_prop = aircraft.n_propellers
    out, first = [], []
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
        f.require_sea_level_origin(f"data[{i}]: ")
        g = f.resample(dt) if dt is not None else f
        t = np.asarray(g.t)
        if dt is not None and not np.allclose(np.diff(t), dt, rtol=1e-6):
            raise InputError(f"data[{i}].t: resampling to dt = {dt} failed")
        u = np.stack([np.asarray(getattr(g, c)) if getattr(g, c) is not None
                      else np.zeros_like(t) for c in _CONTROLS], axis=-1)
        prop = (np.asarray(g.prop_omega) if n_prop else np.zeros((t.shape[0], 0)))
        arr = {"p_w": np.asarray(g.p_w), "v_w": np.asarray(g.v_w), "q_wb": np.asarray(g.q_wb),
               "omega_b": np.asarray(g.omega_b), "prop_omega": prop, "u": u}
        first.append({k: v[0] for k, v in arr.items()})  # as recorded: not smoothed
        if method == "equation_error":
            dtt = float(np.mean(np.diff(t)))
            half = max(2, int(round(0.04 / dtt)))
            wdot = savgol_derivative(arr["omega_b"], dtt, half)
            if g.accel_b is not None:
                acc = np.asarray(g.accel_b)
            else:
                vdot = savgol_derivative(arr["v_w"], dtt, half)
                R = np.asarray(jax.vmap(quat_to_matrix)(jnp.asarray(arr["q_wb"])))
                acc = np.einsum("nji,nj->ni", R, vdot - np.array([0.0, 0.0, G0]))
            # errors in the regressors bias equation error: smooth the measured states
            # (quadratic, over `smooth_seconds`) before evaluating the model at them
            sm = max(1, int(round(smooth_seconds / 2 / dtt)))
            for key in ("v_w", "q_wb", "omega_b", "prop_omega"):
                arr[key] = savgol_smooth(arr[key], sm)
            arr["q_wb"] = arr["q_wb"] / np.linalg.norm(arr["q_wb"], axis=1, keepdims=True)
            keep = slice(max(half, sm), t.shape[0] - max(half, sm))
            arr = {k: v[keep] for k, v in arr.items()}
            arr["accel_b"], arr["omega_dot_b"] = acc[keep], wdot[keep]
        out.append(arr)
    n = min(a["p_w"].shape[0] for a in out)
    return [{k: v[:n] for k, v in a.items()} for a in out], first, (
        dt if dt is not None else float(np.mean(np.diff(np.asarray(flights[0].t)))))


def make_problem(aircraft: Aircraft, data, fit: Sequence[str | Param], *,
                 method: str = "output_error", dt: float | None = None,
                 segment_seconds: float = 2.0, weights: dict | None = None,
                 steady_start: bool = False) -> Problem:
    """Build the least-squares problem of :func:`fit` (see there for the arguments).

    `steady_start`: the data also hold each flight's first sample (``arrays["steady"]``,
    each leaf ``(F, ...)``), at which :func:`steady_residuals` weigh the model's
    accelerations."""
    if not isinstance(steady_start, bool):
        raise InputError(f"steady_start: must be True or False, got {steady_start!r}")
    if method not in ("output_error", "equation_error"):
        raise InputError(f"method: must be 'output_error' or 'equation_error', got {method!r}")
    unknown = sorted(set(weights or {}) - set(DEFAULT_WEIGHTS))
    if unknown:
        raise InputError(f"weights.{unknown[0]}: not a channel; the weighted channels are "
                         f"{', '.join(DEFAULT_WEIGHTS)}")
    w = {**DEFAULT_WEIGHTS, **(weights or {})}
    for k, v in w.items():
        if not (isinstance(v, int | float) and v > 0 and math.isfinite(v)):
            raise InputError(f"weights.{k}: must be a positive number, got {v!r}")
    flights = _flights(data)
    arrays, first, dt = _flight_arrays(flights, aircraft, dt, method)
    stacked = jax.tree.map(lambda *x: np.stack(x), *arrays)  # cut on the host
    steady = ({"steady": {k: jnp.asarray(v) for k, v in
                          jax.tree.map(lambda *x: np.stack(x), *first).items()}}
              if steady_start else {})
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
    space, residuals, segment_residuals, translation_columns, global_residuals = made

    if method == "output_error":
        S = (n - 1) // L
        if S < 1:
            raise InputError(f"data: {n} samples at dt = {dt:g} s is shorter than one "
                             f"segment of {segment_seconds:g} s")

        def seg(x):  # (F, n, ...) -> (F * S, L + 1, ...)
            idx = np.arange(S)[:, None] * L + np.arange(L + 1)[None, :]
            y = x[:, idx]
            return y.reshape((y.shape[0] * y.shape[1],) + y.shape[2:])  # works for 0 columns

        arrays = {k: jnp.asarray(seg(v)) for k, v in stacked.items()} | steady
        n_local = 12 + aircraft.n_propellers
        n_seg = F * S
        locals0 = jnp.zeros((n_seg, n_local))
        n_res = int(jax.eval_shape(residuals, space.initial(), locals0, arrays).shape[0])
        return Problem(space, residuals, arrays, method, n_res, n_local, n_seg,
                       segment_residuals, translation_columns=translation_columns,
                       global_residuals=global_residuals)
    arrays = {k: jnp.asarray(v) for k, v in stacked.items()} | steady
    locals0 = jnp.zeros((0, 0))
    n_res = int(jax.eval_shape(residuals, space.initial(), locals0, arrays).shape[0])
    return Problem(space, residuals, arrays, method, n_res,
                   global_residuals=global_residuals)


#: Residual functions of the models fitted recently (:func:`make_problem`), by
#: :func:`_model_key`; at most this many are kept.
_MAX_CACHED_MODELS = 16
_RESIDUAL_FUNCTIONS: collections.OrderedDict = collections.OrderedDict()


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
    """``(space, residuals, segment_residuals, translation_columns, global_residuals)`` of
    :func:`make_problem` (the third and fourth are None for equation error)."""
    n_prop = space.aircraft.n_propellers

    def global_residuals(theta, steady):
        """The residuals of `theta` alone: the accelerations at the first samples (`steady`;
        none if None) and the priors."""
        own = [] if steady is None else [steady_residuals(
            space.apply(theta), steady, sig["accel_b"], sig["omega_dot_b"])]
        return jnp.concatenate([*own, space.prior_residuals(theta)])

    if method == "output_error":
        # a host array: read at trace time by translation_columns
        init_sigma = np.asarray([sig["p_w"]] * 3 + [sig["v_w"]] * 3 + [2 * sig["q_wb"]] * 3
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
            traj = simulate_looped(ac, s0, dt, L, controls=_controls_at(a["u"][:-1]))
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
            segments, steady = _split_steady(arr)
            r = jax.vmap(segment_residuals, in_axes=(None, 0, 0))(theta, local, segments)
            return jnp.concatenate([r.reshape(-1), global_residuals(theta, steady)])

        def translation_columns(n_rows: int, dtype):
            # the dynamics do not depend on the horizontal position (flat earth, uniform
            # wind: docs/model.md, section 2), so an offset of it moves the whole
            # simulated path and nothing else: its columns are the offset's own residual
            # and every position sample's
            J = np.zeros((n_rows, 2))
            J[0, 0], J[1, 1] = 1.0 / init_sigma[0], 1.0 / init_sigma[1]
            k = init_sigma.shape[0]                            # (local / init_sigma)
            J[k:k + 3 * L:3, 0] = J[k + 1:k + 3 * L:3, 1] = 1.0 / sig["p_w"]
            return jnp.asarray(J, dtype)

        return space, residuals, segment_residuals, translation_columns, global_residuals

    def residuals(theta, local, arr):
        del local  # equation error has no nuisance parameters
        arr, steady = _split_steady(arr)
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
        return jnp.concatenate([r.reshape(-1), global_residuals(theta, steady)])

    return space, residuals, None, None, global_residuals


def _split_steady(arrays):
    """``(the per-segment or per-sample data, the first samples or None)``."""
    return {k: v for k, v in arrays.items() if k != "steady"}, arrays.get("steady")


def steady_residuals(aircraft: Aircraft, samples, sigma_accel: float, sigma_omega_dot: float):
    """The weighted accelerations of `aircraft` at states that were steady when recorded
    (:func:`fit`'s ``steady_start``): the model's rate of change of the body-axis velocity
    ``d v_b / dt = R^T dv_w/dt - omega_b x v_b`` (m/s^2; zero in straight flight and in a
    steady turn alike) over `sigma_accel`, and of the body rates ``d omega_b / dt``
    (rad/s^2) over `sigma_omega_dot`, at the recorded controls, in still air.

    `samples`: a dict of ``p_w (F, 3), v_w (F, 3), q_wb (F, 4), omega_b (F, 3),
    prop_omega (F, P), u (F, 5)`` (the controls in :data:`_CONTROLS` order).
    **Returns** ``(6 F,)``: per sample ``d v_b / dt`` then ``d omega_b / dt``.
    """
    mp = aircraft.mass_properties()
    n_prop = aircraft.n_propellers

    def one(p, v, q, w, pw, u):
        s = State(p, v, q, w, pw, jnp.zeros(n_prop, p.dtype))
        d = state_derivative(aircraft, mp, s, _controls_at(u), jnp.zeros(3, p.dtype))
        R = quat_to_matrix(q)
        vdot_b = R.T @ d.v_w - jnp.cross(w, R.T @ v)
        return jnp.concatenate([vdot_b / sigma_accel, d.omega_b / sigma_omega_dot])

    r = jax.vmap(one)(samples["p_w"], samples["v_w"], samples["q_wb"], samples["omega_b"],
                      samples["prop_omega"], samples["u"])
    return r.reshape(-1)


def normal_equations(problem: Problem, theta, local, arrays):
    """Residuals and the Gauss-Newton normal equations, using the block structure of the
    per-segment nuisance parameters (each segment's Jacobian is computed on its own).

    **Returns** ``(r, Hgg (p, p), gg (p,), Hgl (S, p, k), Hll (S, k, k), gl (S, k))``.
    """
    local, arrays = _constrain(problem.sharding, local, arrays)
    if problem.n_local == 0:
        r, J = residuals_and_jacobian(problem.residuals, theta, local, arrays)
        S = 0
        empty = jnp.zeros((S, theta.shape[0], 0)), jnp.zeros((S, 0, 0)), jnp.zeros((S, 0))
        return r, J.T @ J, J.T @ r, *empty
    seg, columns = problem.segment_residuals, problem.translation_columns
    arrays, steady = _split_steady(arrays)
    # the residuals of theta alone (the first samples' accelerations, the priors): their
    # Jacobian by forward mode over theta
    global_r, global_J = residuals_and_jacobian(problem.global_residuals, theta, steady)

    def one(loc, a):
        # forward mode over the global parameters and the nuisance offsets but the
        # horizontal position, whose two columns are known exactly (translation_columns):
        # two tangent directions fewer
        def f(th, rest):
            return seg(th, jnp.concatenate([loc[:2], rest]), a)

        r, (Jg, Jr) = residuals_and_jacobian(f, theta, loc[2:], argnums=(0, 1))
        Jl = jnp.concatenate([columns(r.shape[0], r.dtype), Jr], axis=1)
        return r, Jg.T @ Jg, Jg.T @ r, Jg.T @ Jl, Jl.T @ Jl, Jl.T @ r

    r, Hgg, gg, Hgl, Hll, gl = jax.vmap(one)(local, arrays)
    r_all = jnp.concatenate([r.reshape(-1), global_r])
    return (r_all, Hgg.sum(0) + global_J.T @ global_J, gg.sum(0) + global_J.T @ global_r,
            Hgl, Hll, gl)


def sharded(problem: Problem, devices) -> Problem:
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

    from .._rollout.batch import _put
    from .._rollout.devices import batch_mesh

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


def _constrain(mesh, local, arrays):
    """The nuisance parameters ``(S, k)`` and every per-segment data array ``(S, ...)``
    split along the segment axis over `mesh` (:func:`sharded`); unchanged for None."""
    if mesh is None:
        return local, arrays
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    split = NamedSharding(mesh, P("batch"))
    segments, steady = _split_steady(arrays)
    local, segments = jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, split),
                                   (local, segments))
    return local, segments | ({} if steady is None else {"steady": steady})


