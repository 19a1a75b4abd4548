"""Jets: YASim's ``<jet>`` thrust from throttle, reheat, vectoring and reverser, with the
stagnation-air and the speed corrections (docs/model.md, section 4.8).

flightjax's dynamics use the quasi-steady jet, N1 and N2 settled at their targets, where
YASim's thrust reduces to ``F = T_set (1 + reheat (k_ab - 1))`` with
``T_set = thrust vcorr(v) (rho_t / 1.225) throttle`` (equation 4.21): the spool lag is not a
flightjax state. :func:`jet_step` is YASim's time step of the lagged spools (its trim is one
step of 3600 s), for the procedures that reproduce YASim's tools.

A jet acts along its axis (rotated by the vectoring angle about the body y axis) at its
position; it has no rotor, no reaction torque and no gyroscopic momentum.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _validation as v
from .atmosphere import YASIM_R_AIR, Air
from .engine import RHO_SEA_LEVEL, YASIM_P0
from .layout import where

__all__ = ["Jet", "JetControls", "JetState", "stagnation_air", "jet_thrust", "jet_direction",
           "jet_step", "JET_IDLE_STATE"]

_GAMMA = 1.4

#: YASim's N1, N2 (%) of a new jet: its built-in idle values, whatever the file says.
JET_IDLE_STATE = (55.0, 73.0)


class JetControls(NamedTuple):
    """A jet's controls (docs/model.md, equation 4.21), each broadcastable.

    - `throttle`: -1 .. 1 (clipped; YASim's thruster range).
    - `reheat`: 0 .. 1 (clipped), the afterburner.
    - `vector`: 0 .. 1 (clipped), the fraction of the maximum vectoring angle.
    - `reverse`: != 0 deploys the reverser.
    """

    throttle: Any = 0.0
    reheat: Any = 0.0
    vector: Any = 0.0
    reverse: Any = 0.0


class JetState(NamedTuple):
    """YASim's lagged spool speeds (%), for :func:`jet_step`: `n1`, `n2`.
    (docs/model.md, equation 4.22)"""

    n1: Any
    n2: Any


class Jet(eqx.Module):
    """One jet (or, after :meth:`stack`, several with a leading axis). Every field an array
    leaf. (docs/model.md, section 4.8)

    - `position_b`: (3,) m, where the force acts (YASim's ``x y z`` or ``<actionpt>``), body
      FRD axes.
    - `axis_b`: (3,) unit thrust direction (YASim's ``<dir>``), body axes.
    - `thrust`: () N, dry sea-level static thrust (``thrust``).
    - `afterburner`: () N, the total with full reheat (``afterburner``; 0: none).
    - `rotate`: () rad, the maximum vectoring angle (``rotate``).
    - `reverse_eff`: () the reverser's effectiveness (``reverse``, 0.2).
    - `exhaust_speed`: () m/s, where the thrust has fallen to 0 (``exhaust-speed``, 800).
    - `n1_idle`, `n1_max`, `n2_idle`, `n2_max`: () % (55, 102, 73, 103).
    - `epr`: () the engine pressure ratio at full throttle (3.0).
    - `spool_time`: () s (4; only YASim's time step, :func:`jet_step`, uses it).
    """

    position_b: jax.Array
    axis_b: jax.Array
    thrust: jax.Array
    afterburner: jax.Array
    rotate: jax.Array
    reverse_eff: jax.Array
    exhaust_speed: jax.Array
    n1_idle: jax.Array
    n1_max: jax.Array
    n2_idle: jax.Array
    n2_max: jax.Array
    epr: jax.Array
    spool_time: jax.Array

    def __init__(self, thrust, *, position_b=(0.0, 0.0, 0.0), axis_b=(1.0, 0.0, 0.0),
                 afterburner=0.0, rotate=0.0, reverse_eff=0.2, exhaust_speed=800.0,
                 n1_idle=55.0, n1_max=102.0, n2_idle=73.0, n2_max=103.0, epr=3.0,
                 spool_time=4.0, name: str = "jet"):
        """Build and validate a jet from YASim's attributes in SI units (N, rad, m/s, s)
        with YASim's defaults. `name` is used in error messages only."""
        f = {}
        for key, val in [("thrust", thrust), ("afterburner", afterburner), ("rotate", rotate),
                         ("reverse_eff", reverse_eff), ("exhaust_speed", exhaust_speed),
                         ("n1_idle", n1_idle), ("n1_max", n1_max), ("n2_idle", n2_idle),
                         ("n2_max", n2_max), ("epr", epr), ("spool_time", spool_time)]:
            f[key] = v.as_array(f"{name}.{key}", val, ())
        for key in ("thrust", "exhaust_speed", "spool_time"):
            v.require_positive(f"{name}.{key}", f[key])
        v.require_nonnegative(f"{name}.afterburner", f["afterburner"])
        for lo, hi in (("n1_idle", "n1_max"), ("n2_idle", "n2_max")):
            if v.is_concrete(f[lo]) and v.is_concrete(f[hi]) and not float(f[hi]) > float(f[lo]):
                raise v.InputError(f"{name}.{hi}: must exceed {lo} ({float(f[lo])!r}), got "
                                   f"{float(f[hi])!r}")
        if v.is_concrete(f["epr"]) and not float(f["epr"]) > 1.0:
            raise v.InputError(f"{name}.epr: must be > 1, got {float(f['epr'])!r}")
        self.position_b = v.as_array(f"{name}.position_b", position_b, (3,))
        axis = v.as_array(f"{name}.axis_b", axis_b, (3,))
        v.require_unit_vector(f"{name}.axis_b", axis)
        self.axis_b = axis
        for key, val in f.items():
            setattr(self, key, val)

    @staticmethod
    def stack(jets) -> Jet:
        """Stack jets into one whose leaves have a leading (n_jets,) axis."""
        return v.stack_modules(Jet, jets, "jets", "jet")


def stagnation_air(air: Air, v_axial) -> Air:
    """The air brought to rest isentropically from the axial speed (what YASim calls its
    "static" air): ``T_t = T + v^2 (gamma - 1) / (2 R gamma)``, ``rho_t = rho (T_t /
    T)^(1/(gamma - 1))``, ``p_t = rho_t R T_t`` with gamma = 1.4, R = 287.058.
    (docs/model.md, equation 4.20)

    **Arguments:** `air` (:class:`Air`, kg/m^3, Pa, K), `v_axial` m/s. **Returns:** an
    :class:`Air` of the total conditions. Finite for every speed (``T_t / T >= 1``).
    """
    T = air.temperature
    Tt = T + v_axial**2 * ((_GAMMA - 1.0) / (2.0 * YASIM_R_AIR * _GAMMA))
    rho_t = air.density * jnp.exp(jnp.log(Tt / T) / (_GAMMA - 1.0))
    return Air(rho_t, rho_t * YASIM_R_AIR * Tt, Tt)


def _reheat_factor(jet: Jet, reheat):
    k_ab = where(jet.afterburner > 0, jet.afterburner / jet.thrust, 1.0)
    return 1.0 + jnp.clip(reheat, 0.0, 1.0) * (k_ab - 1.0)


def _reverser(jet: Jet, reverse, F):
    return where(reverse != 0, -jet.reverse_eff * F, F)


def _demand(jet: Jet, throttle, v_axial, air: Air):
    """``(T_set, stagnation air)``: the thrust the throttle asks for at this speed."""
    total = stagnation_air(air, v_axial)
    vcorr = jnp.clip(1.0 - jnp.maximum(v_axial, 0.0) / jet.exhaust_speed, 0.0, 1.0)
    t_set = (jet.thrust * vcorr * (total.density / RHO_SEA_LEVEL)
             * jnp.clip(throttle, -1.0, 1.0))
    return t_set, total


def jet_thrust(jet: Jet, controls: JetControls, v_axial, air: Air):
    """The quasi-steady thrust of a jet (N, along :func:`jet_direction`; negative with the
    reverser deployed): N1 and N2 settled. (docs/model.md, equation 4.21)

    **Arguments:** `jet` (single or in the kernel layout); `controls`
    (:class:`JetControls`); `v_axial` m/s, the airspeed along the jet's (unrotated) axis,
    positive moving forward; `air` (:class:`Air`, ambient). Shapes broadcast.

    **Returns:** N, ``T_set (1 + reheat (k_ab - 1))``, times ``-reverse_eff`` reversed.
    """
    t_set, _ = _demand(jet, controls.throttle, v_axial, air)
    return _reverser(jet, controls.reverse, t_set * _reheat_factor(jet, controls.reheat))


def jet_direction(axis, rotate, vector):
    """The jet's thrust direction: its axis rotated about the body y axis by
    ``theta = clip(vector, 0, 1) rotate`` (YASim's vectoring; in FRD axes
    ``x' = cos(theta) x - sin(theta) z``, ``z' = sin(theta) x + cos(theta) z``).
    (docs/model.md, equation 4.21)

    **Arguments:** `axis`: 3 components (each any shape, e.g. the kernel's ``(n, *L)``);
    `rotate`: rad; `vector`: 0 .. 1. **Returns:** a 3-tuple of components.
    """
    theta = jnp.clip(vector, 0.0, 1.0) * rotate
    c, s = jnp.cos(theta), jnp.sin(theta)
    return (c * axis[0] - s * axis[2], jnp.broadcast_to(axis[1], jnp.shape(c * axis[1])),
            s * axis[0] + c * axis[2])


def jet_step(jet: Jet, state: JetState, controls: JetControls, v_axial, air: Air, dt):
    """YASim's time step of a jet: N2 and then N1 follow their targets by implicit Euler
    with the rate ``1.5 * 2.3 / spool_time``, and the thrust comes from the new N1.
    YASim's trim of a jet is this step with ``dt = 3600`` s from the current state.
    (docs/model.md, equation 4.22)

    **Arguments:** `jet`; `state` (:class:`JetState`, %; a new jet starts at
    :data:`JET_IDLE_STATE`); `controls`, `v_axial`, `air` as in :func:`jet_thrust`;
    `dt` s.

    **Returns:** ``(new_state, thrust)``: the :class:`JetState` after the step and the
    thrust (N) along :func:`jet_direction` (what YASim reports for the step).
    """
    t_set, total = _demand(jet, controls.throttle, v_axial, air)
    b0 = jet.epr - 1.0
    corr = (YASIM_P0 / air.pressure) * (air.temperature / total.temperature)
    beta = b0 * (t_set / jet.thrust) * corr
    k = dt * (1.5 * 2.3 / jet.spool_time)
    n2_target = jet.n2_idle + beta / b0 * (jet.n2_max - jet.n2_idle)
    n2 = (state.n2 + k * n2_target) / (1.0 + k)
    beta2 = b0 * (n2 - jet.n2_idle) / (jet.n2_max - jet.n2_idle)
    n1_target = jet.n1_idle + beta2 / b0 * (jet.n1_max - jet.n1_idle)
    n1 = (state.n1 + k * n1_target) / (1.0 + k)
    beta1 = b0 * (n1 - jet.n1_idle) / (jet.n1_max - jet.n1_idle)
    F = jet.thrust * beta1 / (b0 * corr) * _reheat_factor(jet, controls.reheat)
    return JetState(n1, n2), _reverser(jet, controls.reverse, F)
