"""Pilot controls, a pytree of their own (docs/model.md, section 1)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp

from .._validation import as_array

__all__ = ["Controls", "SURFACE_CHANNELS", "surface_inputs"]

#: Order of the control channels that surfaces can be tied to (``Surface.control_gain``).
SURFACE_CHANNELS = ("elevator", "aileron", "rudder", "flaps")


def surface_inputs(channels: dict):
    """The four inputs of ``Surface.control_gain`` from a dict of channels, components
    first: ``(4, *L)`` (the trims added; docs/model.md, equation 3.2)."""
    return jnp.stack([channels["elevator"] + channels["elevator_trim"],
                      channels["aileron"] + channels["aileron_trim"],
                      channels["rudder"] + channels["rudder_trim"], channels["flaps"]])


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
    - `elevator_trim`, `aileron_trim`, `rudder_trim`: -1 .. 1, added to the control's
      input (the same signs).
    - `spoilers`, `speedbrake`: 0 .. 1.
    - `mixture` [1], `advance` [1] (a constant-speed propeller's speed lever, 0 .. 1 from
      its minimum to its maximum speed), `condition` [1] (a turbine's condition lever),
      `reheat` [0], `boost` [1] (a supercharger's boost control): engine controls.

    flightjax's own configs use the first seven (and the trims, through
    :meth:`surface_inputs`); a YASim aircraft reads what its control map routes
    (:class:`flightjax._physics.control_map.ControlMap`).
    """

    throttle: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    elevator: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    aileron: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    rudder: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    flaps: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    prop_speed_target: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    prop_feather: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    elevator_trim: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    aileron_trim: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    rudder_trim: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    spoilers: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    speedbrake: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    mixture: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    advance: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    condition: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    reheat: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    boost: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)

    def surface_inputs(self):
        """``(..., 4)`` inputs in the order of :data:`SURFACE_CHANNELS`, the trims added
        (docs/model.md, equation 3.2)."""
        return jnp.moveaxis(surface_inputs(self.channels()), 0, -1)

    def channels(self) -> dict:
        """Every field by name (the channels of the control map)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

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
