"""Aircraft-level propulsion: forces, moments, rotor momentum and propeller-state rates
(docs/model.md, section 4.4).

For each propeller ``i`` (written once in the kernel layout of :mod:`.layout`: per-propeller
quantities ``(n, *L)``, vectors ``(3, n, *L)``; one aircraft has ``L = ()``):

- air velocity at the hub, body axes: ``v_i = v_air_cg_b - omega_b x (p_i - c)``;
- axial speed ``v_axial = -v_i . a_i`` (positive when moving along the thrust axis);
- pitch ``J0_eff`` from the governor state (:mod:`flightjax.governor`);
- thrust and aerodynamic torque from :func:`flightjax.propeller.propeller_forces`,
  engine torque from :func:`flightjax.engine.engine_torque`;
- force ``T a_i`` at ``p_i``; moment about the CG ``(p_i - c) x T a_i`` plus the engine's
  reaction on the airframe ``-s_i tau_engine a_i``;
- rotor angular momentum (relative to the airframe) ``h_i = s_i I_i omega_i a_i``;
- ``I_i d(omega_i)/dt = tau_engine - tau_prop``.

The caller's Euler equation is ``I dω/dt = τ − ω × (I ω + h)`` with τ including
``torque_b``: the propeller's aerodynamic torque acts on the rotor (it is in
``prop_omega_dot``), so no ``dh/dt`` term may be added on top. With that, world-frame total
angular momentum is conserved exactly when no external torque acts.

Propeller speed boundary: engines do not run backwards. The kernels treat ``omega <= 0`` as
a stopped propeller, and where ``omega <= 0`` the rate is clipped to be >= 0, so an
integrator can overshoot below 0 by at most one step of a decelerating rate and is then
held there (a stopped propeller) until the net torque turns positive; the rotor momentum
uses ``max(omega, 0)``. The clip is a kink, not a NaN: gradients stay finite.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .engine import PistonEngine, engine_torque
from .governor import effective_J0, pitch_rate
from .layout import keep, to_kernel, total
from .linalg import cross, dot
from .propeller import Propeller, propeller_forces

__all__ = ["PropulsionLoads", "PropulsionCoefficients", "prepare_propulsion",
           "propulsion_kernel", "propulsion_loads"]


class PropulsionLoads(eqx.Module):
    """What the propulsion system does to the aircraft (body axes, about the CG). Shapes
    for one aircraft; the kernel (:func:`propulsion_kernel`) has the vectors as 3-tuples
    of lane-shaped arrays and ``(n, *L)`` per-propeller fields.
    (docs/model.md, equation 4.10).

    - `force_b`: (3,) N, total thrust force.
    - `torque_b`: (3,) N m, moment about the CG: thrust moments plus engine reactions.
    - `h_b`: (3,) kg m^2/s, total rotor angular momentum relative to the airframe.
    - `prop_omega_dot`: (n,) rad/s^2, propeller angular accelerations.
    - `prop_pitch_dot`: (n,) 1/s, pitch-state rates.
    - `thrust`: (n,) N, each propeller's thrust (diagnostic).
    - `prop_torque`: (n,) N m, each propeller's aerodynamic torque (diagnostic).
    - `engine_torque`: (n,) N m, each engine's shaft torque (diagnostic).
    """

    force_b: jax.Array
    torque_b: jax.Array
    h_b: jax.Array
    prop_omega_dot: jax.Array
    prop_pitch_dot: jax.Array
    thrust: jax.Array
    prop_torque: jax.Array
    engine_torque: jax.Array


class PropulsionCoefficients(NamedTuple):
    """Propellers and engines in the kernel layout (:func:`prepare_propulsion`): every leaf
    ``(n, *L')`` (vectors ``(3, n, *L')``), positions relative to the CG.
    (docs/model.md, section 9)"""

    propellers: Propeller
    engines: PistonEngine


def prepare_propulsion(propellers: Propeller, engines: PistonEngine, cg_b, n_lanes: int = 0,
                       batched: bool = False) -> PropulsionCoefficients:
    """:class:`PropulsionCoefficients` of a stack of propellers and their engines (leaves
    ``(*B, n, ...)``), with `cg_b` ``(3, *L')`` (or ``(3,)``) in the kernel layout.
    (docs/model.md, section 9)"""
    cg = jnp.asarray(cg_b)
    cg = cg.reshape(cg.shape[:1] + (1,) + cg.shape[1:])

    def lanes(x):
        return to_kernel(x, 0, n_lanes, batched)

    props = jax.tree.map(lanes, propellers)
    props = eqx.tree_at(
        lambda p: (p.position_b, p.axis_b), props,
        (to_kernel(propellers.position_b, 1, n_lanes, batched) - cg,
         to_kernel(propellers.axis_b, 1, n_lanes, batched)))
    return PropulsionCoefficients(props, jax.tree.map(lanes, engines))


def _per_prop(x, n, dtype):
    x = jnp.asarray(x, dtype)
    return x if x.ndim and x.shape[0] == n else x[None]


def propulsion_kernel(pc: PropulsionCoefficients, prop_omega, prop_pitch, v_air, omega, rho,
                      throttle, target, feather, one=None):
    """Propulsion loads in the kernel layout (docs/model.md, equations 4.6-4.10).

    **Arguments:** `pc` (:func:`prepare_propulsion`); `prop_omega`, `prop_pitch`
    ``(n, *L)``; `v_air`, `omega` 3 components ``L``: air velocity relative to the CG and
    body rates (body axes); `rho` ``L``; `throttle`, `target`, `feather` broadcastable to
    ``(n, *L)`` or ``L``; `one`: :func:`flightjax._physics.layout.keep`.

    **Returns:** a :class:`PropulsionLoads` whose vectors are 3-tuples of ``L``-shaped
    arrays and per-propeller fields ``(n, *L)``.
    """
    props, engines = pc
    n = prop_omega.shape[0]
    dtype = prop_omega.dtype
    throttle, target, feather = (_per_prop(x, n, dtype) for x in (throttle, target, feather))
    r, a = props.position_b, props.axis_b  # (3, n, *L'): position relative to the CG; axis
    wxr = cross(omega, r)
    v = tuple(v_air[i] - wxr[i] for i in range(3))
    v_axial = -dot(v, a)
    J0 = effective_J0(props, prop_pitch, feather)
    thrust, tau_prop = propeller_forces(props, v_axial, prop_omega, rho, J0=J0)
    tau_eng = engine_torque(engines, throttle, prop_omega, rho)
    shape = jnp.broadcast_shapes(thrust.shape, tau_prop.shape, tau_eng.shape)
    thrust, tau_prop, tau_eng = keep(jnp.stack([jnp.broadcast_to(x, shape) for x in
                                                (thrust, tau_prop, tau_eng)]), one)
    Fp = tuple(thrust * a[i] for i in range(3))
    rxF = cross(r, Fp)
    w = jnp.where(prop_omega >= 0, prop_omega, 0.0)
    force = tuple(total(Fp[i]) for i in range(3))
    torque = tuple(total(rxF[i] - props.spin * tau_eng * a[i]) for i in range(3))
    h = tuple(total(props.spin * props.inertia * w * a[i]) for i in range(3))
    omega_dot = (tau_eng - tau_prop) / props.inertia
    omega_dot = jnp.where(prop_omega <= 0, jnp.maximum(omega_dot, 0.0), omega_dot)
    pitch_dot = jnp.broadcast_to(pitch_rate(props, prop_omega, prop_pitch, target, feather),
                                 omega_dot.shape)
    return PropulsionLoads(force, torque, h, omega_dot, pitch_dot, thrust, tau_prop, tau_eng)


def propulsion_loads(propellers: Propeller | None, engines: PistonEngine | None, prop_omega,
                     prop_pitch, v_air_cg_b, omega_b, cg_b, density, throttle,
                     prop_speed_target, prop_feather) -> PropulsionLoads:
    """Propulsion forces, moments, rotor momentum and propeller-state rates of one aircraft
    (:func:`propulsion_kernel` with the public layout).
    (docs/model.md, equations 4.8-4.10)

    **Arguments:**

    - `propellers`: :class:`Propeller` stacked with a leading (n,) axis
      (:meth:`Propeller.stack`), or None for an aircraft without propellers.
    - `engines`: :class:`PistonEngine` stacked with the same leading (n,) axis (engine ``i``
      drives propeller ``i``), or None.
    - `prop_omega`: (n,) rad/s, propeller speeds (>= 0; see the module docstring).
    - `prop_pitch`: (n,) pitch states ``s`` (:mod:`flightjax._physics.governor`).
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
    pc = prepare_propulsion(propellers, engines, cg_b)
    pl = propulsion_kernel(pc, jnp.asarray(prop_omega), jnp.asarray(prop_pitch),
                           jnp.asarray(v_air_cg_b), jnp.asarray(omega_b), density, throttle,
                           prop_speed_target, prop_feather)
    return eqx.tree_at(lambda p: (p.force_b, p.torque_b, p.h_b), pl,
                       (jnp.stack(pl.force_b), jnp.stack(pl.torque_b), jnp.stack(pl.h_b)))
