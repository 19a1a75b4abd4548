"""YASim's mass model: point masses, CG and inertia, as functions of the numbers
(docs/yasim.md, section 8).

The rows of ``yasim -m``, in its order: the ``<ballast>`` (kept as given, negative too)
and ``<weight>`` points in file order, the wing-like and fuselage segments (mass weight
``w^1.5``, all rescaled by one factor so that surfaces + ballast + engines = the empty
mass), the thrusters (propeller and jet masses, 0 for ``<thruster>``) and the tanks
(capacity x the configuration's fuel fraction). Weights get the configuration's
solve-weights.

YASim's inertia tensor (what ``-test`` prints and what it flies with) takes the *static*
masses (ballast, surfaces, engines) about their own centre and the others (weights, fuel)
about the CG, without the parallel-axis term of the static group; :class:`MassModel` has
it and the true tensor. flightjax's point masses must be positive:
:func:`equivalent_point_masses` gives six that reproduce a total mass, CG and tensor
exactly, where positive masses can have that tensor (negative ballast can make YASim's
tensor one that no positive masses have).
"""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np

from .._validation import InputError, is_concrete
from ._geometry import YASIM_TO_FRD, _thruster_rows, aero_segments
from ._model import Numbers, Structure, array_namespace, concrete

Array = jax.Array

__all__ = ["MassModel", "mass_model", "weight_masses", "tank_masses", "inertia_about",
           "equivalent_point_masses", "CONFIGURATIONS"]

#: The mass states: the solver's two configurations, and "empty" (no fuel, no payload).
CONFIGURATIONS = ("approach", "cruise", "empty")


def _check_configuration(configuration: str) -> None:
    if configuration not in CONFIGURATIONS:
        raise InputError(f"configuration: must be one of {', '.join(CONFIGURATIONS)}, got "
                         f"{configuration!r}")


def weight_masses(structure: Structure, numbers: Numbers, configuration: str):
    """The ``<weight>`` masses (n_weights,) kg in a configuration: its solve-weights (the
    last one for an index wins), 0 for every other weight and in ``"empty"``."""
    _check_configuration(configuration)
    xp = array_namespace(numbers)
    n = len(structure.weights)
    zero = 0.0 * numbers.weights["size"]
    if configuration == "empty" or n == 0:
        return zero
    sw = getattr(numbers, configuration)["solve-weights"]
    rows = dict(structure.configuration(configuration).solve_weights)
    if not rows:
        return zero
    src = np.array([rows.get(i, 0) for i in range(n)])
    given = np.array([i in rows for i in range(n)])
    return xp.where(given, sw[src], zero)


def tank_masses(structure: Structure, numbers: Numbers, configuration: str):
    """Fuel masses (n_tanks,) kg: capacity x the configuration's ``fuel`` fraction (0 in
    ``"empty"``)."""
    _check_configuration(configuration)
    cap = numbers.tanks["capacity"]
    if configuration == "empty":
        return 0.0 * cap
    return cap * getattr(numbers, configuration)["fuel"]


def inertia_about(masses, positions, about):
    """``sum_i m_i (|r_i|^2 1 - r_i r_i^T)``, ``r_i = p_i - about``: (3, 3) kg m^2 for
    masses (n,) kg at positions (n, 3) m."""
    xp = array_namespace(masses, positions, about)
    r = positions - about
    r2 = xp.sum(r * r, axis=-1)
    eye = xp.eye(3, dtype=r.dtype)
    per = r2[:, None, None] * eye - r[:, :, None] * r[:, None, :]
    return xp.einsum("i,ijk->jk", masses, per)


class MassModel(eqx.Module):
    """YASim's point masses in one configuration (docs/yasim.md, section 8). YASim axes (x
    forward, y left, z up), m, kg.

    - `masses` (n,) kg, `positions` (n, 3) m: the ``yasim -m`` rows, in order (masses may
      be negative: ballast, and surfaces when the ballast is heavy).
    - `total` () kg, `cg` (3,) m.
    - `inertia` (3, 3) kg m^2: YASim's tensor about the CG (static masses about their own
      centre, without the parallel-axis term; what ``-test`` prints and YASim flies with);
      `inertia_true` (3, 3): the exact tensor of the same masses about the CG.
    - `static` (per row: ballast, surfaces, engines), `kinds`, `owners`, `lines`: static
      row descriptions; `configuration`: static.
    """

    masses: Array
    positions: Array
    total: Array
    cg: Array
    inertia: Array
    inertia_true: Array
    static: tuple = eqx.field(static=True)
    kinds: tuple = eqx.field(static=True)
    owners: tuple = eqx.field(static=True)
    lines: tuple = eqx.field(static=True)
    configuration: str = eqx.field(static=True)

    def point_masses(self, inertia: str = "yasim", *, floor: float | None = None):
        """flightjax point masses with this model's total mass, CG and tensor: ``(masses
        (6,) kg, positions_b (6, 3) m FRD)`` (:func:`equivalent_point_masses`, `floor`
        likewise). `inertia`: ``"yasim"`` (the tensor YASim flies with) or ``"true"``."""
        if inertia not in ("yasim", "true"):
            raise InputError(f"inertia: must be 'yasim' or 'true', got {inertia!r}")
        tensor = self.inertia if inertia == "yasim" else self.inertia_true
        return equivalent_point_masses(self.total, self.cg, tensor, floor=floor)


def mass_model(structure: Structure, numbers: Numbers,
               configuration: str = "approach") -> MassModel:
    """YASim's mass model (:class:`MassModel`) in ``"approach"`` (what ``yasim -m`` and
    ``-test`` show after a converged solve), ``"cruise"`` (after a failed one that ends in
    a cruise run, e.g. ``dragFactor < 0``) or ``"empty"``. Traceable in `numbers`."""
    _check_configuration(configuration)
    xp = array_namespace(numbers)
    if xp is np:
        numbers = concrete(numbers)
    dtype = numbers.airplane["mass"].dtype
    seg = aero_segments(structure, numbers)
    w = seg.weight
    mass_weight = xp.where(w > 0, w * xp.sqrt(xp.where(w > 0, w, 1.0)), 0.0)
    B, W, T = numbers.ballast, numbers.weights, numbers.tanks
    thr = _thruster_rows(xp, structure, numbers)
    thr_mass = xp.stack([m for _, _, _, m in thr]) if thr else xp.zeros((0,), dtype)
    thr_pos = xp.stack([p for _, _, p, _ in thr]) if thr else xp.zeros((0, 3), dtype)
    scale = ((numbers.airplane["mass"] - xp.sum(B["mass"]) - xp.sum(thr_mass))
             / xp.sum(mass_weight))
    wm = weight_masses(structure, numbers, configuration)
    # ballast and weights in file order: a static permutation of [ballast..., weights...]
    n_ballast = len(structure.ballast)
    perm = np.array([i if kind == "ballast" else n_ballast + i
                     for kind, i in structure.body_order], dtype=int)
    body_static = tuple(kind == "ballast" for kind, _ in structure.body_order)
    body_m = xp.concatenate([B["mass"], wm])[perm]
    body_p = xp.concatenate([xp.stack([B["x"], B["y"], B["z"]], -1),
                             xp.stack([W["x"], W["y"], W["z"]], -1)])[perm]
    masses = xp.concatenate([body_m, mass_weight * scale, thr_mass,
                             tank_masses(structure, numbers, configuration)])
    positions = xp.concatenate([body_p, seg.position, thr_pos,
                                xp.stack([T["x"], T["y"], T["z"]], -1)])
    n_aero, n_thr = structure.n_aero, len(structure.thrusters)
    static = (body_static + (True,) * (n_aero + n_thr)
              + (False,) * len(structure.tanks))
    st = np.array(static)
    total = xp.sum(masses)
    cg = masses @ positions / total
    if st.any():
        ms, ps = masses[st], positions[st]
        cs = ms @ ps / xp.sum(ms)
        i_static = inertia_about(ms, ps, cs)
    else:
        i_static = xp.zeros((3, 3), dtype)
    inertia = i_static + inertia_about(masses[~st], positions[~st], cg)
    info = seg.info
    kinds = (tuple(k for k, _ in structure.body_order) + ("surface",) * n_aero
             + ("thruster",) * n_thr + ("tank",) * len(structure.tanks))
    owners = (tuple((structure.ballast if k == "ballast" else structure.weights)[i].owner
                    for k, i in structure.body_order)
              + tuple(s.owner for s in info) + tuple(t.owner for t in structure.thrusters)
              + tuple(t.owner for t in structure.tanks))
    lines = (tuple((structure.ballast if k == "ballast" else structure.weights)[i].line
                   for k, i in structure.body_order)
             + tuple(s.line for s in info) + tuple(t.line for t in structure.thrusters)
             + tuple(t.line for t in structure.tanks))
    return MassModel(masses=masses, positions=positions, total=total, cg=cg, inertia=inertia,
                     inertia_true=inertia_about(masses, positions, cg), static=static,
                     kinds=kinds, owners=owners, lines=lines, configuration=configuration)


def equivalent_point_masses(total, cg, inertia, *, floor: float | None = None):
    """Six positive point masses with a given total mass, CG and inertia tensor, in FRD.

    **Arguments:** `total` () kg (> 0), `cg` (3,) m and `inertia` (3, 3) kg m^2 about the
    CG, both in YASim's axes (x forward, y left, z up).

    **Returns:** ``(masses, positions_b)``: (6,) kg, each ``total / 6``, and (6, 3) m in
    flightjax's FRD body axes: ``cg +- sqrt(3 / total) l_k`` for the columns ``l_k`` of a
    square root ``L`` of the second-moment matrix ``S = tr(I)/2 1 - I`` (``L L^T = S``, so
    ``sum m r r^T = S`` and ``sum m (|r|^2 1 - r r^T) = I`` exactly). ``L`` is the Cholesky
    factor (no eigen-decomposition: differentiable also where principal moments coincide).
    Traceable (jax.numpy where traced).

    Positive masses exist only when ``S`` is positive semi-definite, i.e. the principal
    moments satisfy the triangle inequality ``I_a <= I_b + I_c``; YASim's tensor of an
    aircraft with large negative ballast can violate it (in the corpus: the Mosquito in
    every state, the Aerostar and, empty, the J3Cub). Then, with `floor` None (the default),
    concrete inputs raise :class:`~flightjax.InputError`; with a `floor` (e.g. 1e-3) the
    eigenvalues of ``S`` are raised to at least ``floor`` x its largest one and the masses
    sit on the principal axes: they reproduce the mass and CG exactly and the nearest tensor
    positive masses can have (the caller should report the difference).
    """
    xp = array_namespace(total, cg, inertia)
    total = xp.asarray(total)
    inertia = xp.asarray(inertia)
    inertia = 0.5 * (inertia + inertia.T)
    s = 0.5 * xp.trace(inertia) * xp.eye(3, dtype=inertia.dtype) - inertia
    concrete_in = is_concrete(total) and is_concrete(inertia)
    if concrete_in and not float(total) > 0:
        raise InputError(f"total: the total mass must be > 0, got {float(total)!r} kg")
    if floor is None:
        if concrete_in:
            eig = np.linalg.eigvalsh(np.asarray(s, dtype=float))
            if not eig[0] > 1e-12 * max(abs(eig[-1]), 1e-300):
                raise InputError(
                    "inertia: no positive point masses have this tensor (the second moments "
                    f"tr(I)/2 - I have eigenvalues {np.array2string(eig, precision=4)} "
                    "kg m^2; they must be > 0: principal moments I_a < I_b + I_c). "
                    "floor= gives the nearest tensor positive masses can have")
        root = xp.linalg.cholesky(s)
    else:
        w, q = xp.linalg.eigh(s)
        w = xp.maximum(w, floor * xp.max(w))
        root = q * xp.sqrt(w)[None, :]
    a = xp.sqrt(3.0 / total) * root.T  # rows: the scaled columns l_k
    offsets = xp.stack([a[0], -a[0], a[1], -a[1], a[2], -a[2]])
    c = xp.asarray(YASIM_TO_FRD, inertia.dtype)
    positions_b = (xp.asarray(cg) + offsets) * c
    return xp.full((6,), 1.0, inertia.dtype) * total / 6.0, positions_b
