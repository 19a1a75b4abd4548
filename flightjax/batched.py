"""The state derivative of many aircraft at once, laid out for the CPU's vector units.

Same physics as :func:`flightjax.state_derivative` (the reference; ``tests/test_parallel.py``
checks the two agree to rounding in float64), written for a batch in *structure-of-arrays*
form with the **batch axis last**:

- a per-aircraft quantity has the *lane shape* ``L``: ``(B,)`` for a batch of ``B``
  aircraft, ``()`` for one aircraft;
- a vector is a leading component axis: ``v_w`` is ``(3, *L)``, ``q_wb`` ``(4, *L)``;
- a per-surface quantity is ``(n_surfaces, *L)``, per-propeller ``(n_propellers, *L)``;
- coefficients shared by the whole batch carry size-1 lane axes (``(n_surfaces, 1)``) and
  broadcast; a batch of aircraft carries full ones.

Why: ``jax.vmap`` of the one-aircraft kernels puts the batch axis first and the tiny
``(3,)``/``(n_surfaces, 3)`` axes last, so XLA's loops run over 3 components or 20 surfaces
and its small ``dot``s are not vectorised. With the batch axis last every operation is an
elementwise loop over ``B`` contiguous lanes (16 float32 per AVX-512 register); for one
aircraft the surfaces are the lanes. Matrix-vector products are written out as sums of
products, everything that depends only on the parameters is computed once per rollout
(:func:`prepare`) and everything that depends only on the controls once per step
(:func:`deflection`), not once per RK stage.

All operations are branch-free with the same double-where guards as the reference kernels,
so value and gradients are finite everywhere the reference's are.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .aircraft import Aircraft
from .atmosphere import _H_BASE, _LAPSE, _P_BASE, _T_BASE, G0, R_AIR, geopotential_altitude
from .engine import engine_torque
from .governor import effective_J0, pitch_rate
from .propeller import propeller_forces
from .state import State

__all__ = ["Prepared", "Frames", "prepare", "frames", "derivative", "density", "renormalize",
           "to_lanes", "from_lanes"]


class _Surfaces(NamedTuple):
    """Surface coefficients, per surface ``(n_s, *L')`` (``L'``: lane shape or ones)."""

    r_b: jax.Array            # (3, n_s, *L') m, position relative to the CG
    axes: jax.Array           # (3, 3, n_s, *L') axes[j][i]: component i of axis j (x, y, z)
    gain: jax.Array           # (4, n_s, *L') rad per unit control input
    half_c0: jax.Array        # (n_s, *L') m^2, c0 / 2
    cz: jax.Array             # (n_s, *L')
    cz0: jax.Array            # (n_s, *L')
    inv_w: jax.Array          # (4, n_s, *L') 1/rad, per flow case: 1 / stall width (0: no stall)
    t0: jax.Array             # (4, n_s, *L') stall angle / stall width (0: no stall)
    boost: jax.Array          # (4, n_s, *L') pre-stall factor c_s / (2 a_p) (1: no stall)


class Prepared(NamedTuple):
    """What a rollout needs from the aircraft, computed once (:func:`prepare`).

    Per-aircraft fields have the lane shape ``L'`` (``L`` for a batch of aircraft, ones for
    an aircraft shared by the batch): `mass` ``L'`` kg; `inertia`, `inertia_inv`
    ``(3, 3, *L')``; `cg_b` ``(3, *L')`` m. `surfaces` (or None), `propellers` and
    `engines` (or None) hold the coefficients per element with the lanes last. `one` is
    a runtime 1.0 (or None), see :func:`_keep`.
    """

    mass: jax.Array
    cg_b: jax.Array
    inertia: jax.Array
    inertia_inv: jax.Array
    surfaces: _Surfaces | None
    propellers: object
    engines: object
    one: jax.Array | None


class Frames(NamedTuple):
    """Deflected surface frames of one step (:func:`frames`): for each surface axis ``j``
    (chord, span, up) its body components `e` ``(3, 3, n_s, *L)`` (``e[j][i]``) and the
    moment arm ``r x e_j`` `m` ``(3, 3, n_s, *L)``. With them the surface air velocity is
    ``u_j = e_j . v_air - m_j . omega`` and the loads are ``F_b = sum_j e_j F_j``,
    ``tau_b = sum_j m_j F_j``: one 6 x 3 matrix per surface, both ways."""

    e: jax.Array
    m: jax.Array


def _lanes_last(x, n_lanes: int, batched: bool):
    """Move a leaf's leading batch axis (if `batched`) to the end, or give a shared leaf
    `n_lanes` trailing size-1 lane axes."""
    x = jnp.asarray(x)
    if batched:
        return jnp.moveaxis(x, 0, -1) if n_lanes else x[0]
    return x.reshape(x.shape + (1,) * n_lanes)


def _comp_first(x):
    """``(n, 3, *L)`` -> ``(3, n, *L)``: the component axis first."""
    return jnp.moveaxis(x, 1, 0)


def prepare(aircraft: Aircraft, n_lanes: int, batched: bool, one=None) -> Prepared:
    """Per-rollout constants of `aircraft` in the lanes-last layout.

    **Arguments:**

    - `aircraft`: one :class:`Aircraft` (`batched` False) or a batch of them, every array
      leaf with a leading ``(B,)`` axis (`batched` True).
    - `n_lanes`: 1 for a batch (lane shape ``(B,)``), 0 for one aircraft (``()``).
    - `batched`: whether `aircraft` has the leading batch axis.
    - `one`: a traced scalar equal to 1 (an argument of the compiled function, so that
      XLA cannot fold it), or None; see :func:`_keep`.

    **Returns:** :class:`Prepared`. Differentiable in every coefficient.
    """
    if batched:
        mp = jax.vmap(lambda a: a.mass_properties())(aircraft)
    else:
        mp = aircraft.mass_properties()

    def lanes(x):
        return _lanes_last(x, n_lanes, batched)

    cg = lanes(mp.cg_b)                     # (3, *L')
    surfaces = None
    s = aircraft.surfaces
    if s is not None:
        pos = _comp_first(lanes(s.position_b))          # (3, n_s, *L')
        axes = lanes(s.axes_b)                          # (n_s, 3, 3, *L'): [s, i, j]
        axes = jnp.moveaxis(axes, (0, 1, 2), (2, 1, 0))  # (3 axis j, 3 comp i, n_s, *L')
        sa = _comp_first(lanes(s.stall_alpha))          # (4, n_s, *L')
        sw = _comp_first(lanes(s.stall_width))
        sp = _comp_first(lanes(s.stall_peak))           # (2, n_s, *L')
        # The four flow cases of MODEL.md section 3: stall angle, width, peak and the
        # positive stall angle of the same flow direction (see surface.stall_factor).
        c_s = jnp.stack([sp[0], sp[0], sp[1], sp[1]])
        a_pos = jnp.stack([sa[0], sa[0], sa[2], sa[2]])
        a_p = jnp.where(a_pos > 0, a_pos, sa)
        a_p_safe = jnp.where(a_p > 0, a_p, 1.0)
        w_safe = jnp.where(sw > 0, sw, 1.0)
        stall = sa > 0  # a case without a stall angle has f_s = 1: boost 1, t = 0
        inv_w = jnp.where(stall, 1.0 / w_safe, 0.0)
        surfaces = _Surfaces(
            r_b=pos - cg[:, None], axes=axes, gain=_comp_first(lanes(s.control_gain)),
            half_c0=0.5 * lanes(s.c0), cz=lanes(s.cz), cz0=lanes(s.cz0),
            inv_w=inv_w, t0=sa * inv_w, boost=jnp.where(stall, c_s / (2 * a_p_safe), 1.0))
    props, engines = aircraft.propellers, aircraft.engines
    if props is not None:
        props = jax.tree.map(lanes, props)
        props = eqx.tree_at(lambda p: (p.position_b, p.axis_b), props,
                            (_comp_first(props.position_b) - cg[:, None],
                             _comp_first(props.axis_b)))
        engines = jax.tree.map(lanes, engines)
    return Prepared(lanes(mp.mass), cg, lanes(mp.inertia_b), lanes(mp.inertia_inv_b),
                    surfaces, props, engines, one)


def frames(prep: Prepared, surface_inputs) -> Frames | None:
    """The deflected surface frames of one step (:class:`Frames`), or None without
    surfaces.

    `surface_inputs`: ``(4, *L)`` or ``(4,)`` (elevator, aileron, rudder, flaps), held over
    the step. The deflection ``delta = gain . inputs`` turns the chord and up axes about
    the span: ``x' = cos(delta) x + sin(delta) z``, ``z' = cos(delta) z - sin(delta) x``
    (:func:`flightjax.deflected_axes`).
    """
    s = prep.surfaces
    if s is None:
        return None
    u = surface_inputs
    delta = s.gain[0] * u[0] + s.gain[1] * u[1] + s.gain[2] * u[2] + s.gain[3] * u[3]
    c, sn = jnp.cos(delta), jnp.sin(delta)
    x, y, z = s.axes[0], s.axes[1], s.axes[2]
    y = jnp.broadcast_to(y, jnp.broadcast_shapes(y.shape, c.shape))
    e = (c * x + sn * z, y, c * z - sn * x)  # (3, n_s, *L) each
    r = s.r_b
    m = tuple(jnp.stack(_cross(r, ej)) for ej in e)
    return Frames(jnp.stack(e), jnp.stack(m))


def density(altitude_m):
    """Air density (kg/m^3) of the standard atmosphere at geometric altitude (m), any
    shape: the formulas of :func:`flightjax.isa` with the layer chosen by comparisons and
    selects (elementwise, so it fuses and vectorises) instead of a search and gathers."""
    z = jnp.asarray(altitude_m)
    h = geopotential_altitude(z)
    dtype = h.dtype
    hb, Tb, pb, L = (jnp.asarray(a[0], dtype) for a in (_H_BASE, _T_BASE, _P_BASE, _LAPSE))
    for k in range(1, len(_H_BASE)):
        above = h >= _H_BASE[k]
        hb = jnp.where(above, jnp.asarray(_H_BASE[k], dtype), hb)
        Tb = jnp.where(above, jnp.asarray(_T_BASE[k], dtype), Tb)
        pb = jnp.where(above, jnp.asarray(_P_BASE[k], dtype), pb)
        L = jnp.where(above, jnp.asarray(_LAPSE[k], dtype), L)
    dh = h - hb
    T = Tb + L * dh
    isothermal = L == 0.0
    L_safe = jnp.where(isothermal, 1.0, L)
    T_ratio = jnp.where(isothermal, 1.0, T / Tb)
    # pb (T/Tb)^(-g/(R L)) as exp(.. log ..): XLA:CPU vectorises exp and log but calls a
    # scalar library function for a general power.
    p_power = pb * jnp.exp((-G0 / (R_AIR * L_safe)) * jnp.log(T_ratio))
    p_iso = pb * jnp.exp(-G0 * jnp.where(isothermal, dh, 0.0) / (R_AIR * Tb))
    p = jnp.where(isothermal, p_iso, p_power)
    return p / (R_AIR * T)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _matvec(M, v):
    """``M @ v`` for ``M`` indexable as ``M[i][j]`` and ``v`` a 3-sequence."""
    return tuple(M[i][0] * v[0] + M[i][1] * v[1] + M[i][2] * v[2] for i in range(3))


def _quat_matrix(q):
    """``R(q)`` as nested tuples ``R[i][j]`` (same expressions as rotations.quat_to_matrix)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def _keep(x, one):
    """`x` unchanged, materialised in memory when `one` is a runtime 1.0.

    XLA:CPU has no multi-output fusion: a cheap value with several consumers is fused
    into (recomputed by) each of them, and the recomputation compounds through the RK
    stages (``lax.optimization_barrier`` is removed before fusion on CPU). XLA does not
    duplicate an *expensive* op, and ``x / one`` is one: exact (division by 1 is exact in
    IEEE arithmetic, and so is its derivative) and about one vector instruction.
    """
    return x if one is None else x / one


def _total(x):
    """Sum over the leading (element) axis as a chain of slices and adds: it fuses into
    one vectorised elementwise loop over the lanes (an XLA:CPU ``reduce`` over the major
    axis runs several times slower)."""
    out = x[0]
    for k in range(1, x.shape[0]):
        out = out + x[k]
    return out


# The surface frames K (3, 6, n_s) map the body twist w (6, *L) to the air velocities
# u = K w (3, n_s, *L), and the forces F (3, n_s, *L) back to the body loads K^T F (6, *L).
# The two products are each other's transposes, so each one's VJP is the other plus an
# outer product for K. Written out (custom VJPs) so that every operand keeps the lanes as
# its minor axis: JAX's own transpose of the einsums asks for lanes-major transposes of
# the cotangents, which XLA:CPU computes with the lanes as the major loop axis, several
# times slower.


def _K_times(K, w):
    """``u[j, s] = sum_k K[j, k, s] w[k]``."""
    return jnp.einsum("jks,k...->js...", K, w)


def _K_transpose_times(K, F):
    """``G[k] = sum_{j, s} K[j, k, s] F[j, s]``."""
    return jnp.einsum("jks,js...->k...", K, F)


def _outer(a, b):
    """``dK[j, k, s] = sum_lanes a[j, s] b[k]``: the cotangent of `K` in either product."""
    return jnp.einsum("js...,k...->jks", a, b)


@jax.custom_vjp
def _twist_to_air(K, w):
    """``u = K w``: ``(3, 6, n_s) x (6, *L) -> 3 x (n_s, *L)``, one matrix product over
    the batch."""
    u = _K_times(K, w)
    return u[0], u[1], u[2]


def _twist_to_air_fwd(K, w):
    return _twist_to_air(K, w), (K, w)


def _twist_to_air_bwd(res, u_bar):
    K, w = res
    u_bar = jnp.stack(u_bar)
    return _outer(u_bar, w), _K_transpose_times(K, u_bar)


_twist_to_air.defvjp(_twist_to_air_fwd, _twist_to_air_bwd)


@jax.custom_vjp
def _air_to_loads(K, F):
    """``G = K^T F``: ``(3, 6, n_s) x (3, n_s, *L) -> 6 x (*L)``, one matrix product over
    the batch."""
    G = _K_transpose_times(K, F)
    return tuple(G[k] for k in range(6))


def _air_to_loads_fwd(K, F):
    return _air_to_loads(K, F), (K, F)


def _air_to_loads_bwd(res, G_bar):
    K, F = res
    G_bar = jnp.stack(G_bar)
    return _outer(F, G_bar), _K_times(K, G_bar)


_air_to_loads.defvjp(_air_to_loads_fwd, _air_to_loads_bwd)


def _surface_loads(s: _Surfaces, fr: Frames, v_air, omega, rho, one):
    """Force and torque sums (3-tuples of ``L``-shaped arrays) of all surfaces.

    Each surface maps the body "twist" ``w = (v_air, -omega)`` to its air velocity
    ``u = K w`` and its force ``F`` back to the body loads ``K^T F`` with one 3 x 6 matrix
    ``K`` (:class:`Frames`). When the frames are the same for the whole batch (one
    aircraft, controls shared by the batch) both are matrix products over the batch,
    ``(3 n_s, 6) @ (6, B)`` and ``(6, 3 n_s) @ (3 n_s, B)``: XLA runs them as GEMMs and
    materialises their operands, so nothing is recomputed. Otherwise they are written out
    elementwise and `u` and `F` are materialised explicitly (:func:`_keep`).
    """
    e, m = fr.e, fr.m
    shared = e.ndim == 3 or all(d == 1 for d in e.shape[3:])
    lanes = v_air[0].shape
    if shared:
        K = jnp.concatenate([e.reshape(e.shape[:3]), m.reshape(m.shape[:3])], axis=1)
        w = jnp.stack([*v_air, -omega[0], -omega[1], -omega[2]])       # (6, *L)
        u = _twist_to_air(K, w)                                         # 3 x (n_s, *L)
    else:
        u = _keep(jnp.stack([
            e[j][0] * v_air[0] + e[j][1] * v_air[1] + e[j][2] * v_air[2]
            - (m[j][0] * omega[0] + m[j][1] * omega[1] + m[j][2] * omega[2])
            for j in range(3)]), one)
    ux, uy, uz = u[0], u[1], u[2]
    n2 = ux * ux + uy * uy + uz * uz
    dtype = n2.dtype
    moving = n2 > jnp.finfo(dtype).tiny ** 0.5
    n = jnp.where(moving, jnp.sqrt(jnp.where(moving, n2, 1.0)), 0.0)
    # Stall factor: surface.stall_factor with the per-case constants precomputed and its
    # branches folded into the smoothstep, which equals them exactly at its ends
    # (t <= 0: phi = 0, f = boost; t >= 1: phi = 1, f = 1) and has zero slope there; no
    # stall: boost 1 and t 0; edgewise flow: alpha made large so t = 1 and f = 1.
    forward = ux < 0
    positive = uz >= 0

    def case(a):
        return jnp.where(forward, jnp.where(positive, a[0], a[1]),
                         jnp.where(positive, a[2], a[3]))

    inv_w, t0, boost = case(s.inv_w), case(s.t0), case(s.boost)
    abs_ux = jnp.abs(ux)
    edgewise = abs_ux <= jnp.finfo(dtype).tiny ** 0.25
    alpha = jnp.abs(uz) / jnp.where(edgewise, 1.0, abs_ux)
    t = jnp.clip(jnp.where(edgewise, 1.0, alpha * inv_w - t0), 0.0, 1.0)
    phi = t * t * (3 - 2 * t)
    f = boost * (1 - phi) + phi
    qn = s.half_c0 * rho * n
    F = jnp.stack([qn * ux, qn * uy, qn * (s.cz * f * uz + s.cz0 * n)])  # (3, n_s, *L)
    if shared:
        G = _air_to_loads(K, F)
    else:
        F = _keep(F, one)
        G = [_total(sum(M[j][i] * F[j] for j in range(3))) for M in (e, m) for i in range(3)]
    G = [_keep(jnp.reshape(g, lanes), one) for g in G]
    return (G[0], G[1], G[2]), (G[3], G[4], G[5])


def _propeller_torques(props, engines, prop_omega, prop_pitch, v_air, omega, rho, throttle,
                       target, feather, one):
    """Thrust, aerodynamic torque and engine torque of every propeller, ``(3, n_p, *L)``
    (propulsion._one's kernels), materialised together."""
    r, a = props.position_b, props.axis_b  # position relative to the CG; axis
    wxr = _cross(omega, (r[0], r[1], r[2]))
    v = tuple(v_air[i] - wxr[i] for i in range(3))
    v_axial = -(v[0] * a[0] + v[1] * a[1] + v[2] * a[2])
    J0 = effective_J0(props, prop_pitch, feather)
    thrust, tau_prop = propeller_forces(props, v_axial, prop_omega, rho, J0=J0)
    tau_eng = engine_torque(engines, throttle, prop_omega, rho)
    shape = jnp.broadcast_shapes(thrust.shape, tau_prop.shape, tau_eng.shape)
    return _keep(jnp.stack([jnp.broadcast_to(x, shape) for x in (thrust, tau_prop, tau_eng)]),
                 one)


def derivative(prep: Prepared, y: State, controls, wind_w, fr: Frames | None) -> State:
    """``d(state)/dt`` of a batch in the lanes-last layout.

    **Arguments:**

    - `prep`: :func:`prepare` of the aircraft.
    - `y`: a :class:`State` with component-first leaves: `p_w`, `v_w`, `omega_b`
      ``(3, *L)``, `q_wb` ``(4, *L)``, `prop_omega`, `prop_pitch` ``(n_p, *L)``.
    - `controls`: ``(throttle, prop_speed_target, prop_feather)``, each broadcastable to
      ``L``.
    - `wind_w`: ``(3, *L)`` (or broadcastable) m/s, world axes.
    - `fr`: :func:`frames` of this step's control inputs.

    **Returns:** the derivative as a :class:`State` of the same layout (its `q_wb` is
    dq/dt), equal to :func:`flightjax.state_derivative` of each aircraft.

    Materialisation (:func:`_keep`): the air data ``(v_air, rho)``, the propeller
    torques and the whole derivative are each one stacked array, so each is one loop
    and nothing is recomputed downstream.
    """
    one = prep.one
    # the stage input, materialised: under reverse mode it is a saved residual read back
    # with a dynamic slice, which must not be fused into (and scalarise) the kernel's loops
    y = jax.tree.map(lambda x: _keep(x, one), y)
    R = _quat_matrix(y.q_wb)
    dv = tuple(wind_w[i] - y.v_w[i] for i in range(3))
    RT = tuple(tuple(R[j][i] for j in range(3)) for i in range(3))
    v_air = _matvec(RT, dv)           # air velocity relative to the CG, body axes
    air = _keep(jnp.stack([*v_air, density(-y.p_w[2])]), one)
    v_air, rho = (air[0], air[1], air[2]), air[3]
    omega = (y.omega_b[0], y.omega_b[1], y.omega_b[2])
    zero = jnp.zeros_like(rho)
    F, tau, h = (zero,) * 3, (zero,) * 3, (zero,) * 3
    if prep.surfaces is not None:
        F, tau = _surface_loads(prep.surfaces, fr, v_air, omega, rho, one)
    rates = []
    props = prep.propellers
    if props is not None:
        throttle, target, feather = controls
        thrust, tau_prop, tau_eng = _propeller_torques(
            props, prep.engines, y.prop_omega, y.prop_pitch, v_air, omega, rho, throttle,
            target, feather, one)
        r, a = props.position_b, props.axis_b
        Fp = tuple(thrust * a[i] for i in range(3))
        rxF = _cross((r[0], r[1], r[2]), Fp)
        w = jnp.where(y.prop_omega >= 0, y.prop_omega, 0.0)
        F = tuple(F[i] + _total(Fp[i]) for i in range(3))
        tau = tuple(tau[i] + _total(rxF[i] - props.spin * tau_eng * a[i]) for i in range(3))
        h = tuple(_total(props.spin * props.inertia * w * a[i]) for i in range(3))
        omega_dot = (tau_eng - tau_prop) / props.inertia
        omega_dot = jnp.where(y.prop_omega <= 0, jnp.maximum(omega_dot, 0.0), omega_dot)
        pitch_dot = pitch_rate(props, y.prop_omega, y.prop_pitch, target, feather)
        rates = [omega_dot, jnp.broadcast_to(pitch_dot, omega_dot.shape)]
    RF = _matvec(R, F)
    q = y.q_wb
    Iw = _matvec(prep.inertia, omega)
    L_b = tuple(Iw[i] + h[i] for i in range(3))
    wxL = _cross(omega, L_b)
    rhs = tuple(tau[i] - wxL[i] for i in range(3))
    rows = [RF[0] / prep.mass, RF[1] / prep.mass, RF[2] / prep.mass + G0,
            0.5 * (-q[1] * omega[0] - q[2] * omega[1] - q[3] * omega[2]),
            0.5 * (q[0] * omega[0] + q[2] * omega[2] - q[3] * omega[1]),
            0.5 * (q[0] * omega[1] - q[1] * omega[2] + q[3] * omega[0]),
            0.5 * (q[0] * omega[2] + q[1] * omega[1] - q[2] * omega[0]),
            *_matvec(prep.inertia_inv, rhs)]
    shape = jnp.broadcast_shapes(*(x.shape for x in rows))
    d = jnp.stack([jnp.broadcast_to(x, shape) for x in rows])
    d = jnp.concatenate([d] + [jnp.broadcast_to(x, (x.shape[0],) + shape) for x in rates])
    d = _keep(d, one)
    n_p = y.prop_omega.shape[0]
    return State(p_w=y.v_w, v_w=d[0:3], q_wb=d[3:7], omega_b=d[7:10],
                 prop_omega=d[10:10 + n_p], prop_pitch=d[10 + n_p:10 + 2 * n_p])


def renormalize(y: State) -> State:
    """Project each attitude of a lanes-last state back to a unit quaternion."""
    q = y.q_wb
    return State(y.p_w, y.v_w, q / jnp.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]),
                 y.omega_b,
                 y.prop_omega, y.prop_pitch)


def to_lanes(states: State, n_lanes: int) -> State:
    """Public layout ``(B, k)`` leaves -> component-first ``(k, B)`` (``n_lanes`` 1), or
    unchanged for one aircraft (``n_lanes`` 0)."""
    if not n_lanes:
        return states
    return jax.tree.map(lambda x: jnp.moveaxis(x, 0, -1), states)


def from_lanes(traj: State, n_lanes: int) -> State:
    """Trajectory ``(T, k, B)`` -> public ``(B, T, k)`` (``n_lanes`` 1); ``(T, k)`` ->
    ``(1, T, k)`` for one aircraft."""
    if not n_lanes:
        return jax.tree.map(lambda x: x[None], traj)
    return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), traj)
