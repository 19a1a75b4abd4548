"""Fit the C172-like config to JSBSim c172p flight data, then predict a held-out manoeuvre.

    python benchmarks/fit_jsbsim.py          # writes docs/fit-jsbsim.md and docs/fit-jsbsim.png

Training data: JSBSim's c172p trimmed at 55 m/s, 1000 m, flown through an elevator 3-2-1-1,
an aileron doublet, a rudder doublet and a throttle step (40 s, recorded at 120 Hz and
resampled to the 50 Hz simulation step). Held out: a different manoeuvre (elevator
doublets, an aileron 3-2-1-1 and a throttle reduction) not used in the fit. The prediction
error is the RMS error of flightjax's simulation from the measured state at the start of
each 5 s window (so that the comparison is of the dynamics, not of a 40 s drift).
"""

from __future__ import annotations

import datetime
import pathlib
import sys
import time
import warnings

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import flightjax as fj  # noqa: E402
from flightjax import manoeuvres as mn  # noqa: E402
from flightjax._identification.fit import IdentifiabilityWarning  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
DT, WINDOW = 0.02, 5.0
FIT = ["wing*.c0", "wing*.cz", "wing*.cz0", "htail*.cz", "htail*.cz0", "fin*.cz",
       "fuselage.c0", "landing_gear.c0", "prop.J0", "prop.F0",
       "htail*.control_gain[0]", "wing*.control_gain[1]", "fin*.control_gain[2]"]

TRAIN = (mn.input_3211("elevator", 0.1, 2.0, 1.0) + mn.doublet("aileron", 0.15, 12.0, 2.0)
         + mn.doublet("rudder", 0.2, 18.0, 2.0) + mn.throttle_step(0.2, 25.0)
         + mn.doublet("elevator", -0.08, 32.0, 2.0))
HELD_OUT = (mn.doublet("elevator", 0.12, 2.0, 3.0) + mn.input_3211("aileron", 0.1, 9.0, 0.8)
            + mn.throttle_step(-0.25, 18.0) + mn.doublet("rudder", -0.15, 26.0, 3.0))


def windows_error(aircraft, data) -> dict:
    """RMS errors of simulations restarted from the measured state every WINDOW s."""
    g = data.resample(DT)
    n_win = int(WINDOW / DT)
    errs = {"airspeed [m/s]": [], "altitude [m]": [], "pitch [deg]": [], "roll [deg]": [],
            "q [deg/s]": [], "p [deg/s]": []}
    for k0 in range(0, g.n_samples - n_win, n_win):
        w = g[k0:k0 + n_win + 1]
        traj = fj.simulate(aircraft, w.initial_state(), DT, n_win, controls=w.controls())
        sim = fj.FlightData(t=np.asarray(w.t), p_w=np.asarray(traj.p_w),
                            v_w=np.asarray(traj.v_w), q_wb=np.asarray(traj.q_wb),
                            omega_b=np.asarray(traj.omega_b))
        a_m, a_s = np.asarray(w.air_data()[0]), np.asarray(sim.air_data()[0])
        e_m, e_s = np.degrees(np.asarray(w.euler())), np.degrees(np.asarray(sim.euler()))
        errs["airspeed [m/s]"].append(a_s - a_m)
        errs["altitude [m]"].append(np.asarray(sim.p_w)[:, 2] - np.asarray(w.p_w)[:, 2])
        errs["pitch [deg]"].append(e_s[:, 1] - e_m[:, 1])
        errs["roll [deg]"].append(e_s[:, 0] - e_m[:, 0])
        errs["q [deg/s]"].append(np.degrees(np.asarray(sim.omega_b)[:, 1]
                                            - np.asarray(w.omega_b)[:, 1]))
        errs["p [deg/s]"].append(np.degrees(np.asarray(sim.omega_b)[:, 0]
                                            - np.asarray(w.omega_b)[:, 0]))
    return {k: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for k, v in errs.items()}


def main() -> int:
    cfg = fj.load_aircraft(ROOT / "configs" / "c172.toml")
    t0 = time.perf_counter()
    train = fj.jsbsim.record("c172p", TRAIN, seconds=40.0, airspeed_mps=55.0,
                             altitude_m=1000.0)
    held = fj.jsbsim.record("c172p", HELD_OUT, seconds=40.0, airspeed_mps=55.0,
                            altitude_m=1000.0)
    t_rec = time.perf_counter() - t0
    before = {"train": windows_error(cfg.aircraft, train),
              "held out": windows_error(cfg.aircraft, held)}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IdentifiabilityWarning)
        res = fj.fit(cfg.aircraft, train, FIT, dt=DT, segment_seconds=2.0, steps=60,
                     callback=lambda i, loss, g: print(f"  iteration {i}: loss {loss:.5g}",
                                                       file=sys.stderr))
    t_fit = time.perf_counter() - t0
    after = {"train": windows_error(res.aircraft, train),
             "held out": windows_error(res.aircraft, held)}
    fj.save_aircraft(res.aircraft, ROOT / "docs" / "c172-fitted-to-jsbsim.toml",
                     name="c172-like fitted to JSBSim c172p", cruise_speed=55.0,
                     cruise_altitude=1000.0)
    lines = ["# Fitting the C172-like config to JSBSim c172p data", "",
             f"Measured {datetime.date.today().isoformat()} with "
             "`python benchmarks/fit_jsbsim.py` (float64; recording "
             f"{t_rec:.0f} s, fit {t_fit:.0f} s on 2 cores).", "",
             __doc__.strip().split("\n\n")[2].replace("\n", " "), "",
             f"Fitted: {', '.join(f'`{p}`' for p in FIT)} (output error, 2 s segments with "
             f"free initial states, Levenberg-Marquardt, {res.message}; loss "
             f"{res.loss_history[0]:.4g} -> {res.loss_history[-1]:.4g}).", "",
             "## Prediction error (RMS over 5 s windows)", "",
             "| channel | train, before | train, after | held out, before | held out, after |",
             "|---|---|---|---|---|"]
    for k in before["train"]:
        lines.append(f"| {k} | {before['train'][k]:.3f} | {after['train'][k]:.3f} | "
                     f"{before['held out'][k]:.3f} | {after['held out'][k]:.3f} |")
    lines += ["", "## Fitted parameters", "", "```", res.table(), "```", ""]
    if caught:
        lines += ["Warnings:", ""] + [f"- {w.message}" for w in caught] + [""]
    lines += ["The fitted aircraft is saved as `docs/c172-fitted-to-jsbsim.toml`.", ""]
    text = "\n".join(lines)
    (ROOT / "docs" / "fit-jsbsim.md").write_text(text)
    print(text)
    try:
        from flightjax._cli import _fit_plot

        _fit_plot(held.resample(DT).crop(0.0, 10.0), cfg.aircraft, res.aircraft,
                  ROOT / "docs" / "fit-jsbsim.png",
                  "held-out JSBSim manoeuvre: measured vs flightjax before/after the fit")
    except ImportError:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
