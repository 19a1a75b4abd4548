"""Stability and control derivatives of the C172-like model against JSBSim's c172p.

    python benchmarks/jsbsim_derivatives.py   # writes docs/jsbsim-derivatives.md (~2.5 min)
    python benchmarks/jsbsim_derivatives.py --model dihedral=out/fit-jsbsim-....toml
                                              # and a variant fit: out/jsbsim-derivatives.md

Issue 18 asks which term of the model cannot represent what JSBSim does. The fitted model's
20 s predictions drift (docs/fit-jsbsim.md); this looks at the cause one derivative at a
time. At each of the eight conditions of benchmarks/fit_jsbsim.py JSBSim is trimmed
straight and level and linearised (``fj.jsbsim.linearize``: JSBSim's own numerical
linearisation, in flightjax's variables, units and signs), and flightjax's models are
linearised at JSBSim's trimmed state with JSBSim's trim controls (``fj.linearize``, the
propeller speed eliminated quasi-statically as JSBSim's linearisation does). The models:
the config (configs/c172.toml), the config with JSBSim's mass and inertia
(``Aircraft.with_mass_properties``: weight and balance are measured, not fitted), and the
model fitted to JSBSim flights (docs/c172-fitted-to-jsbsim.toml).

The derivatives are the dimensional ones of the body-axis equations (``dx/dt = A x + B
u``, SI units): for example ``M_w = d(dq/dt)/dw`` (1/(m s)), ``L_p = d(dp/dt)/dp`` (1/s),
``N_r``, ``L_da = d(dp/dt)/d(aileron)`` (rad/s^2 per unit input).
"""

from __future__ import annotations

import argparse
import datetime
import pathlib
import sys
import time
import xml.etree.ElementTree as ET

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import flightjax as fj  # noqa: E402
from flightjax._io.jsbsim import LINEAR_STATES as STATES  # noqa: E402
from flightjax._io.jsbsim import _trimmed_fdm  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from fit_jsbsim import HELD_OUT, TRAIN  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
INPUTS = ("throttle", "elevator", "aileron", "rudder")
#: (name, row variable, column variable or input, unit, what it is)
DERIVATIVES = [
    ("X_u", "u", "u", "1/s", "speed damping (drag and thrust against speed)"),
    ("X_w", "u", "w", "1/s", "axial force with angle of attack"),
    ("Z_u", "w", "u", "1/s", "lift with speed"),
    ("Z_w", "w", "w", "1/s", "lift slope (heave damping)"),
    ("M_u", "q", "u", "1/(m s)", "pitch moment with speed"),
    ("M_w", "q", "w", "1/(m s)", "static pitch stability"),
    ("M_q", "q", "q", "1/s", "pitch damping"),
    ("Y_v", "v", "v", "1/s", "side force with sideslip"),
    ("L_v", "p", "v", "1/(m s)", "dihedral effect"),
    ("L_p", "p", "p", "1/s", "roll damping"),
    ("L_r", "p", "r", "1/s", "roll with yaw rate"),
    ("N_v", "r", "v", "1/(m s)", "weathercock stability"),
    ("N_p", "r", "p", "1/s", "yaw with roll rate (adverse yaw)"),
    ("N_r", "r", "r", "1/s", "yaw damping"),
    ("X_dt", "u", "throttle", "m/s^2", "thrust per unit throttle"),
    ("M_dt", "q", "throttle", "rad/s^2", "pitch moment per unit throttle"),
    ("Z_de", "w", "elevator", "m/s^2", "lift per unit elevator"),
    ("M_de", "q", "elevator", "rad/s^2", "elevator power"),
    ("L_da", "p", "aileron", "rad/s^2", "aileron power"),
    ("N_da", "r", "aileron", "rad/s^2", "aileron yaw"),
    ("L_dr", "p", "rudder", "rad/s^2", "rudder roll"),
    ("N_dr", "r", "rudder", "rad/s^2", "rudder power"),
]


def quasi_steady(lin: fj.Linearization) -> tuple[np.ndarray, np.ndarray]:
    """``A, B`` over :data:`STATES` with the propeller speeds eliminated: ``d(omega)/dt = 0``
    solved for omega (they settle in a fraction of a second)."""
    n = len(STATES)
    A, B = lin.A, lin.B
    if A.shape[0] == n:
        return A, B
    solve = np.linalg.solve(A[n:, n:], np.concatenate([A[n:, :n], B[n:]], axis=1))
    return A[:n, :n] - A[:n, n:] @ solve[:, :n], B[:n] - A[:n, n:] @ solve[:, n:]


def value(A, B, row, col):
    i = STATES.index(row)
    return A[i, STATES.index(col)] if col in STATES else B[i, INPUTS.index(col)]


def flightjax_linearization(aircraft, flight):
    s0 = flight.initial_state()
    c0 = jax.tree.map(lambda x: x[0] if np.ndim(x) else x, flight.controls(1))
    return quasi_steady(fj.linearize(aircraft, s0, c0, states=STATES, inputs=INPUTS))


def modes(A):
    """Short period, phugoid, Dutch roll: ``(period s, damping)``; roll and spiral: time
    constant s (negative: divergent)."""
    lin = fj.Linearization(A, np.zeros((len(STATES), 0)), STATES, ())
    m = fj.modes(lin)
    out = {}
    for name in ("short_period", "phugoid", "dutch_roll"):
        mode = m[name] if name in m else None
        out[name] = None if mode is None else (mode.period, mode.damping)
    for name in ("roll_subsidence", "spiral"):
        mode = m[name] if name in m else None
        out[name] = None if mode is None else -1.0 / mode.eigenvalue.real
    return out


def jsbsim_coefficients() -> dict:
    """The c172p's pitch-damping coefficients ``Cmq`` and ``Cmadot`` and roll coefficients
    ``Clp`` from JSBSim's aircraft file (read as data; ElementTree runs nothing)."""
    import jsbsim

    path = pathlib.Path(jsbsim.__file__).parent / "aircraft" / "c172p" / "c172p.xml"
    root = ET.parse(path).getroot()
    out = {}
    for f in root.iter("function"):
        name = f.get("name", "")
        if name in ("aero/coefficient/Cmq", "aero/coefficient/Cmadot",
                    "aero/coefficient/Clp"):
            out[name.rsplit("/", 1)[1]] = float(f.find("product/value").text)
    return out


def pitch_damping_split(v, h, coeff):
    """JSBSim's pitch damping at the trim from its file: ``M_q`` of ``Cmq`` and the
    angle-of-attack-rate term ``M_adot`` of ``Cmadot`` (1/s), each ``C q S c (c/2V) / Iyy``.
    In the linearisation ``alpha_dot ~ q`` in a pitch-rate perturbation, so JSBSim's
    effective pitch damping is about their sum."""
    fdm = _trimmed_fdm("c172p", v, h, 1 / 120, 45.0, 0.0, 0.0)
    k = (fdm["aero/qbar-psf"] * fdm["metrics/Sw-sqft"] * fdm["metrics/cbarw-ft"]
         * fdm["aero/ci2vel"] / fdm["inertia/iyy-slugs_ft2"])
    return coeff["Cmq"] * k, coeff["Cmadot"] * k


def throttle_per_degree(v, h, models) -> dict:
    """Steady throttle per degree of climb, ``(throttle(+1 deg) - throttle(-1 deg)) / 2``:
    JSBSim's own trims (``fj.jsbsim.trim_point``) and each model's (``fj.trim``). None
    where a trim fails (not enough power)."""
    js = [fj.jsbsim.trim_point("c172p", v, h, climb_angle_deg=g) for g in (-1.0, 1.0)]
    out = {"JSBSim": (js[1]["throttle"] - js[0]["throttle"]) / 2,
           # the engine's power per unit throttle over the power: d ln P / d throttle
           "JSBSim power": np.log(js[1]["power_w"] / js[0]["power_w"])
           / (js[1]["throttle"] - js[0]["throttle"])}
    for name, ac in models.items():
        try:
            t = [float(fj.trim(ac, v, h, np.radians(g)).controls.throttle) for g in (-1, 1)]
            out[name] = (t[1] - t[0]) / 2
        except fj.TrimError:
            out[name] = None
            continue
        if isinstance(ac.engines, fj.PistonEngine):
            engine = jax.tree.map(lambda x: x[0], ac.engines)
            p = [float(fj.engine_power_available(engine, x, fj.isa(h).density)) for x in t]
            out[name + " power"] = np.log(p[1] / p[0]) / (t[1] - t[0])
    return out


def median_ratio(rows, model, row, col):
    """The model's derivative over JSBSim's, median over the conditions."""
    return float(np.median([value(*r[2][model], row, col) / value(*r[2]["JSBSim"], row, col)
                            for r in rows]))


def findings(rows, models, coeff, ref_condition) -> list[str]:
    """The summary: each JSBSim behaviour the fitted model misses, measured, and what in
    the model could or could not represent it."""
    r = dict(zip(("M_q", "L_v", "L_p", "N_p", "X_dt", "M_dt"), (
        median_ratio(rows, "fitted", *rc) for rc in (("q", "q"), ("p", "v"), ("p", "p"),
                                                    ("r", "p"), ("u", "throttle"),
                                                    ("q", "throttle")))))
    tpd = float(np.median([t["fitted"] / t["JSBSim"] for *_, t in rows
                           if t["fitted"] is not None]))
    slope_js = float(np.median([t["JSBSim power"] for *_, t in rows]))
    slope_fit = float(np.median([t["fitted power"] for *_, t in rows
                                 if "fitted power" in t]))
    mq, mad = zip(*[r_[3] for r_ in rows], strict=True)
    share = float(np.median(np.array(mad) / (np.array(mq) + np.array(mad))))
    own_q = float(np.median([value(*r_[2]["fitted"], "q", "q") / r_[3][0] for r_ in rows]))
    # the fitted model's roll damping as a coefficient, at the reference condition
    v, h = ref_condition
    i = [k for k, r_ in enumerate(rows) if (r_[0], r_[1]) == (v, h)][0]
    ac = models["fitted"]
    ixx = float(ac.mass_properties().inertia_b[0, 0])
    qbar = 0.5 * float(fj.isa(h).density) * v * v
    s_ref, b = float(ac.reference_area), float(ac.reference_span)
    clp = value(*rows[i][2]["fitted"], "p", "p") * ixx / (qbar * s_ref * b * b / (2 * v))
    sf = ac.surfaces
    names = ac.surface_names

    def fitted_value(prefix, values):
        v = [float(x) for n, x in zip(names, np.asarray(values), strict=True)
             if n.startswith(prefix)]
        return v[0] if v else None

    k_tail = fitted_value("htail", sf.rate_factor) if sf.rate_term else None
    slip_tail = fitted_value("htail", sf.slipstream) if sf.slipstream_term else 0.0
    k_wing = fitted_value("wing", sf.rate_factor) if sf.rate_term else None
    from flightjax._identification.parameters import dihedral_angles

    gamma = np.degrees(fitted_value("wing", dihedral_angles(sf)))
    spirals = [modes(r_[2][m][0])["spiral"] for r_ in rows for m in ("JSBSim", "fitted")]
    js_div = sum(1 for x in spirals[0::2] if x is not None and x < 0)
    fit_div = sum(1 for x in spirals[1::2] if x is not None and x < 0)
    return [
        "", "## What the fitted model cannot represent, and what would", "",
        "Medians over the eight conditions of the fitted model's derivative over JSBSim's "
        "(tables below).", "",
        "| JSBSim's c172p | fitted / JSBSim | in YASim's model | what would represent it |",
        "|---|---|---|---|",
        f"| pitch damping `M_q`, of which the angle-of-attack-rate term (`Cmadot` = "
        f"{coeff['Cmadot']:g}, the wing's downwash reaching the tail late) is "
        f"{share:.0%} | {r['M_q']:.2f} (and {own_q:.2f} of the pitch-rate term `Cmq` "
        "alone) | no: a surface sees the instantaneous flow, so the tail's lift has no "
        "memory of the wing's angle of attack | a downwash lag (the tail's flow angle "
        "from the wing's angle of attack `l_t / V` earlier: a state per tail, or "
        "`alpha_dot` from the previous step as JSBSim does); in a pitch-rate motion "
        "`alpha_dot ~ q`, so the tail's rate factor (docs/model.md, section 3.12) stands "
        "for it: "
        + ("not fitted" if k_tail is None else f"fitted {k_tail:.2f}") + " |",
        f"| rolling moment due to sideslip `L_v` | {r['L_v']:.2f} | through the wing's "
        "dihedral geometry only (a high wing's interference with the fuselage is "
        "missing) | the wing's effective dihedral as a fitted angle (docs/model.md, "
        f"section 3.11): the fitted model's is {gamma:.1f} deg (the config's 1.7) |",
        f"| roll damping `L_p` (`Clp` = {coeff['Clp']:g}) | {r['L_p']:.2f} (the fitted "
        f"model's `Clp` = {clp:.2f} at {v:g} m/s) | strip theory: each wing segment's lift "
        "responds to its local roll-rate flow with the full lift slope, where a "
        "rolling wing's antisymmetric loading has a lower effective slope | a smaller "
        "lift slope for the rotation's flow: the wing's rate factor (docs/model.md, "
        "section 3.12): " + ("not fitted" if k_wing is None else f"fitted {k_wing:.2f}")
        + " |",
        f"| yaw due to roll rate `N_p` | {r['N_p']:.2f} | from the same strip theory (the "
        "tilt of each segment's force in the roll-rate flow) | as for `L_p` |",
        f"| steady thrust per unit throttle `X_dt`; throttle per degree of climb | "
        f"{r['X_dt']:.2f}; {1 / tpd:.2f} (the fitted model needs {tpd:.1f} times the "
        "throttle per degree) | the config's engine makes a power linear in the throttle "
        "whatever its speed (torque = power / speed): between the trims at -1 and +1 deg "
        f"of climb the fitted model's power rises by {slope_fit:.2f} of itself per unit "
        f"throttle, JSBSim's by {slope_js:.2f} (its piston engine's power follows the manifold "
        "pressure and the engine speed, less friction and pumping losses) | an engine law "
        "with torque rather than power set by the throttle and an offset for the losses: "
        "YASim's piston engine (constant torque, equation 4.17) with its closed-throttle "
        "manifold pressure fitted below 0 (a dead band of the throttle) fits "
        "the training flights far better and predicts the held-out ones worse "
        "(`--yasim-engine`; docs/identification.md, \"Variants\", measured before the "
        "recorder's altitude fix); so does the config's engine with its idle fraction "
        "below 0, before the fix and after it |",
        f"| pitching moment per unit throttle `M_dt` | {r['M_dt']:.2f} | the slipstream "
        "extension (docs/model.md, section 3.10) washes the whole tail (the fitted "
        f"model's coefficient {slip_tail:.2f}) | JSBSim scales only the elevator's moment "
        "with the slipstream's dynamic pressure: a slipstream factor on the control "
        "deflection's lift alone; not built. With JSBSim's thrust as the input "
        "(`fit_jsbsim.py --thrust-from-jsbsim`), JSBSim's controls in the free stream (a "
        "modified copy, `--jsbsim-free-stream-controls`) take 0.8 m/s and 4 m off the "
        "held-out 20 s errors (docs/identification.md, \"After the altitude fix\") |",
        f"| the spiral: stable at {len(rows) - js_div} of {len(rows)} conditions | "
        f"divergent at {fit_div} of {len(rows)} | follows from `L_v`, `L_r`, `N_v`, `N_r` "
        "| the dihedral above |",
    ]


def fmt(x, digits=3):
    if x is None:
        return "-"
    return x if isinstance(x, str) else f"{x:.{digits}g}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--model", action="append", default=[], metavar="LABEL=CONFIG",
                    help="also compare the aircraft of CONFIG (e.g. a variant fit's "
                    "out/fit-jsbsim-*.toml); writes out/jsbsim-derivatives.md, not the docs")
    args = ap.parse_args()
    t0 = time.perf_counter()
    cfg = fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    fitted = fj.load_aircraft(ROOT / "docs" / "c172-fitted-to-jsbsim.toml").aircraft
    conditions = [(v, h) for v, h, _, _ in TRAIN + HELD_OUT]
    wb = fj.jsbsim.trim_point("c172p", *conditions[0])
    models = {"config": cfg,
              "config, JSBSim's mass": cfg.with_mass_properties(wb["mass_kg"],
                                                                wb["inertia_b_kgm2"]),
              "fitted": fitted}
    for m in args.model:
        label, _, path = m.partition("=")
        if not path:
            ap.error(f"--model: expected LABEL=CONFIG, got {m!r}")
        models[label] = fj.load_aircraft(path).aircraft
    compared = ["fitted", *(m.partition("=")[0] for m in args.model)]
    coeff = jsbsim_coefficients()
    mass_cfg = float(cfg.mass_properties().mass)
    rows = []  # per condition: {"JSBSim": (A, B), model: (A, B)}, pitch damping split
    for v, h in conditions:
        js = fj.jsbsim.linearize("c172p", v, h)
        flight = fj.jsbsim.record("c172p", seconds=1 / 120, airspeed_mps=v, altitude_m=h)
        lins = {"JSBSim": (js.A, js.B)}
        for name, ac in models.items():
            lins[name] = flightjax_linearization(ac, flight)
        rows.append((v, h, lins, pitch_damping_split(v, h, coeff),
                     throttle_per_degree(v, h, models)))
    elapsed = time.perf_counter() - t0
    ref = 6  # 55 m/s, 1000 m (a held-out condition)
    v_ref, h_ref = conditions[ref]
    lines = ["# Stability and control derivatives: the C172-like model against JSBSim's "
             "c172p", "",
             f"Measured {datetime.date.today().isoformat()} with `python "
             f"benchmarks/jsbsim_derivatives.py` (float64, {elapsed:.0f} s on 2 cores).", ""]
    lines += [p.replace("\n", " ") for p in __doc__.strip().split("\n\n")[2:]]
    lines += findings(rows, models, coeff, conditions[ref])
    lines += ["", "## The derivatives", "",
              f"JSBSim's value at {v_ref:g} m/s, {h_ref:g} m, and each model's ratio to "
              "JSBSim's: the median over the eight conditions (40-65 m/s, 300-2000 m) and "
              "its range. A ratio of 1 is JSBSim's aircraft; a negative ratio is the "
              "opposite sign.", "",
              "| derivative | unit | what | JSBSim | " + " | ".join(
                  f"{n} / JSBSim" for n in models) + " |",
              "|---|---|---|---:|" + "---|" * len(models)]
    for name, row, col, unit, what in DERIVATIVES:
        js = [value(*r[2]["JSBSim"], row, col) for r in rows]
        cells = []
        for m in models:
            ratio = np.array([value(*r[2][m], row, col) for r in rows]) / np.array(js)
            cells.append(f"{fmt(np.median(ratio), 2)} [{fmt(ratio.min(), 2)}, "
                         f"{fmt(ratio.max(), 2)}]")
        lines.append(f"| {name} | {unit} | {what} | {fmt(js[ref])} | "
                     + " | ".join(cells) + " |")
    lines += ["", "## The modes", "",
              "Periods (s) and damping ratios of the oscillatory modes, time constants (s) "
              "of the roll subsidence and the spiral (negative: divergent), of the "
              "linearisations above: JSBSim / " + " / ".join(compared) + ".", "",
              "| condition | short period | phugoid | Dutch roll | roll | spiral |",
              "|---|---|---|---|---|---|"]
    for v, h, lins, _, _ in rows:
        ms = [modes(lins[n][0]) for n in ["JSBSim", *compared]]
        cells = []
        for k in ("short_period", "phugoid", "dutch_roll"):
            cells.append(" / ".join("-" if m[k] is None else f"{m[k][0]:.3g} s, "
                                    f"{m[k][1]:.2f}" for m in ms))
        for k in ("roll_subsidence", "spiral"):
            cells.append(" / ".join(fmt(m[k]) for m in ms))
        lines.append(f"| {v:g} m/s, {h:g} m | " + " | ".join(cells) + " |")
    lines += ["", "## JSBSim's pitch damping", "",
              f"The c172p's file gives `Cmq` = {coeff['Cmq']:g} and `Cmadot` = "
              f"{coeff['Cmadot']:g} (per rad, with `c/2V`): JSBSim's pitch damping is the "
              "pitch-rate term plus the angle-of-attack-rate term (the lag of the wing's "
              "downwash at the tail), which in a pitch-rate perturbation acts like more "
              "pitch-rate damping. flightjax's surfaces see the instantaneous relative "
              "wind: they make the first and have no second (docs/model.md, section 3), "
              "except through the tail's rate factor (section 3.12), which stands for it "
              "in a pitch-rate motion where it is fitted.", "",
              "| condition | JSBSim M_q (Cmq) | JSBSim M_adot (Cmadot) | sum | JSBSim's "
              "linearisation | " + " | ".join(models) + " |",
              "|---|---|---|---|---|" + "---|" * len(models)]
    for v, h, lins, (mq, mad), _ in rows:
        total = value(*lins["JSBSim"], "q", "q")
        lines.append(f"| {v:g} m/s, {h:g} m | {mq:.3g} | {mad:.3g} | {mq + mad:.3g} | "
                     f"{total:.3g} | " + " | ".join(
                         f"{value(*lins[m], 'q', 'q'):.3g}" for m in models) + " |")
    lines += ["", "## Throttle per degree of climb", "",
              "Steady trims at -1 and +1 deg flight-path angle (no linearisation): the "
              "throttle it takes to climb one degree more at the same airspeed. The "
              f"config's mass ({mass_cfg:.0f} kg; JSBSim's c172p {wb['mass_kg']:.0f} kg) "
              f"needs {mass_cfg / wb['mass_kg']:.2f} times the thrust per degree; the rest "
              "of a difference is the engine and propeller's steady response to the "
              "throttle.", "",
              "| condition | JSBSim | " + " | ".join(models) + " |",
              "|---|---|" + "---|" * len(models)]
    for v, h, _, _, tpd in rows:
        lines.append(f"| {v:g} m/s, {h:g} m | {fmt(tpd['JSBSim'])} | " + " | ".join(
            "no trim" if tpd[m] is None else fmt(tpd[m]) for m in models) + " |")
    text = "\n".join(lines) + "\n"
    out = ROOT / ("out" if args.model else "docs") / "jsbsim-derivatives.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
