"""JSBSim's c172p propeller against flightjax's fitted model in steady flight: thrust,
throttle and propeller speed at trims over speed, altitude and climb angle.

    python benchmarks/jsbsim_thrust.py      # writes docs/jsbsim-thrust.md (about a minute)

Issue 18's held-out errors point at the engine and propeller (docs/jsbsim-derivatives.md:
the fitted model needs 3.4 times JSBSim's throttle per degree of climb). A steady trim
separates the two things a throttle error can come from: the **thrust** a trim needs is
the drag plus the weight's component along the path (so it compares the drag), and the
**throttle** that gives that thrust compares the engine and propeller law. At each
condition both aircraft are trimmed (JSBSim's own trim, ``fj.jsbsim.trim_point``;
``fj.trim`` of the model) and the table lists thrust, throttle and propeller speed of
each. Then, per speed and altitude, the slopes over the climb angle: thrust per degree
(weight and drag) and throttle per degree (the engine and propeller), and the
throttle's change with altitude at a fixed speed and climb angle (the altitude law).
Last, the transient: a throttle step from the trim at 55 m/s and 1000 m, JSBSim's thrust,
propeller speed and manifold pressure against the two models' thrust and propeller speed
(JSBSim's piston engine lags its manifold pressure, by ``ManifoldPressureLag`` = 1 s unless
the engine file says otherwise; flightjax's engine laws have no such lag).
"""

from __future__ import annotations

import argparse
import datetime
import math
import pathlib
import sys
import time
import warnings

import equinox as eqx
import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import flightjax as fj  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
SPEEDS, ALTITUDES, CLIMBS = (45.0, 55.0, 65.0), (300.0, 1000.0, 2000.0), (-2.0, 0.0, 2.0)
MODELS = {"config": ROOT / "configs" / "c172.toml",
          "fitted": ROOT / "docs" / "c172-fitted-to-jsbsim.toml"}


def propulsion_at(ac, s, controls, throttle):
    """``fj.propulsion_loads`` of `ac` in state `s` (still air, the density at its
    altitude) with `controls`' propeller settings and `throttle`."""
    R = fj.rotations.quat_to_matrix(s.q_wb)
    return fj.propulsion_loads(ac.propellers, ac.engines, s.prop_omega, s.prop_pitch,
                               R.T @ (-s.v_w), s.omega_b, ac.mass_properties().cg_b,
                               fj.isa(-s.p_w[2]).density, throttle,
                               controls.prop_speed_target, controls.prop_feather)


def model_point(ac, V, h, gamma_deg):
    """(throttle, thrust N, propeller speed rad/s, shaft power W) of flightjax's trim, or
    None. The shaft power is the power the propeller absorbs (aerodynamic torque times its
    speed), which a trim balances with the engine's."""
    try:
        r = fj.trim(ac, V, h, math.radians(gamma_deg))
    except fj.TrimError:
        return None
    s, c = r.state, r.controls
    pl = propulsion_at(ac, s, c, c.throttle)
    return (float(c.throttle), float(pl.thrust[0]), float(s.prop_omega[0]),
            float(pl.prop_torque[0] * s.prop_omega[0]))


def jsbsim_point(V, h, gamma_deg):
    try:
        t = fj.jsbsim.trim_point("c172p", V, h, climb_angle_deg=gamma_deg)
    except fj.jsbsim.JSBSimTrimError:
        return None
    return t["throttle"], t["thrust_n"], t["prop_omega_radps"], t["power_w"]


#: The throttle steps (from the trim at STEP_CONDITION), the seconds recorded and the
#: times tabulated; the steps are those of the fit's manoeuvres (benchmarks/fit_jsbsim.py)
STEPS, STEP_CONDITION, STEP_SECONDS = (0.2, -0.2), (55.0, 1000.0), 5.0
STEP_TIMES = (0.0, 0.1, 0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0)
STEP_DT = 1 / 120


def jsbsim_step(V, h, delta):
    """JSBSim c172p trimmed at (`V`, `h`), throttle stepped by `delta` at t = 0: thrust N,
    propeller speed rad/s, manifold pressure inHg and shaft power W every :data:`STEP_DT`,
    ``(n + 1, 4)``."""
    from flightjax._io.jsbsim import HP, LBF, _trimmed_fdm  # the trimmed instance itself

    fdm = _trimmed_fdm("c172p", V, h, STEP_DT, 45.0, 0.0, 0.0)
    fdm["fcs/throttle-cmd-norm"] = fdm["fcs/throttle-cmd-norm"] + delta
    rows = []
    for _ in range(round(STEP_SECONDS / STEP_DT) + 1):
        rows.append((fdm["propulsion/engine/thrust-lbs"] * LBF,
                     fdm["propulsion/engine/propeller-rpm"] * math.pi / 30,
                     fdm["propulsion/engine/map-inhg"],
                     fdm["propulsion/engine/power-hp"] * HP))
        fdm.run()
    return np.array(rows)


def model_step(ac, V, h, delta):
    """flightjax's trim of `ac` at (`V`, `h`), throttle stepped by `delta`: thrust N and
    propeller speed rad/s every :data:`STEP_DT`, ``(n + 1, 2)``."""
    r = fj.trim(ac, V, h)
    n = round(STEP_SECONDS / STEP_DT)
    throttle = r.controls.throttle + delta
    traj = fj.simulate(ac, r.state, STEP_DT, n,
                       eqx.tree_at(lambda c: c.throttle, r.controls, jnp.full(n, throttle)))
    thrust = jax.vmap(lambda s: propulsion_at(ac, s, r.controls, throttle).thrust[0])(traj)
    return np.stack([np.asarray(thrust), np.asarray(traj.prop_omega[:, 0])], 1)


def rise_time(thrust):
    """Seconds until the thrust first reaches 63 % of its change at the end of the step."""
    frac = (thrust - thrust[0]) / (thrust[-1] - thrust[0])
    return float(np.argmax(frac >= 1 - math.exp(-1))) * STEP_DT


def slope(xs, ys):
    ok = [(x, y) for x, y in zip(xs, ys, strict=True) if y is not None]
    if len(ok) < 2:
        return None
    x, y = np.array(ok).T
    return float(np.polyfit(x, y, 1)[0])


def fmt(x, d=3):
    return "-" if x is None else f"{x:.{d}g}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None,
                    help="the report (default docs/jsbsim-thrust.md; with --fitted, "
                    "out/jsbsim-thrust-<its name>.md)")
    ap.add_argument("--fitted", type=pathlib.Path, default=MODELS["fitted"],
                    help="the fitted model compared (default the official fit's "
                    "docs/c172-fitted-to-jsbsim.toml; e.g. a variant's out/fit-jsbsim-*.toml)")
    args = ap.parse_args(argv)
    MODELS["fitted"] = args.fitted.resolve()
    official_fit = MODELS["fitted"] == ROOT / "docs" / "c172-fitted-to-jsbsim.toml"
    if args.out is None:
        args.out = str(ROOT / "docs" / "jsbsim-thrust.md" if official_fit
                       else ROOT / "out" / f"jsbsim-thrust-{args.fitted.stem}.md")
        pathlib.Path(args.out).parent.mkdir(exist_ok=True)
    try:
        fitted_name = MODELS["fitted"].relative_to(ROOT).as_posix()
    except ValueError:
        fitted_name = str(MODELS["fitted"])
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    acs = {k: fj.load_aircraft(p).aircraft for k, p in MODELS.items()}
    pts = {}
    for V in SPEEDS:
        for h in ALTITUDES:
            for g in CLIMBS:
                pts[V, h, g] = {"JSBSim": jsbsim_point(V, h, g),
                                **{k: model_point(a, V, h, g) for k, a in acs.items()}}
                print(V, h, g, pts[V, h, g], file=sys.stderr, flush=True)
    names = ["JSBSim", *MODELS]
    L = ["# JSBSim's c172p propeller against flightjax's model in steady flight", "",
         f"Measured {datetime.date.today()} with `python benchmarks/jsbsim_thrust.py"
         f"{'' if official_fit else ' --fitted ' + fitted_name}` "
         f"({time.perf_counter() - t0:.0f} s). JSBSim's own trim (`fj.jsbsim.trim_point`) "
         "and `fj.trim` of the config (`configs/c172.toml`) and of the fitted model "
         f"(`{fitted_name}`) at each speed, altitude "
         "and climb angle; '-' where a trim fails (not enough power). The thrust a trim "
         "needs is the drag plus `W sin(gamma)`: it compares the drag (and the weight: "
         "JSBSim's c172p is lighter than the config); the throttle that gives it compares "
         "the engine and propeller; the propeller efficiency (thrust power over shaft power) "
         "separates those two.", "",
         "| speed [m/s] | altitude [m] | climb [deg] | thrust [N]: "
         + ", ".join(names) + " | throttle: " + ", ".join(names)
         + " | propeller speed [rpm]: " + ", ".join(names)
         + " | shaft power [kW] | propeller efficiency `T V / P` |",
         "|---|---|---|---|---|---|---|---|"]
    scale = {0: 1.0, 1: 1.0, 2: 30 / math.pi, 3: 1e-3}
    for (V, h, g), p in pts.items():
        cols = []
        for i, digits in ((1, 4), (0, 3), (2, 4), (3, 3)):  # thrust, throttle, rpm, kW
            cols.append(" / ".join(fmt(None if p[n] is None else p[n][i] * scale[i], digits)
                                   for n in names))
        cols.append(" / ".join(fmt(None if p[n] is None else p[n][1] * V / p[n][3], 3)
                               for n in names))
        L.append(f"| {V:g} | {h:g} | {g:g} | " + " | ".join(cols) + " |")
    L += ["", "## Slopes", "",
          "Per speed and altitude, least-squares slopes over the climb angles: the thrust "
          "per degree of climb (the weight's share, `W pi/180`, plus the drag's change) "
          "and the throttle per degree (what the engine and propeller need for it), "
          "JSBSim / config / fitted.", "",
          "| speed [m/s] | altitude [m] | thrust per degree [N] | throttle per degree |",
          "|---|---|---|---|"]
    ratio = {n: [] for n in MODELS}
    for V in SPEEDS:
        for h in ALTITUDES:
            s_t = {n: slope(CLIMBS, [None if pts[V, h, g][n] is None else pts[V, h, g][n][1]
                                      for g in CLIMBS]) for n in names}
            s_u = {n: slope(CLIMBS, [None if pts[V, h, g][n] is None else pts[V, h, g][n][0]
                                      for g in CLIMBS]) for n in names}
            for n in MODELS:
                if s_u[n] is not None and s_u["JSBSim"]:
                    ratio[n].append(s_u[n] / s_u["JSBSim"])
            L.append(f"| {V:g} | {h:g} | " + " / ".join(fmt(s_t[n]) for n in names) + " | "
                     + " / ".join(fmt(s_u[n]) for n in names) + " |")
    L += ["", "Throttle per degree, model / JSBSim, median over the speed-altitude pairs "
          "where both trim: " + ", ".join(f"{n} {np.median(r):.2f}" if r else f"{n} -"
                                         for n, r in ratio.items()) + ".", "",
          "## The altitude law", "",
          "The level-flight throttle at each speed against altitude (its change from 300 "
          "to 2000 m), JSBSim / config / fitted:", "",
          "| speed [m/s] | throttle at 300 m | throttle at 2000 m | change |", "|---|---|---|---|"]
    for V in SPEEDS:
        lo = [None if pts[V, 300.0, 0.0][n] is None else pts[V, 300.0, 0.0][n][0] for n in names]
        hi = [None if pts[V, 2000.0, 0.0][n] is None else pts[V, 2000.0, 0.0][n][0]
              for n in names]
        ch = [None if a is None or b is None else b - a for a, b in zip(lo, hi, strict=True)]
        L.append(f"| {V:g} | " + " / ".join(fmt(x) for x in lo) + " | "
                 + " / ".join(fmt(x) for x in hi) + " | " + " / ".join(fmt(x) for x in ch) + " |")
    V, h = STEP_CONDITION
    L += ["", "## Throttle steps", "",
          f"From the trim at {V:g} m/s and {h:g} m, the throttle stepped by the fit's "
          "step sizes at t = 0 and held (the airspeed drifts by a few m/s over the 5 s). "
          "Thrust [N] and propeller speed [rpm], JSBSim / config / fitted, and JSBSim's "
          "manifold pressure [inHg] and shaft power [kW]:", ""]
    summary = []
    for delta in STEPS:
        js = jsbsim_step(V, h, delta)
        ms = {k: model_step(a, V, h, delta) for k, a in acs.items()}
        L += [f"Step {delta:+g}:", "",
              "| t [s] | thrust [N] | propeller speed [rpm] | manifold pressure [inHg] "
              "| JSBSim's shaft power [kW] |", "|---|---|---|---|---|"]
        for t in STEP_TIMES:
            i = round(t / STEP_DT)
            L.append(f"| {t:g} | " + " / ".join([fmt(js[i, 0], 4)] + [fmt(ms[k][i, 0], 4)
                                                 for k in MODELS]) + " | "
                     + " / ".join([fmt(js[i, 1] * 30 / math.pi, 4)]
                                  + [fmt(ms[k][i, 1] * 30 / math.pi, 4) for k in MODELS])
                     + f" | {js[i, 2]:.3g} | {js[i, 3] / 1e3:.3g} |")
        L.append("")
        summary.append(f"| {delta:+g} | " + " / ".join(
            fmt(x[-1, 0] - x[0, 0], 4) for x in (js, *ms.values())) + " | " + " / ".join(
            fmt(rise_time(x[:, 0]), 2) for x in (js, *ms.values())) + " |")
    L += ["The thrust's change after 5 s and the time to 63 % of it, JSBSim / config / "
          "fitted:", "", "| step | thrust change at 5 s [N] | rise time [s] |",
          "|---|---|---|", *summary]
    pathlib.Path(args.out).write_text("\n".join(L) + "\n")
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
