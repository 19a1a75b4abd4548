"""Fit the C172-like config to JSBSim c172p flights at several conditions; predict others.

    python benchmarks/fit_jsbsim.py          # writes docs/fit-jsbsim.md, docs/fit-jsbsim.png
                                             # and docs/c172-fitted-to-jsbsim.toml (~20 min)
    python benchmarks/fit_jsbsim.py --quick  # two parameter groups, fewer iterations
                                             # (a check of the script: out/fit-jsbsim-quick.md)

Training data: JSBSim's c172p trimmed straight and level at four conditions inside
40-65 m/s and 300-2000 m (flaps up), each flown through a training manoeuvre (elevator
3-2-1-1s and doublets, aileron and rudder doublets, throttle steps), 30 s recorded at
120 Hz and resampled to the 50 Hz simulation step. Held out: four other conditions in the
same range, 40 s each, flown through manoeuvres that are not in the training data
(elevator doublets, aileron 3-2-1-1s, rudder 3-2-1-1s, throttle reductions and
increases). Each fit is output error with 10 s multiple-shooting segments (every flight,
each with its own trim), solved by Levenberg-Marquardt until it converges or reaches
its iteration limit (the table says which); a parameter the data cannot determine is held at
its prior (`fit(unidentifiable="fix")`) and stays there in the later fits. The parameter
groups are added one at a time, each fit starting from the previous one's result, and the
held-out error is reported after each. The propeller speed's residuals are weighted at
20 rad/s, not at the fit's default of 1 rad/s (:data:`WEIGHTS`): flightjax's engine
cannot follow JSBSim's propeller speed after a throttle step (docs/jsbsim-thrust.md), and
weighted at its noise the fit made the propeller inefficient to chase it.

The prediction errors are RMS errors of open-loop predictions from the measured state
with the measured controls (`fj.prediction_error`): over 20 s (each 40 s flight as two
20 s predictions) and over 5 s windows. The goal (issue 18): held-out 20 s predictions
within airspeed 1 m/s, altitude 10 m, pitch 1 deg and roll 3 deg RMS, and 5 s windows
within half of that.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import pathlib
import re
import shlex
import sys
import tempfile
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import flightjax as fj  # noqa: E402
from flightjax import manoeuvres as mn  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: The segments are 10 s: 2 s segments fit the short-period and roll dynamics but leave the
#: trim and the slow modes unseen (held-out 20 s errors of ~10 m/s and ~100 m after the
#: first two groups, `--segment 2`); 15 s gave the same errors as 10 s.
DT, SEGMENT, SECONDS, TRAIN_SECONDS = 0.02, 10.0, 40.0, 30.0
GOAL_20S = {"airspeed": 1.0, "altitude": 10.0, "pitch": 1.0, "roll": 3.0}
UNITS = {"airspeed": "m/s", "altitude": "m", "pitch": "deg", "roll": "deg"}

TRAIN_A = (mn.input_3211("elevator", 0.1, 1.0, 1.0) + mn.doublet("aileron", 0.15, 9.0, 2.0)
           + mn.doublet("rudder", 0.2, 14.0, 2.0) + mn.throttle_step(0.2, 19.0)
           + mn.doublet("elevator", -0.08, 24.0, 1.5))
TRAIN_B = (mn.doublet("elevator", -0.1, 1.0, 1.5) + mn.doublet("rudder", -0.15, 6.0, 1.5)
           + mn.doublet("aileron", -0.12, 11.0, 1.5) + mn.throttle_step(-0.2, 16.0)
           + mn.input_3211("elevator", -0.06, 22.0, 0.8))
#: A training manoeuvre over the throttle's range (``--train-at V:H:E``): a reduction of
#: 0.35 and then an increase of 0.5 (to 0.15 above trim), with a doublet on each axis. The
#: training flights above keep the throttle between 0.53 and 0.97; the held-out ones go
#: down to 0.39, below which a fitted engine extrapolates (docs/identification.md, "The
#: throttle's range").
TRAIN_E = (mn.doublet("elevator", 0.08, 2.0, 2.0) + mn.throttle_step(-0.35, 7.0)
           + mn.doublet("aileron", 0.12, 12.0, 1.5) + mn.throttle_step(0.5, 18.0)
           + mn.doublet("rudder", 0.12, 24.0, 2.0))
HELD_C = (mn.doublet("elevator", 0.12, 2.0, 3.0) + mn.input_3211("aileron", 0.1, 9.0, 0.8)
          + mn.throttle_step(-0.25, 18.0) + mn.doublet("rudder", -0.15, 26.0, 3.0))
HELD_D = (mn.input_3211("rudder", 0.12, 2.0, 0.7) + mn.input_3211("elevator", -0.08, 10.0, 0.7)
          + mn.throttle_step(0.15, 20.0) + mn.doublet("aileron", 0.2, 28.0, 1.0))

#: (airspeed m/s, altitude m, manoeuvre name, manoeuvre)
TRAIN = [(42.0, 500.0, "train A", TRAIN_A), (52.0, 1800.0, "train B", TRAIN_B),
         (60.0, 900.0, "train A", TRAIN_A), (65.0, 1400.0, "train B", TRAIN_B)]
HELD_OUT = [(40.0, 1500.0, "held C", HELD_C), (47.0, 300.0, "held D", HELD_D),
            (55.0, 1000.0, "held C", HELD_C), (63.0, 2000.0, "held D", HELD_D)]

#: The parameter groups, added in this order (patterns of fj.fit; one shared factor or
#: offset per pattern). Positive coefficients are bounded to [1/5, 5] times the config's
#: value (BOUND_FACTOR): a drag area or a lift slope outside that is not the same aircraft.
#: The tail's and the fin's propeller slipstream coefficients (docs/model.md, section 3.10,
#: a flightjax extension; JSBSim's c172p scales its elevator and rudder moments with the
#: slipstream's dynamic pressure) are fitted with the pitch and the lateral group, from 0
#: (the config has none: YASim's model) within SLIPSTREAM_BOUNDS; the rate factors
#: (section 3.12) from 1 and the wing's effective dihedral (section 3.11) from the config's
#: 1.7 deg, within RATE_FACTOR_BOUNDS and DIHEDRAL_BOUNDS.
GROUPS = [
    ("lift, drag and thrust", ["wing*.c0", "wing*.cz", "wing*.cz0", "fuselage.c0",
                               "landing_gear.c0", "prop.J0", "prop.F0",
                               "prop.engine.power_sl"]),
    ("pitch: tail, elevator, the tail's slipstream and rate factor",
     ["htail*.cz", "htail*.cz0", "htail*.control_gain[0]", "htail*.slipstream",
      "htail*.rate_factor"]),
    ("lateral-directional: fin, aileron, rudder and the fin's slipstream",
     ["fin*.cz", "fin*.cz0", "wing*.control_gain[1]", "fin*.control_gain[2]",
      "fin*.slipstream"]),
    ("roll: the wing's effective dihedral and rate factor",
     ["wing*.dihedral", "wing*.rate_factor"]),
]
SLIPSTREAM_BOUNDS = (0.0, 1.5)
#: The wing's effective dihedral (docs/model.md, section 3.11), rad: from flat to 11.5 deg.
#: YASim's wing rolls against a sideslip through its dihedral only; the config's 1.7 deg
#: gives half of JSBSim's c172p's rolling moment due to sideslip
#: (docs/jsbsim-derivatives.md), which includes the high wing's interference with the
#: fuselage.
DIHEDRAL_BOUNDS = (0.0, 0.2)
#: The rate factors (docs/model.md, section 3.12), from 1 (YASim's model): the tail's
#: stands for the downwash's lag (``1 + d epsilon / d alpha``, at most 2), the wing's for a
#: rolling wing's lower lift slope (below strip theory's 1). JSBSim's c172p has about
#: twice the config's pitch damping and half its roll damping (docs/jsbsim-derivatives.md).
RATE_FACTOR_BOUNDS = {"htail": (1.0, 2.0), "wing": (0.3, 1.0)}
#: The held-out errors and the fitted model's pitch-moment residuals at JSBSim's trim
#: without the slipstream: this script (``--no-slipstream``, the same fits without the
#: two slipstream coefficients), out/fit-jsbsim-no-slipstream.md of
#: :data:`WITHOUT_SLIPSTREAM_RUN`. Pooled and worst held-out condition, 20 s and 5 s:
#: airspeed m/s, altitude m, pitch deg, roll deg; dq/dt deg/s^2 and flightjax's trim
#: elevator per condition (TRAIN + HELD_OUT; None: no trim).
WITHOUT_SLIPSTREAM = {
    "held 20 s": (1.64, 12.5, 1.91, 1.82), "worst 20 s": (1.95, 15.8, 2.34, 2.25),
    "held 5 s": (0.866, 1.33, 0.808, 0.867), "worst 5 s": (1.15, 1.61, 1.16, 1.09),
    "dq/dt": (-19.3, -22.6, -29.2, -31.4, -20.8, -21.8, -25.8, -29.0),
    "dr/dt": (-0.826, -0.969, -1.39, -1.49, -0.643, -1.03, -1.19, -1.32),
    "elevator": (-0.0495, -0.148, -0.24, None, 0.0311, -0.132, -0.199, -0.237),
}
WITHOUT_SLIPSTREAM_RUN = ("2026-12-24, after the recorder's altitude fix, the propeller speed "
                          "weighted at 20 rad/s (WEIGHTS)")
BOUND_FACTOR = 5.0
#: ``--yasim-engine``: YASim's piston engine at the c172p's rated speed (its Lycoming
#: O-320's 2700 rpm), and the bounds of its fitted closed-throttle manifold-pressure
#: fraction; below 0 the torque vanishes at a throttle above closed, as JSBSim's engine
#: does (its friction and pumping losses, docs/jsbsim-derivatives.md): a law outside
#: YASim's range (docs/model.md, 4.16), which flightjax evaluates and loads.
YASIM_ENGINE_RPM, MIN_THROTTLE_BOUNDS = 2700.0, (-0.9, 0.9)
#: Iterations per fit (and per refit after holding a parameter at its prior) and the
#: relative tolerance of the convergence test (the loss's and the step's stall).
STEPS, TOL = 60, 1e-5
#: Residual weights of the fits (``fj.fit(weights=)``; the others at their defaults). The
#: propeller speed at 20 rad/s instead of 1: flightjax's engines answer a throttle step
#: with a fifth to a half of JSBSim's change of propeller speed, its thrust 3.6-5.7 times sooner
#: (docs/jsbsim-thrust.md), and at 1 rad/s its residuals were about 40 % of the training loss;
#: the fit then raised the engine's power to 2.1 times the rated 119 kW and ran the
#: propeller at an efficiency of 0.57 (JSBSim's c172p: 0.84 at 55 m/s and 1000 m) to make
#: the speed swing more. At 20 rad/s the same held-out errors, with the power at 1.1 times
#: the rating and an efficiency of 0.85 (docs/identification.md, 2026-12-24).
WEIGHTS = {"prop_omega": 20.0}


#: The JSBSim model flown: c172p, or (``--jsbsim-free-stream-controls``, ``--jsbsim-drop``)
#: a copy of it written by :func:`jsbsim_copy`.
MODEL = ["c172p"]


#: ``--jsbsim-symmetric-controls``: c172p's control travels (deg, nose-up or left-roll
#: command first) and the symmetric ones of the same total travel that replace them
SYMMETRIC_TRAVEL = {"Elevator Control": ((-28, 23), 25.5),
                    "Left Aileron Control": ((-20, 15), 17.5),
                    "Right Aileron Control": ((-20, 15), 17.5)}


def jsbsim_copy(folder, *, free_stream_controls=False, drop=(),
                symmetric_controls=False) -> pathlib.Path:
    """JSBSim's c172p, modified, as a model file in `folder` (a diagnostic: take a term out
    of the reference and see how much of the fit's error goes with it).

    - `free_stream_controls`: the elevator and rudder moments (``Cmde``, ``Cndr``, the
      only terms that use the propeller's induced dynamic pressure ``qbar-induced-psf``)
      at the free stream's dynamic pressure (flightjax's slipstream term acts on a whole
      surface, not on its deflection alone).
    - `drop`: names of aerodynamic coefficients left out (``"Cmadot"``: the pitching
      moment of the angle-of-attack rate, the wing's downwash reaching the tail late, which
      YASim's model has no term for).
    - `symmetric_controls`: the elevator's and the ailerons' travel made symmetric
      (:data:`SYMMETRIC_TRAVEL`): JSBSim maps a command of -1..0 and 0..1 to different
      angles, a kink that flightjax's linear control gain cannot represent.
    """
    import jsbsim

    text = (pathlib.Path(jsbsim.__file__).parent / "aircraft" / "c172p" / "c172p.xml"
            ).read_text()
    where = f"c172p.xml of JSBSim {jsbsim.__version__}"
    if free_stream_controls:
        uses = "<property>aero/function/qbar-induced-psf</property>"
        if text.count(uses) != 2:
            raise RuntimeError(f"{where}: expected the induced dynamic pressure in two "
                               f"terms, found {text.count(uses)}")
        text = text.replace(uses, "<property>aero/qbar-psf</property>")
    if symmetric_controls:
        for block_name, ((lo, hi), half) in SYMMETRIC_TRAVEL.items():
            m = re.search(rf'<aerosurface_scale name="{block_name}">.*?</aerosurface_scale>',
                          text, re.S)
            old_range = f"<min>{lo}</min>"
            if m is None or old_range not in m.group(0) or f"<max>{hi}</max>" not in m.group(0):
                raise RuntimeError(f"{where}: no {block_name!r} with travel {lo}..{hi} deg")
            text = text.replace(m.group(0), m.group(0).replace(
                old_range, f"<min>{-half}</min>").replace(f"<max>{hi}</max>",
                                                           f"<max>{half}</max>"))
    for name in drop:
        block = re.search(rf'[ \t]*<function name="aero/coefficient/{re.escape(name)}">'
                          r".*?</function>\n", text, re.S)
        if block is None or "<function" in block.group(0)[1:].split(">", 1)[1]:
            raise RuntimeError(f"{where}: no plain coefficient {name!r}")
        text = text.replace(block.group(0), "")
    tag = "-".join((["free-stream-controls"] if free_stream_controls else [])
                   + (["symmetric-controls"] if symmetric_controls else [])
                   + [f"no-{n}" for n in drop]) or "copy"
    path = pathlib.Path(folder) / f"c172p-{tag}.xml"
    path.write_text(text)
    return path


def without_throttle(manoeuvre):
    """`manoeuvre` with its throttle steps left out (``--no-throttle-steps``: the throttle
    held at trim, a diagnostic of how much of the error the throttle response makes)."""
    return mn.Manoeuvre(tuple(i for i in manoeuvre.inputs if i.channel != "throttle"),
                        manoeuvre.stop_alpha_rad)


def lag_throttle(flight, tau):
    """`flight` with its throttle passed through a first-order lag of time constant `tau`
    (s), settled at the first sample (``--throttle-lag``: JSBSim's piston engine lags its
    manifold pressure by 1 s, ``ManifoldPressureLag`` of FGPiston, which flightjax's
    engine laws do not). Exact for the throttle held over each sample interval; each
    interval's value is the lag's mean over it, which the rollout then holds."""
    if tau <= 0:
        return flight
    t, u = np.asarray(flight.t), np.asarray(flight.throttle, dtype=float)
    out, s = np.empty_like(u), u[0]
    for k, h in enumerate(np.diff(t, append=t[-1] + (t[-1] - t[-2]))):
        x = h / tau
        out[k] = u[k] + (s - u[k]) * (-np.expm1(-x) / x)
        s = u[k] + (s - u[k]) * np.exp(-x)
    return flight.replace(throttle=out)


#: ``--thrust-from-jsbsim``: the thrust at a "throttle" of 1 of the model's thrusters (N;
#: above any thrust of JSBSim's c172p in these flights) and JSBSim's properties recorded
#: for it (its propeller's thrust and rolling moment on the airframe), with their units.
THRUST_SCALE = 4000.0
JSBSIM_THRUST, JSBSIM_PROP_ROLL = "propulsion/engine/thrust-lbs", "moments/l-prop-lbsft"


def record(conditions, seconds, thrust_from_jsbsim=False):
    """JSBSim's flights at `conditions`. `thrust_from_jsbsim`: each flight's throttle is
    replaced by JSBSim's propeller thrust over :data:`THRUST_SCALE` (its trim metadata
    too), and its propeller speed dropped: the input of :func:`thrust_oracle`'s model."""
    if not thrust_from_jsbsim:
        return [fj.jsbsim.record(MODEL[0], m, seconds=seconds, airspeed_mps=v, altitude_m=h)
                for v, h, _, m in conditions]
    from flightjax._io.jsbsim import FT, LBF

    out = []
    for v, h, _, m in conditions:
        f, p = fj.jsbsim.record(MODEL[0], m, seconds=seconds, airspeed_mps=v, altitude_m=h,
                                properties=(JSBSIM_THRUST, JSBSIM_PROP_ROLL))
        frac = p[JSBSIM_THRUST] * LBF / THRUST_SCALE
        if not 0 <= frac.min() <= frac.max() <= 1:
            raise RuntimeError(f"JSBSim's thrust at {v:g} m/s, {h:g} m leaves 0.."
                               f"{THRUST_SCALE:g} N: {frac.min() * THRUST_SCALE:.0f}.."
                               f"{frac.max() * THRUST_SCALE:.0f} N")
        md = dict(f.metadata, trim_throttle=float(frac[0]),
                  jsbsim_trim_throttle=f.metadata["trim_throttle"],
                  prop_roll_arm_m=float(-p[JSBSIM_PROP_ROLL][0] * FT
                                        / p[JSBSIM_THRUST][0]))
        out.append(f.replace(throttle=frac, prop_omega=None, metadata=md))
    return out


def thrust_oracle(aircraft, roll_arm_m):
    """`aircraft` with its propeller and engine replaced by thrusters on the throttle
    (``--thrust-from-jsbsim``, a diagnostic: with JSBSim's own thrust as the input, the
    fit and the predictions test the rest of the model alone). One thruster of
    :data:`THRUST_SCALE` at the hub along the propeller's axis (so the recorded throttle,
    JSBSim's thrust over the scale, gives JSBSim's thrust on the thrust line), and a pair
    at +-1 m span pushing up and down whose rolling moment is `roll_arm_m` times the
    thrust: the propeller's torque reaction, proportional to the thrust (its ratio fitted,
    ``torque*.thrust``; JSBSim's is its torque over its thrust). No slipstream, no
    gyroscopic moment, no propeller speed."""
    hub = np.asarray(aircraft.propellers.position_b[0])
    axis = np.asarray(aircraft.propellers.axis_b[0])
    pair = roll_arm_m * THRUST_SCALE / 2
    thrusters = fj.Thruster.stack([
        fj.Thruster(THRUST_SCALE, position_b=hub, axis_b=axis, name="thrust"),
        fj.Thruster(pair, position_b=(hub[0], 1.0, hub[2]), axis_b=(0.0, 0.0, -1.0)),
        fj.Thruster(pair, position_b=(hub[0], -1.0, hub[2]), axis_b=(0.0, 0.0, 1.0))])
    return dataclasses.replace(aircraft, propellers=None, engines=None, propeller_names=(),
                               thrusters=thrusters,
                               thruster_names=("thrust", "torque.right", "torque.left")
                               ).checked()


def errors(aircraft, flights):
    """Per flight and pooled: 20 s and 5 s prediction errors."""
    per = [(fj.prediction_error(aircraft, f, horizon=20.0, dt=DT),
            fj.prediction_error(aircraft, f, horizon=5.0, dt=DT)) for f in flights]
    pooled = (fj.prediction_error(aircraft, flights, horizon=20.0, dt=DT),
              fj.prediction_error(aircraft, flights, horizon=5.0, dt=DT))
    return per, pooled


def bounded(config, patterns, extra=None):
    """:class:`fj.Param` of each pattern, bounded (positive coefficients) from the config;
    `extra`: ``{pattern: (lo, hi)}``, explicit bounds."""
    out = []
    for p in patterns:
        if extra and p in extra:
            out.append(fj.Param(p, bounds=extra[p]))
        elif p.endswith((".slipstream", ".control_slipstream")):
            out.append(fj.Param(p, bounds=SLIPSTREAM_BOUNDS))
        elif p.endswith(".dihedral"):
            out.append(fj.Param(p, bounds=DIHEDRAL_BOUNDS))
        elif p.endswith(".rate_factor") and p.split("*")[0] in RATE_FACTOR_BOUNDS:
            out.append(fj.Param(p, bounds=RATE_FACTOR_BOUNDS[p.split("*")[0]]))
        else:
            out.append(_bounded_from_config(config, p))
    return out


def _bounded_from_config(config, p):
    space = fj.ParameterSpace(config, [p])
    if space.transforms[0] == "log":  # (a negative control gain: bounds negative)
        v = float(space.values(np.zeros(1))[0])
        return fj.Param(p, bounds=tuple(sorted((v / BOUND_FACTOR, v * BOUND_FACTOR))))
    return fj.Param(p)


def yasim_engine(aircraft, throttle_slopes=1):
    """`aircraft` with its piston engine replaced by YASim's (:class:`fj.YasimPistonEngine`)
    of the same sea-level power at :data:`YASIM_ENGINE_RPM`, with a throttle law of
    `throttle_slopes` equal slopes (docs/model.md, equation 4.27: YASim's line)."""
    return aircraft.replace(engines=fj.YasimPistonEngine.stack([
        fj.YasimPistonEngine(float(p), YASIM_ENGINE_RPM * np.pi / 30,
                             throttle_slopes=np.ones(throttle_slopes))
        for p in np.atleast_1d(aircraft.engines.power_sl)]))


def trims(aircraft, conditions, flights):
    """flightjax's trim against JSBSim's at each condition (alpha, throttle, elevator,
    aileron, rudder)."""
    rows = []
    for (v, h, _, _), f in zip(conditions, flights, strict=True):
        md = f.metadata
        js = [np.degrees(md["trim_alpha_rad"]), md["trim_throttle"], md["trim_elevator"],
              md["trim_aileron"], md["trim_rudder"]]
        try:
            r = fj.trim(aircraft, v, h)
            c = r.controls
            ours = [np.degrees(float(r.alpha)), float(c.throttle), float(c.elevator),
                    float(c.aileron), float(c.rudder)]
        except fj.TrimError as e:
            ours = [str(e).split(":")[1].strip()[:40]] + [""] * 4
        rows.append((v, h, js, ours))
    return rows


def equilibrium_residuals(aircraft, conditions, flights):
    """flightjax's accelerations at JSBSim's trimmed state with JSBSim's trim controls (the
    first sample of each recording): body-axis ``du/dt, dw/dt`` (m/s^2) and ``dp/dt,
    dq/dt, dr/dt`` (deg/s^2). Zero where the model balances the forces JSBSim balances."""
    import jax.numpy as jnp

    mp = aircraft.mass_properties()
    rows = []
    for (v, h, _, _), f in zip(conditions, flights, strict=True):
        s0 = f.initial_state()
        c = f.controls(1)
        c0 = jax.tree.map(lambda x: x[0] if jnp.ndim(x) else x, c)
        d = fj.state_derivative(aircraft, mp, s0, c0, jnp.zeros(3))
        R = fj.rotations.quat_to_matrix(s0.q_wb)
        a_b = np.asarray(R.T @ d.v_w)
        w = np.degrees(np.asarray(d.omega_b))
        rows.append((v, h, [a_b[0], a_b[2], w[0], w[1], w[2]]))
    return rows


def before_after(held, trim_rows, residual_rows, res):
    """The section comparing the fits without the slipstream coefficients
    (:data:`WITHOUT_SLIPSTREAM`, stored) and with them (this run)."""
    per, (p20, p5) = held
    now = {"held 20 s": [getattr(p20, k) for k in GOAL_20S],
           "worst 20 s": [max(getattr(f[0], k) for f in per) for k in GOAL_20S],
           "held 5 s": [getattr(p5, k) for k in GOAL_20S],
           "worst 5 s": [max(getattr(f[1], k) for f in per) for k in GOAL_20S]}
    k = {n: res.values[res.names.index(n)] for n in ("htail*.slipstream", "fin*.slipstream")
         if n in res.names}
    lines = ["", "## Before/after the slipstream extension", "",
             "The same fits without the two slipstream coefficients (`python "
             f"benchmarks/fit_jsbsim.py --no-slipstream`; the stored figures of "
             f"{WITHOUT_SLIPSTREAM_RUN}) and with them (this run; docs/model.md, section "
             "3.10). "
             "Fitted slipstream coefficients: "
             + (", ".join(f"`{n}` = {v:.3g}" for n, v in k.items()) or "none") + ".", "",
             "| held-out error | airspeed [m/s] | altitude [m] | pitch [deg] | roll [deg] |",
             "|---|---|---|---|---|"]
    for key in ("held 20 s", "worst 20 s", "held 5 s", "worst 5 s"):
        name = key.replace("held", "pooled").replace("worst", "worst condition,")
        cells = " | ".join(f"{fmt(a)} / {fmt(b)}" for a, b in
                           zip(WITHOUT_SLIPSTREAM[key], now[key], strict=True))
        lines.append(f"| {name}, before / after | {cells} |")
    lines += ["", "At JSBSim's trimmed states with JSBSim's trim controls (the equilibrium "
              "table above), before / after: the fitted model's pitch and yaw "
              "accelerations, and flightjax's own trim elevator against JSBSim's.", "",
              "| condition | dq/dt [deg/s^2] | dr/dt [deg/s^2] | trim elevator, JSBSim | "
              "trim elevator, before / after |", "|---|---|---|---|---|"]
    for i, ((v, h, js, ours), (_, _, acc)) in enumerate(zip(trim_rows, residual_rows,
                                                             strict=True)):
        old_e = WITHOUT_SLIPSTREAM["elevator"][i]
        lines.append(f"| {v:g} m/s, {h:g} m | {fmt(WITHOUT_SLIPSTREAM['dq/dt'][i])} / "
                     f"{fmt(acc[3])} | {fmt(WITHOUT_SLIPSTREAM['dr/dt'][i])} / "
                     f"{fmt(acc[4])} | {fmt(js[2])} | "
                     f"{'no trim' if old_e is None else fmt(old_e)} / "
                     f"{'no trim' if isinstance(ours[2], str) else fmt(ours[2])} |")
    return lines


def fmt(x, digits=3):
    return x if isinstance(x, str) else f"{x:.{digits}g}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="two parameter groups and 10 iterations (a check, not the figures)")
    ap.add_argument("--segment", type=float, default=SEGMENT,
                    help=f"multiple-shooting segment length, s (default {SEGMENT:g}; another "
                    "value writes out/fit-jsbsim-segment<S>.md, not the docs)")
    ap.add_argument("--jsbsim-mass", action="store_true",
                    help="start from the config with JSBSim's c172p mass and inertia "
                    "(Aircraft.with_mass_properties)")
    ap.add_argument("--yasim-engine", action="store_true",
                    help="replace the config's engine by YASim's piston engine (constant "
                    "torque at a throttle setting, equations 4.16-4.17) at the same power "
                    f"and {YASIM_ENGINE_RPM:g} rpm, and fit its min_throttle within "
                    f"{MIN_THROTTLE_BOUNDS}")
    ap.add_argument("--unidentifiable", choices=("fix", "fix-if-free", "report"),
                    default="fix",
                    help="fj.fit's rule for a parameter the data cannot determine (default "
                    "fix; fix-if-free undoes a hold that raises the loss; report holds "
                    "nothing and only reports it: use with --bounds)")
    ap.add_argument("--steady-start", action="store_true",
                    help="weigh each training flight's trim too: the model's accelerations "
                    "at its first sample (JSBSim's trimmed state and controls), "
                    "fj.fit(steady_start=True), at the weights accel_b and omega_dot_b")
    ap.add_argument("--throttle-slopes", type=int, default=0, metavar="K",
                    help="with --yasim-engine: fit its throttle law (docs/model.md, equation "
                    "4.27) as K slopes over equal throttle intervals, from YASim's line, as a "
                    "group of its own after the first; the first slope (closed throttle) is "
                    "the scale's reference (held)")
    ap.add_argument("--extra", action="append", default=[], metavar="PATTERN=LO:HI[@G]",
                    help="also fit PATTERN, bounded to [LO, HI], with parameter group G "
                    f"(1..{len(GROUPS)}; default 1); repeatable")
    ap.add_argument("--bounds", action="append", default=[], metavar="PATTERN=LO:HI",
                    help="bound a fitted pattern to [LO, HI] instead of its default bounds "
                    "(e.g. prop.engine.power=107e3:131e3, the rated power to 10 %%); "
                    "repeatable")
    ap.add_argument("--hold", action="append", default=[], metavar="PATTERN",
                    help="leave a pattern of the groups out of the fits: the config's value "
                    "stays (e.g. prop.engine.power_sl, the engine's rated power)")
    ap.add_argument("--weight", action="append", default=[], metavar="CHANNEL=SIGMA",
                    help="a residual weight of fj.fit (the channel's standard deviation, "
                    f"e.g. prop_omega=1 in rad/s; default {WEIGHTS})")
    ap.add_argument("--no-slipstream", action="store_true",
                    help="leave out the slipstream coefficients (the fits before the "
                    "extension; writes out/fit-jsbsim-no-slipstream.md, not the docs)")
    ap.add_argument("--train-at", action="append", default=[], metavar="V:H:M",
                    help="also train on JSBSim's flight at V m/s and H m through training "
                    "manoeuvre M (A, B or E: E spans the throttle's range); repeatable "
                    "(the held-out flights stay the same)")
    ap.add_argument("--control-slipstream", action="store_true",
                    help="fit the tail's and the fin's control slipstream (the deflection's "
                    "force alone washed, docs/model.md, equation 3.16a: JSBSim's structure) "
                    "instead of their whole-surface slipstream coefficients")
    ap.add_argument("--jsbsim-free-stream-controls", action="store_true",
                    help="fly a copy of JSBSim's c172p whose elevator and rudder moments "
                    "do not see the propeller's slipstream (a diagnostic; jsbsim_copy)")
    ap.add_argument("--jsbsim-symmetric-controls", action="store_true",
                    help="fly a copy of JSBSim's c172p whose elevator and aileron travel "
                    "is symmetric (a diagnostic; jsbsim_copy)")
    ap.add_argument("--jsbsim-drop", action="append", default=[], metavar="COEFFICIENT",
                    help="fly a copy of JSBSim's c172p without this aerodynamic coefficient "
                    "(e.g. Cmadot; a diagnostic; repeatable)")
    ap.add_argument("--throttle-lag", type=float, default=0.0, metavar="SECONDS",
                    help="pass every recorded throttle through a first-order lag of this "
                    "time constant before fitting and predicting (a diagnostic: JSBSim's "
                    "engine lags its manifold pressure by 1 s)")
    ap.add_argument("--no-throttle-steps", action="store_true",
                    help="leave the throttle steps out of every manoeuvre (a diagnostic)")
    ap.add_argument("--method", choices=("output_error", "equation_error"),
                    default="output_error",
                    help="the fits' estimator (fj.fit(method=); default output_error); the "
                    "predictions are open-loop either way")
    ap.add_argument("--thrust-from-jsbsim", action="store_true",
                    help="replace the model's propeller and engine by thrusters driven by "
                    "JSBSim's recorded thrust (a diagnostic: thrust_oracle); no slipstream "
                    "and no propeller coefficients are fitted")
    args = ap.parse_args()
    for e in args.train_at:
        try:
            v, h, m = e.split(":")
            TRAIN.append((float(v), float(h), f"train {m}",
                          {"A": TRAIN_A, "B": TRAIN_B, "E": TRAIN_E}[m]))
        except (ValueError, KeyError):
            ap.error(f"--train-at: expected V:H:M with M in A, B, E, got {e!r}")
    if args.no_throttle_steps:
        TRAIN[:] = [(v, h, f"{n}, no throttle", without_throttle(m)) for v, h, n, m in TRAIN]
        HELD_OUT[:] = [(v, h, f"{n}, no throttle", without_throttle(m))
                       for v, h, n, m in HELD_OUT]
    if args.jsbsim_free_stream_controls or args.jsbsim_drop or args.jsbsim_symmetric_controls:
        MODEL[0] = str(jsbsim_copy(tempfile.mkdtemp(prefix="fit-jsbsim-"),
                                   free_stream_controls=args.jsbsim_free_stream_controls,
                                   drop=args.jsbsim_drop,
                                   symmetric_controls=args.jsbsim_symmetric_controls))
    groups = list(GROUPS[:2] if args.quick else GROUPS)
    if args.no_slipstream or args.thrust_from_jsbsim:
        groups = [(name, [p for p in pats if not p.endswith(".slipstream")])
                  for name, pats in groups]
    elif args.control_slipstream:
        groups = [(name, [p.replace(".slipstream", ".control_slipstream") for p in pats])
                  for name, pats in groups]
    if args.thrust_from_jsbsim:  # the thrust is the input; the torque's ratio is fitted
        groups = [(name, [p for p in pats if not p.startswith("prop.")]
                   + (["torque*.thrust"] if i == 0 else [])) for i, (name, pats) in
                  enumerate(groups)]
    for p in args.hold:
        if not any(p in pats for _, pats in groups):
            ap.error(f"--hold: {p!r} is not in the fitted groups")
        groups = [(name, [q for q in pats if q != p]) for name, pats in groups]
    steps = 10 if args.quick else STEPS
    segment = args.segment
    extra, extra_group = {}, {}
    for e in args.extra:
        try:
            pattern, rest = e.split("=")
            bounds, _, g = rest.partition("@")
            lo, hi = (float(b) for b in bounds.split(":"))
            extra[pattern], extra_group[pattern] = (lo, hi), int(g or 1) - 1
            if not 0 <= extra_group[pattern] < len(GROUPS):
                raise ValueError
        except ValueError:
            ap.error(f"--extra: expected PATTERN=LO:HI[@G] with G in 1..{len(GROUPS)}, "
                     f"got {e!r}")
    override = {}
    for e in args.bounds:
        try:
            pattern, bounds = e.split("=")
            lo, hi = (float(b) for b in bounds.split(":"))
            if not lo < hi:
                raise ValueError
        except ValueError:
            ap.error(f"--bounds: expected PATTERN=LO:HI with LO < HI, got {e!r}")
        if pattern in extra:
            ap.error(f"--bounds: {pattern!r} is an --extra pattern: give its bounds there")
        override[pattern] = (lo, hi)  # a pattern already in a group (checked below)
    weights = dict(WEIGHTS)
    for e in args.weight:
        try:
            k, v = e.split("=")
            weights[k] = float(v)
        except ValueError:
            ap.error(f"--weight: expected CHANNEL=SIGMA, got {e!r}")
    variant = [name for name, on in (("jsbsim-free-stream-controls",
                                      args.jsbsim_free_stream_controls),
                                     ("jsbsim-symmetric-controls",
                                      args.jsbsim_symmetric_controls),
                                     *((f"jsbsim-no-{n}", True) for n in args.jsbsim_drop),
                                     ("no-throttle-steps", args.no_throttle_steps),
                                     ("thrust-from-jsbsim", args.thrust_from_jsbsim),
                                     ("equation-error", args.method == "equation_error"),
                                     (f"throttle-lag{args.throttle_lag:g}",
                                      args.throttle_lag > 0),
                                     *((f"hold-{p}", True) for p in args.hold),
                                     ("no-slipstream", args.no_slipstream),
                                     ("control-slipstream", args.control_slipstream),
                                     ("jsbsim-mass", args.jsbsim_mass),
                                     ("yasim-engine", args.yasim_engine),
                                     (f"throttle-slopes{args.throttle_slopes}",
                                      args.throttle_slopes > 1),
                                     ("fix-if-free", args.unidentifiable == "fix-if-free"),
                                     ("hold-nothing", args.unidentifiable == "report"),
                                     ("steady-start", args.steady_start))
               if on]
    variant += [f"{p}={lo:g}:{hi:g}@{extra_group[p] + 1}" for p, (lo, hi) in extra.items()]
    variant += [f"bounds-{p}={lo:g}:{hi:g}" for p, (lo, hi) in override.items()]
    variant += [f"train-at-{e}" for e in args.train_at]
    variant += [f"weight-{k}={v:g}" for k, v in weights.items() if WEIGHTS.get(k) != v]
    official = not args.quick and segment == SEGMENT and not variant
    cfg = fj.load_aircraft(ROOT / "configs" / "c172.toml")
    if args.jsbsim_mass:
        wb = fj.jsbsim.trim_point(MODEL[0], TRAIN[0][0], TRAIN[0][1])
        cfg = dataclasses.replace(cfg, aircraft=cfg.aircraft.with_mass_properties(
            wb["mass_kg"], wb["inertia_b_kgm2"]))
    if args.throttle_slopes and not args.yasim_engine:
        ap.error("--throttle-slopes: needs --yasim-engine")
    if not 0 <= args.throttle_slopes <= 16:
        ap.error("--throttle-slopes: K must be in 1..16")
    if args.yasim_engine:
        k_slopes = max(args.throttle_slopes, 1)
        cfg = dataclasses.replace(cfg, aircraft=yasim_engine(cfg.aircraft, k_slopes))
        groups = [(name, [p.replace("engine.power_sl", "engine.power") for p in pats])
                  for name, pats in groups]
        extra = {"prop.engine.min_throttle": MIN_THROTTLE_BOUNDS, **extra}
        extra_group["prop.engine.min_throttle"] = 0
    for p, g in extra_group.items():
        if g < len(groups):
            groups[g] = (groups[g][0], groups[g][1] + [p])
    if args.throttle_slopes > 1:
        # a group of its own after the first (whose fit, with its holds, stays that of
        # --yasim-engine). The first interval's slope is the reference (held): the
        # closed-throttle end, which the flights see least; a slope the data cannot
        # determine is then held equal to it (its prior, 1), a local choice (the law is
        # normalised by the slopes' sum)
        groups.insert(1, ("the engine's throttle law (equation 4.27)",
                          [f"prop.engine.throttle_slopes[{k}]"
                           for k in range(1, args.throttle_slopes)]))
    for p in override:
        if not any(p in pats for _, pats in groups):
            ap.error(f"--bounds: {p!r} is not in the fitted groups")
    extra = {**extra, **override}
    t0 = time.perf_counter()
    train = record(TRAIN, TRAIN_SECONDS, args.thrust_from_jsbsim)
    held = record(HELD_OUT, SECONDS, args.thrust_from_jsbsim)
    if args.thrust_from_jsbsim:
        arms = [f.metadata["prop_roll_arm_m"] for f in train + held]
        print(f"JSBSim's propeller rolling moment over its thrust at the trims: "
              f"{min(arms):.3f}..{max(arms):.3f} m", file=sys.stderr)
        cfg = dataclasses.replace(cfg, aircraft=thrust_oracle(
            cfg.aircraft, train[0].metadata["prop_roll_arm_m"]))
    train = [lag_throttle(f, args.throttle_lag) for f in train]
    held = [lag_throttle(f, args.throttle_lag) for f in held]
    t_rec = time.perf_counter() - t0
    before = {"train": errors(cfg.aircraft, train), "held": errors(cfg.aircraft, held)}
    aircraft, selected, stages, results = cfg.aircraft, [], [], []
    t0 = time.perf_counter()
    held_at_prior: list[str] = []  # by an earlier stage: they stay at their value
    for name, patterns in groups:
        selected = [p for p in selected + patterns if p not in held_at_prior]
        t1 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fj.IdentifiabilityWarning)
            res = fj.fit(aircraft, train, bounded(cfg.aircraft, selected, extra), dt=DT,
                         segment_seconds=segment, steps=steps, tol=TOL, method=args.method,
                         weights=weights, unidentifiable=args.unidentifiable,
                         steady_start=args.steady_start,
                         callback=lambda i, loss, g: print(f"  {name}: iteration {i}: loss "
                                                           f"{loss:.5g}", file=sys.stderr))
        aircraft = res.aircraft
        held_at_prior += list(res.fixed)
        e_tr, e_ho = errors(aircraft, train)[1], errors(aircraft, held)[1]
        stages.append((name, len(selected), res, time.perf_counter() - t1, e_tr, e_ho,
                       list(held_at_prior)))
        results.append(res)
        print(f"{name}: {res.message}; held out 20 s: {e_ho[0]}\n{res.table()}",
              file=sys.stderr)  # (the parameters after each group: a stopped run keeps them)
    t_fit = time.perf_counter() - t0
    after = {"train": errors(aircraft, train), "held": errors(aircraft, held)}
    suffix = "-".join((["quick"] if args.quick else []) + variant
                      + ([f"segment{segment:g}"] if segment != SEGMENT else []))
    out = (ROOT / "docs" / "fit-jsbsim.md" if official
           else ROOT / "out" / f"fit-jsbsim-{re.sub(r'[^A-Za-z0-9.@-]+', '_', suffix)}.md")
    saved = (ROOT / "docs" / "c172-fitted-to-jsbsim.toml" if official
             else out.with_suffix(".toml"))
    saved.parent.mkdir(exist_ok=True)
    fj.save_aircraft(aircraft, saved, name="c172-like fitted to JSBSim c172p (4 conditions)",
                     cruise_speed=55.0, cruise_altitude=1000.0)
    doc = __doc__.strip().split("\n\n")
    lines = ["# Fitting the C172-like config to JSBSim c172p flights at several conditions", "",
             f"Measured {datetime.date.today().isoformat()} with "
             f"`{shlex.join(['python', 'benchmarks/fit_jsbsim.py', *sys.argv[1:]])}` (float64; "
             f"recording {t_rec:.0f} s, fits {t_fit:.0f} s on 2 cores).", "",
             doc[2].replace("\n", " "), "", doc[3].replace("\n", " "), "",
             "## Held-out prediction error against the goal", ""]
    final20, final5 = after["held"][1]
    lines += ["| channel | goal, 20 s | held out 20 s, before | held out 20 s, after | "
              "worst held-out condition, 20 s | goal, 5 s | held out 5 s, after | met |",
              "|---|---|---|---|---|---|---|---|"]
    for k, g in GOAL_20S.items():
        worst = max(getattr(p[0], k) for p in after["held"][0])
        ok = getattr(final20, k) <= g and getattr(final5, k) <= g / 2
        lines.append(f"| {k} [{UNITS[k]}] | {g:g} | {fmt(getattr(before['held'][1][0], k))} | "
                     f"{fmt(getattr(final20, k))} | {fmt(worst)} | {g / 2:g} | "
                     f"{fmt(getattr(final5, k))} | {'yes' if ok else 'no'} |")
    lines += ["", "## How the error moved with each parameter group", "",
              "Pooled RMS over the training flights and over the held-out flights (20 s "
              "predictions; 5 s windows in brackets).", "",
              "| stage | parameters | fit | train: airspeed, altitude, pitch, roll | "
              "held out: airspeed, altitude, pitch, roll | fixed at prior |",
              "|---|---|---|---|---|---|"]

    def four(e20, e5):
        return ", ".join(f"{fmt(getattr(e20, k))} ({fmt(getattr(e5, k))})" for k in GOAL_20S)

    lines.append(f"| config (no fit) | 0 | | {four(*before['train'][1])} | "
                 f"{four(*before['held'][1])} | |")
    for name, n, res, t, e_tr, e_ho, fixed in stages:
        kept = f"; kept (a hold cost the fit): {', '.join(res.kept)}" if res.kept else ""
        lines.append(f"| + {name} | {n} | "
                     f"{res.message.split('; held')[0].split('; kept')[0]}, loss "
                     f"{res.loss_history[0]:.4g} -> {res.loss_history[-1]:.4g}, {t:.0f} s | "
                     f"{four(*e_tr)} | {four(*e_ho)} | {', '.join(fixed) or 'none'}{kept} |")
    lines += ["", "## Per flight (after the last fit; before it in brackets)", "",
              "| flight | condition | manoeuvre | 20 s: airspeed, altitude, pitch, roll | "
              "5 s: airspeed, altitude, pitch, roll |", "|---|---|---|---|---|"]
    for kind, conds in (("train", TRAIN), ("held", HELD_OUT)):
        for i, (v, h, mname, _) in enumerate(conds):
            a20, a5 = after[kind][0][i]
            b20, b5 = before[kind][0][i]
            c20 = ", ".join(f"{fmt(getattr(a20, k))} ({fmt(getattr(b20, k))})" for k in GOAL_20S)
            c5 = ", ".join(f"{fmt(getattr(a5, k))} ({fmt(getattr(b5, k))})" for k in GOAL_20S)
            lines.append(f"| {'train' if kind == 'train' else 'held out'} {i + 1} | "
                         f"{v:g} m/s, {h:g} m | {mname} | {c20} | {c5} |")
    lines += ["", "## Trim of the fitted model against JSBSim's", "",
              "Straight and level at each condition: JSBSim's trim, then flightjax's "
              "(`fj.trim` of the fitted aircraft). Where the two differ, the recorded "
              "controls hold flightjax off its equilibrium and the predictions drift even "
              "hands off.", "",
              "| condition | alpha [deg] | throttle | elevator | aileron | rudder |",
              "|---|---|---|---|---|---|"]
    trim_rows = trims(aircraft, TRAIN + HELD_OUT, train + held)
    for v, h, js, ours in trim_rows:
        cells = " | ".join(f"{fmt(a, 3)} / {fmt(b, 3)}" for a, b in zip(js, ours, strict=True))
        lines.append(f"| {v:g} m/s, {h:g} m | {cells} |")
    lines += ["", "## The model at JSBSim's equilibrium", "",
              "flightjax's accelerations at JSBSim's trimmed state with JSBSim's trim "
              "controls (the recordings' first samples), config / fitted: what is left "
              "unbalanced drives the 20 s drift (du/dt: thrust against drag; dw/dt: lift "
              "against weight; dp/dt, dq/dt, dr/dt: the roll, pitch and yaw moments).", "",
              "| condition | du/dt [m/s^2] | dw/dt [m/s^2] | dp/dt [deg/s^2] | dq/dt [deg/s^2] "
              "| dr/dt [deg/s^2] |", "|---|---|---|---|---|---|"]
    conds, fls = TRAIN + HELD_OUT, train + held
    residual_rows = equilibrium_residuals(aircraft, conds, fls)
    for (v, h, a), (_, _, b) in zip(equilibrium_residuals(cfg.aircraft, conds, fls),
                                    residual_rows, strict=True):
        cells = " | ".join(f"{x:.3g} / {y:.3g}" for x, y in zip(a, b, strict=True))
        lines.append(f"| {v:g} m/s, {h:g} m | {cells} |")
    if official or args.quick:  # (the stored figures are the full run's: --quick checks)
        lines += before_after(after["held"], trim_rows, residual_rows, results[-1])
    res = results[-1]
    lines += ["", "## Fitted parameters (last stage)", "", "```", res.table(), "```", ""]
    if res.warnings:
        lines += ["Warnings:", ""] + [f"- {w}" for w in res.warnings] + [""]
    lines += [f"The fitted aircraft is saved as `{saved.relative_to(ROOT)}`.", ""]
    text = "\n".join(lines)
    out.write_text(text)
    print(text)
    if official:
        try:
            from flightjax._cli import _fit_plot

            _fit_plot(held[2].resample(DT).crop(0.0, 20.0), cfg.aircraft, aircraft,
                      ROOT / "docs" / "fit-jsbsim.png",
                      "held-out JSBSim flight (55 m/s, 1000 m): measured vs flightjax "
                      "before/after the fit")
        except ImportError:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
