"""YASim's solver as one root-finding problem, differentiable (docs/yasim.md, section 14).

YASim 2020.3 (``Airplane::solveAirplane``) finds five numbers (the drag factor D, the
lift ratio L, the cruise angle of attack, the tail incidence and the approach elevator)
that make the aircraft fly its ``<cruise>`` and ``<approach>`` figures, by a damped
fixed-point iteration (hundreds to thousands of iterations of five configuration runs).
Its fixed point is five conditions (docs/yasim.md, 14.1), which flightjax solves directly:

- cruise: zero acceleration along the flight path, zero vertical acceleration, zero pitch
  acceleration (the cruise speed, altitude, throttle and masses, pitched by the cruise
  angle of attack);
- approach: zero vertical acceleration and zero pitch acceleration (the approach speed,
  altitude, angle of attack, settings, elevator and masses).

The unknowns are ``x = (ln D, ln(D L), alpha, tail, elevator)``: the wing-like surfaces'
lift scales with ``D L`` and their zero-lift drag with ``D``, so these two decouple. A
configuration run is flightjax's kernel (:func:`flightjax.aircraft_loads` of the aircraft
:func:`~flightjax.yasim.build` builds from the five numbers, YASim's atmosphere) plus the
thrust YASim's run computes (every propeller trimmed by :func:`stabilize` and stepped once
by 1/30 s, every jet trimmed by its 3600 s step and stepped, every thruster at its
throttle). Levenberg-Marquardt with exact (forward-mode) Jacobians and box bounds (YASim's
clamps) finds the root in a few iterations; the implicit-function theorem gives the
derivatives of the root with respect to every traced number of the file, in both autodiff
modes, and the whole solve ``vmap``-s over variants of the numbers.
"""

from __future__ import annotations

import functools
import hashlib
import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._physics.atmosphere import Air, yasim_atmosphere
from .._physics.controls import Controls
from .._physics.derivative import aircraft_loads
from .._physics.jet import JetState, jet_direction, jet_step
from .._physics.prop_engine import READINGS, integrate
from .._physics.rotations import quat_from_euler, quat_to_matrix
from .._physics.state import State
from .._physics.thruster import thruster_thrust
from .._solvers import levenberg_marquardt as _lm
from .._validation import InputError
from ._build import Solution, assemble, parts
from ._model import Numbers, YasimModel
from ._summary import summary
from ._tables import (
    _airframe,
    engine_controls,
    held_thruster_controls,
    jet_controls,
    trim_propeller,
)

__all__ = ["SolveResult", "RunLoads", "solve", "solve_numbers", "residuals", "failure",
           "diagnose", "yasim_path", "RPM_READINGS", "CONDITIONS"]

#: The gravity of YASim's solver (m/s^2): its lift factor and its accelerations.
G_SOLVER = 9.8
#: The gravity YASim's drag factor multiplies the glide angle's weight term by.
G_GLIDE = 9.81
#: YASim's probe step of the angle of attack and the tail incidence, rad.
ARCMIN = 0.0002909
#: YASim's clamp of the cruise angle of attack and the tail incidence, rad.
ANGLE_CLAMP = 0.175
#: YASim's post-check of the same two, rad ("> 10 degrees").
TEN_DEGREES = 0.17453293
#: The propellers' one step after their trim (``Model::initIteration``), s.
RUN_DT = 1.0 / 30.0
#: How YASim's solver reads a governed propeller's min-rpm/max-rpm: ``"engine"`` (what
#: YASim 2020.3's stabilize does, the default) or ``"propeller"`` (its in-flight governor).
RPM_READINGS = READINGS
#: The five conditions, in the order of :attr:`SolveResult.residuals`, with the unknown
#: YASim adjusts for each (its "owner").
CONDITIONS = (
    ("cruise x-force", "drag factor"),
    ("cruise lift", "cruise AoA"),
    ("cruise pitch", "tail incidence"),
    ("approach lift", "lift ratio"),
    ("approach pitch", "approach elevator"),
)


class RunLoads(NamedTuple):
    """What one configuration run gives the solver (YASim's frames are not used: flightjax
    body FRD and world NED axes, the world x axis along the flight path).

    - `acceleration_w`: (3,) m/s^2, the CG's acceleration, gravity (9.8) included.
    - `pitch_acceleration`: () rad/s^2, nose-up positive.
    - `thrust_b`: (3,) N, all thrusters' force; `aero_b`: (3,) N, the airframe's.
    - `mass`: () kg (solve-weights included); `weight`: () kg, YASim's configuration
      weight (without the solve-weights); `iyy`: () kg m^2.
    """

    acceleration_w: jax.Array
    pitch_acceleration: jax.Array
    thrust_b: jax.Array
    aero_b: jax.Array
    mass: jax.Array
    weight: jax.Array
    iyy: jax.Array


class SolveResult(eqx.Module):
    """The solver's answer (:func:`solve`); every field an array (a batch under vmap).

    - `solution`: :class:`~flightjax.yasim.Solution` (drag factor, lift ratio, cruise AoA
      rad, tail incidence rad, approach elevator).
    - `residuals`: (5,) the five conditions at the answer (:data:`CONDITIONS`), each
      dimensionless: accelerations over g (a force over the weight) and pitch
      accelerations times ``I_yy / (m g MAC)`` (a pitching moment over weight times MAC).
    - `converged`: () bool, ``max |residuals| <= tol``.
    - `iterations`: () int, Levenberg-Marquardt iterations after YASim's
      :data:`START_STEPS` factor corrections (each iteration one Jacobian).

    The derivatives of `solution` (by the implicit-function theorem) flow to the numbers in
    both modes; `residuals`, `converged` and `iterations` carry none. The two runs at the
    answer: :func:`runs` (differentiable).
    """

    solution: Solution
    residuals: jax.Array
    converged: jax.Array
    iterations: jax.Array


# --------------------------------------------------------------------------- one run
def _pitched(aoa):
    """``q_wb`` of a nose-up pitch by `aoa` (rad), wings level, heading north."""
    zero = jnp.zeros_like(aoa)
    return quat_from_euler(zero, aoa, zero)


def _element(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def thruster_controls(ac: Aircraft) -> dict:
    """Each thruster's controls under the aircraft's held control map (YASim's default
    where no output drives one): ``{"propellers"|"jets"|"thrusters": [dict, ...]}``."""
    return held_thruster_controls(ac.control_map, {
        "propellers": ac.n_propellers, "jets": ac.n_jets, "thrusters": ac.n_thrusters})


def speed_settings(model: YasimModel, numbers: Numbers, controls: dict) -> list:
    """Each propeller's governed speed setting, rad/s (``min + advance (max - min)`` of its
    min-rpm/max-rpm), or None where the file gives no max-rpm."""
    props = [t for t in model.structure.thrusters if t.kind == "propeller"]
    out = []
    for i, t in enumerate(props):
        if "max-rpm" not in t.given:
            out.append(None)
            continue
        lo = numbers.propellers["min-rpm"][i]
        hi = numbers.propellers["max-rpm"][i]
        out.append(lo + controls["propellers"][i]["advance"] * (hi - lo))
    return out


def _thrust(model, numbers, ac: Aircraft, air: Air, wind_b, cg_b, jet_states, reading):
    """YASim's thrust of one run: ``(force_b, moment_b about the CG, body-x thrust, new jet
    states)``. Propellers: trimmed (:func:`stabilize`, the given rpm reading) then one
    1/30 s step (:func:`integrate`), whose start-of-step forces count; jets: a 3600 s step
    from `jet_states`, then one 1/30 s step; thrusters: thrust at the throttle."""
    dtype = wind_b.dtype
    F = jnp.zeros(3, dtype)
    M = jnp.zeros(3, dtype)
    tx = jnp.zeros((), dtype)
    ctl = thruster_controls(ac)
    settings = speed_settings(model, numbers, ctl)

    def add(force, position, torque=None):
        nonlocal F, M
        F = F + force
        M = M + jnp.cross(position - cg_b, force)
        if torque is not None:
            M = M + torque

    for i in range(ac.n_propellers):
        p, e = _element(ac.propellers, i), _element(ac.engines, i)
        c = ctl["propellers"][i]
        v = -jnp.dot(wind_b, p.axis_b)
        st, _ = trim_propeller(p, e, c, v, air, settings[i], reading=reading)
        _, out = integrate(p, e, st, engine_controls(c), v, air, RUN_DT,
                           speed_setting=settings[i], pitch_command=c["pitch_command"])
        add(out.thrust * p.axis_b, p.position_b, out.reaction_torque * p.axis_b)
        tx = tx + out.thrust * p.axis_b[0]
    new_states = []
    for i in range(ac.n_jets):
        j = _element(ac.jets, i)
        c = ctl["jets"][i]
        v = -jnp.dot(wind_b, j.axis_b)
        st, _ = jet_step(j, jet_states[i], jet_controls(c), v, air, 3600.0)
        d = jnp.stack(jet_direction(j.axis_b, j.rotate, c["thrust_vector"]))
        st, thrust = jet_step(j, st, jet_controls(c), v, air, RUN_DT)
        new_states.append(st)
        add(thrust * d, j.position_b)
        tx = tx + thrust * d[0]
    for i in range(ac.n_thrusters):
        t = _element(ac.thrusters, i)
        thrust = thruster_thrust(t, ctl["thrusters"][i]["throttle"])
        add(thrust * t.axis_b, t.position_b)
        tx = tx + thrust * t.axis_b[0]
    return F, M, tx, new_states


def _fly(model, numbers, ac: Aircraft, aoa, speed, glide, altitude, reading):
    """The physics of one run: the aircraft `ac` pitched by `aoa`, at `speed` (m/s) with the
    glide angle as a sideslip, at `altitude` (m); vmapped over the two configurations."""
    mp = ac.mass_properties()
    dtype = mp.mass.dtype
    q = _pitched(aoa)
    R = quat_to_matrix(q)
    v_w = jnp.stack([speed * jnp.cos(glide), speed * jnp.sin(glide), jnp.zeros_like(speed)])
    wind_b = R.T @ (-v_w)
    atm = yasim_atmosphere(altitude)
    air = Air(atm.density, atm.pressure, atm.temperature)
    zero3 = jnp.zeros(3, dtype)
    st = State(p_w=jnp.stack([jnp.zeros_like(altitude), jnp.zeros_like(altitude), -altitude]),
               v_w=v_w, q_wb=q, omega_b=zero3, prop_omega=jnp.zeros(0, dtype),
               prop_pitch=jnp.zeros(0, dtype))
    ld = aircraft_loads(_airframe(ac), mp, st, Controls(), zero3, atmosphere=yasim_atmosphere)
    jets = [JetState(ac.jets.n1_idle[i], ac.jets.n2_idle[i]) for i in range(ac.n_jets)]
    Ft, Mt, _, _ = _thrust(model, numbers, ac, air, wind_b, mp.cg_b, jets, reading)
    acc_w = R @ (ld.force_b + Ft) / mp.mass + jnp.stack([0.0, 0.0, G_SOLVER]).astype(dtype)
    omega_dot = mp.inertia_inv_b @ (ld.torque_b + Mt)
    return acc_w, omega_dot[1], Ft, ld.force_b, mp.mass, mp.inertia_b[1, 1]


def runs(model: YasimModel, numbers: Numbers, solution: Solution,
         reading: str = "engine", build_parts=None) -> tuple[RunLoads, RunLoads]:
    """The cruise and the approach run of YASim's solver (``Airplane::runConfig``),
    flightjax's way: ``(cruise, approach)`` :class:`RunLoads`.

    Each is the aircraft of `solution` (:func:`~flightjax.yasim.build`) in its
    configuration's masses with every control held at the configuration's settings,
    pitched by ``solution.aoa`` (cruise) or the file's approach AoA, at the
    configuration's speed and altitude in YASim's atmosphere, the glide angle applied as
    YASim applies it (a sideslip, docs/yasim.md 14.1). A jet's trim starts from idle in
    each run (YASim's starts from the previous run's state; its 3600 s step settles it).
    `build_parts`: the two configurations' :func:`~flightjax.yasim._build.parts` (computed
    here where not given).
    """
    configs = ("cruise", "approach")
    if build_parts is None:
        build_parts = [parts(model, numbers, c) for c in configs]
    acs = [assemble(model, numbers, p, solution, c, channels=False)
           for p, c in zip(build_parts, configs, strict=True)]
    pair = jax.tree.map(lambda a, b: jnp.stack([a, b]), *acs)
    dtype = pair.masses.dtype
    cfg = (numbers.cruise, numbers.approach)

    def col(key):
        return jnp.stack([jnp.asarray(c[key], dtype) for c in cfg])

    aoa = jnp.stack([jnp.asarray(solution.aoa, dtype), jnp.asarray(numbers.approach["aoa"],
                                                                    dtype)])
    out = jax.vmap(lambda ac, a, v, g, h: _fly(model, numbers, ac, a, v, g, h, reading))(
        pair, aoa, col("speed"), col("glide-angle"), col("alt"))
    acc, pitch, thrust, aero, mass, iyy = out
    payload = [jnp.sum(jnp.asarray(c["solve-weights"], dtype)) for c in cfg]
    return tuple(RunLoads(acc[i], pitch[i], thrust[i], aero[i], mass[i], mass[i] - payload[i],
                          iyy[i]) for i in range(2))


# --------------------------------------------------------------------------- residuals
def _to_solution(x) -> Solution:
    return Solution(drag=jnp.exp(x[0]), lift=jnp.exp(x[1] - x[0]), aoa=x[2], tail=x[3],
                    elevator=x[4])


def _runs(model, numbers, x, reading, build_parts=None):
    return runs(model, numbers, _to_solution(x), reading, build_parts)


def _residual_vector(mac, c: RunLoads, a: RunLoads):
    g = G_SOLVER
    return jnp.stack([
        c.acceleration_w[0] / g,
        -c.acceleration_w[2] / g,
        c.pitch_acceleration * c.iyy / (c.mass * g * mac),
        -a.acceleration_w[2] / g,
        a.pitch_acceleration * a.iyy / (a.mass * g * mac),
    ])


def _mac(build_parts):
    """The wing's MAC (m), the pitch conditions' length."""
    mac = build_parts[1].summary.wing.mac_length
    return jnp.where(mac > 0, mac, 1.0)


def _parts(model, numbers):
    return [parts(model, numbers, c) for c in ("cruise", "approach")]


def residuals(model: YasimModel, x, numbers: Numbers | None = None,
              rpm_reading: str = "engine") -> jax.Array:
    """The five conditions (:data:`CONDITIONS`) at ``x = (ln D, ln(D L), alpha rad, tail
    rad, elevator)``: (5,) dimensionless (see :class:`SolveResult`)."""
    numbers = model.numbers if numbers is None else numbers
    x = jnp.asarray(x)
    bp = _parts(model, numbers)
    c, a = _runs(model, numbers, x, rpm_reading, bp)
    return _residual_vector(_mac(bp), c, a)


def _bounds(model: YasimModel, numbers: Numbers, dtype):
    """YASim's box: ln D in ln[1e-6, 1e6], alpha and tail within the 0.175 rad clamps
    (the tail also inside the hstab's incidence limits, less YASim's probe), elevator
    within +-1; ln(D L) free."""
    lo = [math.log(1e-6), -jnp.inf, -ANGLE_CLAMP, -ANGLE_CLAMP, -1.0]
    hi = [math.log(1e6), jnp.inf, ANGLE_CLAMP, ANGLE_CLAMP, 1.0]
    lo = [jnp.asarray(v, dtype) for v in lo]
    hi = [jnp.asarray(v, dtype) for v in hi]
    tail = [w for w in model.structure.wings if w.kind == "hstab"]
    if tail:
        w = tail[0]
        sec = numbers.sections
        tmin = sec["incidence-min-deg"][w.incidence_min_row] if w.incidence_min_row >= 0 \
            else jnp.asarray(-math.radians(20.0), dtype)
        tmax = sec["incidence-max-deg"][w.incidence_max_row] if w.incidence_max_row >= 0 \
            else jnp.asarray(math.radians(20.0), dtype)
        lo[3] = jnp.maximum(lo[3], jnp.asarray(tmin, dtype))
        hi[3] = jnp.minimum(hi[3], jnp.asarray(tmax, dtype) - ARCMIN)
    return jnp.stack(lo), jnp.stack(hi)


def _factors(c: RunLoads, a: RunLoads, glide_cruise):
    """YASim's drag and lift factors at a pair of runs, and its thrust term."""
    body_x = c.thrust_b[0]
    thrust = body_x + c.weight * jnp.sin(glide_cruise) * G_GLIDE
    den = thrust - c.weight * c.acceleration_w[0]
    fd = thrust / jnp.where(den == 0, 1.0, den)
    up = -a.acceleration_w[2]
    fl = G_SOLVER / (G_SOLVER + up)
    return fd, fl, thrust


def _tolerance(dtype) -> float:
    """``max |r|`` of a root: 1e-10 in float64, 2e-5 in float32 (the conditions are
    sums of forces of order the weight, each rounded to a few ulp)."""
    return 1e-10 if jnp.dtype(dtype) == jnp.float64 else 2e-5


#: YASim's factor formulas applied this many times (undamped) before the Newton steps.
START_STEPS = 3


def _root(model, numbers, reading, tol, max_iter):
    """The Levenberg-Marquardt root of the five conditions (no derivatives):
    ``(x*, residuals, iterations, Jacobian at x*)``.

    One evaluation per iteration (the residuals, their forward-mode Jacobian and YASim's
    factors, one compiled copy of the two runs): iteration 0 evaluates the start (D = L =
    1, AoA = tail = elevator = 0), iterations 1..:data:`START_STEPS` are YASim's factor
    formulas undamped (D <- D f_D, L <- L f_L: a start near the root), then damped
    Gauss-Newton steps inside YASim's bounds (docs/model.md, equation 8.3a)."""
    dtype = jnp.result_type(float)
    bp = _parts(model, numbers)
    mac = _mac(bp)
    glide = jnp.asarray(numbers.cruise["glide-angle"], dtype)
    lo, hi = _bounds(model, numbers, dtype)

    def with_factors(x):
        c, a = _runs(model, numbers, x, reading, bp)
        fd, fl, _ = _factors(c, a, glide)
        r = _residual_vector(mac, c, a)
        return r, (r, jnp.stack([fd, fl]))

    def evaluate(x):
        J, (r, f) = jax.jacfwd(with_factors, has_aux=True)(x)
        return 0.5 * jnp.sum(r**2), (J.T @ J, J.T @ r, r, J, f)

    def factor_step(x, f):
        fd, fl = f[0], f[1]
        D, L = jnp.exp(x[0]), jnp.exp(x[1] - x[0])
        D = jnp.where(fd > 0, jnp.clip(D * fd, 1e-6, 1e6), D)
        L = jnp.where(fl > 0, jnp.clip(L * fl, 1e-4, 1e4), L)
        return x.at[0].set(jnp.log(D)).at[1].set(jnp.log(D * L))

    linear = _lm.DenseNormalEquations(floor=1e-9)
    rtol = _lm.default_tolerance(dtype)

    def cond(s):
        carry, k = s
        return (((jnp.max(jnp.abs(carry.ne[2])) > tol) & ~carry.converged) | (k <= START_STEPS)) \
            & (k < max_iter + START_STEPS)

    def body(s):
        carry, k = s
        use = (k >= 1) & (k <= START_STEPS)
        step = (use, factor_step(carry.x, carry.ne[4]))
        carry = _lm.iterate(carry, evaluate, linear, rtol, 0.1 * rtol,
                            project=lambda x: jnp.clip(x, lo, hi), prescribed=step)
        return carry, k + 1

    n = 5
    x0 = jnp.zeros(n, dtype)
    carry = _lm.start(x0, 1e-3, (jnp.eye(n, dtype=dtype), jnp.zeros(n, dtype),
                                 jnp.full(n, jnp.inf, dtype), jnp.eye(n, dtype=dtype),
                                 jnp.ones(2, dtype)))
    carry, k = jax.lax.while_loop(cond, body, (carry, jnp.asarray(0)))
    return carry.x, carry.ne[2], k - START_STEPS, carry.ne[3]


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 2, 3, 4))
def _root_x(static, numbers, reading, tol, max_iter):
    x, r, k, _ = _root(static.model, numbers, reading, tol, max_iter)
    return x, r, k.astype(x.dtype)


@_root_x.defjvp
def _root_x_jvp(static, reading, tol, max_iter, primals, tangents):
    """The implicit-function theorem: ``dx = -J^-1 (dr/dnumbers . dnumbers)`` at the root
    (linear in the tangent: reverse mode transposes it)."""
    (numbers,), (dnumbers,) = primals, tangents
    model = static.model
    x, r, k, J = _root(model, numbers, reading, tol, max_iter)

    def r_of(n):
        bp = _parts(model, n)
        return _residual_vector(_mac(bp), *_runs(model, n, x, reading, bp))

    _, dr = jax.jvp(r_of, (numbers,), (dnumbers,))
    dx = -jnp.linalg.solve(J, dr)
    return (x, r, k.astype(x.dtype)), (dx, jnp.zeros_like(r), jnp.zeros_like(x[0]))


def solve_numbers(model: YasimModel, numbers: Numbers, *, rpm_reading: str = "engine",
                  tol: float | None = None, max_iter: int = 60) -> SolveResult:
    """The traceable solver (no checks, no messages): :func:`solve` without its
    validation; use it inside ``jit``, ``vmap``, ``grad``."""
    dtype = jnp.result_type(float)
    numbers = jax.tree.map(lambda v: jnp.asarray(v, dtype), numbers)
    tol = _tolerance(dtype) if tol is None else tol
    x, r, k = _root_x(_static(model), numbers, rpm_reading, tol, max_iter)
    converged = jnp.max(jnp.abs(r)) <= tol
    return SolveResult(_to_solution(x), r, converged, k.astype(jnp.int32))


class _Static:
    """A model as a static argument of ``jit``: equal for the same structure and the same
    concrete numbers (its propulsion is built from them at trace time), so a file parsed
    twice compiles once."""

    def __init__(self, model):
        self.model = model
        leaves = [np.asarray(v) for v in jax.tree.leaves(model.numbers)]
        digest = hashlib.sha256()
        for v in leaves:
            digest.update(str((v.dtype, v.shape)).encode())
            digest.update(np.ascontiguousarray(v).tobytes())
        self.key = (model.structure, digest.hexdigest())

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Static) and other.key == self.key


def _static(model) -> _Static:
    cached = model.__dict__.get("_static")
    if cached is None:
        cached = _Static(model)
        object.__setattr__(model, "_static", cached)
    return cached


@functools.partial(jax.jit, static_argnames=("static", "rpm_reading", "tol", "max_iter"))
def _solve_jit(static, numbers, rpm_reading, tol, max_iter):
    return solve_numbers(static.model, numbers, rpm_reading=rpm_reading, tol=tol,
                         max_iter=max_iter)


def solve(model: YasimModel, numbers: Numbers | None = None, *,
          rpm_reading: str = "engine", tol: float | None = None,
          max_iter: int = 60) -> SolveResult:
    """YASim's solver: the five numbers that make the aircraft fly its cruise and approach
    figures (docs/yasim.md, section 14).

    **Arguments:**

    - `model`: a parsed file (:func:`flightjax.yasim.parse`); it needs a wing and an hstab.
    - `numbers`: the file's numbers (default the model's): a traced or batched variant
      (``jax.vmap(lambda n: solve(model, n).solution)(batch)``), differentiable.
    - `rpm_reading`: ``"engine"`` (default: YASim 2020.3's trim reads a governed
      propeller's min-rpm/max-rpm as engine rpm, which is how every YASim answer is made)
      or ``"propeller"`` (the in-flight governor's reading: propeller rpm).
    - `tol`: ``max |residual|`` of a root (default 1e-10 in float64, 2e-5 in float32).
    - `max_iter`: Levenberg-Marquardt iterations.

    **Returns:** a :class:`SolveResult` (check `converged`; :func:`failure` gives YASim's
    message and :func:`diagnose` the unmet condition). Compiled once per file structure.
    """
    if rpm_reading not in RPM_READINGS:
        raise InputError(f"rpm_reading: must be one of {RPM_READINGS}, got {rpm_reading!r}")
    kinds = {w.kind for w in model.structure.wings}
    if "wing" not in kinds or "hstab" not in kinds:
        raise InputError("flightjax.yasim.solve: YASim's solver needs a <wing> and an <hstab> "
                         "(YASim solves a helicopter otherwise, which flightjax does not)")
    numbers = model.numbers if numbers is None else numbers
    return _solve_jit(_static(model), numbers, rpm_reading=rpm_reading, tol=tol,
                      max_iter=max_iter)


# --------------------------------------------------------------------------- reports
MESSAGES = {
    "drag_bounds": "Drag factor beyond reasonable bounds.",
    "lift_bounds": "Lift ratio beyond reasonable bounds.",
    "aoa": "Cruise AoA > 10 degrees",
    "tail": "Tail incidence > 10 degrees",
    "tail_limits": "Tail incidence out of bounds.",
    "elevator": "Insufficient elevator to trim for approach.",
    "no_root": "Solution failed to converge!",
}


def _concrete(result: SolveResult):
    return jax.tree.map(lambda v: np.asarray(v, float), result)


def failure(model: YasimModel, result: SolveResult, numbers: Numbers | None = None
            ) -> str | None:
    """YASim's failure message for an answer (one, as YASim prints one), or None.

    On a root: YASim's checks after its loop, in its order (drag factor outside 1e-6..1e6,
    lift ratio outside 1e-4..1e4, ``|cruise AoA|`` or ``|tail|`` >= 10 degrees). Without a
    root: the message of the bound the answer is stuck on (the elevator at +-1: the
    tool's "Insufficient elevator"; the tail at the hstab's limit: "Tail incidence out of
    bounds."), else "Solution failed to converge!". A concrete, unbatched result.
    """
    numbers = model.numbers if numbers is None else numbers
    r = _concrete(result)
    s = r.solution
    D, L, aoa, tail, e = (float(s.drag), float(s.lift), float(s.aoa), float(s.tail),
                          float(s.elevator))
    if not bool(r.converged):
        lo, hi = (np.asarray(b, float) for b in _bounds(model, numbers, jnp.result_type(float)))
        if abs(e) >= 1.0 - 1e-9:
            return MESSAGES["elevator"]
        tail_on_limit = (tail <= lo[3] + 1e-9 or tail >= hi[3] - 1e-9)
        if tail_on_limit and max(abs(lo[3]), abs(hi[3])) < ANGLE_CLAMP:
            return MESSAGES["tail_limits"]
        return MESSAGES["no_root"]
    if D < 1e-6 or D > 1e6:
        return MESSAGES["drag_bounds"]
    if L < 1e-4 or L > 1e4:
        return MESSAGES["lift_bounds"]
    if abs(aoa) >= TEN_DEGREES:
        return MESSAGES["aoa"]
    if abs(tail) >= TEN_DEGREES:
        return MESSAGES["tail"]
    return None


def _unknown_values(s) -> list[str]:
    return [f"drag factor {float(s.drag):.6g} (Drag Coefficient {1000 * float(s.drag):.3f})",
            f"lift ratio {float(s.lift):.6g}",
            f"cruise AoA {math.degrees(float(s.aoa)):.3f} deg",
            f"tail incidence {math.degrees(float(s.tail)):.3f} deg",
            f"approach elevator {float(s.elevator):.4f}"]


def diagnose(model: YasimModel, result: SolveResult, numbers: Numbers | None = None,
             rpm_reading: str = "engine") -> list[str]:
    """What an answer means, as lines of text: each condition that is not met (its size as
    a force in N or a pitching moment in N m, and the unknown YASim adjusts for it), the
    unknowns that sit on a bound, the thrust and the airframe's force along the flight
    path in cruise, and the geared constant-speed propellers whose solver-time speed
    YASim's ``"engine"`` reading changes (docs/yasim.md, 14.3). A concrete result."""
    numbers = model.numbers if numbers is None else numbers
    r = _concrete(result)
    s = r.solution
    lines = []
    g = G_SOLVER
    mac = float(np.asarray(summary(model.structure, numbers, "approach").wing.mac_length))
    mac = mac if mac > 0 else 1.0  # as _mac
    cruise, approach = _concrete(_runs_at(model, result, rpm_reading))
    runs_ = {"cruise": cruise, "approach": approach}
    tol = _tolerance(jnp.asarray(result.residuals).dtype)
    for i, ((cond, owner), res) in enumerate(zip(CONDITIONS, r.residuals, strict=True)):
        run_ = runs_[cond.split()[0]]
        weight = float(run_.mass) * g
        if abs(res) <= tol:
            continue
        if "pitch" in cond:
            what = f"{res * weight * mac:+.1f} N m of pitching moment (nose up +)"
        elif "x-force" in cond:
            what = f"{res * weight:+.1f} N of net force along the flight path"
        else:
            what = f"{res * weight:+.1f} N of lift minus weight"
        of = "the weight x MAC" if "pitch" in cond else "the weight"
        lines.append(f"{cond} not met: {what} ({res:+.3g} of {of}); "
                     f"YASim adjusts the {owner} for it")
    lo, hi = (np.asarray(b, float) for b in _bounds(model, numbers, jnp.result_type(float)))
    x = np.array([math.log(float(s.drag)), math.log(float(s.drag) * float(s.lift)),
                  float(s.aoa), float(s.tail), float(s.elevator)])
    labels = _unknown_values(s)
    for k in range(5):
        if x[k] <= lo[k] + 1e-9 or x[k] >= hi[k] - 1e-9:
            lines.append(f"on its bound: {labels[k]}")
    c = cruise
    R = np.asarray(quat_to_matrix(_pitched(jnp.asarray(float(s.aoa)))))
    thrust_path = float((R @ np.asarray(c.thrust_b))[0])
    aero_path = float((R @ np.asarray(c.aero_b))[0])
    lines.append(f"cruise: thrust {thrust_path:+.1f} N along the flight path, airframe "
                 f"{aero_path:+.1f} N ({'forward' if aero_path > 0 else 'drag'}), weight "
                 f"{float(c.mass) * g:.0f} N")
    if thrust_path <= 0:
        lines.append("the cruise thrust is not positive: no drag factor can balance it "
                     "(YASim: dragFactor < 0)")
    if aero_path > 0:
        lines.append("the airframe pushes forward in cruise: YASim's induced-drag term is a "
                     "forward force proportional to lift (docs/model.md 3.9), and here it "
                     "exceeds the drag")
    if rpm_reading == "engine":
        lines += rpm_reading_notes(model)
    return lines


def rpm_reading_notes(model: YasimModel) -> list[str]:
    """A sentence per geared governed propeller: how YASim's solver ("engine" reading)
    turns it, against its in-flight governor (docs/yasim.md, 14.3)."""
    return [f"{name}: gear-ratio {gear:g}: YASim's solver reads max-rpm {rpm:g} as the "
            f"ENGINE speed (it holds the ENGINE at {rpm:g} rpm, the propeller at "
            f"{gear * rpm:.0f} rpm; in flight its governor holds the PROPELLER at {rpm:g} "
            "rpm); rpm_reading='propeller' solves with the in-flight reading"
            for name, gear, rpm in _geared_governed(model)]


def _geared_governed(model: YasimModel):
    """``(name, gear ratio, max-rpm)`` of each governed propeller with a gear ratio != 1."""
    out = []
    props = [t for t in model.structure.thrusters if t.kind == "propeller"]
    n = model.numbers.propellers
    for i, t in enumerate(props):
        gear = float(np.asarray(n["gear-ratio"][i]))
        if "max-rpm" in t.given and gear != 1.0:
            out.append((f"propeller[{i}] (line {t.line})", gear,
                        float(np.asarray(n["max-rpm"][i])) * 30.0 / math.pi))
    return out


class PathResult(NamedTuple):
    """:func:`yasim_path`: `iterations` run, YASim's `message` (None: the gate opened,
    YASim goes on to its Newton steps), and the drag factor and lift ratio reached."""

    iterations: int
    message: str | None
    drag: float
    lift: float
    drag_factor: float
    lift_factor: float


_runs_jit = jax.jit(lambda static, numbers, x, reading: _runs(static.model, numbers, x,
                                                                reading),
                    static_argnames=("static", "reading"))


def _runs_at(model, result: SolveResult, rpm_reading):
    s = result.solution
    x = jnp.asarray([math.log(float(s.drag)), math.log(float(s.drag) * float(s.lift)),
                     float(s.aoa), float(s.tail), float(s.elevator)])
    return _runs_jit(_static(model), model.numbers, x, rpm_reading)


def yasim_path(model: YasimModel, *, rpm_reading: str = "engine", max_iter: int = 400,
               exponent: float = 0.3226) -> PathResult:
    """The first phase of YASim's own iteration (docs/yasim.md, 14.3), where its failures on
    the corpus happen: the cruise AoA, tail and elevator held at 0, the drag factor and
    lift ratio multiplied by their factors to the power 0.3226, until both factors are
    within 1e-4 of 1 (YASim then starts its Newton steps) or a factor is not positive
    (YASim stops: "dragFactor < 0 (drag > thrust)" or "liftFactor < 0"). Concrete."""
    numbers = model.numbers
    glide = float(np.asarray(numbers.cruise["glide-angle"]))
    D = L = 1.0
    static = _static(model)
    fd = fl = 1.0
    for k in range(1, max_iter + 1):
        x = jnp.asarray([math.log(D), math.log(D * L), 0.0, 0.0, 0.0])
        c, a = _runs_jit(static, numbers, x, rpm_reading)
        fd, fl, _ = (float(v) for v in _factors(c, a, glide))
        if fd <= 0:
            return PathResult(k, "dragFactor < 0 (drag > thrust)", D, L, fd, fl)
        if fl <= 0:
            return PathResult(k, "liftFactor < 0", D, L, fd, fl)
        D *= fd ** exponent
        L *= fl ** exponent
        if max(fd, 1 / fd) <= 1.0001 and max(fl, 1 / fl) <= 1.0001:
            return PathResult(k, None, D, L, fd, fl)
    return PathResult(max_iter, None, D, L, fd, fl)
