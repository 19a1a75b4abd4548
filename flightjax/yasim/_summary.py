"""The numbers ``yasim -test`` prints about geometry and mass, and the ``yasim -m`` table
(docs/yasim.md, section 9). YASim's axes (x forward, y left, z up), as the tool prints.
"""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

from ._geometry import _section_roots
from ._mass import MassModel, mass_model
from ._model import Numbers, Structure, array_namespace, concrete

Array = jax.Array

__all__ = ["WingSummary", "Summary", "wing_summary", "summary", "m_table"]


class WingSummary(eqx.Module):
    """What YASim reports about one Wing object (docs/yasim.md, section 9), m, m^2, rad:

    - `mac_x` (the MAC's leading edge), `mac_y`, `mac_z`, `mac_length`: the sections'
      MACs averaged by area (YASim's formula: the x offset ignores the dihedral stretch);
    - `span`: 2 x the last tip's y (about 0 for a vstab); `area`: both halves of a
      mirrored wing (the root gap excluded); `sweep_min`, `sweep_max`: of the leading edge;
    - `base` (n_sections, 3): each section's root point (chained); `root_chord`
      (n_sections,); `incidence` (n_sections,) rad after chaining.
    """

    mac_x: Array
    mac_y: Array
    mac_z: Array
    mac_length: Array
    span: Array
    area: Array
    sweep_min: Array
    sweep_max: Array
    base: Array
    root_chord: Array
    incidence: Array


def wing_summary(structure: Structure, numbers: Numbers, wing: int) -> WingSummary:
    """:class:`WingSummary` of ``structure.wings[wing]``; traceable in `numbers`."""
    xp = array_namespace(numbers)
    if xp is np:
        numbers = concrete(numbers)
    S = numbers.sections
    root, chord, inc, tip, _, _ = _section_roots(xp, structure, S)
    w = structure.wings[wing]
    rows = np.array(w.sections)
    R, T, c, lam = root[rows], tip[rows], chord[rows], S["taper"][rows]
    length, sweep, dihedral = S["length"][rows], S["sweep"][rows], S["dihedral"][rows]
    mean_chord = c * (1.0 + lam) * 0.5
    area = xp.abs(T[:, 1] - R[:, 1]) * mean_chord
    f = (0.5 + lam) / (3.0 * (1.0 + lam))
    mlen = c - 2.0 * c * (1.0 - lam) * f
    y_rel = xp.abs(2.0 * (T[:, 1] - R[:, 1])) * f
    sec_mac = xp.stack([-xp.tan(sweep) * y_rel + 0.5 * mlen + R[:, 0], R[:, 1] + y_rel,
                        R[:, 2] + xp.tan(dihedral) * y_rel, mlen], -1)
    safe_len = xp.where(length == 0, 1.0, length)
    sweeps = xp.where(length == 0, 0.0, xp.arctan(
        (xp.sin(sweep) + (1.0 - lam) * c / (2.0 * safe_len)) / xp.cos(sweep)))
    total = xp.sum(area)
    # YASim accumulates the sections' MACs weighted by area (the first one alone as is)
    mac = sec_mac[0] if len(rows) == 1 else area @ sec_mac / total
    return WingSummary(
        mac_x=mac[0], mac_y=mac[1], mac_z=mac[2], mac_length=mac[3],
        span=2.0 * tip[w.sections[-1], 1], area=(2.0 if w.mirrored else 1.0) * total,
        sweep_min=xp.min(sweeps), sweep_max=xp.max(sweeps), base=R, root_chord=c,
        incidence=inc[rows])


class Summary(eqx.Module):
    """The ``yasim -test`` geometry and mass numbers (docs/yasim.md, section 9). YASim's
    axes; m, m^2, kg, kg m^2, rad.

    - `wing`, `tail`: :class:`WingSummary` of the ``<wing>`` and ``<hstab>`` objects.
    - `cg` (3,) m; `cg_rel_mac`: 100 (MAC x - CG x) / MAC, percent.
    - `soft_limit_front`, `soft_limit_aft`: MAC x - MAC ``cg-min`` / ``cg-max``;
      `hard_limit_front`, `hard_limit_aft`: the largest / smallest gear x (-1e6 / 1e6
      without gear).
    - `wing_lever`, `tail_lever`: (MAC x - MAC / 4) - CG x of the wing / tail.
    - `empty_mass`, `mtow` kg; `wing_load_empty`, `wing_load_mtow` kg/m^2 (-1 for a zero
      wing area).
    - `total_mass` kg, `inertia` (3, 3) kg m^2: YASim's tensor about the CG.
    """

    wing: WingSummary
    tail: WingSummary
    cg: Array
    cg_rel_mac: Array
    soft_limit_front: Array
    soft_limit_aft: Array
    hard_limit_front: Array
    hard_limit_aft: Array
    wing_lever: Array
    tail_lever: Array
    empty_mass: Array
    mtow: Array
    wing_load_empty: Array
    wing_load_mtow: Array
    total_mass: Array
    inertia: Array


def summary(structure: Structure, numbers: Numbers, configuration: str = "approach",
            mass: MassModel | None = None) -> Summary:
    """The ``yasim -test`` numbers (:class:`Summary`) in a mass configuration (give `mass`
    to reuse a :class:`~flightjax.yasim.MassModel`). Traceable in `numbers`."""
    xp = array_namespace(numbers, mass)
    if xp is np:
        numbers = concrete(numbers)
    m = mass_model(structure, numbers, configuration) if mass is None else mass
    wing = wing_summary(structure, numbers, structure.wing_of("wing"))
    tail = wing_summary(structure, numbers, structure.wing_of("hstab"))
    A = numbers.airplane
    gx = numbers.gear["x"]
    dtype = gx.dtype
    front = xp.max(gx) if structure.gear else xp.asarray(-1e6, dtype)
    aft = xp.min(gx) if structure.gear else xp.asarray(1e6, dtype)
    safe_area = xp.where(wing.area > 0, wing.area, 1.0)
    return Summary(
        wing=wing, tail=tail, cg=m.cg,
        cg_rel_mac=100.0 * (wing.mac_x - m.cg[0]) / wing.mac_length,
        soft_limit_front=wing.mac_x - wing.mac_length * A["cg-min"],
        soft_limit_aft=wing.mac_x - wing.mac_length * A["cg-max"],
        hard_limit_front=front, hard_limit_aft=aft,
        wing_lever=(wing.mac_x - 0.25 * wing.mac_length) - m.cg[0],
        tail_lever=(tail.mac_x - 0.25 * tail.mac_length) - m.cg[0],
        empty_mass=A["mass"], mtow=A["mtow"],
        wing_load_empty=xp.where(wing.area > 0, A["mass"] / safe_area, -1.0),
        wing_load_mtow=xp.where(wing.area > 0, A["mtow"] / safe_area, -1.0),
        total_mass=m.total, inertia=m.inertia)


def m_table(mass: MassModel) -> str:
    """The ``yasim -m`` table of a :class:`~flightjax.yasim.MassModel` (m, kg, YASim axes):
    ``id\\tposx\\tposy\\tposz\\tmass`` then one ``%.3f`` row per point mass, and ``Total mass:
    %g``, without a trailing newline."""
    p = np.asarray(mass.positions, dtype=float)
    m = np.asarray(mass.masses, dtype=float)
    rows = ["id\tposx\tposy\tposz\tmass"]
    rows += [f"{i}\t{x:.3f}\t{y:.3f}\t{z:.3f}\t{w:.3f}" for i, ((x, y, z), w)
             in enumerate(zip(p, m, strict=True))]
    return "\n".join(rows) + f"\nTotal mass: {float(np.sum(m)):g}"
