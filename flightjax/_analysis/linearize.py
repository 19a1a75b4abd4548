"""Linearisation about a flight condition, and the aircraft's modes.

:func:`linearize` returns ``A = df/dx`` and ``B = df/du`` (``jax.jacfwd``) of the equations
of motion written in the variables a flight-dynamics engineer uses (body velocities,
rates, Euler angles, ...): the state is mapped to :class:`State`, its derivative computed,
and mapped back with the exact Jacobian of the inverse map, so any choice of variables
below is consistent.

:func:`modes` finds the classical modes: phugoid and short period from the longitudinal
variables (u, w, q, theta), and Dutch roll, roll subsidence and spiral from the lateral
ones (v, p, r, phi), with periods and damping ratios.
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._physics.controls import Controls
from .._physics.derivative import state_derivative
from .._physics.rotations import quat_from_euler, quat_to_euler, quat_to_matrix
from .._physics.state import State
from .._validation import InputError

__all__ = ["STATE_VARIABLES", "INPUT_VARIABLES", "Linearization", "Mode", "Modes",
           "linearize", "modes"]

#: Variables that :func:`linearize` can use, with their units.
STATE_VARIABLES = {
    "u": "m/s", "v": "m/s", "w": "m/s",  # body-axis velocity
    "p": "rad/s", "q": "rad/s", "r": "rad/s",  # body rates
    "phi": "rad", "theta": "rad", "psi": "rad",  # roll, pitch, yaw
    "north": "m", "east": "m", "h": "m",  # position (h = altitude = -down)
}
INPUT_VARIABLES = ("throttle", "elevator", "aileron", "rudder", "flaps")
DEFAULT_STATES = ("u", "v", "w", "p", "q", "r", "phi", "theta", "psi", "h")


class Linearization(eqx.Module):
    """``dx/dt = A x + B u`` about a point.

    - `A`: ``(n_x, n_x)``; `B`: ``(n_x, n_u)``.
    - `states`, `inputs`: the variable names of the rows/columns of `A` and `B` (state
      variables, then ``prop_omega[i]`` per propeller when included).
    """

    A: np.ndarray
    B: np.ndarray
    states: tuple[str, ...] = eqx.field(static=True)
    inputs: tuple[str, ...] = eqx.field(static=True)


class Mode(eqx.Module):
    """One mode: `name`; `eigenvalue` (1/s, complex); `period` (s, inf if
    non-oscillatory); `damping` ratio (for a real mode +1 if it decays, -1 if it grows);
    `time_constant` (s, for real modes ``-1/eigenvalue``, else inf)."""

    name: str = eqx.field(static=True)
    eigenvalue: complex
    period: float
    damping: float
    time_constant: float


class Modes(eqx.Module):
    """The classical modes found by :func:`modes` (None where a mode was not found).

    - `phugoid`, `short_period`: longitudinal; `dutch_roll`, `roll_subsidence`, `spiral`:
      lateral-directional. Each a :class:`Mode`.

    Also reads like a mapping of the modes found (``modes["phugoid"]``, ``"spiral" in
    modes``, ``modes.items()``), as the previous release's dict did.
    """

    phugoid: Mode | None = None
    short_period: Mode | None = None
    dutch_roll: Mode | None = None
    roll_subsidence: Mode | None = None
    spiral: Mode | None = None

    def items(self):
        """``(name, Mode)`` of the modes found, in the order of the fields."""
        return [(k, v) for k in _MODE_NAMES if (v := getattr(self, k)) is not None]

    def keys(self):
        """The names of the modes found."""
        return [k for k, _ in self.items()]

    def values(self):
        """The :class:`Mode` s found."""
        return [v for _, v in self.items()]

    def __getitem__(self, name: str) -> Mode:
        mode = getattr(self, name, None) if name in _MODE_NAMES else None
        if mode is None:
            raise KeyError(name)
        return mode

    def __contains__(self, name) -> bool:
        return name in _MODE_NAMES and getattr(self, name) is not None

    def __iter__(self):
        return iter(self.keys())

    def __len__(self) -> int:
        return len(self.items())


_MODE_NAMES = ("phugoid", "short_period", "dutch_roll", "roll_subsidence", "spiral")


def _to_vars(state: State):
    R = quat_to_matrix(state.q_wb)
    v_b = R.T @ state.v_w
    e = quat_to_euler(state.q_wb)
    p = state.p_w
    return {"u": v_b[0], "v": v_b[1], "w": v_b[2], "p": state.omega_b[0],
            "q": state.omega_b[1], "r": state.omega_b[2], "phi": e[0], "theta": e[1],
            "psi": e[2], "north": p[0], "east": p[1], "h": -p[2],
            "prop_omega": state.prop_omega}


def _from_vars(d: dict, ref: State) -> State:
    q = quat_from_euler(d["phi"], d["theta"], d["psi"])
    v_b = jnp.stack([d["u"], d["v"], d["w"]])
    return State(p_w=jnp.stack([d["north"], d["east"], -d["h"]]),
                 v_w=quat_to_matrix(q) @ v_b, q_wb=q,
                 omega_b=jnp.stack([d["p"], d["q"], d["r"]]),
                 prop_omega=d["prop_omega"], prop_pitch=ref.prop_pitch)


@functools.partial(jax.jit, static_argnums=(4, 5, 6))
@eqx.debug.assert_max_traces(max_traces=None)  # counts traces: eqx.debug.get_num_traces
def _jacobians(aircraft, state, controls, wind, states, inputs, n_p):
    """``(A, B)``: forward-mode Jacobians of the chosen variables' rates with respect to
    the variables and the inputs at the point; one compiled program per aircraft
    structure and choice of variables (the aircraft, the point and the wind are
    arguments, so a sweep over trims or coefficients does not recompile)."""
    mp = aircraft.mass_properties()
    base = _to_vars(state)

    def pack(d):
        x = [d[s] for s in states]
        return jnp.concatenate([jnp.stack(x), d["prop_omega"][:n_p]])

    def unpack(x):
        d = dict(base)
        for i, s in enumerate(states):
            d[s] = x[i]
        if n_p:
            d["prop_omega"] = base["prop_omega"].at[:n_p].set(x[len(states):])
        return d

    def f(x, u):
        c = controls
        c = Controls(**{**{k: getattr(c, k) for k in c.__dataclass_fields__},
                        **{name: u[i] for i, name in enumerate(inputs)}})
        s = _from_vars(unpack(x), state)
        ds = state_derivative(aircraft, mp, s, c, wind)
        _, dvars = jax.jvp(lambda s: pack(_to_vars(s)), (s,), (ds,))
        return dvars

    x0 = pack(base)
    u0 = jnp.stack([jnp.asarray(getattr(controls, name), x0.dtype) for name in inputs])
    return jax.jacfwd(f, argnums=(0, 1))(x0, u0)


def linearize(aircraft: Aircraft, state: State, controls: Controls,
              states=DEFAULT_STATES, inputs=("throttle", "elevator", "aileron", "rudder"),
              include_propellers: bool = True, wind_w=None) -> Linearization:
    """Jacobians of the equations of motion in the chosen variables.

    **Arguments:**

    - `aircraft`, `state`, `controls`: the point (typically a trim, :func:`flightjax.trim`).
    - `states`: names from :data:`STATE_VARIABLES`, in the order wanted.
    - `inputs`: names from :data:`INPUT_VARIABLES`.
    - `include_propellers`: append each propeller's speed as a state.
    - `wind_w`: ``(3,)`` m/s constant wind (default still air).

    **Returns:** a :class:`Linearization` (numpy arrays). Variables not listed are held at
    their values in `state`.
    """
    bad = [s for s in states if s not in STATE_VARIABLES]
    if bad:
        raise InputError(f"states: unknown variable {bad[0]!r}; choose from "
                         f"{', '.join(STATE_VARIABLES)}")
    bad = [u for u in inputs if u not in INPUT_VARIABLES]
    if bad:
        raise InputError(f"inputs: unknown input {bad[0]!r}; choose from "
                         f"{', '.join(INPUT_VARIABLES)}")
    states = tuple(states)
    inputs = tuple(inputs)
    n_p = aircraft.n_propellers if include_propellers else 0
    wind = jnp.zeros(3) if wind_w is None else jnp.asarray(wind_w)
    A, B = _jacobians(aircraft, state, controls, wind, states, inputs, n_p)
    names = states + tuple(f"prop_omega[{i}]" for i in range(n_p))
    return Linearization(np.asarray(A), np.asarray(B), names, inputs)


def _mode(name, lam) -> Mode:
    lam = complex(lam)
    wn = abs(lam)
    if abs(lam.imag) > 1e-12:
        return Mode(name, lam, 2 * np.pi / abs(lam.imag), -lam.real / wn, np.inf)
    tc = -1.0 / lam.real if lam.real != 0 else np.inf
    return Mode(name, lam, np.inf, 1.0 if lam.real < 0 else -1.0, tc)


def modes(lin: Linearization) -> Modes:
    """Classical modes from a linearisation that contains u, w, q, theta (longitudinal)
    and/or v, p, r, phi (lateral).

    Longitudinal: the oscillatory pair of lowest frequency is the phugoid, of highest the
    short period (if the short period is overdamped, its faster real root is reported).
    Lateral: the oscillatory pair is the Dutch roll, the fastest real root the roll
    subsidence, the slowest the spiral (positive eigenvalue: divergent).

    **Returns:** :class:`Modes`.
    """
    idx = {s: i for i, s in enumerate(lin.states)}
    out: dict[str, Mode] = {}
    lon = [idx[s] for s in ("u", "w", "q", "theta") if s in idx]
    if len(lon) == 4:
        ev = np.linalg.eigvals(lin.A[np.ix_(lon, lon)])
        osc = sorted([e for e in ev if e.imag > 1e-9], key=abs)
        real = sorted([e for e in ev if abs(e.imag) <= 1e-9], key=abs)
        if len(osc) == 2:
            out["phugoid"], out["short_period"] = _mode("phugoid", osc[0]), _mode(
                "short_period", osc[1])
        elif len(osc) == 1:
            # one pair: decide by frequency (phugoid is slow, well below 1 rad/s)
            if abs(osc[0]) < 1.0:
                out["phugoid"] = _mode("phugoid", osc[0])
                if real:
                    out["short_period"] = _mode("short_period", real[-1])
            else:
                out["short_period"] = _mode("short_period", osc[0])
                if real:
                    out["phugoid"] = _mode("phugoid", real[0])
    lat = [idx[s] for s in ("v", "p", "r", "phi") if s in idx]
    if len(lat) == 4:
        ev = np.linalg.eigvals(lin.A[np.ix_(lat, lat)])
        osc = [e for e in ev if e.imag > 1e-9]
        real = sorted([e for e in ev if abs(e.imag) <= 1e-9], key=abs)
        if osc:
            out["dutch_roll"] = _mode("dutch_roll", osc[0])
        if len(real) >= 2:
            out["spiral"] = _mode("spiral", real[0])
            out["roll_subsidence"] = _mode("roll_subsidence", real[-1])
        elif len(real) == 1:
            out["roll_subsidence"] = _mode("roll_subsidence", real[0])
    return Modes(**out)
