"""Flight data: recorded (or synthetic) time histories of states and controls.

A :class:`FlightData` holds one flight as arrays with a leading time axis, in flightjax's
frames and SI units (world NED, body FRD, ``q_wb`` body -> world; docs/model.md, section 1). Every
channel except the time ``t`` may be missing (``None``); which channels are present is part
of the pytree's static structure, so a flight can be passed through ``jit`` and ``vmap``.
The file formats are in :mod:`flightjax.data_io` and ``docs/data-format.md``.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics import rotations as rot
from .._physics.controls import Controls
from .._physics.state import State
from .._validation import InputError
from .flight_schema import (
    CHANNELS,
    CONTROL_CHANNELS,
    RANGES,
    Metadata,
    as_float_array,
    channel_problem,
)

__all__ = ["FlightData", "Metadata", "CHANNELS", "CONTROL_CHANNELS"]


class FlightData(eqx.Module):
    """One flight: time histories of measured states, controls and sensors.

    Fields (``n`` samples; every field but `t` may be None, meaning "not recorded"):

    - `t`: ``(n,)`` s, strictly increasing (need not be uniform).
    - `p_w`: ``(n, 3)`` m, CG position, world NED. `v_w`: ``(n, 3)`` m/s, CG velocity, world.
    - `q_wb`: ``(n, 4)`` unit quaternion (scalar first), body -> world.
    - `omega_b`: ``(n, 3)`` rad/s, body rates (FRD: p, q, r).
    - `prop_omega`: ``(n, n_propellers)`` rad/s, propeller speeds.
    - `throttle` (0..1), `elevator`, `aileron`, `rudder` (-1..1, pilot signs: positive =
      nose up / roll right / yaw right), `flaps` (0..1): ``(n,)`` normalised controls; the
      value at ``t[k]`` is held over the step from ``t[k]`` to ``t[k + 1]``.
    - `accel_b`: ``(n, 3)`` m/s^2, specific force in body axes (what an accelerometer at the
      CG measures): ``(F_aero + F_thrust) / M``, i.e. acceleration minus gravity.
    - `airspeed` (m/s, true), `alpha`, `beta` (rad): ``(n,)`` measured air data;
      ``alpha = atan2(w, u)``, ``beta = asin(v / |V|)`` of the body air velocity ``(u, v, w)``.
    - `metadata`: a :class:`Metadata` (static), e.g. aircraft name, source, true values.

    Concrete arrays are stored as float64 numpy arrays and validated: shapes, finite values,
    control ranges, unit quaternions (to 1e-6); errors are :class:`flightjax.InputError`
    naming the field and sample, e.g. ``q_wb[3]: must be a unit quaternion, got norm 1.1``.
    """

    t: np.ndarray = eqx.field(converter=as_float_array)
    p_w: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    v_w: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    q_wb: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    omega_b: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    prop_omega: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    throttle: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    elevator: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    aileron: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    rudder: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    flaps: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    accel_b: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    airspeed: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    alpha: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    beta: np.ndarray | None = eqx.field(converter=as_float_array, default=None)
    metadata: Metadata = eqx.field(static=True, converter=Metadata, default=())

    def __check_init__(self):
        if jnp.ndim(self.t) != 1 or jnp.shape(self.t)[0] < 1:
            raise InputError(f"t: expected shape (n,) with n >= 1, got {jnp.shape(self.t)}")
        n = jnp.shape(self.t)[0]
        arrays = {"t": self.t, **{c: getattr(self, c) for c in self.channels}}
        for name, a in arrays.items():
            comps = CHANNELS.get(name, (None,))[0]
            if name == "prop_omega":
                ok = jnp.ndim(a) == 2 and a.shape[0] == n and a.shape[1] >= 1
                want = "(n, n_propellers) with n_propellers >= 1"
            else:
                shape = (n,) if comps is None else (n, len(comps))
                ok, want = jnp.shape(a) == shape, str(shape)
            if not ok:
                raise InputError(f"{name}: expected shape {want} with n = len(t) = {n}, "
                                 f"got {tuple(jnp.shape(a))}")
            if isinstance(a, np.ndarray):
                problem = channel_problem(name, a)
                if problem is not None:
                    i, c, msg = problem
                    raise InputError(f"{name}[{i}{'' if c is None else f', {c}'}]: {msg}")

    # --- structure -------------------------------------------------------------------

    @property
    def channels(self) -> tuple[str, ...]:
        """Names of the channels present (static), in file order; `t` is always present."""
        return tuple(c for c in CHANNELS if getattr(self, c) is not None)

    @property
    def n_samples(self) -> int:
        """Number of samples ``n``."""
        return int(jnp.shape(self.t)[0])

    def __len__(self) -> int:
        return self.n_samples

    @property
    def n_propellers(self) -> int:
        """Number of recorded propeller speeds (0 without `prop_omega`)."""
        return 0 if self.prop_omega is None else int(jnp.shape(self.prop_omega)[1])

    def arrays(self) -> dict:
        """``{"t": t, channel: values}`` for the channels present."""
        return {"t": self.t, **{c: getattr(self, c) for c in self.channels}}

    def replace(self, **changes) -> FlightData:
        """A validated copy with some fields changed (``None`` drops a channel)."""
        fields = {**self.arrays(), "metadata": self.metadata, **changes}
        return FlightData(**fields)

    def __getitem__(self, index: slice) -> FlightData:
        """Samples ``index`` (a slice with a positive step) as a new flight."""
        if not isinstance(index, slice) or (index.step is not None and index.step < 1):
            raise InputError(f"index: must be a slice with a positive step, got {index!r}")
        return self.replace(**{k: v[index] for k, v in self.arrays().items()})

    def crop(self, t_start=None, t_end=None) -> FlightData:
        """The samples with ``t_start <= t <= t_end`` (s; None: no bound)."""
        t = np.asarray(self.t)
        keep = np.ones(t.shape, bool)
        if t_start is not None:
            keep &= t >= t_start
        if t_end is not None:
            keep &= t <= t_end
        if not keep.any():
            raise InputError(f"crop: no samples in [{t_start}, {t_end}] s; the flight spans "
                             f"[{float(t[0])!r}, {float(t[-1])!r}] s")
        return self.replace(**{k: v[keep] for k, v in self.arrays().items()})

    def _require(self, *names, what: str):
        missing = [c for c in names if getattr(self, c) is None]
        if missing:
            raise InputError(f"{what}: needs channel(s) {', '.join(missing)}, which this flight "
                             f"lacks (present: {', '.join(self.channels) or 'none'})")

    # --- to the simulator ------------------------------------------------------------

    def initial_state(self, prop_omega=None, prop_pitch=None) -> State:
        """The :class:`flightjax.State` at ``t[0]``.

        **Arguments:**

        - `prop_omega`: ``(n_propellers,)`` rad/s; default the recorded ``prop_omega[0]``
          (or no propellers when none is recorded).
        - `prop_pitch`: ``(n_propellers,)`` pitch states; default zeros.

        **Returns:** a validated :class:`flightjax.State` (needs `p_w`, `v_w`, `q_wb`,
        `omega_b`; works on traced data inside ``jit``).
        """
        self._require("p_w", "v_w", "q_wb", "omega_b", what="initial_state")
        self.require_sea_level_origin()
        if prop_omega is None:
            prop_omega = () if self.prop_omega is None else self.prop_omega[0]
        return State.create(p_w=self.p_w[0], v_w=self.v_w[0], q_wb=self.q_wb[0],
                            omega_b=self.omega_b[0], prop_omega=prop_omega,
                            prop_pitch=prop_pitch)

    def require_sea_level_origin(self, where: str = "") -> None:
        """Raise :class:`flightjax.InputError` if the metadata puts `p_w`'s origin away
        from sea level (``origin_altitude_m`` != 0): a simulation from these states would
        fly at ``-p_w[2]``, in the wrong air (docs/data-format.md)."""
        origin = self.metadata.get("origin_altitude_m", 0.0)
        if origin != 0:
            raise InputError(f"{where}metadata['origin_altitude_m']: p_w's origin is "
                             f"{origin!r} m above sea level, but flightjax's atmosphere "
                             "reads the altitude as -p_w[2]; shift p_w[:, 2] by "
                             "-origin_altitude_m and drop the key (docs/data-format.md)")

    def controls(self, n_steps: int | None = None, **defaults) -> Controls:
        """The recorded controls as a :class:`flightjax.Controls` time series for
        ``flightjax.simulate(aircraft, data.initial_state(), dt, n_steps, controls=...)``.

        **Arguments:**

        - `n_steps`: number of steps; default ``n - 1`` (the steps between samples, so the
          rollout's ``n_steps + 1`` states line up with the ``n`` samples).
        - `defaults`: values for channels that were not recorded, e.g. ``throttle=0.7``
          (also `prop_speed_target`, `prop_feather`); otherwise :class:`Controls`'s defaults.

        **Returns:** a :class:`flightjax.Controls` whose recorded fields have shape
        ``(n_steps,)``: sample ``k`` drives step ``k`` (sample-and-hold).
        """
        n_steps = self.n_samples - 1 if n_steps is None else n_steps
        if not isinstance(n_steps, int) or not 1 <= n_steps <= self.n_samples:
            raise InputError(f"n_steps: must be an integer in [1, {self.n_samples}], "
                             f"got {n_steps!r}")
        unknown = set(defaults) - set(CONTROL_CHANNELS) - {"prop_speed_target", "prop_feather"}
        if unknown:
            raise InputError(f"controls: unknown default(s) {sorted(unknown)}")
        fields = dict(defaults)
        for c in CONTROL_CHANNELS:
            if getattr(self, c) is not None:
                fields[c] = getattr(self, c)[:n_steps]
        return Controls(**fields)

    # --- derived quantities ----------------------------------------------------------

    def euler(self):
        """``(n, 3)`` rad: roll, pitch, yaw of `q_wb` (z-y-x)."""
        self._require("q_wb", what="euler")
        return _euler(jnp.asarray(self.q_wb))

    def body_air_velocity(self, wind_w=None):
        """``(n, 3)`` m/s: ``(u, v, w)``, the CG velocity relative to the air in body axes,
        ``R(q_wb)^T (v_w - wind_w)``.

        **Arguments:** `wind_w`: ``(3,)`` or ``(n, 3)`` m/s world wind; default still air.
        """
        self._require("v_w", "q_wb", what="body_air_velocity")
        v_rel_w = jnp.asarray(self.v_w) - (0.0 if wind_w is None else jnp.asarray(wind_w))
        return _to_body(jnp.asarray(self.q_wb), v_rel_w)

    def air_data(self, wind_w=None):
        """Airspeed (m/s), alpha and beta (rad), each ``(n,)``, derived from `v_w` and `q_wb`
        (compare with the measured `airspeed`, `alpha`, `beta`).

        **Arguments:** `wind_w`: ``(3,)`` or ``(n, 3)`` m/s world wind; default still air.

        **Returns:** ``(airspeed, alpha, beta)``.
        """
        return _air_data(self.body_air_velocity(wind_w))

    def altitude(self):
        """``(n,)`` m: ``metadata["origin_altitude_m"]`` (0 if absent) minus ``p_w[:, 2]``."""
        self._require("p_w", what="altitude")
        return float(self.metadata.get("origin_altitude_m", 0.0)) - jnp.asarray(self.p_w)[:, 2]

    # --- resampling ------------------------------------------------------------------

    def resample(self, dt, *, t_start=None, t_end=None, controls: str = "hold") -> FlightData:
        """This flight on the uniform grid ``t_start + k dt`` (``k = 0 .. floor((t_end -
        t_start) / dt)``, to within 1e-9 dt), by interpolation within the recorded span.

        Vectors and scalars are interpolated linearly; `q_wb` by slerp along the shorter
        arc (unit norm, exact at the recorded samples); controls by sample-and-hold (the
        latest sample at or before each grid time, matching how :meth:`controls` and
        :func:`flightjax.simulate` hold a control over a step) or, with
        ``controls="linear"``, linearly.

        **Arguments:**

        - `dt`: grid step, s (> 0).
        - `t_start`, `t_end`: grid span, s; default the recorded span (no extrapolation).
        - `controls`: ``"hold"`` (default) or ``"linear"``.

        **Returns:** a new :class:`FlightData` with the same channels and metadata.
        """
        if controls not in ("hold", "linear"):
            raise InputError(f"controls: must be 'hold' or 'linear', got {controls!r}")
        t = np.asarray(self.t)
        t_start = t[0] if t_start is None else float(t_start)
        t_end = t[-1] if t_end is None else float(t_end)
        if not (isinstance(dt, int | float | np.floating) and math.isfinite(dt) and dt > 0):
            raise InputError(f"dt: must be a finite number > 0, got {dt!r}")
        if not t[0] <= t_start <= t_end <= t[-1]:
            raise InputError(f"resample: the grid [{float(t_start)!r}, {float(t_end)!r}] s must "
                             f"lie within the recorded span [{float(t[0])!r}, {float(t[-1])!r}] s")
        t_new = t_start + dt * np.arange(int(math.floor((t_end - t_start) / dt + 1e-9)) + 1)
        t_new = np.minimum(t_new, t[-1])
        tol = max(1e-9 * dt, 64 * np.finfo(float).eps * float(np.max(np.abs(t))))
        i = np.clip(np.searchsorted(t, t_new, side="right") - 1, 0, max(len(t) - 2, 0))
        hold = np.searchsorted(t, t_new + tol, side="right") - 1
        if len(t) == 1:
            w = np.zeros_like(t_new)
            j = i
        else:
            j = i + 1
            w = np.clip((t_new - t[i]) / (t[j] - t[i]), 0.0, 1.0)
        out = {"t": t_new}
        for name in self.channels:
            a = np.asarray(getattr(self, name))
            if name == "q_wb":
                out[name] = _slerp(a[i], a[j], w)
            elif name in CONTROL_CHANNELS and controls == "hold":
                out[name] = a[hold]
            else:
                ww = w.reshape(w.shape + (1,) * (a.ndim - 1))
                out[name] = (1.0 - ww) * a[i] + ww * a[j]  # exact at both ends
        for name, (lo, hi) in RANGES.items():
            if name in out:
                out[name] = np.clip(out[name], lo, hi)
        return FlightData(**out, metadata=self.metadata)


@jax.jit
def _euler(q_wb):
    return jax.vmap(rot.quat_to_euler)(q_wb)


@jax.jit
def _to_body(q_wb, v_w):
    return jax.vmap(lambda q, v: rot.quat_to_matrix(q).T @ v)(q_wb, v_w)


@jax.jit
def _air_data(uvw):
    speed = jnp.linalg.norm(uvw, axis=-1)
    alpha = jnp.arctan2(uvw[:, 2], uvw[:, 0])
    beta = jnp.arcsin(jnp.clip(uvw[:, 1] / jnp.where(speed > 0, speed, 1.0), -1.0, 1.0))
    return speed, alpha, beta


def _slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Row-wise slerp of unit quaternions ``(m, 4)``, ``(m, 4)`` at fractions ``(m,)``."""
    d = np.sum(q0 * q1, axis=-1)
    q1_given = q1
    q1 = np.where(d[:, None] < 0, -q1, q1)
    d = np.abs(d)
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    small = theta < 1e-6
    s = np.sin(np.where(small, 1.0, theta))
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / s)
    b = np.where(small, w, np.sin(w * theta) / s)
    q = a[:, None] * q0 + b[:, None] * q1
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where((w == 1)[:, None], q1_given, q)
    return np.where((w == 0)[:, None], q0, q)
