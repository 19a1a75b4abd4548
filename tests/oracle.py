"""The test oracle: the readable, one-element formulation of the state derivative.

The physics as first written: each kernel for ONE surface or propeller, batched with
``jax.vmap``, vectors as ``(3,)`` arrays and ``@``. flightjax itself runs the kernel of
``flightjax/_physics`` (components first, lanes last, written once for one aircraft and
for batches); the tests check that kernel against this oracle to rounding, in value and in
both autodiff modes. Not part of the package: nothing in ``flightjax/`` imports it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

import flightjax as fj
from flightjax._physics.atmosphere import (
    _H_BASE,
    _LAPSE,
    _P_BASE,
    _T_BASE,
    G0,
    GAMMA,
    R_AIR,
    Atmosphere,
    geopotential_altitude,
)
from flightjax._physics.engine import engine_torque
from flightjax._physics.governor import effective_J0, pitch_rate
from flightjax._physics.propeller import propeller_forces

Surface = fj.Surface


def quat_to_matrix(q):
    w, x, y, z = q[0], q[1], q[2], q[3]
    return jnp.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                      [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                      [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_multiply(p, q):
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    return jnp.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                      pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw])


def quat_derivative(q_wb, omega_b):
    return 0.5 * quat_multiply(q_wb, jnp.concatenate([jnp.zeros((1,), omega_b.dtype), omega_b]))


def angular_acceleration(inertia, omega_b, torque_b, h_b, inertia_inv):
    return inertia_inv @ (torque_b - jnp.cross(omega_b, inertia @ omega_b + h_b))


def isa(altitude_m, *, geopotential: bool = False) -> Atmosphere:
    """Standard-atmosphere temperature, pressure, density and speed of sound.

    **Arguments:**

    - `altitude_m`: altitude above mean sea level, m, any shape. Geometric by default.
    - `geopotential`: if True, `altitude_m` is geopotential altitude (the ICAO tables'
      argument, and what the spec's figures at 11 km refer to).

    **Returns:** an :class:`Atmosphere` of arrays with the shape of `altitude_m`.
    """
    z = jnp.asarray(altitude_m)
    if not jnp.issubdtype(z.dtype, jnp.floating):
        z = z.astype(jnp.result_type(float))
    h = z if geopotential else geopotential_altitude(z)
    dtype = h.dtype
    k = jnp.clip(jnp.searchsorted(jnp.asarray(_H_BASE, dtype), h, side="right") - 1, 0, 6)
    hb = jnp.asarray(_H_BASE, dtype)[k]
    Tb = jnp.asarray(_T_BASE, dtype)[k]
    pb = jnp.asarray(_P_BASE, dtype)[k]
    L = jnp.asarray(_LAPSE, dtype)[k]
    dh = h - hb
    T = Tb + L * dh
    isothermal = L == 0.0
    # Double where: the power-law branch gets a harmless lapse rate where the layer is
    # isothermal, so neither branch produces a NaN that could reach a gradient.
    L_safe = jnp.where(isothermal, 1.0, L)
    T_ratio = jnp.where(isothermal, 1.0, T / Tb)
    p_power = pb * T_ratio ** (-G0 / (R_AIR * L_safe))
    p_iso = pb * jnp.exp(-G0 * jnp.where(isothermal, dh, 0.0) / (R_AIR * Tb))
    p = jnp.where(isothermal, p_iso, p_power)
    rho = p / (R_AIR * T)
    a = jnp.sqrt(GAMMA * R_AIR * T)
    return Atmosphere(temperature=T, pressure=p, density=rho, speed_of_sound=a)


def stall_factor(surface: Surface, u_hat_s) -> jax.Array:
    """The stall factor ``f_s`` of the spec section 3 for one surface.

    **Arguments:**

    - `surface`: one (unstacked) `Surface`.
    - `u_hat_s`: (3,) air flow direction in the surface frame. Only the ratio
      ``alpha = |u_z / u_x|`` and the signs of ``u_x``, ``u_z`` are used, so any positive
      multiple of the unit vector (e.g. the air velocity ``u_s`` itself) gives the same
      result. ``|u_x| <= tiny**0.25`` (about 1e-77 in float64) counts as edgewise.

    **Returns:** () the factor that multiplies ``cz * u_z``: ``c_s / (2 a_p)`` before the
    stall, 1 after it (and for edgewise flow ``u_x = 0`` and surfaces without stall), a
    smoothstep blend in between. Branch-free with finite gradients everywhere.
    """
    ux, uz = u_hat_s[0], u_hat_s[2]
    dtype = jnp.result_type(ux, surface.stall_alpha)
    sa, sw, sp = surface.stall_alpha, surface.stall_width, surface.stall_peak
    forward = ux < 0
    positive = uz >= 0
    a_s = jnp.where(forward, jnp.where(positive, sa[0], sa[1]), jnp.where(positive, sa[2], sa[3]))
    w_s = jnp.where(forward, jnp.where(positive, sw[0], sw[1]), jnp.where(positive, sw[2], sw[3]))
    c_s = jnp.where(forward, sp[0], sp[1])
    a_pos = jnp.where(forward, sa[0], sa[2])
    a_p = jnp.where(a_pos > 0, a_pos, a_s)
    # Safe operands: unselected branches must stay finite (and so must their gradients).
    a_p_safe = jnp.where(a_p > 0, a_p, 1.0)
    w_safe = jnp.where(w_s > 0, w_s, 1.0)
    # Flow with |u_x| <= tiny**(1/4) (1e-77 in float64, 3e-10 in float32) counts as edgewise,
    # so that alpha and its first three derivatives stay finite; the force is unaffected.
    edgewise = jnp.abs(ux) <= jnp.finfo(dtype).tiny ** 0.25
    alpha = jnp.abs(uz) / jnp.where(edgewise, 1.0, jnp.abs(ux))
    boost = c_s / (2 * a_p_safe)
    t = jnp.clip((alpha - a_s) / w_safe, 0.0, 1.0)
    phi = t * t * (3 - 2 * t)
    f = jnp.where(alpha <= a_s, boost, jnp.where(alpha >= a_s + w_s, 1.0, boost * (1 - phi) + phi))
    return jnp.where((a_s > 0) & ~edgewise, f, jnp.ones_like(f))


def deflected_axes(surface: Surface, control_inputs=None) -> jax.Array:
    """``R_s`` (3, 3) of one surface after its control deflection.

    ``delta = control_gain @ control_inputs`` (rad); ``x' = cos(delta) x + sin(delta) z``,
    ``z' = -sin(delta) x + cos(delta) z``, ``y' = y``. `control_inputs` (4,) or None (none).
    """
    if control_inputs is None:
        return surface.axes_b
    delta = surface.control_gain @ control_inputs
    c, s = jnp.cos(delta), jnp.sin(delta)
    x, y, z = surface.axes_b[:, 0], surface.axes_b[:, 1], surface.axes_b[:, 2]
    return jnp.stack([c * x + s * z, y, c * z - s * x], axis=1)


def surface_force(surface: Surface, air_velocity_b, density, control_inputs=None) -> jax.Array:
    """Aerodynamic force on one surface, in body axes.

    ``u = R_s^T v``, ``Q = rho |u|^2 / 2``,
    ``F_s = Q c0 ([u_x, u_y, cz f_s u_z] / |u| + [0, 0, cz0])``, ``F_b = R_s F_s``,
    written as ``(rho/2) c0 (|u| u_x, |u| u_y, cz f_s |u| u_z + cz0 |u|^2)`` so that value
    and gradients are finite (and zero) at zero wind.

    **Arguments:**

    - `surface`: one (unstacked) `Surface`.
    - `air_velocity_b`: (3,) m/s, velocity of the air relative to the surface, body axes.
    - `density`: () kg/m^3.
    - `control_inputs`: (4,) (elevator, aileron, rudder, flaps) or None for no deflection.

    **Returns:** (3,) N, force in body axes.
    """
    R_s = deflected_axes(surface, control_inputs)
    u_s = R_s.T @ air_velocity_b
    n2 = jnp.sum(u_s * u_s)
    # Double where: |u| and its first two derivatives finite; below |u| = tiny**(1/4)
    # (1e-77 m/s in float64) the wind counts as zero.
    moving = n2 > jnp.finfo(u_s.dtype).tiny ** 0.5
    n = jnp.where(moving, jnp.sqrt(jnp.where(moving, n2, 1.0)), 0.0)
    f_s = stall_factor(surface, u_s)  # depends on the direction of u_s only
    F_s = (0.5 * density * surface.c0) * jnp.stack(
        [n * u_s[0], n * u_s[1], surface.cz * f_s * n * u_s[2] + surface.cz0 * n2]
    )
    return R_s @ F_s


def slipstream_speed(thrust, v_axial, density, radius):
    """The far-wake velocity increase ``2 v_i`` of momentum theory (the spec's 3.14), as
    the textbook writes it: ``v_i = (-V + sqrt(V^2 + 2 T / (rho A))) / 2``, ``A = pi R^2``
    with the tip radius ``R = radius / 0.75``; no slipstream for ``T <= 0``, ``V < 0`` as
    static; 0 (and zero gradients) where the root's argument is below ``tiny**(1/2)``."""
    T = jnp.maximum(thrust, 0.0) * (thrust > 0)
    V = jnp.maximum(v_axial, 0.0) * (v_axial > 0)
    A = jnp.pi * (radius / 0.75) ** 2
    arg = V**2 + 2 * T / (density * A)
    ok = arg > jnp.finfo(jnp.result_type(arg)).tiny ** 0.5
    v_i = 0.5 * (-V + jnp.sqrt(jnp.where(ok, arg, 1.0)))
    return jnp.where(ok, 2 * v_i, 0.0)


def slipstream_shares(surface_position_b, propellers):
    """(n_p,) the shares of the propellers' slipstreams reaching a surface at
    `surface_position_b`: the nearest axis line (within 1 mm, shared equally)."""
    def distance(hub, axis):
        r = surface_position_b - hub
        return jnp.linalg.norm(r - (r @ axis) * axis)

    d = jax.vmap(distance)(propellers.position_b, propellers.axis_b)
    near = (d <= jnp.min(d) + 1e-3).astype(d.dtype)
    return jax.lax.stop_gradient(near / jnp.sum(near))


def surface_loads(
    surfaces: Surface, v_air_cg_b, omega_b, cg_b, density, control_inputs=None, wash_b=None,
    control_wash_b=None,
) -> tuple[jax.Array, jax.Array]:
    """Total aerodynamic force and torque about the CG of an aircraft's stacked surfaces.

    Each surface sees ``v = v_air_cg_b - k omega_b x (p_s - cg_b)`` (``k`` its rate factor
    where the term is on, else 1); the torque is
    ``sum (p_s - cg_b) x F_b``. One ``jax.vmap`` over the stack, no Python loop.

    **Arguments:**

    - `surfaces`: a stacked `Surface` (leaves with a leading ``(n,)`` axis); a single
      unstacked surface is accepted as a stack of one.
    - `v_air_cg_b`: (3,) m/s, air velocity relative to the CG, body axes
      (``R(q)^T wind_w - v_b``).
    - `omega_b`: (3,) rad/s, body angular velocity.
    - `cg_b`: (3,) m, CG position in body axes.
    - `density`: () kg/m^3.
    - `control_inputs`: (4,) (elevator, aileron, rudder, flaps), or None for zeros.
    - `wash_b`: (n, 3) m/s, the slipstream's velocity at each surface (body axes), or None.
    - `control_wash_b`: (n, 3) m/s, the further velocity that the control deflection's
      force of the surfaces with the control slipstream sees (the spec's 3.16a), or None.

    **Returns:** `(force_b, torque_b)`, (3,) N and (3,) N m, body axes, torque about the CG.
    """
    if len(surfaces.batch_shape) == 0:
        surfaces = jax.tree.map(lambda x: x[None], surfaces)
    elif len(surfaces.batch_shape) != 1:
        raise fj.InputError(
            f"surfaces: expected one stack of surfaces (leading shape (n,)), got leading "
            f"shape {surfaces.batch_shape}; vmap over extra batch axes"
        )

    def one(surface, wash, control_wash, controlled):
        r_b = surface.position_b - cg_b
        k = surface.rate_factor if surface.rate_term else 1.0  # the rate factor (3.18)
        v_b = v_air_cg_b - k * jnp.cross(omega_b, r_b) + wash
        F_b = surface_force(surface, v_b, density, control_inputs)
        if control_wash_b is not None:  # (3.16a): at rest in v_b, the increment in v_c
            v_c = v_b + control_wash
            F_c = (surface_force(surface, v_b, density)
                   + surface_force(surface, v_c, density, control_inputs)
                   - surface_force(surface, v_c, density))
            F_b = jnp.where(controlled, F_c, F_b)
        return F_b, jnp.cross(r_b, F_b)

    zeros = jnp.zeros(surfaces.position_b.shape, surfaces.position_b.dtype)
    controlled = np.zeros(surfaces.position_b.shape[0], bool)
    controlled[list(surfaces.control_slipstream_term)] = True
    F_b, tau_b = jax.vmap(one)(surfaces, zeros if wash_b is None else wash_b,
                               zeros if control_wash_b is None else control_wash_b,
                               controlled)
    return jnp.sum(F_b, axis=0), jnp.sum(tau_b, axis=0)


class PropulsionLoads(NamedTuple):
    force_b: jax.Array
    torque_b: jax.Array
    h_b: jax.Array
    prop_omega_dot: jax.Array
    prop_pitch_dot: jax.Array
    thrust: jax.Array
    prop_torque: jax.Array
    engine_torque: jax.Array


class Loads(NamedTuple):
    force_b: jax.Array
    torque_b: jax.Array
    h_b: jax.Array
    prop_omega_dot: jax.Array
    prop_pitch_dot: jax.Array


def _one(prop, engine, omega, pitch, v_air_cg_b, omega_b, cg_b,
         density, throttle, target, feather):
    r_b = prop.position_b - cg_b
    v_b = v_air_cg_b - jnp.cross(omega_b, r_b)
    v_axial = -jnp.dot(v_b, prop.axis_b)
    J0 = effective_J0(prop, pitch, feather)
    thrust, tau_prop = propeller_forces(prop, v_axial, omega, density, J0=J0)
    tau_eng = engine_torque(engine, throttle, omega, density)
    F_b = thrust * prop.axis_b
    M_b = jnp.cross(r_b, F_b) - prop.spin * tau_eng * prop.axis_b
    w = jnp.where(omega >= 0, omega, 0.0)
    h_b = prop.spin * prop.inertia * w * prop.axis_b
    omega_dot = (tau_eng - tau_prop) / prop.inertia
    omega_dot = jnp.where(omega <= 0, jnp.maximum(omega_dot, 0.0), omega_dot)
    pitch_dot = pitch_rate(prop, omega, pitch, target, feather)
    return F_b, M_b, h_b, omega_dot, pitch_dot, thrust, tau_prop, tau_eng


def propulsion_loads(propellers, engines, prop_omega,
                     prop_pitch, v_air_cg_b, omega_b, cg_b, density, throttle,
                     prop_speed_target, prop_feather) -> PropulsionLoads:
    """Propulsion forces, moments, rotor momentum and propeller-state rates of one aircraft.

    **Arguments:**

    - `propellers`: :class:`Propeller` stacked with a leading (n,) axis
      (:meth:`Propeller.stack`), or None for an aircraft without propellers.
    - `engines`: :class:`PistonEngine` stacked with the same leading (n,) axis (engine ``i``
      drives propeller ``i``), or None.
    - `prop_omega`: (n,) rad/s, propeller speeds (>= 0; see the module docstring).
    - `prop_pitch`: (n,) pitch states ``s`` (:mod:`flightjax.governor`).
    - `v_air_cg_b`: (3,) m/s, air velocity relative to the CG in body axes,
      ``R(q)^T wind_w - v_b``.
    - `omega_b`: (3,) rad/s, body angular velocity.
    - `cg_b`: (3,) m, CG position in body axes.
    - `density`: () kg/m^3, air density.
    - `throttle`: () or (n,), 0 .. 1.
    - `prop_speed_target`: () or (n,) rad/s; <= 0 selects each propeller's `omega_target`.
    - `prop_feather`: () or (n,), 0 .. 1.

    **Returns:** a :class:`PropulsionLoads`.
    """
    if propellers is None:
        dtype = jnp.result_type(v_air_cg_b, float)
        z3 = jnp.zeros(3, dtype)
        z0 = jnp.zeros((0,), dtype)
        return PropulsionLoads(z3, z3, z3, z0, z0, z0, z0, z0)
    n = propellers.J0.shape[0]

    def per_prop(x):
        return jnp.broadcast_to(jnp.asarray(x), (n,))

    F, M, h, wdot, sdot, T, Qp, Qe = jax.vmap(
        _one, in_axes=(0, 0, 0, 0, None, None, None, None, 0, 0, 0)
    )(propellers, engines, jnp.asarray(prop_omega), jnp.asarray(prop_pitch), v_air_cg_b,
      omega_b, cg_b, density, per_prop(throttle), per_prop(prop_speed_target),
      per_prop(prop_feather))
    return PropulsionLoads(force_b=F.sum(0), torque_b=M.sum(0), h_b=h.sum(0),
                           prop_omega_dot=wdot, prop_pitch_dot=sdot, thrust=T,
                           prop_torque=Qp, engine_torque=Qe)


def loads(aircraft, mp, state, controls, wind_w) -> Loads:
    """Aerodynamic and propulsive loads on one aircraft.

    **Arguments:**

    - `aircraft`: the parameters.
    - `mp`: its mass properties (``aircraft.mass_properties()``, computed once per rollout).
    - `state`: the current :class:`State`.
    - `controls`: the current :class:`Controls` (scalar fields).
    - `wind_w`: ``(3,)`` m/s, wind velocity in world axes (the air's motion over ground).

    **Returns:** :class:`Loads`.
    """
    R_wb = quat_to_matrix(state.q_wb)
    v_b = R_wb.T @ state.v_w
    v_air_cg_b = R_wb.T @ wind_w - v_b  # air velocity relative to the CG, body axes
    density = isa(-state.p_w[2]).density

    zero3 = jnp.zeros(3, dtype=state.v_w.dtype)
    force_b, torque_b, h_b = zero3, zero3, zero3
    prop_omega_dot = jnp.zeros_like(state.prop_omega)
    prop_pitch_dot = jnp.zeros_like(state.prop_pitch)

    wash_b = control_wash_b = None
    if (aircraft.surfaces is not None and aircraft.propellers is not None
            and (aircraft.surfaces.slipstream_term
                 or aircraft.surfaces.control_slipstream_term)):
        # the slipstream (the spec's 3.14-3.16): each propeller's far-wake increase, along
        # minus its axis, times the surface's coefficient and its share
        pl = propulsion_loads(aircraft.propellers, aircraft.engines, state.prop_omega,
                              state.prop_pitch, v_air_cg_b, state.omega_b, mp.cg_b, density,
                              controls.throttle, controls.prop_speed_target,
                              controls.prop_feather)
        props = aircraft.propellers

        def axial(position, axis):
            return -jnp.dot(v_air_cg_b - jnp.cross(state.omega_b, position - mp.cg_b), axis)

        v_axial = jax.vmap(axial)(props.position_b, props.axis_b)
        dv = slipstream_speed(pl.thrust, v_axial, density, props.radius)       # (n_p,)
        shares = jax.vmap(lambda p: slipstream_shares(p, props))(
            aircraft.surfaces.position_b)                                       # (n, n_p)
        k_s = (aircraft.surfaces.slipstream if aircraft.surfaces.slipstream_term
               else jnp.zeros_like(aircraft.surfaces.slipstream))
        wash_b = (k_s[:, None] * shares * dv) @ (-props.axis_b)
        if aircraft.surfaces.control_slipstream_term:  # (3.16a)
            control_wash_b = ((aircraft.surfaces.control_slipstream[:, None] * shares * dv)
                              @ (-props.axis_b))

    if aircraft.surfaces is not None:
        f, t = surface_loads(aircraft.surfaces, v_air_cg_b, state.omega_b, mp.cg_b, density,
                             controls.surface_inputs(), wash_b, control_wash_b)
        force_b, torque_b = force_b + f, torque_b + t

    if aircraft.propellers is not None:
        pl = propulsion_loads(aircraft.propellers, aircraft.engines, state.prop_omega,
                              state.prop_pitch, v_air_cg_b, state.omega_b, mp.cg_b, density,
                              controls.throttle, controls.prop_speed_target,
                              controls.prop_feather)
        force_b, torque_b, h_b = force_b + pl.force_b, torque_b + pl.torque_b, pl.h_b
        prop_omega_dot, prop_pitch_dot = pl.prop_omega_dot, pl.prop_pitch_dot

    return Loads(force_b, torque_b, h_b, prop_omega_dot, prop_pitch_dot)


def state_derivative(aircraft, mp, state, controls, wind_w, force_b=None, torque_b=None):
    """``d(state)/dt`` of one aircraft (a :class:`State` of rates; its `q_wb` is dq/dt).

    **Arguments:**

    - `aircraft`, `mp`, `state`, `controls`, `wind_w`: as for :func:`loads`.
    - `force_b`: optional extra force ``(3,)`` N in body axes, applied at the CG.
    - `torque_b`: optional extra torque ``(3,)`` N m in body axes.

    Gravity is ``(0, 0, g)`` in world (NED) axes. Translational motion is integrated in the
    world frame (``M dv_w/dt = R F_b + M g``), rotational motion in the body frame with
    Euler's equation including the rotors' momentum (the spec section 2).
    """
    ld = loads(aircraft, mp, state, controls, wind_w)
    F_b, tau_b = ld.force_b, ld.torque_b
    if force_b is not None:
        F_b = F_b + force_b
    if torque_b is not None:
        tau_b = tau_b + torque_b
    R_wb = quat_to_matrix(state.q_wb)
    gravity_w = jnp.array([0.0, 0.0, G0], dtype=state.v_w.dtype)
    return fj.State(
        p_w=state.v_w,
        v_w=R_wb @ F_b / mp.mass + gravity_w,
        q_wb=quat_derivative(state.q_wb, state.omega_b),
        omega_b=angular_acceleration(mp.inertia_b, state.omega_b, tau_b, ld.h_b,
                                     mp.inertia_inv_b),
        prop_omega=ld.prop_omega_dot,
        prop_pitch=ld.prop_pitch_dot,
    )
