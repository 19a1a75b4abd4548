"""Pitch control: fixed pitch, a constant-speed governor, and feathering (docs/model.md,
section 4.3).

The pitch state of each propeller is ``s = prop_pitch`` (dimensionless), the log of the pitch
relative to the propeller's reference ``J0``. The effective zero-thrust advance ratio is

    J0_gov = clip(J0 exp(s), J0_fine, J0_coarse)
    J0_eff = J0_gov^(1 - f) J0_feather^f            f = clip(prop_feather, 0, 1)

so ``s = 0`` is the reference pitch and gradients with respect to ``Propeller.J0`` pass
through ``J0_eff`` (except where a stop holds the pitch: there ``J0_eff`` does not depend on
``J0``, as for a real propeller against its stop; the clip is a hard, documented kink).
Feathering blends geometrically to `J0_feather` (about 100: hardly any thrust, the
propeller stops), so a smooth feather command is differentiable too.

The governor moves the pitch at a rate proportional to the relative speed error, like a
flyweight governor driving the pitch-change motor (speed too high -> coarser pitch, which
loads the propeller and slows it down)::

    ds/dt = k (omega - omega_target) / omega_target

Because ``s`` integrates the error, the governor holds the target exactly in steady state
(no droop). With ``k = Propeller.governor_gain = 0`` the pitch is fixed. The rate is set to
zero when the pitch sits on a stop and the command pushes further (anti-windup, so leaving
the stop is immediate), and is scaled by ``1 - f`` while feathering.

A manual-pitch propeller (``Propeller.manual_pitch = 1``, YASim's ``manual-pitch``) takes
its pitch from a command ``p`` in [0, 1] instead, ``J0_gov = J0 2^(2 - 4 p)`` (no stops, as
in YASim; docs/model.md, equation 4.15), and its pitch state does not move.
"""

from __future__ import annotations

import jax.numpy as jnp

from .layout import where
from .propeller import Propeller

__all__ = ["effective_J0", "pitch_rate"]

_LN2 = 0.6931471805599453


def effective_J0(propeller: Propeller, prop_pitch, prop_feather, pitch_command=0.0):
    """The effective ``J0`` (m, shape ()) of one propeller. (docs/model.md, equations 4.7,
    4.15)

    **Arguments:**

    - `propeller`: a single :class:`Propeller`.
    - `prop_pitch`: () the pitch state ``s = log(J0_gov / J0)``.
    - `prop_feather`: () 0 (normal) .. 1 (feathered); clipped.
    - `pitch_command`: () 0 .. 1 (clipped), the pitch of a manual-pitch propeller
      (``propeller.manual_pitch = 1``; YASim's PROPPITCH); ignored by the others.

    **Returns:** () m, ``J0_eff`` of the module docstring.
    """
    # in logs (the same values; one exp of the state per evaluation, the logs of the
    # coefficients loop-invariant): log J0_gov = clip(log J0 + s, log J0_fine, log J0_coarse)
    f = jnp.clip(prop_feather, 0.0, 1.0)
    log_J0 = jnp.log(propeller.J0)
    log_gov = jnp.clip(log_J0 + prop_pitch, jnp.log(propeller.J0_fine),
                       jnp.log(propeller.J0_coarse))
    log_manual = log_J0 + (2.0 - 4.0 * jnp.clip(pitch_command, 0.0, 1.0)) * _LN2
    log_gov = where(propeller.manual_pitch > 0, log_manual, log_gov)
    return jnp.exp(log_gov + f * (jnp.log(propeller.J0_feather) - log_gov))


def pitch_rate(propeller: Propeller, omega, prop_pitch, prop_speed_target, prop_feather):
    """Rate of change of the pitch state, ``ds/dt`` (1/s, shape ()).
    (docs/model.md, equation 4.7)

    **Arguments:**

    - `propeller`: a single :class:`Propeller`.
    - `omega`: () rad/s, propeller speed.
    - `prop_pitch`: () the pitch state ``s``.
    - `prop_speed_target`: () rad/s, governor target; <= 0 selects
      ``propeller.omega_target``.
    - `prop_feather`: () 0 .. 1.

    **Returns:** () 1/s. Zero for a fixed-pitch propeller (``governor_gain = 0``) and a
    manual-pitch one.
    """
    target = where(prop_speed_target > 0, prop_speed_target, propeller.omega_target)
    ok = target > 0
    error = where(ok, (omega - target) / where(ok, target, 1.0), 0.0)
    rate = propeller.governor_gain * error
    J0_raw = propeller.J0 * jnp.exp(prop_pitch)
    at_fine = (J0_raw <= propeller.J0_fine) & (rate < 0)
    at_coarse = (J0_raw >= propeller.J0_coarse) & (rate > 0)
    rate = where(at_fine | at_coarse | (propeller.manual_pitch > 0), 0.0, rate)
    return rate * (1.0 - jnp.clip(prop_feather, 0.0, 1.0))
