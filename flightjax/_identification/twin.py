"""Synthetic twins: flights simulated from a known aircraft, with realistic sensor noise.

The standard test of an identification method: fly a manoeuvre with a known aircraft,
add noise from an explicit PRNG key, fit a perturbed aircraft to it, and compare.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._io.flight_data import FlightData
from .._physics.aircraft import Aircraft
from .._physics.atmosphere import G0
from .._physics.controls import Controls
from .._physics.derivative import state_derivative
from .._physics.rotations import quat_to_matrix
from .._physics.state import State
from .._rollout.simulate import simulate
from .manoeuvres import Manoeuvre

__all__ = ["SENSOR_NOISE", "synthetic_flight"]

#: Sensor noise (1 sigma) of a GPS-aided inertial system, per channel (accel_b: the
#: accelerometer's specific force, m/s^2).
SENSOR_NOISE = {"p_w": 0.5, "v_w": 0.05, "q_wb": 0.001, "omega_b": 0.002,
                "prop_omega": 0.5, "accel_b": 0.02}


@jax.jit
def _specific_forces(aircraft: Aircraft, traj: State, ctrl: Controls) -> jax.Array:
    """``(n, 3)`` m/s^2: the body-axis specific force (what an accelerometer at the CG reads)
    along a trajectory ``(n,)`` with its controls ``(n,)``; one compiled program per
    aircraft structure and length."""
    mp = aircraft.mass_properties()

    def specific_force(state, c):
        d = state_derivative(aircraft, mp, state, c, jnp.zeros(3, state.v_w.dtype))
        R = quat_to_matrix(state.q_wb)
        return R.T @ (d.v_w - jnp.array([0.0, 0.0, G0], state.v_w.dtype))

    return jax.vmap(specific_force)(traj, ctrl)


def synthetic_flight(aircraft: Aircraft, state0: State, trim_controls: Controls,
                     manoeuvre: Manoeuvre | None, seconds: float, dt: float, *,
                     noise: dict | None = None, key=None, metadata: dict | None = None
                     ) -> FlightData:
    """Fly `manoeuvre` (offsets on `trim_controls`) for `seconds` with step `dt` and record
    every `dt`, with Gaussian sensor noise (``noise``: sigma per channel, default
    :data:`SENSOR_NOISE`; ``{}`` for none) drawn from the PRNG `key`.

    **Returns:** a :class:`FlightData` with ``n = round(seconds / dt) + 1`` samples; the
    recorded controls are the commanded ones (noise-free).
    """
    n = int(round(seconds / dt))
    trim = {k: float(getattr(trim_controls, k)) for k in
            ("throttle", "elevator", "aileron", "rudder", "flaps")}
    if manoeuvre is None:
        manoeuvre = Manoeuvre(())
    sched = manoeuvre.apply(trim, dt, n + 1)
    ctrl = Controls(**{k: jnp.asarray(v[:n]) for k, v in sched.items()},
                    prop_speed_target=trim_controls.prop_speed_target,
                    prop_feather=trim_controls.prop_feather)
    traj = simulate(aircraft, state0, dt, n, controls=ctrl)
    ctrl_k = jax.tree.map(lambda x: jnp.concatenate([jnp.broadcast_to(x, (n,)), x[-1:]
                                                     if jnp.ndim(x) else x[None]]), ctrl)
    accel_b = _specific_forces(aircraft, traj, ctrl_k)
    noise = dict(SENSOR_NOISE if noise is None else noise)
    key = jax.random.PRNGKey(0) if key is None else key
    rec = {}
    for i, name in enumerate(("p_w", "v_w", "q_wb", "omega_b", "prop_omega", "accel_b")):
        x = np.asarray(accel_b if name == "accel_b" else getattr(traj, name), dtype=float)
        sigma = noise.get(name, 0.0)
        if sigma and x.size:
            x = x + sigma * np.asarray(jax.random.normal(jax.random.fold_in(key, i), x.shape))
        if name == "q_wb":
            x = x / np.linalg.norm(x, axis=1, keepdims=True)
        rec[name] = x
    return FlightData(t=np.arange(n + 1) * dt, **{k: v for k, v in rec.items()
                                                  if not (k == "prop_omega" and v.shape[1] == 0)},
                      **{k: np.asarray(v) for k, v in sched.items()},
                      metadata={"source": "flightjax.twin.synthetic_flight",
                                **(metadata or {})})
