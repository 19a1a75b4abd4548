"""Pilot controls, a pytree of their own (docs/model.md, section 1)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp

from .._validation import as_array

__all__ = ["Controls", "SURFACE_CHANNELS"]

#: Order of the control channels that surfaces can be tied to (``Surface.control_gain``).
SURFACE_CHANNELS = ("elevator", "aileron", "rudder", "flaps")


class Controls(eqx.Module):
    """Control inputs. Each field is a scalar (constant over a rollout) or has a leading
    time axis of length ``n_steps`` (held constant within each step) when passed to
    :func:`flightjax.simulate`. (docs/model.md, section 1).

    - `throttle`: 0 (idle) .. 1 (full power).
    - `elevator`, `aileron`, `rudder`: normalised -1 .. 1; what a unit input does is the
      tied surfaces' ``control_gain`` (rad per unit input). The bundled configs use the
      pilot's signs: positive elevator pitches the nose up, positive aileron rolls right,
      positive rudder yaws right.
    - `flaps`: 0 (retracted) .. 1 (fully extended).
    - `prop_speed_target`: rad/s, the constant-speed governor's target; <= 0 means "use
      each propeller's configured target".
    - `prop_feather`: 0 (normal) .. 1 (feathered) for variable-pitch propellers.
    """

    throttle: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    elevator: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    aileron: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    rudder: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    flaps: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    prop_speed_target: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    prop_feather: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)

    def surface_inputs(self):
        """``(..., 4)`` inputs in the order of :data:`SURFACE_CHANNELS`."""
        return jnp.stack([self.elevator, self.aileron, self.rudder, self.flaps], axis=-1)

    def validated(self, n_steps: int | None = None) -> Controls:
        """Return a copy with float arrays of the default dtype, checking that every field
        is finite and either a scalar or of shape ``(n_steps,)``."""
        fields = {}
        for f in dataclasses.fields(self):
            name, value = f.name, getattr(self, f.name)
            ndim = jnp.ndim(value)
            shape = () if ndim == 0 else (n_steps,) if n_steps is not None else (None,)
            fields[name] = as_array(f"controls.{name}", value, shape)
        return Controls(**fields)

    def at(self, k) -> Controls:
        """The controls of step `k` of a time series (scalars pass through)."""
        return Controls(**{
            f.name: (v if jnp.ndim(v := getattr(self, f.name)) == 0 else v[k])
            for f in dataclasses.fields(self)
        })
