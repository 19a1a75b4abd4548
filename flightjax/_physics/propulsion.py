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

With a gear ratio ``g`` (YASim's ``gear-ratio``) the engine turns at ``omega_i / g`` and drives the
propeller with ``tau_engine / g`` (equation 4.14): that torque enters the rotor equation and
the reaction. Jets (:mod:`.jet`) and thrusters (:mod:`.thruster`) add a force at their
position and its moment about the CG, and no state.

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

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .._validation import InputError
from .atmosphere import Air
from .controls import ENGINE_DEFAULTS
from .engine import EngineControls, PistonEngine, YasimPistonEngine, needs_air, shaft_torque
from .governor import effective_J0, pitch_rate
from .jet import Jet, JetControls, jet_direction, jet_thrust
from .layout import keep, to_kernel, total, where
from .linalg import cross, dot
from .propeller import Propeller, propeller_forces, slipstream_speed
from .thruster import Thruster, thruster_thrust

__all__ = ["PropulsionLoads", "PropulsionCoefficients", "ExtraControls", "prepare_propulsion",
           "propulsion_kernel", "propulsion_loads", "propulsion_needs_air"]


class PropulsionLoads(eqx.Module):
    """What the propulsion system does to the aircraft (body axes, about the CG). Shapes
    for one aircraft; the kernel (:func:`propulsion_kernel`) has the vectors as 3-tuples
    of lane-shaped arrays and ``(n, *L)`` per-element fields.
    (docs/model.md, equation 4.10).

    - `force_b`: (3,) N, total thrust force.
    - `torque_b`: (3,) N m, moment about the CG: thrust moments plus engine reactions.
    - `h_b`: (3,) kg m^2/s, total rotor angular momentum relative to the airframe.
    - `prop_omega_dot`: (n,) rad/s^2, propeller angular accelerations.
    - `prop_pitch_dot`: (n,) 1/s, pitch-state rates.
    - `thrust`: (n,) N, each propeller's thrust (diagnostic).
    - `prop_torque`: (n,) N m, each propeller's aerodynamic torque (diagnostic).
    - `engine_torque`: (n,) N m, each engine's shaft torque at the engine (diagnostic; the
      propeller receives ``engine_torque / gear_ratio``).
    - `jet_thrust`: (n_jets,) N, each jet's thrust (diagnostic; None without jets).
    - `thruster_thrust`: (n_thrusters,) N, each thruster's force (diagnostic; None without).
    - `slipstream`: (n,) m/s, each propeller's far-wake velocity increase ``2 v_i``
      (docs/model.md, equation 3.14), where asked for (else None).
    """

    force_b: jax.Array
    torque_b: jax.Array
    h_b: jax.Array
    prop_omega_dot: jax.Array
    prop_pitch_dot: jax.Array
    thrust: jax.Array
    prop_torque: jax.Array
    engine_torque: jax.Array
    jet_thrust: jax.Array | None = None
    thruster_thrust: jax.Array | None = None
    slipstream: jax.Array | None = None


class PropulsionCoefficients(NamedTuple):
    """Propellers, engines, jets and thrusters in the kernel layout
    (:func:`prepare_propulsion`): every leaf ``(n, *L')`` (vectors ``(3, n, *L')``),
    positions relative to the CG; None where the aircraft has none.
    (docs/model.md, section 9)"""

    propellers: Propeller | None
    engines: Any
    jets: Jet | None = None
    thrusters: Thruster | None = None

    @property
    def n_propellers(self) -> int:
        return 0 if self.propellers is None else self.propellers.J0.shape[0]

    @property
    def n_jets(self) -> int:
        return 0 if self.jets is None else self.jets.thrust.shape[0]

    @property
    def n_thrusters(self) -> int:
        return 0 if self.thrusters is None else self.thrusters.thrust.shape[0]


class ExtraControls(NamedTuple):
    """The controls beyond throttle, speed target and feather (those of YASim's engines,
    manual pitch and jets), each broadcastable to ``L`` or per element ``(n_all, *L)``
    (see :func:`propulsion_kernel`). Defaults: YASim's values where a control is unmapped
    (mixture 1, as yasim-proptest sets it). (docs/model.md, sections 4.7-4.8)

    - `mixture` (1), `condition` (1), `boost` (1), `wastegate` (1), `magnetos` (3),
      `starter` (0): :class:`flightjax._physics.engine.EngineControls`.
    - `pitch_command` (0): 0 .. 1, a manual-pitch propeller's pitch (equation 4.15).
    - `reheat` (0), `thrust_vector` (0), `reverse_thrust` (0): a jet's `reheat`, `vector`
      and `reverse` (:class:`flightjax._physics.jet.JetControls`).

    The names and order are those of the same fields of :class:`flightjax.Controls`.
    """

    mixture: Any = ENGINE_DEFAULTS["mixture"]
    condition: Any = ENGINE_DEFAULTS["condition"]
    boost: Any = ENGINE_DEFAULTS["boost"]
    wastegate: Any = ENGINE_DEFAULTS["wastegate"]
    magnetos: Any = ENGINE_DEFAULTS["magnetos"]
    starter: Any = ENGINE_DEFAULTS["starter"]
    pitch_command: Any = ENGINE_DEFAULTS["pitch_command"]
    reheat: Any = ENGINE_DEFAULTS["reheat"]
    thrust_vector: Any = ENGINE_DEFAULTS["thrust_vector"]
    reverse_thrust: Any = ENGINE_DEFAULTS["reverse_thrust"]


def prepare_propulsion(propellers: Propeller | None, engines, cg_b, n_lanes: int = 0,
                       batched: bool = False, *, jets: Jet | None = None,
                       thrusters: Thruster | None = None) -> PropulsionCoefficients:
    """:class:`PropulsionCoefficients` of stacks of propellers and their engines, jets and
    thrusters (leaves ``(*B, n, ...)``; any may be None), with `cg_b` ``(3, *L')`` (or
    ``(3,)``) in the kernel layout. (docs/model.md, section 9)"""
    cg = jnp.asarray(cg_b)
    cg = cg.reshape(cg.shape[:1] + (1,) + cg.shape[1:])

    def lanes(x):
        return to_kernel(x, 0, n_lanes, batched)

    def placed(elements):
        if elements is None:
            return None
        out = jax.tree.map(lanes, elements)
        return eqx.tree_at(
            lambda p: (p.position_b, p.axis_b), out,
            (to_kernel(elements.position_b, 1, n_lanes, batched) - cg,
             to_kernel(elements.axis_b, 1, n_lanes, batched)))

    def engine_lanes(engines):
        if engines is None:
            return None
        out = jax.tree.map(lanes, engines)
        if isinstance(engines, YasimPistonEngine):  # (n, K) -> (K, n, *L): slopes first
            out = eqx.tree_at(lambda e: e.throttle_slopes, out,
                              to_kernel(engines.throttle_slopes, 1, n_lanes, batched))
        return out

    return PropulsionCoefficients(placed(propellers), engine_lanes(engines), placed(jets),
                                  placed(thrusters))


def propulsion_needs_air(pc: PropulsionCoefficients) -> bool:
    """Whether the kernel needs the air's pressure and temperature as well as its density
    (YASim's piston and turbine engines, jets): a static property. (docs/model.md,
    section 9)"""
    return pc.jets is not None or (pc.engines is not None and needs_air(pc.engines))


def _count(elements, field):
    return 0 if elements is None else int(getattr(elements, field).shape[0])


def _splitter(counts, n_lanes, dtype):
    """Per-element inputs ``(n_all, *L)`` split by kind; lane-shaped ones broadcast."""
    n_all = sum(counts)

    def split(x, name):
        x = jnp.asarray(x, dtype)
        if x.ndim == n_lanes + 1 and x.shape[0] != 1:
            if x.shape[0] != n_all:
                raise InputError(f"controls.{name}: per-element inputs need one entry per "
                                 f"propeller, jet and thruster ({n_all}), got {x.shape[0]}")
            out, k = [], 0
            for n in counts:
                out.append(x[k:k + n])
                k += n
            return out
        x = x if x.ndim == n_lanes + 1 else x[None]
        return [x] * len(counts)

    return split


def propulsion_kernel(pc: PropulsionCoefficients, prop_omega, prop_pitch, v_air, omega, rho,
                      throttle, target, feather, one=None, *, pressure=None, temperature=None,
                      extra: ExtraControls | None = None, slipstream: bool = False):
    """Propulsion loads in the kernel layout (docs/model.md, equations 4.6-4.10, 4.14-4.23).

    **Arguments:** `pc` (:func:`prepare_propulsion`); `prop_omega`, `prop_pitch`
    ``(n, *L)`` (``(0, *L)`` without propellers); `v_air`, `omega` 3 components ``L``: air
    velocity relative to the CG and body rates (body axes); `rho` ``L`` kg/m^3;
    `throttle`, `target`, `feather` and the fields of `extra` (:class:`ExtraControls`;
    None, or a None field: its default) broadcastable to ``L``, or per element ``(n_all, *L)``
    with ``n_all = n_propellers + n_jets + n_thrusters`` in that order (a thruster's
    throttle may be negative); `one`: :func:`flightjax._physics.layout.keep`;
    `pressure` Pa, `temperature` K, ``L``: needed when :func:`propulsion_needs_air`;
    `slipstream` (static): also return each propeller's far-wake velocity increase
    (docs/model.md, equation 3.14).

    **Returns:** a :class:`PropulsionLoads` whose vectors are 3-tuples of ``L``-shaped
    arrays and per-element fields ``(n, *L)``.
    """
    props, engines, jets, thrusters = pc
    defaults = ExtraControls()
    extra = defaults if extra is None else ExtraControls(*(
        d if x is None else x for x, d in zip(extra, defaults, strict=True)))
    dtype = jnp.result_type(prop_omega, rho, float)
    n_lanes = jnp.ndim(rho)
    counts = (_count(props, "J0"), _count(jets, "thrust"), _count(thrusters, "thrust"))
    split = _splitter(counts, n_lanes, dtype)
    if propulsion_needs_air(pc) and (pressure is None or temperature is None):
        raise InputError("propulsion: YASim's piston and turbine engines and jets need the "
                         "air's pressure and temperature")
    air = Air(rho, pressure, temperature)
    zero = jnp.zeros(jnp.shape(rho), dtype)
    F, M, h = [zero] * 3, [zero] * 3, [zero] * 3
    n_p = counts[0]
    omega_dot = jnp.zeros((n_p,) + jnp.shape(rho), dtype)
    pitch_dot = thrust = tau_prop = tau_eng = omega_dot
    wash = None
    if props is not None:
        thr, tgt, fea = (split(x, k)[0] for x, k in ((throttle, "throttle"),
                                                     (target, "prop_speed_target"),
                                                     (feather, "prop_feather")))
        e = {k: split(getattr(extra, k), k)[0] for k in ExtraControls._fields}
        r, a = props.position_b, props.axis_b  # (3, n, *L'): position relative to the CG; axis
        wxr = cross(omega, r)
        v = tuple(v_air[i] - wxr[i] for i in range(3))
        v_axial = -dot(v, a)
        J0 = effective_J0(props, prop_pitch, fea, e["pitch_command"])
        thrust, tau_prop = propeller_forces(props, v_axial, prop_omega, rho, J0=J0)
        gear = props.gear_ratio
        controls = EngineControls(thr, e["mixture"], e["condition"], e["boost"],
                                  e["wastegate"], e["magnetos"], e["starter"])
        # divisions by coefficients as products with their reciprocals (loop-invariant:
        # XLA hoists them), so that the products fuse into their consumers
        inv_gear, inv_inertia = 1.0 / gear, 1.0 / props.inertia
        tau_eng = shaft_torque(engines, controls, prop_omega * inv_gear, air)
        shape = jnp.broadcast_shapes(thrust.shape, tau_prop.shape, tau_eng.shape)
        thrust, tau_prop, tau_eng = keep(jnp.stack([jnp.broadcast_to(x, shape) for x in
                                                    (thrust, tau_prop, tau_eng)]), one)
        tau_shaft = tau_eng * inv_gear  # the engine's torque on the propeller shaft
        if slipstream:
            wash = slipstream_speed(thrust, v_axial, rho, props.radius)
        Fp = tuple(thrust * a[i] for i in range(3))
        rxF = cross(r, Fp)
        w = where(prop_omega >= 0, prop_omega, 0.0)
        F = [total(Fp[i]) for i in range(3)]
        M = [total(rxF[i] - props.spin * tau_shaft * a[i]) for i in range(3)]
        h = [total(props.spin * props.inertia * w * a[i]) for i in range(3)]
        omega_dot = (tau_shaft - tau_prop) * inv_inertia
        omega_dot = where(prop_omega <= 0, jnp.maximum(omega_dot, 0.0), omega_dot)
        pitch_dot = jnp.broadcast_to(pitch_rate(props, prop_omega, prop_pitch, tgt, fea),
                                     omega_dot.shape)
    F_jet = F_thr = None
    for kind, elements in ((1, jets), (2, thrusters)):
        if elements is None:
            continue
        r, a = elements.position_b, elements.axis_b
        thr = split(throttle, "throttle")[kind]
        if kind == 1:
            rh, vec, rev = (split(getattr(extra, k), k)[1]
                            for k in ("reheat", "thrust_vector", "reverse_thrust"))
            wxr = cross(omega, r)
            v_axial = -dot(tuple(v_air[i] - wxr[i] for i in range(3)), a)
            mag = jet_thrust(elements, JetControls(thr, rh, vec, rev), v_axial, air)
            d = jet_direction(a, elements.rotate, vec)
            F_jet = mag
        else:
            mag = thruster_thrust(elements, thr)
            d = a
            F_thr = mag
        Fe = tuple(mag * d[i] for i in range(3))
        rxF = cross(r, Fe)
        F = [F[i] + total(Fe[i]) for i in range(3)]
        M = [M[i] + total(rxF[i]) for i in range(3)]
    return PropulsionLoads(tuple(F), tuple(M), tuple(h), omega_dot, pitch_dot, thrust,
                           tau_prop, tau_eng, F_jet, F_thr, wash)


def propulsion_loads(propellers: Propeller | None, engines: PistonEngine | None, prop_omega,
                     prop_pitch, v_air_cg_b, omega_b, cg_b, density, throttle,
                     prop_speed_target, prop_feather, *, jets: Jet | None = None,
                     thrusters: Thruster | None = None, pressure=None, temperature=None,
                     extra: ExtraControls | None = None) -> PropulsionLoads:
    """Propulsion forces, moments, rotor momentum and propeller-state rates of one aircraft
    (:func:`propulsion_kernel` with the public layout).
    (docs/model.md, equations 4.8-4.10)

    **Arguments:**

    - `propellers`: :class:`Propeller` stacked with a leading (n,) axis
      (:meth:`Propeller.stack`), or None for an aircraft without propellers.
    - `engines`: an engine stack of one class (:func:`flightjax._physics.engine.stack_engines`)
      with the same leading (n,) axis (engine ``i`` drives propeller ``i``), or None.
    - `prop_omega`: (n,) rad/s, propeller speeds (>= 0; see the module docstring).
    - `prop_pitch`: (n,) pitch states ``s`` (:mod:`flightjax._physics.governor`).
    - `v_air_cg_b`: (3,) m/s, air velocity relative to the CG in body axes,
      ``R(q)^T wind_w - v_b``.
    - `omega_b`: (3,) rad/s, body angular velocity.
    - `cg_b`: (3,) m, CG position in body axes.
    - `density`: () kg/m^3, air density.
    - `throttle`: () or (n_all,), 0 .. 1 (``n_all``: propellers, jets, thrusters, in that
      order; a thruster's may be -1 .. 1).
    - `prop_speed_target`: () or (n_all,) rad/s; <= 0 selects each propeller's `omega_target`.
    - `prop_feather`: () or (n_all,), 0 .. 1.
    - `jets`, `thrusters`: stacked :class:`flightjax.Jet`, :class:`flightjax.Thruster`, or None.
    - `pressure` (Pa), `temperature` (K): () the ambient air, needed by YASim's piston and
      turbine engines and by jets.
    - `extra`: :class:`ExtraControls` (fields () or (n_all,)); default YASim's defaults.

    **Returns:** a :class:`PropulsionLoads`.
    """
    if propellers is None and jets is None and thrusters is None:
        dtype = jnp.result_type(v_air_cg_b, float)
        z3 = jnp.zeros(3, dtype)
        z0 = jnp.zeros((0,), dtype)
        return PropulsionLoads(z3, z3, z3, z0, z0, z0, z0, z0)
    pc = prepare_propulsion(propellers, engines, cg_b, jets=jets, thrusters=thrusters)
    dtype = jnp.result_type(v_air_cg_b, float)
    if prop_omega is None or propellers is None:
        prop_omega = prop_pitch = jnp.zeros((0,), dtype)
    pl = propulsion_kernel(pc, jnp.asarray(prop_omega), jnp.asarray(prop_pitch),
                           jnp.asarray(v_air_cg_b), jnp.asarray(omega_b), jnp.asarray(density),
                           throttle, prop_speed_target, prop_feather, pressure=pressure,
                           temperature=temperature, extra=extra)
    return eqx.tree_at(lambda p: (p.force_b, p.torque_b, p.h_b), pl,
                       (jnp.stack(pl.force_b), jnp.stack(pl.torque_b), jnp.stack(pl.h_b)))
