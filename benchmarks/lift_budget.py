"""The lift budget of a fitted model at JSBSim's trims (issue 18's diagnostic: why does the
fitted model trim at other angles of attack than JSBSim's c172p?).

    python benchmarks/lift_budget.py [CONFIG]     # default docs/c172-fitted-to-jsbsim.toml

At each of ``fit_jsbsim.py``'s eight conditions (its training and held-out trims), JSBSim's
c172p is trimmed straight and level and CONFIG is evaluated at JSBSim's trimmed state with
JSBSim's trim controls (``fj.state_derivative``): the body-z acceleration of the whole
model (0 where it balances as JSBSim does; + down, m/s^2) and each surface group's part
of it (the change when that group's drag areas ``c0`` are set to 0). The lift the model
would need there is its surfaces' part less the imbalance; both are written as a lift
area ``C_L S = L / q`` (m^2, with the model's mass and the flight's dynamic pressure) and
fitted by a straight line in JSBSim's angle of attack: the slope (m^2/rad) and the angle
of zero lift. A model whose line is flatter than the needed one trims at a wider range
of angles than JSBSim across the speeds, whatever its coefficients' scale. float64.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import fit_jsbsim as F  # noqa: E402

import flightjax as fj  # noqa: E402
from flightjax._physics.atmosphere import density  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
GROUPS = ("wing", "htail", "fin", "fuselage", "landing_gear")


def without(aircraft, prefix):
    """`aircraft` with the drag areas of the surfaces named ``prefix*`` set to 0."""
    m = jnp.asarray([n.startswith(prefix) for n in aircraft.surface_names])
    return eqx.tree_at(lambda a: a.surfaces.c0, aircraft,
                       jnp.where(m, 0.0, aircraft.surfaces.c0))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("config", nargs="?", type=pathlib.Path,
                    default=ROOT / "docs" / "c172-fitted-to-jsbsim.toml")
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    ac = fj.load_aircraft(args.config).aircraft
    mass = float(ac.mass_properties().mass)
    groups = [g for g in GROUPS if any(n.startswith(g) for n in ac.surface_names)]
    conditions = F.TRAIN + F.HELD_OUT
    print(f"{args.config}: {mass:.0f} kg. Body-z accelerations at JSBSim's trims, m/s^2 "
          "(+ down); lift areas C_L S = L/q, m^2.\n")
    print("| condition | JSBSim's alpha [deg] | model's imbalance | "
          + " | ".join(groups) + " | C_L S, model | C_L S, needed |")
    print("|---" * (5 + len(groups)) + "|")
    flights = [fj.jsbsim.record(F.MODEL[0], m, seconds=0.5, airspeed_mps=v, altitude_m=h)
               for v, h, _, m in conditions]

    def body_z(aircraft):  # dw/dt at each flight's first sample (fit_jsbsim's equilibrium)
        return [row[2][1] for row in F.equilibrium_residuals(aircraft, conditions, flights)]

    totals = body_z(ac)
    by_group = [body_z(without(ac, g)) for g in groups]
    alpha, have, need = [], [], []
    for i, ((v, h, _, _), f) in enumerate(zip(conditions, flights, strict=True)):
        total = totals[i]
        parts = [total - rest[i] for rest in by_group]
        q = 0.5 * float(density(-f.p_w[0][2])) * float(np.linalg.norm(f.v_w[0])) ** 2
        a = float(f.metadata["trim_alpha_rad"])
        aero = sum(parts)
        alpha.append(a)
        have.append(-aero * mass / q)
        need.append(-(aero - total) * mass / q)
        print(f"| {v:g} m/s, {h:g} m | {np.degrees(a):.2f} | {total:.3f} | "
              + " | ".join(f"{p:.3f}" for p in parts)
              + f" | {have[-1]:.3f} | {need[-1]:.3f} |")
    print()
    for name, y in (("model", have), ("needed (JSBSim's balance)", need)):
        slope, icpt = np.polyfit(alpha, y, 1)
        misfit = np.max(np.abs(np.polyval((slope, icpt), alpha) - y))
        print(f"- {name}: C_L S = {slope:.2f} m^2/rad x (alpha - "
              f"({np.degrees(-icpt / slope):.2f} deg)); largest misfit of the line "
              f"{misfit:.3f} m^2")
    return 0


if __name__ == "__main__":
    sys.exit(main())
