"""Record reference flights with JSBSim, in flightjax's frames and SI units.

Needs the JSBSim Python package (``pip install flightjax[jsbsim]``), imported lazily.

Conversions (see ``docs/data-format.md``, section "JSBSim recordings"):

- World frame: the NED frame of the start point, fixed to the Earth (a tangent plane),
  with its origin at sea level under the start (flightjax's atmosphere reads the altitude
  as ``-p_w[2]``). `p_w` is JSBSim's ECEF position relative to the start, rotated into
  that frame (so it is independent of `v_w`), less the start's altitude above sea level
  (``position/h-sl-ft``) in the down axis; `v_w` is JSBSim's Earth-relative ECEF velocity
  in the same frame.
- `q_wb`: body (FRD) -> world, ``q(C_w<-e C_e<-n(t)) * quat_from_euler(phi, theta, psi)``:
  JSBSim's Euler angles are relative to the local (geodetic) NED frame under the aircraft,
  which turns away from the start frame by about ``distance / 6400 km``.
- `omega_b`: ``velocities/{p,q,r}-rad_sec`` (Earth-relative body rates).
- `prop_omega`: ``propulsion/engine[i]/propeller-rpm * 2 pi / 60``.
- `accel_b`: specific force at the CG, ``forces/fb{x,y,z}-total-lbs / inertia/mass-slugs``
  (JSBSim's total force excludes weight: aero + propulsion + gear), ft/s^2 -> m/s^2. (The
  ``a-pilot`` properties add rotational terms at the pilot's eye point; not used.)
- Air data: ``velocities/vt-fps``, ``aero/alpha-rad``, ``aero/beta-rad`` (no wind).
- Controls (flightjax pilot signs, found by experiment on the c172p): JSBSim's positive
  ``fcs/elevator-cmd-norm`` pitches the nose *down* and positive ``fcs/rudder-cmd-norm``
  yaws *left*, so both are negated; ``fcs/aileron-cmd-norm`` positive rolls right (kept).
  Recorded surfaces are ``sign * clip(cmd + trim_cmd, -1, 1)`` (JSBSim's trim summers);
  `throttle` is ``fcs/throttle-cmd-norm``; `flaps` is the surface ``fcs/flap-pos-norm``
  (after JSBSim's flap motor, which lags the command by seconds).

The Earth in JSBSim is round and rotating (WGS84, J2 gravity): over a recording that stays
within a few km this differs from flightjax's flat Earth by Coriolis terms (~0.01 m/s^2)
and gravity (the default latitude 45 deg makes the effective gravity, about 9.800 m/s^2,
closest to flightjax's 9.80665; the trimmed value is stored as ``gravity_mps2``).
"""

from __future__ import annotations

import atexit
import math
import os
import pathlib
import shutil
import tempfile
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .._identification.manoeuvres import Manoeuvre, pulse
from .._physics import rotations as rot
from .._validation import InputError
from .flight_data import FlightData

__all__ = ["record", "trim_point", "linearize", "record_phugoid", "steps_per_second",
           "JSBSimTrimError", "SIGNS"]

FT = 0.3048  # m per ft
SLUG = 14.59390294  # kg per slug
HP = 745.69987  # W per (mechanical) horsepower
LBF = 4.4482216152605  # N per pound-force
SLUG_FT2 = SLUG * FT * FT  # kg m^2 per slug ft^2
#: Sign from JSBSim's ``fcs/<channel>-cmd-norm`` to flightjax's pilot sign.
SIGNS = {"elevator": -1.0, "aileron": 1.0, "rudder": -1.0}
_TRIM_PROP = {"elevator": "pitch-trim", "aileron": "roll-trim", "rudder": "yaw-trim"}


class JSBSimTrimError(RuntimeError):
    """JSBSim's trim did not converge at the requested flight condition."""


def _jsbsim():
    try:
        import jsbsim
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("flightjax.jsbsim needs the JSBSim Python package: "
                          "pip install flightjax[jsbsim]") from e
    return jsbsim


_OUTPUT_DIR: list[str] = []


def _output_dir() -> str:
    """A private temporary folder (removed at exit) for the files that a model's own
    ``<output>`` directives open even when output is disabled (c172x: JSBout172B.csv)."""
    if not _OUTPUT_DIR:
        _OUTPUT_DIR.append(tempfile.mkdtemp(prefix="flightjax-jsbsim-"))
        atexit.register(shutil.rmtree, _OUTPUT_DIR[0], ignore_errors=True)
    return _OUTPUT_DIR[0]


def _new_fdm(aircraft: str | os.PathLike, dt: float):
    """A JSBSim instance of `aircraft`: a model name in JSBSim's own aircraft folder
    (``"c172p"``), or the path of a model file (``.xml``; its engines and propellers are
    looked up in JSBSim's engine folder)."""
    jsbsim = _jsbsim()
    os.environ.setdefault("JSBSIM_DEBUG", "0")  # no start-up banner
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.set_output_path(_output_dir())
    name = os.fspath(aircraft)
    if name.endswith(".xml"):
        path = pathlib.Path(name)
        if not path.is_file():
            raise InputError(f"aircraft: no JSBSim model file {name!r}")
        fdm.set_aircraft_path(str(path.resolve().parent))
        loaded = fdm.load_model(path.stem, False)
    else:
        loaded = fdm.load_model(name)
    if not loaded:
        raise InputError(f"aircraft: JSBSim has no model {name!r}")
    fdm.disable_output()  # after loading, so that the model's own <output>s are off too
    fdm.set_dt(dt)
    return fdm


def _trimmed_fdm(aircraft, airspeed_mps, altitude_m, dt, latitude_deg, longitude_deg,
                 heading_deg, flaps=0.0, climb_angle_deg=0.0):
    for name, v in (("airspeed_mps", airspeed_mps), ("altitude_m", altitude_m), ("dt", dt)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise InputError(f"{name}: must be a finite number > 0, got {v!r}")
    fdm = _new_fdm(aircraft, dt)
    fdm["ic/h-sl-ft"] = altitude_m / FT
    fdm["ic/vt-fps"] = airspeed_mps / FT
    fdm["ic/gamma-deg"] = climb_angle_deg
    fdm["ic/psi-true-deg"] = heading_deg
    fdm["ic/lat-geod-deg"] = latitude_deg
    fdm["ic/long-gc-deg"] = longitude_deg
    fdm["propulsion/set-running"] = -1  # every engine running (c172p: mixture 1 by default)
    fdm["fcs/flap-cmd-norm"] = flaps
    fdm.run_ic()
    try:
        fdm["simulation/do_simple_trim"] = 1  # full trim: throttle, pitch trim, aileron, rudder
    except _jsbsim().TrimFailureError as e:
        raise JSBSimTrimError(f"JSBSim could not trim {aircraft} at {airspeed_mps} m/s, "
                              f"{altitude_m} m: {e}") from None
    return fdm


def _engine_prop(fdm, name: str, i: int) -> str:
    return f"propulsion/engine[{i}]/{name}" if i else f"propulsion/engine/{name}"


def _n_engines(fdm) -> int:
    return int(fdm.get_propulsion().get_num_engines())


def _cmds(fdm) -> dict:
    """The JSBSim commands the trim left: cmd and trim-cmd per surface, throttle, flaps."""
    c = {ch: (fdm[f"fcs/{ch}-cmd-norm"], fdm[f"fcs/{_TRIM_PROP[ch]}-cmd-norm"])
         for ch in SIGNS}
    c["throttle"] = fdm["fcs/throttle-cmd-norm"]
    c["flaps"] = fdm["fcs/flap-cmd-norm"]
    return c


def _trim_values(cmds: dict) -> dict:
    """Trim in flightjax's normalised controls and signs."""
    out = {ch: SIGNS[ch] * float(np.clip(sum(cmds[ch]), -1, 1)) for ch in SIGNS}
    return {"throttle": float(cmds["throttle"]), "flaps": float(cmds["flaps"]), **out}


def trim_point(aircraft: str = "c172p", airspeed_mps: float = 55.0, altitude_m: float = 1000.0,
               *, latitude_deg: float = 45.0, heading_deg: float = 0.0,
               climb_angle_deg: float = 0.0) -> dict:
    """JSBSim's own trim of straight flight, level or at a steady climb angle.

    **Arguments:** `aircraft`: JSBSim model name, or the path of a model file (``.xml``);
    `airspeed_mps`: true airspeed, m/s; `altitude_m`: above sea level, m; `latitude_deg`,
    `heading_deg`: where and which way; `climb_angle_deg`: flight-path angle, deg (positive
    climbing; default level).

    **Returns:** ``{"alpha_rad", "theta_rad", "throttle", "elevator", "aileron", "rudder",
    "prop_omega_radps", "power_w", "thrust_n", "gravity_mps2", "mass_kg",
    "inertia_b_kgm2"}``: controls normalised with flightjax's pilot signs (positive elevator =
    nose up), propeller speed (rad/s), shaft power (W) and thrust (N) of engine 0, the
    effective gravity (specific force magnitude in the trim, m/s^2), and JSBSim's weight
    and balance at the trim: total mass (kg) and the inertia tensor about the CG,
    ``(3, 3)`` kg m^2 in body axes (FRD; the off-diagonal entries are the tensor's, minus
    JSBSim's products of inertia).

    **Raises:** :class:`JSBSimTrimError` if the trim fails.
    """
    if not (isinstance(climb_angle_deg, int | float) and abs(climb_angle_deg) < 90):
        raise InputError("climb_angle_deg: must be a number between -90 and 90, got "
                         f"{climb_angle_deg!r}")
    fdm = _trimmed_fdm(aircraft, airspeed_mps, altitude_m, 1 / 120, latitude_deg, 0.0,
                       heading_deg, climb_angle_deg=climb_angle_deg)
    out = {"alpha_rad": fdm["aero/alpha-rad"], "theta_rad": fdm["attitude/theta-rad"],
           **_trim_values(_cmds(fdm))}
    out.pop("flaps")
    out["prop_omega_radps"] = fdm[_engine_prop(fdm, "propeller-rpm", 0)] * math.pi / 30
    out["power_w"] = fdm[_engine_prop(fdm, "power-hp", 0)] * HP
    out["thrust_n"] = fdm[_engine_prop(fdm, "thrust-lbs", 0)] * LBF
    f = [fdm[f"forces/fb{a}-total-lbs"] for a in "xyz"]
    out["gravity_mps2"] = float(np.linalg.norm(f)) / fdm["inertia/mass-slugs"] * FT
    return out | _mass_properties(fdm)


def _mass_properties(fdm) -> dict:
    """JSBSim's total mass (kg) and inertia tensor about the CG (kg m^2, body axes).

    JSBSim's body axes are FRD like flightjax's. Its ``inertia/ixz-slugs_ft2`` is the
    product of inertia ``I_xz``; the tensor's entry is ``-I_xz`` (equation 2.2's
    convention). For the c172p it is 1 % of ``I_xx``.
    """
    i = {a: fdm[f"inertia/i{a}-slugs_ft2"] * SLUG_FT2 for a in ("xx", "yy", "zz", "xy",
                                                               "xz", "yz")}
    inertia = np.array([[i["xx"], -i["xy"], -i["xz"]], [-i["xy"], i["yy"], -i["yz"]],
                        [-i["xz"], -i["yz"], i["zz"]]])
    return {"mass_kg": fdm["inertia/mass-slugs"] * SLUG, "inertia_b_kgm2": inertia}


#: JSBSim's linearisation variables -> (flightjax name, SI factor); JSBSim's ``Rpm0``,
#: ``Latitude`` and ``Longitude`` are left out (see :func:`linearize`).
_LIN_STATES = {"Vt": FT, "Alpha": 1.0, "Beta": 1.0, "P": 1.0, "Q": 1.0, "R": 1.0,
               "Phi": 1.0, "Theta": 1.0, "Psi": 1.0, "Alt": FT}
_LIN_INPUTS = {"throttle": ("ThtlCmd", 1.0), "elevator": ("DeCmd", SIGNS["elevator"]),
               "aileron": ("DaCmd", SIGNS["aileron"]), "rudder": ("DrCmd", SIGNS["rudder"])}
LINEAR_STATES = ("u", "v", "w", "p", "q", "r", "phi", "theta", "psi", "h")


def linearize(aircraft: str = "c172p", airspeed_mps: float = 55.0, altitude_m: float = 1000.0,
              *, latitude_deg: float = 45.0, heading_deg: float = 0.0):
    """JSBSim's own linearisation about its straight and level trim, in flightjax's
    variables, units and signs: a :class:`flightjax.Linearization` comparable with
    :func:`flightjax.linearize`'s at the same state.

    JSBSim's ``FGLinearization`` differentiates its equations of motion numerically in
    ``(Vt, alpha, beta, p, q, r, phi, theta, psi, altitude)`` (plus propeller speed,
    latitude and longitude); this maps them to body velocities with the exact Jacobian of
    ``u = V cos(alpha) cos(beta)``, ``v = V sin(beta)``, ``w = V sin(alpha) cos(beta)``
    (``A -> G A G^-1``, ``B -> G B``) and to SI units, and the inputs to flightjax's
    normalised controls and pilot signs (:data:`SIGNS`).

    The propeller speed is left out: perturbing JSBSim's ``Rpm0`` changes none of its
    forces (the propeller takes its speed from the engine model), so its column is zero;
    JSBSim's throttle column therefore holds the thrust's response at the trim's engine
    state, comparable with a flightjax linearisation whose propeller speed is eliminated
    quasi-statically. Position (latitude, longitude) is left out; altitude ``h`` is kept.

    **Arguments:** as for :func:`trim_point`.

    **Returns:** :class:`flightjax.Linearization` with ``states = ("u", "v", "w", "p", "q",
    "r", "phi", "theta", "psi", "h")`` (m/s, rad/s, rad, m) and ``inputs = ("throttle",
    "elevator", "aileron", "rudder")``.

    **Raises:** :class:`JSBSimTrimError` if the trim fails.
    """
    from .._analysis.linearize import Linearization

    fdm = _trimmed_fdm(aircraft, airspeed_mps, altitude_m, 1 / 120, latitude_deg, 0.0,
                       heading_deg)
    lin = _jsbsim().FGLinearization(fdm)
    A, B = np.array(lin.system_matrix), np.array(lin.input_matrix)
    xi = [list(lin.x_names).index(n) for n in _LIN_STATES]
    sx = np.array(list(_LIN_STATES.values()))
    ui = [list(lin.u_names).index(n) for n, _ in _LIN_INPUTS.values()]
    su = np.array([sign for _, sign in _LIN_INPUTS.values()])
    A = A[np.ix_(xi, xi)] * sx[:, None] / sx[None, :]
    B = B[np.ix_(xi, ui)] * sx[:, None] * su[None, :]
    x0 = np.array(lin.x0)
    V, alpha, beta = x0[xi[0]] * FT, x0[xi[1]], x0[xi[2]]
    ca, sa, cb, sb = math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta)
    G = np.eye(len(xi))  # d(u, v, w)/d(V, alpha, beta)
    G[:3, :3] = [[ca * cb, -V * sa * cb, -V * ca * sb], [sb, 0.0, V * cb],
                 [sa * cb, V * ca * cb, -V * sa * sb]]
    return Linearization(G @ A @ np.linalg.inv(G), G @ B, LINEAR_STATES,
                         tuple(_LIN_INPUTS))


def _x64():
    """A context with JAX's float64 mode on (``jax.enable_x64`` or its older home)."""
    if hasattr(jax, "enable_x64"):
        return jax.enable_x64(True)
    from jax.experimental import enable_x64  # pragma: no cover - jax < 0.7

    return enable_x64()


def _ned_of_ecef(lat: float, lon: float) -> np.ndarray:
    """``C_n<-e``: rows are north, east, down of the geodetic NED frame, in ECEF."""
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array([[-sl * co, -sl * so, cl], [-so, co, 0.0], [-cl * co, -cl * so, -sl]])


def _sample(fdm, n_props: int) -> dict:
    g = lambda *names: np.array([fdm[n] for n in names], dtype=np.float64)  # noqa: E731
    return {
        "r_e": g(*(f"position/ecef-{a}-ft" for a in "xyz")) * FT,
        "h_sl": fdm["position/h-sl-ft"] * FT,
        "v_e": g(*(f"velocities/ecef-{a}-fps" for a in "xyz")) * FT,
        "lat": fdm["position/lat-geod-rad"], "lon": fdm["position/long-gc-rad"],
        "euler": g("attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad"),
        "omega_b": g("velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec"),
        "prop_omega": g(*(_engine_prop(fdm, "propeller-rpm", i) for i in range(n_props)))
        * (math.pi / 30),
        "accel_b": g(*(f"forces/fb{a}-total-lbs" for a in "xyz"))
        / fdm["inertia/mass-slugs"] * FT,
        "air": g("velocities/vt-fps", "aero/alpha-rad", "aero/beta-rad") * [FT, 1.0, 1.0],
        "controls": _trim_values(_cmds(fdm)) | {"flaps": fdm["fcs/flap-pos-norm"]},
    }


@jax.jit
def _attitude(euler, c_w_n):
    """``q_wb = q(C_w<-n) * q_nb(phi, theta, psi)``, ``(n, 3)``, ``(n, 3, 3)`` -> ``(n, 4)``."""
    q_nb = jax.vmap(rot.quat_from_euler)(euler[:, 0], euler[:, 1], euler[:, 2])
    return jax.vmap(rot.quat_multiply)(jax.vmap(rot.matrix_to_quat)(c_w_n), q_nb)


_quat_products = jax.jit(jax.vmap(rot.quat_multiply))


def _to_flight(samples: list, dt: float, metadata: dict) -> FlightData:
    stack = lambda k: np.stack([s[k] for s in samples])  # noqa: E731
    lat, lon, euler = stack("lat"), stack("lon"), stack("euler")
    c_w_e = _ned_of_ecef(lat[0], lon[0])
    c_w_n = np.stack([c_w_e @ _ned_of_ecef(a, b).T for a, b in zip(lat, lon, strict=True)])
    with _x64():  # attitude to float64 precision whatever JAX's default dtype
        q_wb = np.array(_attitude(jnp.asarray(euler), jnp.asarray(c_w_n)), dtype=np.float64)
    q_wb /= np.linalg.norm(q_wb, axis=1, keepdims=True)
    # one sign along the record (w >= 0 at the start): psi wrapping at 2 pi flips q_nb
    flips = np.concatenate([[q_wb[0, 0] < 0], np.sum(q_wb[1:] * q_wb[:-1], axis=1) < 0])
    q_wb *= np.where(np.cumsum(flips) % 2, -1.0, 1.0)[:, None]
    air = stack("air")
    ctl = {c: np.array([s["controls"][c] for s in samples]) for c in samples[0]["controls"]}
    r_e = stack("r_e")
    # the world origin at sea level under the start: flightjax's atmosphere reads the
    # altitude as -p_w[2] (docs/model.md, equation 5.1)
    p_w = (r_e - r_e[0]) @ c_w_e.T - np.array([0.0, 0.0, samples[0]["h_sl"]])
    return FlightData(
        t=dt * np.arange(len(samples)), p_w=p_w,
        v_w=stack("v_e") @ c_w_e.T, q_wb=q_wb, omega_b=stack("omega_b"),
        prop_omega=stack("prop_omega") if samples[0]["prop_omega"].size else None,
        accel_b=stack("accel_b"), airspeed=air[:, 0], alpha=air[:, 1], beta=air[:, 2],
        metadata=metadata, **ctl)


def record(aircraft: str = "c172p", manoeuvre: Manoeuvre | None = None, seconds: float = 10.0,
           dt: float = 1 / 120, altitude_m: float = 1000.0, airspeed_mps: float = 55.0,
           seed: int | None = None, *, noise: dict | None = None, latitude_deg: float = 45.0,
           heading_deg: float = 0.0, flaps: float = 0.0,
           properties: Sequence[str] = ()) -> FlightData | tuple[FlightData, dict]:
    """Trim JSBSim in straight and level flight, fly a manoeuvre, and record it.

    **Arguments:**

    - `aircraft`: JSBSim model name (e.g. ``"c172p"``), or the path of a model file
      (``.xml``, e.g. a modified copy of one; its engines from JSBSim's engine folder).
    - `manoeuvre`: a :class:`flightjax.manoeuvres.Manoeuvre` (offsets on the trim, in
      flightjax's signs); default none (hands off).
    - `seconds`: recording length, s; `dt`: JSBSim's step, s.
    - `altitude_m`, `airspeed_mps`: trim point (above sea level; true airspeed).
    - `seed`, `noise`: optional Gaussian measurement noise, ``{channel: std}`` in the
      channel's SI unit (for `q_wb`: rad, applied as a small body rotation), drawn with
      ``numpy.random.default_rng(seed)``; controls and `t` are never noised.
    - `latitude_deg`, `heading_deg`: start point and heading; `flaps`: 0..1 during trim.
    - `properties`: names of JSBSim properties to record too, each sample read with the
      flight's (e.g. ``"propulsion/engine/thrust-lbs"``; in JSBSim's units, never noised).

    **Returns:** a :class:`flightjax.FlightData` with ``n = round(seconds / dt) + 1``
    samples at ``t = k dt`` (fewer if the manoeuvre's stop condition fired), every channel
    recorded; sample ``k``'s controls drive the step from ``t_k`` to ``t_{k+1}``. Metadata:
    aircraft, source, trim values (``trim_alpha_rad``, ``trim_theta_rad``, ``trim_throttle``,
    ``trim_elevator``, ...), ``altitude_m``, ``gravity_mps2``, the manoeuvre (JSON).
    With `properties`: ``(flight, values)``, ``values[name]`` an ``(n,)`` float64 array.
    """
    manoeuvre = Manoeuvre() if manoeuvre is None else manoeuvre
    if not isinstance(manoeuvre, Manoeuvre):
        raise InputError(f"manoeuvre: must be a Manoeuvre, got {type(manoeuvre).__name__}")
    if not (isinstance(seconds, int | float) and math.isfinite(seconds) and seconds > 0):
        raise InputError(f"seconds: must be a finite number > 0, got {seconds!r}")
    properties = [properties] if isinstance(properties, str) else list(properties)
    fdm = _trimmed_fdm(aircraft, airspeed_mps, altitude_m, dt, latitude_deg, 0.0,
                       heading_deg, flaps)
    for name in properties:
        try:
            known = isinstance(name, str) and math.isfinite(float(fdm[name]))
        except KeyError:
            known = False
        if not known:
            raise InputError(f"properties: {name!r} is not a property of JSBSim's "
                             f"{os.fspath(aircraft)!r}")
    values = {name: [] for name in properties}
    trim_cmds = _cmds(fdm)
    trim = _trim_values(trim_cmds)
    n = int(round(seconds / dt)) + 1
    offsets = manoeuvre.schedule(dt, n)
    n_props = _n_engines(fdm)
    try:
        [fdm[_engine_prop(fdm, "propeller-rpm", i)] for i in range(n_props)]
    except KeyError:  # engines without propellers
        n_props = 0
    samples, stopped = [], None
    for k in range(n):
        for ch, sign in SIGNS.items():
            fdm[f"fcs/{ch}-cmd-norm"] = trim_cmds[ch][0] + sign * offsets[ch][k]
        fdm["fcs/throttle-cmd-norm"] = float(np.clip(trim_cmds["throttle"]
                                                     + offsets["throttle"][k], 0.0, 1.0))
        fdm["fcs/flap-cmd-norm"] = float(np.clip(trim_cmds["flaps"] + offsets["flaps"][k], 0, 1))
        for i in range(1, n_props):
            fdm[f"fcs/throttle-cmd-norm[{i}]"] = fdm["fcs/throttle-cmd-norm"]
        if k == 0:  # recompute the forces at t = 0 with the new commands, without moving
            fdm.suspend_integration()
            fdm.run()
            fdm.resume_integration()
        elif not fdm.run():
            raise RuntimeError(f"JSBSim stopped at t = {fdm['simulation/sim-time-sec']} s")
        samples.append(_sample(fdm, n_props))
        for name in properties:
            values[name].append(fdm[name])
        alpha = samples[-1]["air"][1]
        if manoeuvre.stop_alpha_rad is not None and alpha > manoeuvre.stop_alpha_rad:
            stopped = k * dt
            break
    metadata = {
        "aircraft": os.fspath(aircraft), "source": f"JSBSim {_jsbsim().__version__}", "dt": dt,
        "airspeed_mps": airspeed_mps, "altitude_m": altitude_m,
        "latitude_deg": latitude_deg, "heading_deg": heading_deg,
        "trim_alpha_rad": samples[0]["air"][1], "trim_theta_rad": samples[0]["euler"][1],
        **{f"trim_{c}": v for c, v in trim.items()},
        "gravity_mps2": float(np.linalg.norm(samples[0]["accel_b"])),
        "manoeuvre": manoeuvre.to_json(),
    }
    if stopped is not None:
        metadata["stopped_at_s"] = stopped
    data = _to_flight(samples, dt, metadata)
    data = data if not noise else _add_noise(data, noise, seed)
    if not properties:
        return data
    return data, {name: np.asarray(v, dtype=np.float64) for name, v in values.items()}


def _add_noise(data: FlightData, noise: dict, seed) -> FlightData:
    rng = np.random.default_rng(seed)
    changes = {}
    for ch, std in noise.items():
        if ch not in data.channels or ch in ("throttle", "elevator", "aileron", "rudder",
                                             "flaps"):
            raise InputError(f"noise: {ch!r} is not a noisy measured channel of this record")
        if not (isinstance(std, int | float) and math.isfinite(std) and std >= 0):
            raise InputError(f"noise[{ch!r}]: must be a finite number >= 0, got {std!r}")
        a = np.asarray(getattr(data, ch))
        if ch == "q_wb":
            half = 0.5 * std * rng.standard_normal((a.shape[0], 3))
            dq = np.concatenate([np.ones((a.shape[0], 1)), half], axis=1)
            dq /= np.linalg.norm(dq, axis=1, keepdims=True)
            with _x64():
                a = np.array(_quat_products(jnp.asarray(a), jnp.asarray(dq)), dtype=np.float64)
            changes[ch] = a / np.linalg.norm(a, axis=1, keepdims=True)
        else:
            changes[ch] = a + std * rng.standard_normal(a.shape)
    return data.replace(**changes)


def record_phugoid(aircraft: str = "c172p", airspeed_mps: float = 55.0,
                   altitude_m: float = 1000.0, *, seconds: float = 150.0,
                   amplitude: float = 0.1, duration: float = 1.0, dt: float = 1 / 120,
                   channel: str = "airspeed") -> tuple[FlightData, dict]:
    """Excite and measure JSBSim's phugoid: trim, a nose-up elevator pulse of `amplitude`
    (normalised) for `duration` s at t = 1 s, hands off for `seconds` s, then
    :func:`flightjax.oscillation.phugoid_fit` on `channel` from 10 s after the pulse.

    **Returns:** ``(data, fit)``: the recording and the fit (``fit["period_s"]``: damped
    period, s; ``fit["damping_ratio"]``).
    """
    from .._analysis.oscillation import phugoid_fit

    data = record(aircraft, pulse("elevator", amplitude, 1.0, duration), seconds, dt,
                  altitude_m, airspeed_mps)
    return data, phugoid_fit(data, channel, t_start=1.0 + duration + 10.0)


def steps_per_second(aircraft: str = "c172x", n_steps: int = 5000, n_instances: int = 1,
                     dt: float = 1 / 120, altitude_m: float = 1000.0,
                     airspeed_mps: float = 55.0) -> dict:
    """Time JSBSim's ``fdm.run()`` (output off) in cruise, one instance and round-robin.

    Each instance starts from JSBSim's initial condition at the given point with the
    engines running (no trim; timing does not need it), takes 100 warm-up steps, and is
    then stepped `n_steps` times: alone, then all `n_instances` in turn (one step each per
    round), as a Python loop would drive a batch of JSBSim aircraft.

    **Returns:** ``{"single_steps_per_s", "round_robin_steps_per_s" (total steps over all
    instances per second), "n_instances", "n_steps", "dt", "aircraft", "jsbsim_version"}``.
    """
    if not isinstance(n_steps, int) or n_steps < 1:
        raise InputError(f"n_steps: must be a positive integer, got {n_steps!r}")
    if not isinstance(n_instances, int) or n_instances < 1:
        raise InputError(f"n_instances: must be a positive integer, got {n_instances!r}")
    fdms = []
    for _ in range(n_instances):
        fdm = _new_fdm(aircraft, dt)
        fdm["ic/h-sl-ft"] = altitude_m / FT
        fdm["ic/vt-fps"] = airspeed_mps / FT
        fdm["propulsion/set-running"] = -1
        fdm.run_ic()
        fdm["fcs/throttle-cmd-norm"] = 0.7
        for _ in range(100):
            fdm.run()
        fdms.append(fdm)
    run = fdms[0].run
    start = time.perf_counter()
    for _ in range(n_steps):
        run()
    single = n_steps / (time.perf_counter() - start)
    runs = [f.run for f in fdms]
    start = time.perf_counter()
    for _ in range(n_steps):
        for r in runs:
            r()
    robin = n_steps * n_instances / (time.perf_counter() - start)
    sim_time = fdms[0]["simulation/sim-time-sec"]
    if abs(sim_time - (100 + 2 * n_steps) * dt) > 1e-6 * sim_time:
        raise RuntimeError(f"JSBSim did not advance: sim time {sim_time} s")  # pragma: no cover
    return {"single_steps_per_s": single, "round_robin_steps_per_s": robin,
            "n_instances": n_instances, "n_steps": n_steps, "dt": dt, "aircraft": aircraft,
            "jsbsim_version": _jsbsim().__version__}
