"""What FlightGear's ``yasim`` tool prints, computed by flightjax (docs/yasim.md, section 12):
the ``-g`` lift and drag table, the ``-d`` drag table, the ``-test`` report and the ``-m``
mass table, in the tool's layout, so that a YASim author can diff the two.

The aerodynamic forces are flightjax's kernel (:func:`flightjax.aircraft_loads` of the
imported aircraft, its propulsion removed) in YASim's table atmosphere (docs/model.md,
equation 5.4). The thrust re-creates the tool's sequence with flightjax's YASim procedures
(docs/model.md, section 4.10): the solver's last run (the approach configuration, the
elevator 0.001 past the solved one) trims every thruster at the approach altitude and air
velocity and steps it once (1/30 s); ``-approach`` / ``-cruise`` then set that
configuration's controls; each table row steps every thruster 1/30 s more at the table's
altitude, in the approach air velocity, and adds its thrust. ``-test`` first runs YASim's
"max thrust" (sea level, still air, throttle 1, trimmed), whose states the table inherits.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._physics.aircraft import Aircraft
from .._physics.atmosphere import Air, yasim_atmosphere
from .._physics.control_map import outputs
from .._physics.controls import Controls
from .._physics.derivative import aircraft_loads
from .._physics.engine import (
    EngineControls,
    YasimPistonEngine,
    YasimTurbineEngine,
    yasim_charge_target,
    yasim_n2_target,
)
from .._physics.jet import JetControls, JetState, jet_direction, jet_step
from .._physics.prop_engine import YasimPropState, integrate, stabilize
from .._physics.state import State
from .._physics.thruster import thruster_thrust
from .._validation import InputError
from ._build import YasimAircraft, build
from ._geometry import YASIM_TO_FRD

__all__ = ["g_table", "d_table", "max_thrust", "format_g_table", "format_d_table",
           "format_test_report", "G_YASIM"]

_F32 = np.float32
#: The tool's constants, as it evaluates them (float32).
_DEG2RAD = float(_F32(math.pi) / _F32(180.0))
_KT = float(_F32(1852.0) / _F32(3600.0))
#: The gravity the tool divides by (its "g").
G_YASIM = 9.8
_DT = 1.0 / 30.0

# the tool's procedures, compiled (each is called once per element and table row)
_integrate = jax.jit(integrate)
_jet_step = jax.jit(jet_step)


def _angle(deg: float) -> float:
    """``deg * DEG2RAD`` in float32, as the tool computes a row's angle (at 90 deg the
    chordwise flow is then a tiny positive number, which several terms switch on)."""
    return float(_F32(_F32(deg) * _F32(_DEG2RAD)))


def _air(altitude) -> Air:
    a = yasim_atmosphere(jnp.asarray(altitude, jnp.float64))
    return Air(a.density, a.pressure, a.temperature)


def _airframe(ac: Aircraft) -> Aircraft:
    """The aircraft without its propulsion (the tables add the tool's thrust)."""
    return dataclasses.replace(ac, propellers=None, engines=None, jets=None, thrusters=None,
                               propeller_names=(), jet_names=(), thruster_names=())


@jax.jit
def _aero_rows(ac: Aircraft, aoa, speed, altitude):
    """FRD body force (N) of the airframe at each row's angle of attack and speed, no
    rotation, YASim's atmosphere: ``(n, 3)``."""
    mp = ac.mass_properties()
    dtype = aoa.dtype

    def one(a, v):
        q = jnp.stack([jnp.cos(a / 2), jnp.zeros_like(a), jnp.sin(a / 2), jnp.zeros_like(a)])
        st = State(p_w=jnp.stack([0.0, 0.0, -altitude]).astype(dtype),
                   v_w=jnp.stack([v, 0.0, 0.0]).astype(dtype), q_wb=q,
                   omega_b=jnp.zeros(3, dtype), prop_omega=jnp.zeros(0, dtype),
                   prop_pitch=jnp.zeros(0, dtype))
        return aircraft_loads(ac, mp, st, Controls(), jnp.zeros(3, dtype),
                              atmosphere=yasim_atmosphere).force_b

    return jax.vmap(one)(aoa, speed)


# --------------------------------------------------------------------------- thrust
#: A thruster control's value where no output drives it (YASim's): 0, except condition,
#: boost and wastegate 1.
THRUSTER_DEFAULTS = {"throttle": 0.0, "mixture": 0.0, "condition": 1.0, "boost": 1.0,
                     "wastegate": 1.0, "magnetos": 0.0, "starter": 0.0,
                     "pitch_command": 0.0, "prop_feather": 0.0, "reheat": 0.0,
                     "thrust_vector": 0.0, "reverse_thrust": 0.0, "advance": 0.0}


def held_thruster_controls(cm, counts: dict) -> dict:
    """Each thruster's controls under a control map whose properties are all held (a
    configuration's settings): the routed output clipped to its range, YASim's default
    (:data:`THRUSTER_DEFAULTS`) where no output drives one. `counts`: ``{"propellers"|
    "jets"|"thrusters": n}``; returns ``{kind: [dict, ...]}`` (docs/model.md, 3.13)."""
    left, _ = outputs(cm, Controls().channels(), ())
    out = {kind: [dict(THRUSTER_DEFAULTS) for _ in range(n)] for kind, n in counts.items()}
    for (kind, field), (routed, lo, hi) in cm.thruster_parts.items():
        for i, o in enumerate(routed):
            if o >= 0:
                out[kind][i][field] = jnp.clip(left[o], lo, hi)
    return out


def engine_controls(c: dict, magnetos=None) -> EngineControls:
    """:class:`EngineControls` from a thruster's control dict (`magnetos` overrides)."""
    return EngineControls(c["throttle"], c["mixture"], c["condition"], c["boost"],
                          c["wastegate"], c["magnetos"] if magnetos is None else magnetos,
                          c["starter"])


def jet_controls(c: dict) -> JetControls:
    return JetControls(c["throttle"], c["reheat"], c["thrust_vector"], c["reverse_thrust"])


def trim_propeller(p, e, c: dict, v_axial, air: Air, setting, *, method: str = "solve",
                   reading: str = "engine"):
    """YASim's trim of one propeller (``PropEngine::stabilize``, magnetos 3) at its
    controls `c` and speed `setting` (rad/s or None), with the engine's lags settled at
    the trimmed speed: ``(YasimPropState, PropellerTrim)``."""
    ec = engine_controls(c, magnetos=3.0)
    r = stabilize(p, e, ec, v_axial, air, speed_setting=setting,
                  pitch_command=c["pitch_command"], method=method, reading=reading)
    st = YasimPropState(r.omega_engine, r.J)
    if isinstance(e, YasimTurbineEngine):
        st = st._replace(n2=yasim_n2_target(e, ec, r.omega_engine, air))
    if isinstance(e, YasimPistonEngine):
        st = st._replace(charge=yasim_charge_target(e, ec, r.omega_engine)[1])
    return st, r


_trim_propeller = jax.jit(trim_propeller, static_argnames=("method", "reading"))


class _Thrusters:
    """The thrusters of one aircraft as the tool steps them (numpy floats, YASim order
    within each kind: propellers, jets, thrusters; their force summed)."""

    def __init__(self, ya: YasimAircraft):
        self.ya = ya
        ac = ya.aircraft
        self.ac = ac
        n = ya.model.numbers.propellers
        self.governed = [("max-rpm" in t.given) for t in ya.model.structure.thrusters
                         if t.kind == "propeller"]
        self.w_min = np.asarray(n["min-rpm"], float) if ac.n_propellers else np.zeros(0)
        self.w_max = np.asarray(n["max-rpm"], float) if ac.n_propellers else np.zeros(0)
        self.props = [jax.tree.map(lambda x, i=i: x[i], ac.propellers)
                      for i in range(ac.n_propellers)]
        self.engines = [jax.tree.map(lambda x, i=i: x[i], ac.engines)
                        for i in range(ac.n_propellers)]
        self.jets = [jax.tree.map(lambda x, i=i: x[i], ac.jets) for i in range(ac.n_jets)]
        self.thr = [jax.tree.map(lambda x, i=i: x[i], ac.thrusters)
                    for i in range(ac.n_thrusters)]
        self.prop_state = [None] * ac.n_propellers
        self.jet_state = [JetState(j.n1_idle, j.n2_idle) for j in self.jets]
        self.controls = None

    def set_controls(self, configuration: str, elevator_offset: float = 0.0):
        """The controls the configuration's settings give each thruster (YASim's value
        where no output drives one: 0, except boost, wastegate and condition 1)."""
        sol = self.ya.solution
        sol = eqx.tree_at(lambda s: s.elevator, sol, sol.elevator + elevator_offset)
        cm = build(self.ya.model, sol, "approach", held=configuration,
                   channels=False).control_map
        counts = {"propellers": self.ac.n_propellers, "jets": self.ac.n_jets,
                  "thrusters": self.ac.n_thrusters}
        out = {kind: [{f: float(v) for f, v in c.items()} for c in held]
               for kind, held in held_thruster_controls(cm, counts).items()}
        if self.controls is None:
            self.controls = out
        else:  # YASim applies the settings' outputs only; the rest keep their values
            for kind in out:
                for i, c in enumerate(out[kind]):
                    routed = {f for (k, f), (r, _, _) in cm.thruster_parts.items()
                              if k == kind and r[i] >= 0}
                    self.controls[kind][i].update({f: c[f] for f in routed})

    def _setting(self, i, c):
        if not self.governed[i]:
            return None
        return self.w_min[i] + c["advance"] * (self.w_max[i] - self.w_min[i])

    def trim(self, air: Air, wind_b, throttle=None):
        """YASim's stabilize() of every thruster at `air` and the body air velocity
        `wind_b` (FRD, m/s); `throttle`: override (the "max thrust" run sets 1). Each
        propeller's and jet's thrust along body x at its trimmed state goes to
        `trim_thrust_x` (N)."""
        self.trim_thrust_x = []
        for i, (p, e) in enumerate(zip(self.props, self.engines, strict=True)):
            c = dict(self.controls["propellers"][i])
            if throttle is not None:
                c["throttle"] = throttle
                self.controls["propellers"][i]["throttle"] = throttle
            v = -float(np.dot(wind_b, np.asarray(p.axis_b)))
            st, r = _trim_propeller(p, e, c, v, air, self._setting(i, c), method="yasim")
            self.prop_state[i] = st
            self.trim_thrust_x.append(float(r.thrust) * float(p.axis_b[0]))
        for i, j in enumerate(self.jets):
            c = self.controls["jets"][i]
            if throttle is not None:
                c["throttle"] = throttle
            v = -float(np.dot(wind_b, np.asarray(j.axis_b)))
            self.jet_state[i], F = _jet_step(j, self.jet_state[i], jet_controls(c), v,
                                             air, 3600.0)
            d = jet_direction(j.axis_b, j.rotate, c["thrust_vector"])
            self.trim_thrust_x.append(float(F) * float(np.asarray(d)[0]))
        if throttle is not None:
            for c in self.controls["thrusters"]:
                c["throttle"] = throttle

    def step(self, air: Air, wind_b) -> np.ndarray:
        """One 1/30 s step of every thruster; their summed force (FRD, N), as the tool
        sums them (the forces at the start of the step)."""
        total = np.zeros(3)
        for i, (p, e) in enumerate(zip(self.props, self.engines, strict=True)):
            c = self.controls["propellers"][i]
            axis = np.asarray(p.axis_b)
            v = -float(np.dot(wind_b, axis))
            setting = self._setting(i, c)
            self.prop_state[i], out = _integrate(
                p, e, self.prop_state[i], engine_controls(c), v, air, _DT,
                speed_setting=setting, pitch_command=c["pitch_command"])
            total += float(out.thrust) * axis
        for i, j in enumerate(self.jets):
            c = self.controls["jets"][i]
            axis = np.asarray(j.axis_b)
            v = -float(np.dot(wind_b, axis))
            self.jet_state[i], F = _jet_step(j, self.jet_state[i], jet_controls(c), v,
                                            air, _DT)
            d = np.asarray(jet_direction(j.axis_b, j.rotate, c["thrust_vector"]))
            total += float(F) * d
        for i, t in enumerate(self.thr):
            total += float(thruster_thrust(t, self.controls["thrusters"][i]["throttle"])) * \
                np.asarray(t.axis_b)
        return total


def _approach_wind_b(ya: YasimAircraft) -> np.ndarray:
    """The air velocity of the solver's approach run, body FRD axes (m/s): the approach
    speed at its angle of attack, the glide angle as a sideslip (as YASim runs it)."""
    a = ya.model.numbers.approach
    s, g, aoa = (float(np.asarray(a[k])) for k in ("speed", "glide-angle", "aoa"))
    yasim = np.array([-s * math.cos(g) * math.cos(aoa), s * math.sin(g),
                      s * math.cos(g) * math.sin(aoa)])
    return YASIM_TO_FRD * yasim


def _after_solver_run(ya: YasimAircraft) -> tuple[_Thrusters, np.ndarray] | None:
    """The thrusters as the solver's last run leaves them (the approach controls with the
    elevator 0.001 past the solved one, trimmed at the approach altitude and air velocity,
    stepped once) and that air velocity; None without thrusters."""
    ac = ya.aircraft
    if ac.n_propellers + ac.n_jets + ac.n_thrusters == 0:
        return None
    t = _Thrusters(ya)
    wind = _approach_wind_b(ya)
    app_air = _air(float(np.asarray(ya.model.numbers.approach["alt"])))
    t.set_controls("approach", elevator_offset=0.001)
    t.trim(app_air, wind)
    t.step(app_air, wind)
    return t, wind


def _thrust_rows(ya: YasimAircraft, configuration: str | None, altitude: float, n: int,
                 max_thrust_first: bool = False) -> np.ndarray:
    run = _after_solver_run(ya)
    if run is None:
        return np.zeros((n, 3))
    t, wind = run
    if max_thrust_first:
        t.trim(_air(0.0), np.zeros(3), throttle=1.0)
    if configuration is not None:
        t.set_controls(configuration)
    air = _air(altitude)
    return np.stack([t.step(air, wind) for _ in range(n)])


def _check(configuration):
    if configuration not in (None, "approach", "cruise"):
        raise InputError(f"configuration: must be None, 'approach' or 'cruise', got "
                         f"{configuration!r}")


def _tables_aircraft(ya: YasimAircraft, configuration: str | None) -> Aircraft:
    """The airframe as the tool evaluates it: the approach masses, the held controls of
    `configuration` (None: the solver's last run, the approach with the elevator 0.001
    past the solved one)."""
    sol = ya.solution
    if configuration is None:
        sol = eqx.tree_at(lambda s: s.elevator, sol, sol.elevator + 0.001)
    held = "approach" if configuration is None else configuration
    return _airframe(build(ya.model, sol, "approach", held=held, channels=False))


def _global(force_b: np.ndarray, aoa: np.ndarray, mass: float):
    """``(lift, drag)`` in g: the force in the flight path's axes over ``9.8 m``."""
    fx, fz = force_b[:, 0], force_b[:, 2]
    gx = fx * np.cos(aoa) + fz * np.sin(aoa)
    gz = fx * np.sin(aoa) - fz * np.cos(aoa)
    return gz / (G_YASIM * mass), -gx / (G_YASIM * mass)


def g_table(ya: YasimAircraft, altitude: float = 5000.0, speed_kt: float = 100.0,
            configuration: str | None = None, *, test_report: bool = False) -> np.ndarray:
    """``yasim FILE -g [-a altitude] [-s speed] [-approach|-cruise]``: rows ``(aoa deg,
    lift g, drag g)`` from -15 to 90 deg (see the module docstring).

    **Arguments:** `ya` (:func:`flightjax.yasim.load`); `altitude` m; `speed_kt` knots;
    `configuration` None (the tool's "Config 0"), ``"approach"`` or ``"cruise"``;
    `test_report`: the table of ``yasim -test`` (after its "max thrust" run).
    """
    _check(configuration)
    degs = np.arange(-15, 91)
    ac = _tables_aircraft(ya, configuration)
    aoa = np.array([_angle(d) for d in degs])
    speed = np.full(len(degs), speed_kt * _KT)
    F = np.asarray(_aero_rows(ac, jnp.asarray(aoa), jnp.asarray(speed),
                              jnp.asarray(altitude, jnp.asarray(aoa).dtype)))
    F = F + _thrust_rows(ya, configuration, altitude, len(degs), test_report)
    lift, drag = _global(F, aoa, float(np.sum(np.asarray(ac.masses))))
    return np.stack([degs, lift, drag], axis=1)


def d_table(ya: YasimAircraft, altitude: float = 2000.0,
            configuration: str | None = None) -> np.ndarray:
    """``yasim FILE -d [-a altitude] [-approach|-cruise]``: rows ``(speed kt, drag g)`` from
    15 to 150 kt at the solved cruise angle of attack (see the module docstring)."""
    _check(configuration)
    kts = np.arange(15, 151)
    ac = _tables_aircraft(ya, configuration)
    aoa = np.full(len(kts), float(np.asarray(ya.solution.aoa)))
    F = np.asarray(_aero_rows(ac, jnp.asarray(aoa), jnp.asarray(kts * _KT),
                              jnp.asarray(altitude, jnp.asarray(aoa).dtype)))
    F = F + _thrust_rows(ya, configuration, altitude, len(kts))
    _, drag = _global(F, aoa, float(np.sum(np.asarray(ac.masses))))
    return np.stack([kts, drag], axis=1)


def format_g_table(rows: np.ndarray) -> str:
    """The tool's ``-g`` layout: a header, ``aoa<TAB>lift<TAB>drag`` rows (``%2d``, 4 decimals),
    and its three summary lines (the first row reaching each running extreme)."""
    lines = ["aoa\tlift\tdrag"]
    cl, cd, ld, cld, cdd, ldd = 0.0, 1e6, 0.0, 0, 0, 0
    for d, lift, drag in rows:
        lines.append(f"{int(d):2d}\t{lift:.4f}\t{drag:.4f}")
        r = lift / drag if drag != 0 else math.copysign(math.inf, lift)
        if cd > drag:
            cd, cdd = drag, int(d)
        if cl < lift:
            cl, cld = lift, int(d)
        if ld < r:
            ld, ldd = r, int(d)
    lines += [f"# cl_max {cl:.4f} at {cld} deg", f"# cd_min {cd:.4f} at {cdd} deg",
              f"# ld_max {ld:.4f} at {ldd} deg"]
    return "\n".join(lines) + "\n"


def format_d_table(rows: np.ndarray) -> str:
    """The tool's ``-d`` layout: ``#kts, drag``, ``KTS DRAG`` rows (``%g``), and the first
    minimum."""
    lines = ["#kts, drag"] + [f"{int(v)} {drag:g}" for v, drag in rows]
    k = int(np.argmin(rows[:, 1]))
    lines.append(f"# cd_min {rows[k, 1]:g} at {int(rows[k, 0])} kts")
    return "\n".join(lines) + "\n"


def max_thrust(ya: YasimAircraft) -> float:
    """YASim's "max thrust" (N, the summed x component): after the solver's last run,
    every thruster at sea level in still air, throttle 1, trimmed (``yasim -test``)."""
    run = _after_solver_run(ya)
    if run is None:
        return 0.0
    t, _ = run
    t.trim(_air(0.0), np.zeros(3), throttle=1.0)
    return sum(t.trim_thrust_x) + sum(float(th.thrust) * float(th.axis_b[0]) for th in t.thr)


def _c_float(x: float, fmt: str) -> str:
    """``printf`` of a float as C prints it (inf, -inf, and -nan for 0/0 on x86)."""
    if math.isnan(x):
        return "-nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return format(x, fmt)


def format_test_report(ya: YasimAircraft) -> str:
    """The tool's ``-test`` report: the solution, CG and limits, levers, thrust, wing and
    tail, the wing sections, the inertia tensor, the ``-g`` table at 5000 m and 100 kt
    (after the "max thrust" run, as the tool) and the ``-m`` table. "Iterations" is the
    number of Levenberg-Marquardt iterations of flightjax's solver (0 where the solution
    was given)."""
    from ._mass import mass_model
    from ._summary import m_table, summary

    model, sol = ya.model, ya.solution
    iterations = 0 if ya.solve_result is None else int(np.asarray(ya.solve_result.iterations))
    st, num = model.structure, model.numbers
    mm = mass_model(st, num, "approach")
    sm = summary(st, num, "approach", mass=mm)
    f = lambda x: float(np.asarray(x))  # noqa: E731
    deg = math.degrees
    cg = np.asarray(sm.cg, float)
    thrust = max_thrust(ya)
    empty, mtow = f(sm.empty_mass), f(sm.mtow)
    w, t = sm.wing, sm.tail
    with np.errstate(divide="ignore", invalid="ignore"):
        per_empty = np.float64(thrust) / np.float64(empty * G_YASIM)
        per_mtow = np.float64(thrust) / np.float64(mtow * G_YASIM)
    lines = [
        "==========================", "= YASim solution results =",
        "==========================",
        f"Iterations        : {iterations}",
        f"Drag Coefficient  : {1000 * f(sol.drag):.3f}",
        f"Lift Ratio        : {f(sol.lift):.3f}",
        f"Cruise AoA        : {deg(f(sol.aoa)):.2f} deg",
        f"Tail Incidence    : {deg(f(sol.tail)):.2f} deg",
        f"Approach Elevator : {f(sol.elevator):.3f}", "",
        f"CG                : x:{cg[0]:.3f}, y:{cg[1]:.3f}, z:{cg[2]:.3f}",
        f"Wing MAC          : (x:{f(w.mac_x):.2f}, y:{f(w.mac_y):.2f}), "
        f"length:{f(w.mac_length):.1f} ",
        f"hard limit CG-x   : {f(sm.hard_limit_front):.3f} m",
        f"soft limit CG-x   : {f(sm.soft_limit_front):.3f} m",
        f"CG-x              : {cg[0]:.3f} m",
        f"CG-x rel. MAC     : {f(sm.cg_rel_mac):3.0f}%",
        f"soft limit CG-x   : {f(sm.soft_limit_aft):.3f} m",
        f"hard limit CG-x   : {f(sm.hard_limit_aft):.3f} m", "",
        f"wing lever        : {f(sm.wing_lever):.3f} m",
        f"tail lever        : {f(sm.tail_lever):.3f} m", "",
        f"max thrust        : {thrust / 1000:.2f} kN",
        f"thrust/empty      : {_c_float(float(per_empty), '.2f')}",
        f"thrust/mtow       : {_c_float(float(per_mtow), '.2f')}", "",
        f"wing span         : {f(w.span):.2f} m",
        f"sweep lead. edge  : {deg(f(w.sweep_min)):.1f} .. {deg(f(w.sweep_max)):.1f} deg",
        f"wing area         : {f(w.area):.2f} m^2",
        f"wing load empty   : {f(sm.wing_load_empty):.2f} kg/m^2 (Empty {empty:.0f} kg)",
        f"wing load MTOW    : {f(sm.wing_load_mtow):.2f} kg/m^2 (MTOW {mtow:2.0f} kg)", "",
        f"tail span         : {f(t.span):.3f} m",
        f"tail area         : {f(t.area):.3f} m^2", "",
        f"#wing sections: {len(np.asarray(w.root_chord))}"]
    base = np.asarray(w.base, float)
    for i, (b, c, inc) in enumerate(zip(base, np.asarray(w.root_chord, float),
                                        np.asarray(w.incidence, float), strict=True)):
        lines.append(f'Section {i} base point: x="{b[0]:.3f}" y="{b[1]:.3f}" z="{b[2]:.3f}" '
                     f'chord="{c:.3f}" incidence="{deg(inc):.1f}" (at section root in deg)')
    lines += ["", "Inertia tensor [kg*m^2], origo at CG:", ""]
    inertia = np.asarray(sm.inertia, float)
    lines += [f"{r[0]:9.0f},{r[1]:8.0f},{r[2]:8.0f}" for r in inertia]
    lines += ["", "#-- lift, drag at altitude 5000 meters, 100 knots, Config 0 --"]
    text = "\n".join(lines) + "\n" + format_g_table(g_table(ya, test_report=True))
    return text + "\n#-- mass distribution --\n" + m_table(mm)
