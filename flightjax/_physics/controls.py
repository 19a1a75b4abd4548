"""Pilot controls, a pytree of their own (docs/model.md, section 1)."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from .._validation import as_array

__all__ = ["Controls", "SURFACE_CHANNELS"]

#: Order of the control channels that surfaces can be tied to (``Surface.control_gain``).
SURFACE_CHANNELS = ("elevator", "aileron", "rudder", "flaps")


def _optional_array(x):
    return None if x is None else jnp.asarray(x)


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

    The controls of YASim's engines, manual-pitch propellers and jets (docs/model.md,
    sections 4.6-4.8); flightjax's own engines ignore them. Each is None (the default: the
    value in brackets, YASim's where a control is not mapped; None fields are no pytree
    leaves) or an array like the fields above:

    - `mixture`: 0 .. 1 [1, as yasim-proptest; YASim leaves an unmapped mixture 0].
    - `condition`: a turbine's condition lever [1].
    - `boost`, `wastegate`: a piston engine's boost and wastegate controls [1].
    - `magnetos`: 0 .. 3 [3]; `starter`: != 0 cranks [0].
    - `pitch_command`: 0 .. 1, a manual-pitch propeller's pitch [0].
    - `reheat`: 0 .. 1; `thrust_vector`: 0 .. 1 of a jet's vectoring angle;
      `reverse_thrust`: != 0 deploys a jet's reverser [0].
    """

    #: The surface control channels, in the order of ``Surface.control_gain``.
    SURFACE_CHANNELS: ClassVar[tuple[str, ...]] = SURFACE_CHANNELS

    throttle: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    elevator: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    aileron: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    rudder: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    flaps: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    prop_speed_target: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    prop_feather: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
    mixture: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    condition: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    boost: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    wastegate: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    magnetos: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    starter: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    pitch_command: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    reheat: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    thrust_vector: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)
    reverse_thrust: jnp.ndarray | None = eqx.field(converter=_optional_array, default=None)

    #: The propulsion controls in the kernel's order (docs/model.md, section 9).
    PROPULSION_FIELDS: ClassVar[tuple[str, ...]] = (
        "throttle", "prop_speed_target", "prop_feather", "mixture", "condition", "boost",
        "wastegate", "magnetos", "starter", "pitch_command", "reheat", "thrust_vector",
        "reverse_thrust")

    def propulsion_inputs(self) -> tuple:
        """The propulsion controls, in :attr:`PROPULSION_FIELDS` order: what the kernel's
        ``loads`` takes (throttle, speed target, feather, then the fields of
        :class:`flightjax._physics.propulsion.ExtraControls`; None: the default)."""
        return tuple(getattr(self, f) for f in self.PROPULSION_FIELDS)

    def surface_inputs(self):
        """``(..., 4)`` inputs in the order of :data:`SURFACE_CHANNELS`."""
        return jnp.stack([self.elevator, self.aileron, self.rudder, self.flaps], axis=-1)

    def validated(self, n_steps: int | None = None) -> Controls:
        """Return a copy with float arrays of the default dtype, checking that every field
        is finite and either a scalar or of shape ``(n_steps,)``."""
        fields = {}
        for f in dataclasses.fields(self):
            name, value = f.name, getattr(self, f.name)
            if value is None:
                fields[name] = None
                continue
            ndim = jnp.ndim(value)
            shape = () if ndim == 0 else (n_steps,) if n_steps is not None else (None,)
            fields[name] = as_array(f"controls.{name}", value, shape)
        return Controls(**fields)

    def at(self, k) -> Controls:
        """The controls of step `k` of a time series (scalars pass through)."""
        return Controls(**{
            f.name: (v if (v := getattr(self, f.name)) is None or jnp.ndim(v) == 0 else v[k])
            for f in dataclasses.fields(self)
        })
