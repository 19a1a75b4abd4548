"""Thrusters: YASim's ``<thruster>``, a force along a fixed direction proportional to the
throttle (docs/model.md, section 4.9).

``F = thrust clip(throttle, -1, 1) d`` at the thruster's position: no dependence on the
air or the speed, no mass, no state, no reaction torque (a negative throttle is reverse
thrust, as YASim's control map can make it).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _validation as v

__all__ = ["Thruster", "thruster_thrust"]


class Thruster(eqx.Module):
    """One thruster (or, after :meth:`stack`, several with a leading axis). Every field an
    array leaf. (docs/model.md, equation 4.23)

    - `position_b`: (3,) m, where the force acts, body FRD axes.
    - `axis_b`: (3,) unit direction of the force at positive throttle, body axes.
    - `thrust`: () N at throttle 1 (YASim's ``thrust``).
    """

    position_b: jax.Array
    axis_b: jax.Array
    thrust: jax.Array

    def __init__(self, thrust, *, position_b=(0.0, 0.0, 0.0), axis_b=(1.0, 0.0, 0.0),
                 name: str = "thruster"):
        """Build and validate a thruster (N, m, a unit direction). `name` is used in error
        messages only."""
        self.thrust = v.as_array(f"{name}.thrust", thrust, ())
        v.require_nonnegative(f"{name}.thrust", self.thrust)
        self.position_b = v.as_array(f"{name}.position_b", position_b, (3,))
        axis = v.as_array(f"{name}.axis_b", axis_b, (3,))
        v.require_unit_vector(f"{name}.axis_b", axis)
        self.axis_b = axis

    @staticmethod
    def stack(thrusters) -> Thruster:
        """Stack thrusters into one whose leaves have a leading (n_thrusters,) axis."""
        return v.stack_modules(Thruster, thrusters, "thrusters", "thruster")


def thruster_thrust(thruster: Thruster, throttle):
    """The thruster's force along its axis (N): ``thrust clip(throttle, -1, 1)``.
    (docs/model.md, equation 4.23)"""
    return thruster.thrust * jnp.clip(throttle, -1.0, 1.0)
