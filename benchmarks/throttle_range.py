"""Held-out predictions of fitted models with the held-out throttle step changed
(issue 18's diagnostic: is the error the throttle's range?).

    python benchmarks/throttle_range.py CONFIG [CONFIG ...] [--speeds 40:1500 55:1000]

For each condition (airspeed m/s : altitude m) JSBSim's c172p flies ``fit_jsbsim.py``'s
held-out manoeuvre C four ways: as held out (the throttle reduced by 0.25 at 18 s), without
the throttle step, with a reduction of 0.1 instead, and with an increase of 0.25 instead;
each fitted CONFIG (e.g. ``docs/c172-fitted-to-jsbsim.toml`` or a variant's
``out/fit-jsbsim-*.toml``) predicts each flight from its measured initial state with the
measured controls, as ``fit_jsbsim.py`` scores them. Prints a Markdown table of the 20 s
RMS errors (airspeed, altitude, pitch, roll) with each flight's throttle range, against
the throttle range of ``fit_jsbsim.py``'s training flights. float64.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import fit_jsbsim as F  # noqa: E402

import flightjax as fj  # noqa: E402
from flightjax import manoeuvres as mn  # noqa: E402

CHANNELS = ("airspeed", "altitude", "pitch", "roll")


def with_throttle_step(manoeuvre, scale):
    """`manoeuvre` with its throttle steps' amplitudes times `scale` (0: none)."""
    return mn.Manoeuvre(tuple(
        i if i.channel != "throttle" else dataclasses.replace(i, amplitude=scale * i.amplitude)
        for i in manoeuvre.inputs if i.channel != "throttle" or scale != 0))


VARIANTS = (("as held out (-0.25)", 1.0), ("no throttle step", 0.0),
            ("-0.1 instead", 0.4), ("+0.25 instead", -1.0))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("configs", nargs="+", type=pathlib.Path)
    ap.add_argument("--speeds", nargs="+", default=["40:1500", "55:1000"], metavar="V:H")
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    models = [(c, fj.load_aircraft(c).aircraft) for c in args.configs]
    train = F.record(F.TRAIN, F.TRAIN_SECONDS)
    lo = min(float(np.min(f.throttle)) for f in train)
    hi = max(float(np.max(f.throttle)) for f in train)
    print(f"Training flights of fit_jsbsim.py (its default set): throttle {lo:.3f}..{hi:.3f}.")
    print()
    head = " | ".join(f"{c.stem}: " + ", ".join(CHANNELS) for c, _ in models)
    print(f"| condition | held C's throttle step | throttle | {head} |")
    print("|---|---|---|" + "---|" * len(models))
    for vh in args.speeds:
        v, h = (float(x) for x in vh.split(":"))
        for name, scale in VARIANTS:
            f = fj.jsbsim.record(F.MODEL[0], with_throttle_step(F.HELD_C, scale),
                                 seconds=F.SECONDS, airspeed_mps=v, altitude_m=h)
            thr = np.asarray(f.throttle)
            cells = []
            for _, ac in models:
                e = fj.prediction_error(ac, f, horizon=20.0, dt=F.DT)
                cells.append(", ".join(f"{float(getattr(e, k)):.3g}" for k in CHANNELS))
            print(f"| {v:g} m/s, {h:g} m | {name} | {thr.min():.2f}..{thr.max():.2f} | "
                  + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
