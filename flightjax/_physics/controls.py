"""Pilot controls, a pytree of their own (docs/model.md, section 1)."""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax.numpy as jnp

from .._validation import InputError, as_array

__all__ = ["Controls", "SURFACE_CHANNELS", "ENGINE_DEFAULTS", "surface_inputs", "checked_fields",
           "control_values"]

#: Order of the control channels that surfaces can be tied to (``Surface.control_gain``).
SURFACE_CHANNELS = ("elevator", "aileron", "rudder", "flaps")

#: The value an engine control takes where it is None (YASim's, where a control is not
#: mapped; mixture 1 as yasim-proptest sets it). docs/model.md, sections 4.7-4.8.
ENGINE_DEFAULTS = {"mixture": 1.0, "condition": 1.0, "boost": 1.0, "wastegate": 1.0,
                   "magnetos": 3.0, "starter": 0.0, "pitch_command": 0.0, "reheat": 0.0,
                   "thrust_vector": 0.0, "reverse_thrust": 0.0}


def surface_inputs(channels: dict):
    """The four inputs of ``Surface.control_gain`` from a dict of channels, components
    first: ``(4, *L)`` (the trims added; docs/model.md, equation 3.2)."""
    return jnp.stack([channels["elevator"] + channels["elevator_trim"],
                      channels["aileron"] + channels["aileron_trim"],
                      channels["rudder"] + channels["rudder_trim"], channels["flaps"]])


def control_values(controls: Controls | None) -> dict:
    """The fields of `controls` by name, as they are (None: ``Controls()``'s defaults,
    without building one: its converters are eager ``jnp.asarray`` calls; docs/model.md,
    section 1). Raises :class:`flightjax.InputError` for anything but a :class:`Controls`
    or None."""
    if controls is not None and not isinstance(controls, Controls):
        raise InputError(f"controls: expected a Controls, got {type(controls).__name__}")
    return {f.name: f.default if controls is None else getattr(controls, f.name)
            for f in dataclasses.fields(Controls)}


def checked_fields(controls: Controls | None, n_steps: int | None = None, *,
                   host: bool = False) -> dict:
    """The fields of `controls` (None: the defaults) by name, checked as
    :meth:`Controls.validated` checks them (docs/model.md, section 1): float arrays of the
    default dtype (NumPy arrays for concrete values with `host`, for a compiled program's
    arguments: building a :class:`Controls` converts every field with an eager
    ``jnp.asarray``), None fields kept."""
    fields = {}
    for name, value in control_values(controls).items():
        if value is None:
            fields[name] = None
            continue
        ndim = jnp.ndim(value)
        shape = () if ndim == 0 else (n_steps,) if n_steps is not None else (None,)
        fields[name] = as_array(f"controls.{name}", value, shape, host=host)
    return fields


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
    - `elevator_trim`, `aileron_trim`, `rudder_trim`: -1 .. 1, added to the control's
      input (the same signs).
    - `spoilers`, `speedbrake`, `slats`: 0 .. 1 (a YASim aircraft's spoilers, speed
      brake and slats; its control map says which surfaces they move).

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
    slats: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.0)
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

    def surface_inputs(self):
        """``(..., 4)`` inputs in the order of :data:`SURFACE_CHANNELS`, the trims added
        (docs/model.md, equation 3.2)."""
        return jnp.moveaxis(surface_inputs(self.channels()), 0, -1)

    def channels(self) -> dict:
        """Every field by name (the channels of the control map), the engine controls
        that are None at their defaults (:data:`ENGINE_DEFAULTS`)."""
        return {f.name: (ENGINE_DEFAULTS[f.name] if (v := getattr(self, f.name)) is None
                         else v) for f in dataclasses.fields(self)}

    def validated(self, n_steps: int | None = None) -> Controls:
        """Return a copy with float arrays of the default dtype, checking that every field
        is finite and either a scalar or of shape ``(n_steps,)``."""
        return Controls(**checked_fields(self, n_steps))

    def at(self, k) -> Controls:
        """The controls of step `k` of a time series (scalars pass through)."""
        return Controls(**{
            f.name: (v if (v := getattr(self, f.name)) is None or jnp.ndim(v) == 0 else v[k])
            for f in dataclasses.fields(self)
        })
