"""The state of one aircraft, a pytree separate from its parameters (docs/model.md,
section 1)."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .._validation import InputError, as_array, require_unit_quaternion

__all__ = ["State"]


class State(eqx.Module):
    """Six-degree-of-freedom state of one aircraft, plus its propellers.
    (docs/model.md, section 1).

    Fields (shapes for one aircraft; a batch or a trajectory adds leading axes):

    - `p_w`: ``(3,)`` m, CG position, world frame (NED: north, east, down).
    - `v_w`: ``(3,)`` m/s, CG velocity, world frame.
    - `q_wb`: ``(4,)`` unit quaternion, scalar first, mapping body vectors to world vectors.
    - `omega_b`: ``(3,)`` rad/s, angular velocity of the body, body frame (FRD).
    - `prop_omega`: ``(n_propellers,)`` rad/s, propeller speeds (empty without propellers).
    - `prop_pitch`: ``(n_propellers,)`` dimensionless pitch state of variable-pitch
      propellers, ``log(J0_effective / J0)``; stays 0 for fixed pitch.

    Construct with :meth:`State.create`, which validates and fills defaults. The derivative
    of a state (used by the integrator) has the same type; there ``q_wb`` is not unit.
    """

    p_w: jnp.ndarray
    v_w: jnp.ndarray
    q_wb: jnp.ndarray
    omega_b: jnp.ndarray
    prop_omega: jnp.ndarray
    prop_pitch: jnp.ndarray

    @classmethod
    def create(
        cls,
        p_w=(0.0, 0.0, 0.0),
        v_w=(0.0, 0.0, 0.0),
        q_wb=(1.0, 0.0, 0.0, 0.0),
        omega_b=(0.0, 0.0, 0.0),
        prop_omega=(),
        prop_pitch=None,
    ) -> State:
        """A validated state; `prop_pitch` defaults to zeros like `prop_omega`.

        Raises :class:`flightjax.InputError` naming the field for wrong shapes, non-finite
        values or a quaternion whose norm is not 1 (to 1e-6).
        """
        prop_omega = as_array("state.prop_omega", prop_omega, (None,))
        if prop_pitch is None:
            prop_pitch = jnp.zeros_like(prop_omega)
        state = cls(
            p_w=as_array("state.p_w", p_w, (3,)),
            v_w=as_array("state.v_w", v_w, (3,)),
            q_wb=as_array("state.q_wb", q_wb, (4,)),
            omega_b=as_array("state.omega_b", omega_b, (3,)),
            prop_omega=prop_omega,
            prop_pitch=as_array("state.prop_pitch", prop_pitch, (prop_omega.shape[0],)),
        )
        require_unit_quaternion("state.q_wb", state.q_wb)
        return state

    def validate(self, n_propellers: int) -> None:
        """Check shapes (always) and values (when concrete) for an aircraft with
        `n_propellers` propellers; raises :class:`flightjax.InputError` naming the field."""
        for name, shape in (("p_w", (3,)), ("v_w", (3,)), ("q_wb", (4,)), ("omega_b", (3,)),
                            ("prop_omega", (n_propellers,)), ("prop_pitch", (n_propellers,))):
            value = getattr(self, name)
            if jnp.shape(value) != shape:
                extra = (" (one entry per propeller of the aircraft)"
                         if name.startswith("prop_") else "")
                raise InputError(
                    f"state.{name}: expected shape {shape}{extra}, got {jnp.shape(value)}"
                )
            as_array(f"state.{name}", value, shape, host=True)
        require_unit_quaternion("state.q_wb", self.q_wb)
