"""The time derivative of an aircraft's state: loads and the equations of motion.

One kernel, in the layout of :mod:`.layout` (components first, lanes last), serves one
aircraft (lane shape ``()``) and a batch (``(B,)``); every rollout, trim, linearisation,
fit and sweep of flightjax runs on it. A short pipeline of named stages:

1. :func:`prepare`: what depends only on the parameters (mass properties, the surfaces'
   stall constants, positions relative to the CG), once per rollout;
2. :func:`frames`: the surfaces deflected by this step's control inputs, once per step;
3. :func:`loads`: kinematics (the relative wind in body axes), the atmosphere, the
   surfaces and the propellers (docs/model.md, sections 3-5);
4. :func:`derivative`: Newton in the world frame, Euler with the rotors' momentum in the
   body frame, quaternion kinematics, propeller speed and pitch (docs/model.md, section 2).

:func:`state_derivative` and :func:`aircraft_loads` are the same kernel for one aircraft
with the public pytrees.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .aircraft import Aircraft
from .atmosphere import G0, density, isa
from .control_map import ControlMap, outputs, surface_actuators
from .controls import ENGINE_DEFAULTS, Controls, surface_inputs
from .layout import keep, to_kernel
from .linalg import matvec, transpose
from .mass import MassProperties
from .propulsion import (
    ExtraControls,
    PropulsionCoefficients,
    prepare_propulsion,
    propulsion_kernel,
    propulsion_needs_air,
)
from .rigid_body import angular_acceleration
from .rotations import quat_derivative, quat_normalize, quat_to_matrix
from .state import State
from .surface import (
    SurfaceActuators,
    SurfaceCoefficients,
    SurfaceFrames,
    expand_actuators,
    prepare_surfaces,
    surface_air_loads,
    surface_frames,
)

__all__ = ["Prepared", "Loads", "StepInputs", "prepare", "frames", "loads", "derivative",
           "renormalize",
           "state_derivative", "aircraft_loads", "to_lanes", "from_lanes"]


class Prepared(NamedTuple):
    """What the kernel needs from the aircraft, computed once (:func:`prepare`).
    (docs/model.md, section 9).

    Per-aircraft fields have the lane shape ``L'`` (``L`` for a batch of aircraft, size-1
    lanes for an aircraft shared by a batch, ``()`` for one aircraft): `mass` ``L'`` kg;
    `inertia`, `inertia_inv` ``(3, 3, *L')``; `cg_b` ``(3, *L')`` m. `surfaces` and
    `propulsion` hold the elements' coefficients (or None). `one` is a runtime 1.0 (or
    None), see :func:`flightjax._physics.layout.keep`.
    """

    mass: jax.Array
    cg_b: jax.Array
    inertia: jax.Array
    inertia_inv: jax.Array
    surfaces: SurfaceCoefficients | None
    propulsion: PropulsionCoefficients | None
    one: jax.Array | None
    control_map: ControlMap | None = None


class Loads(eqx.Module):
    """Forces and torques on the airframe, body axes, about the CG (gravity excluded).
    (docs/model.md, equations 3.6, 4.10).

    Shapes for one aircraft; in the kernel the vectors are 3-tuples of lane-shaped arrays
    and the propeller rates ``(n, *L)``.

    - `force_b`: ``(3,)`` N.
    - `torque_b`: ``(3,)`` N m, about the CG.
    - `h_b`: ``(3,)`` kg m^2/s, angular momentum of the rotors relative to the airframe.
    - `prop_omega_dot`: ``(n_propellers,)`` rad/s^2.
    - `prop_pitch_dot`: ``(n_propellers,)`` 1/s.
    - `density`: ``()`` kg/m^3, the air density at the CG.
    """

    force_b: Any
    torque_b: Any
    h_b: Any
    prop_omega_dot: jax.Array
    prop_pitch_dot: jax.Array
    density: jax.Array


def prepare(aircraft: Aircraft, n_lanes: int = 0, batched: bool = False, one=None,
            mass_properties: MassProperties | None = None) -> Prepared:
    """Per-rollout constants of `aircraft` in the kernel layout. (docs/model.md, section 9)

    **Arguments:**

    - `aircraft`: one :class:`Aircraft` (`batched` False) or a batch of them, every array
      leaf with a leading ``(B,)`` axis (`batched` True).
    - `n_lanes`: 1 for a batch layout (lane shape ``(B,)``), 0 for one aircraft (``()``).
    - `batched`: whether `aircraft` has the leading batch axis.
    - `one`: a traced scalar equal to 1 (an argument of the compiled function, so that
      XLA cannot fold it), or None; see :func:`flightjax._physics.layout.keep`.
    - `mass_properties`: the aircraft's :class:`MassProperties` if already computed
      (default: computed here).

    **Returns:** :class:`Prepared`. Differentiable in every coefficient.
    """
    mp = mass_properties
    if mp is None:
        mp = (jax.vmap(lambda a: a.mass_properties())(aircraft) if batched
              else aircraft.mass_properties())

    def k(x, n_comp=0):
        return to_kernel(x, n_comp, n_lanes, batched)

    cg = k(mp.cg_b, 1)
    surfaces = (None if aircraft.surfaces is None
                else prepare_surfaces(aircraft.surfaces, cg, n_lanes, batched,
                                      propellers=aircraft.propellers))
    propulsion = (None if (aircraft.propellers is None and aircraft.jets is None
                           and aircraft.thrusters is None)
                  else prepare_propulsion(aircraft.propellers, aircraft.engines, cg, n_lanes,
                                          batched, jets=aircraft.jets,
                                          thrusters=aircraft.thrusters))
    cm = aircraft.control_map
    if cm is not None and batched:  # the routing is static; its numbers may be per aircraft
        cm = jax.tree.map(lambda x: jnp.moveaxis(x, 0, -1) if n_lanes else x[0], cm)
    return Prepared(k(mp.mass), cg, k(mp.inertia_b, 2), k(mp.inertia_inv_b, 2), surfaces,
                    propulsion, one, cm)


class StepInputs(NamedTuple):
    """What the controls do in one step (:func:`frames`), held over the step
    (docs/model.md, equations 3.2 and 3.13).

    - `frames`: the deflected :class:`SurfaceFrames` (or None without surfaces).
    - `actuators`: the surfaces' moving parts (:class:`SurfaceActuators`), or None
      without a control map.
    - `propulsion`: ``(throttle, prop_speed_target, prop_feather, *extra)``, `extra` the
      fields of :class:`flightjax._physics.propulsion.ExtraControls` in order; each
      broadcastable to ``L`` or per element ``(n_all, *L)`` (propellers, jets, thrusters).
    """

    frames: SurfaceFrames | None
    actuators: SurfaceActuators | None
    propulsion: tuple


def frames(prep: Prepared, channels: dict) -> StepInputs:
    """What this step's controls do (docs/model.md, equations 3.2 and 3.13).

    `channels`: a dict of the control channels
    (:data:`flightjax._physics.control_map.CHANNELS`, e.g. ``Controls.channels()``), each
    lane-shaped (``L`` or broadcastable; the throttle may be per engine, ``(n, *L)``):
    the deflections of ``Surface.control_gain`` (the trims added), the control map's
    parts, and the propellers' controls.
    """
    # an engine control left None takes its default (docs/model.md, sections 4.7-4.8)
    channels = {**ENGINE_DEFAULTS, **{k: v for k, v in channels.items() if v is not None}}
    fr = act = None
    # the kernel's lane shape: the controls' and the aircraft's (size-1 lanes for an
    # aircraft shared by a batch)
    lanes = jnp.broadcast_shapes(jnp.shape(prep.mass),
                                 *(jnp.shape(channels[c]) for c in
                                   ("elevator", "aileron", "rudder", "flaps")))
    if prep.surfaces is not None:
        fr = surface_frames(prep.surfaces, surface_inputs(channels))
    cm = prep.control_map
    left = right = None
    if cm is not None:
        left, right = outputs(cm, channels, lanes)
        if prep.surfaces is not None:
            inc = prep.surfaces.increments
            n = prep.surfaces.half_c0.shape[0] if inc is None else inc.n
            act = surface_actuators(cm, left, right, n, lanes)
            if inc is not None:  # the control slipstream's elements (3.16a)
                rest = surface_actuators(cm, jnp.zeros_like(left), jnp.zeros_like(right),
                                         n, lanes)
                act = expand_actuators(act, rest, inc)
    fields = ("throttle", "prop_speed_target", "prop_feather", *ExtraControls._fields)
    values = {f: channels[f] for f in fields}
    pc = prep.propulsion
    if cm is not None and pc is not None and cm.thruster_parts:
        # a control routed by the map: each element's value from the output its mapping
        # drives (the control's default where none does), clipped as YASim clamps it; an
        # element kind without a mapping for the control takes the channel (3.13)
        counts = (("propellers", pc.n_propellers), ("jets", pc.n_jets),
                  ("thrusters", pc.n_thrusters))
        for f in fields:
            if not any((kind, f) in cm.thruster_parts for kind, _ in counts):
                continue
            default = 0.0 if f == "throttle" else ENGINE_DEFAULTS.get(f, 0.0)
            per_element = []
            for kind, n in counts:
                part = cm.thruster_parts.get((kind, f))
                if part is None:
                    per_element += [jnp.broadcast_to(values[f], lanes)] * n
                    continue
                routed, lo, hi = part
                per_element += [jnp.clip(left[o], lo, hi) if o >= 0
                                else jnp.full(lanes, default, cm.src0.dtype) for o in routed]
            values[f] = jnp.stack(per_element)
    prop = tuple(values[f] for f in fields)
    return StepInputs(fr, act, prop)


def loads(prep: Prepared, y: State, step: StepInputs, wind_w, *, atmosphere=isa) -> Loads:
    """Aerodynamic and propulsive loads (docs/model.md, equations 1.3, 3.6, 4.10).

    **Arguments:**

    - `prep`: :func:`prepare` of the aircraft.
    - `y`: a :class:`State` in the kernel layout: `p_w`, `v_w`, `omega_b` ``(3, *L)``,
      `q_wb` ``(4, *L)``, `prop_omega`, `prop_pitch` ``(n_p, *L)``.
    - `step`: :func:`frames` of this step's controls.
    - `wind_w`: ``(3, *L)`` (or broadcastable) m/s, world axes.
    - `atmosphere`: the air at an altitude (m): :func:`~flightjax._physics.atmosphere.isa`
      (the default; docs/model.md, section 5) or
      :func:`~flightjax._physics.atmosphere.yasim_atmosphere` (YASim's table, 5.4).

    **Returns:** :class:`Loads` in the kernel layout. The air data ``(v_air, rho)`` (and
    the speed of sound where a surface has YASim's terms, the pressure and temperature
    where YASim's engines or jets need them) are materialised once
    (:func:`flightjax._physics.layout.keep`).
    """
    one = prep.one
    R = quat_to_matrix(y.q_wb)
    dv = tuple(wind_w[i] - y.v_w[i] for i in range(3))
    v_air = matvec(transpose(R), dv)  # air velocity relative to the CG, body axes
    extended = prep.surfaces is not None and prep.surfaces.yasim is not None
    need_air = prep.propulsion is not None and propulsion_needs_air(prep.propulsion)
    if extended or need_air:
        atm = atmosphere(-y.p_w[2])
        extra_air = ([atm.speed_of_sound] if extended else []) + (
            [atm.pressure, atm.temperature] if need_air else [])
        air = keep(jnp.stack([*v_air, atm.density, *extra_air]), one)
    else:
        air = keep(jnp.stack([*v_air, atmosphere(-y.p_w[2]).density if atmosphere is not isa
                              else density(-y.p_w[2])]), one)
    v_air, rho = (air[0], air[1], air[2]), air[3]
    sound = air[4] if extended else None
    pressure, temperature = (air[-2], air[-1]) if need_air else (None, None)
    omega = (y.omega_b[0], y.omega_b[1], y.omega_b[2])
    zero = jnp.zeros_like(rho)
    F, tau, h = (zero,) * 3, (zero,) * 3, (zero,) * 3
    # the slipstream (docs/model.md, section 3.10): the propellers before the surfaces
    washed = prep.surfaces is not None and prep.surfaces.wash is not None
    pl = None
    if prep.propulsion is not None:
        throttle, target, feather, *extra = step.propulsion
        pl = propulsion_kernel(prep.propulsion, y.prop_omega, y.prop_pitch, v_air, omega,
                               rho, throttle, target, feather, one, pressure=pressure,
                               temperature=temperature, extra=ExtraControls(*extra),
                               slipstream=washed)
    if prep.surfaces is not None:
        F, tau = surface_air_loads(prep.surfaces, step.frames, v_air, omega, rho, one,
                                   step.actuators, sound,
                                   wash=None if pl is None else pl.slipstream)
    omega_dot = jnp.zeros(y.prop_omega.shape, rho.dtype)
    pitch_dot = omega_dot
    if pl is not None:
        F = tuple(F[i] + pl.force_b[i] for i in range(3))
        tau = tuple(tau[i] + pl.torque_b[i] for i in range(3))
        h = pl.h_b
        if prep.propulsion.propellers is not None:
            omega_dot, pitch_dot = pl.prop_omega_dot, pl.prop_pitch_dot
    return Loads(F, tau, h, omega_dot, pitch_dot, rho)


def derivative(prep: Prepared, y: State, step: StepInputs, wind_w, extra_force_b=None,
               extra_torque_b=None) -> State:
    """``d(state)/dt`` in the kernel layout (docs/model.md, equations 2.3, 2.4, 1.2).

    **Arguments:** as :func:`loads`, plus optional extra body-axis force and torque
    (3 components ``L``) at the CG.

    **Returns:** the derivative as a :class:`State` of the same layout (its `q_wb` is
    dq/dt), materialised as one stacked array (one loop, nothing recomputed downstream).

    ``M dv_w/dt = R F_b + M g`` with ``g = (0, 0, g0)`` (NED),
    ``I dω/dt = τ − ω × (I ω + h)``, ``dq/dt = q ⊗ (0, ω) / 2``.
    """
    one = prep.one
    # the stage input, materialised: under reverse mode it is a saved residual read back
    # with a dynamic slice, which must not be fused into (and scalarise) the kernel's loops
    y = _keep_state(y, one)
    ld = loads(prep, y, step, wind_w)
    F, tau = ld.force_b, ld.torque_b
    if extra_force_b is not None:
        F = tuple(F[i] + extra_force_b[i] for i in range(3))
    if extra_torque_b is not None:
        tau = tuple(tau[i] + extra_torque_b[i] for i in range(3))
    RF = matvec(quat_to_matrix(y.q_wb), F)
    omega_dot = angular_acceleration(prep.inertia, y.omega_b, tau, ld.h_b, prep.inertia_inv)
    q_dot = quat_derivative(y.q_wb, y.omega_b)
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in RF), jnp.shape(prep.mass),
                                 q_dot.shape[1:], omega_dot.shape[1:],
                                 jnp.shape(ld.prop_omega_dot)[1:])
    g = jnp.reshape(jnp.asarray([0.0, 0.0, G0], q_dot.dtype), (3,) + (1,) * len(shape))
    # one array division (three scalar ones were three kernels for one aircraft)
    a = jnp.stack([jnp.broadcast_to(x, shape) for x in RF]) / prep.mass + g
    n_p = y.prop_omega.shape[0]
    rows = [a, q_dot, omega_dot, ld.prop_omega_dot, ld.prop_pitch_dot]
    d = keep(jnp.concatenate([jnp.broadcast_to(x, x.shape[:1] + shape) for x in rows]), one)
    return State(p_w=jnp.broadcast_to(y.v_w, (3,) + shape), v_w=d[0:3], q_wb=d[3:7],
                 omega_b=d[7:10], prop_omega=d[10:10 + n_p], prop_pitch=d[10 + n_p:])


def _keep_state(y: State, one) -> State:
    """`y` materialised as one stacked array (:func:`flightjax._physics.layout.keep`): one
    kernel for the whole state, not one per field (XLA:CPU has no multi-output fusion)."""
    if one is None:
        return y
    leaves, treedef = jax.tree.flatten(y)
    lanes = jnp.broadcast_shapes(*(x.shape[1:] for x in leaves))
    flat = keep(jnp.concatenate([jnp.broadcast_to(x, x.shape[:1] + lanes) for x in leaves]),
                one)
    ends = np.cumsum([x.shape[0] for x in leaves])
    parts = [flat[e - x.shape[0]:e] for x, e in zip(leaves, ends, strict=True)]
    return jax.tree.unflatten(treedef, parts)


def renormalize(y: State) -> State:
    """Project each attitude back to a unit quaternion (after every step; docs/model.md,
    equation 6.2)."""
    return State(y.p_w, y.v_w, quat_normalize(y.q_wb), y.omega_b, y.prop_omega,
                 y.prop_pitch)


def to_lanes(states: State, n_lanes: int) -> State:
    """Public layout ``(B, k)`` leaves -> kernel layout ``(k, B)`` (`n_lanes` 1), or
    unchanged for one aircraft (`n_lanes` 0). (docs/model.md, section 9)"""
    if not n_lanes:
        return states
    return jax.tree.map(lambda x: jnp.moveaxis(x, 0, -1), states)


def from_lanes(traj: State, n_lanes: int) -> State:
    """Kernel-layout trajectory ``(T, k, B)`` -> public ``(B, T, k)`` (`n_lanes` 1);
    unchanged ``(T, k)`` for one aircraft. (docs/model.md, section 9)"""
    if not n_lanes:
        return traj
    return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), traj)


# --------------------------------------------------------------------------- one aircraft


def aircraft_loads(aircraft: Aircraft, mp: MassProperties, state: State, controls: Controls,
                   wind_w, *, atmosphere=isa) -> Loads:
    """Aerodynamic and propulsive loads on one aircraft (the kernel's :func:`loads`).
    (docs/model.md, equations 1.3, 3.6, 4.10)

    **Arguments:**

    - `aircraft`: the parameters.
    - `mp`: its mass properties (``aircraft.mass_properties()``, computed once per rollout).
    - `state`: the current :class:`State`.
    - `controls`: the current :class:`Controls` (scalar fields; throttle, speed target and
      feather may be per propeller, ``(n_propellers,)``).
    - `wind_w`: ``(3,)`` m/s, wind velocity in world axes (the air's motion over ground).
    - `atmosphere`: the air at an altitude, :func:`~flightjax._physics.atmosphere.isa`
      (default) or :func:`~flightjax._physics.atmosphere.yasim_atmosphere`.

    **Returns:** :class:`Loads` (vectors ``(3,)``).
    """
    prep = prepare(aircraft, mass_properties=mp)
    ld = loads(prep, state, frames(prep, controls.channels()), jnp.asarray(wind_w),
               atmosphere=atmosphere)
    return Loads(jnp.stack(ld.force_b), jnp.stack(ld.torque_b), jnp.stack(ld.h_b),
                 ld.prop_omega_dot, ld.prop_pitch_dot, ld.density)


def state_derivative(aircraft: Aircraft, mp: MassProperties, state: State,
                     controls: Controls, wind_w, force_b=None, torque_b=None) -> State:
    """``d(state)/dt`` of one aircraft (a :class:`State` of rates; its `q_wb` is dq/dt).

    **Arguments:**

    - `aircraft`, `mp`, `state`, `controls`, `wind_w`: as for :func:`aircraft_loads`.
    - `force_b`: optional extra force ``(3,)`` N in body axes, applied at the CG.
    - `torque_b`: optional extra torque ``(3,)`` N m in body axes.

    Gravity is ``(0, 0, g)`` in world (NED) axes. Translational motion is integrated in the
    world frame (``M dv_w/dt = R F_b + M g``), rotational motion in the body frame with
    Euler's equation including the rotors' momentum (docs/model.md, section 2).
    """
    prep = prepare(aircraft, mass_properties=mp)
    return derivative(prep, state, frames(prep, controls.channels()), jnp.asarray(wind_w),
                      force_b, torque_b)
