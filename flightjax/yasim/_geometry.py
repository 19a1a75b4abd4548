"""The aerodynamic surfaces YASim builds from a file, as functions of the numbers
(docs/yasim.md, sections 4-7).

:func:`surfaces` turns a :class:`~flightjax.yasim.Structure` and its
:class:`~flightjax.yasim.Numbers` into :class:`YasimSurfaces`: every wing, hstab, vstab
and mstab segment (sections chained, segmented, swept, with dihedral, taper, twist,
incidence, camber, induced drag, pdrag and the stall tables of the file's version level,
flap0/flap1/slat/spoiler parameters), every fuselage segment (per version), and the drag
surfaces of the weights and the gear, in flightjax's conventions: FRD body axes, surface
frames ``R_s`` with columns = the surface's x (chord, forward), y (span) and z (up) axes.
Everything is traceable (jax.numpy where the numbers are traced: differentiable,
``vmap``-able over variants of one structure; numpy in float64 for concrete numbers); the
structure fixes the segment counts and memberships (docs/yasim.md, section 3).

The values are those *before* YASim's solver: :func:`apply_solution` multiplies in the
solved drag factor and lift ratio and adds the tail incidence.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import equinox as eqx
import jax
import numpy as np

from .._validation import InputError
from ._model import BOUNDS, V32, V2017_2, Numbers, Structure, array_namespace, concrete

Array = jax.Array

__all__ = ["SurfaceInfo", "YasimSurfaces", "AeroSegments", "surface_layout", "aero_segments",
           "surfaces", "apply_solution", "ThrusterFrames", "thruster_frames", "YASIM_TO_FRD"]

#: Positions and vectors: FRD = YASIM_TO_FRD * YASim (x forward, y left, z up).
YASIM_TO_FRD = np.array([1.0, -1.0, -1.0])

_REVERSE_STALL = 0.2267  # rad: YASim's fixed reverse-flow stall angle (13 deg)
_DEFAULT_WIDTH = 0.01  # rad: a Surface's default stall width
_MOMENT_ARM = 0.1667  # pitch-moment lever per unit chord
_SUBSONIC_MCRIT = 0.6
_WING_KINDS = ("wing", "hstab", "vstab", "mstab")


@dataclass(frozen=True)
class SurfaceInfo:
    """Static description of one surface.

    - `kind` (wing, hstab, vstab, mstab, fuselage, weight, gear), `owner` (``"wing"``,
      ``"vstab[0]"``, ``"fuselage[1]"``, ``"gear[2]"``), `side` (``left`` = the +y half
      as written in YASim axes, i.e. the aircraft's left; ``right`` = its mirror;
      ``single``), `line` (XML).
    - `wing`, `section` (row of ``numbers.sections``), `interval` (index in the section),
      `segment` (index within its owner; the two halves share it), `mirror_of` (index of
      the left twin of a right half), `element` (index of the fuselage, weight or gear).
    - `flap0`, `flap1`, `spoiler`, `slat`: memberships.
    - `flap_output`, `effectiveness_output`, `slat_output`, `spoiler_output`,
      `incidence_output`, `extend_output`: index of the control output that drives the
      surface's flap position, flap effectiveness, slat, spoiler, its wing's incidence, the
      gear's extension; -1 for none. (A wing's output acts on every section; of several,
      the last created wins.) Flap and spoiler positions of a ``right`` surface are the
      output's right value, every other the left value.
    - `drag_factor_on`: ``"c0"`` or ``"cx"`` (what the solver's drag factor multiplies);
      `lift_ratio_on`: whether the solver's lift ratio replaces `cz`.
    - `mass_row`: index of its row in ``yasim -m`` (-1: no mass); `yasim_id`: YASim's
      Surface id (weights first, then wings, stabs, fuselages, then gear).
    """

    kind: str
    owner: str
    side: str
    line: int
    wing: int = -1
    section: int = -1
    interval: int = -1
    segment: int = -1
    mirror_of: int = -1
    element: int = -1
    flap0: bool = False
    flap1: bool = False
    spoiler: bool = False
    slat: bool = False
    flap_output: int = -1
    effectiveness_output: int = -1
    slat_output: int = -1
    spoiler_output: int = -1
    incidence_output: int = -1
    extend_output: int = -1
    drag_factor_on: str = "c0"
    lift_ratio_on: bool = False
    mass_row: int = -1
    yasim_id: int = -1


def _last(outputs: tuple[int, ...]) -> int:
    return outputs[-1] if outputs else -1


@functools.lru_cache(maxsize=64)
def surface_layout(structure: Structure) -> tuple[SurfaceInfo, ...]:
    """Every surface's :class:`SurfaceInfo`, in the order of :func:`surfaces`: the wing-like
    and fuselage segments in YASim's compile order (wing, hstab, stabs, fuselages: the
    order of the ``-m`` surface rows), then the weights, then the gear."""
    ctl = structure.controls
    out: list[SurfaceInfo] = []
    n_body = len(structure.body_order)
    n_weights = len(structure.weights)
    for wi, wing in enumerate(structure.wings):
        def outs(control, wi=wi, kind=wing.kind):
            return ctl.outputs_of(kind, wi, control)

        incidence = _last(outs("INCIDENCE"))
        segment = 0
        for row in wing.sections:
            sec = structure.sections[row]
            for k, it in enumerate(sec.intervals):
                flap = _last(tuple(sorted((outs("FLAP0") if it.flap0 else ())
                                          + (outs("FLAP1") if it.flap1 else ()))))
                eff = _last(tuple(sorted((outs("FLAP0EFFECTIVENESS") if it.flap0 else ())
                                         + (outs("FLAP1EFFECTIVENESS") if it.flap1
                                            else ()))))
                common = dict(
                    kind=wing.kind, owner=wing.owner, line=sec.line, wing=wi, section=row,
                    interval=k, flap0=it.flap0, flap1=it.flap1, spoiler=it.spoiler,
                    slat=it.slat, flap_output=flap, effectiveness_output=eff,
                    slat_output=_last(outs("SLAT")) if it.slat else -1,
                    spoiler_output=_last(outs("SPOILER")) if it.spoiler else -1,
                    incidence_output=incidence, drag_factor_on="c0", lift_ratio_on=True)
                for _ in range(it.segments):
                    i = len(out)
                    out.append(SurfaceInfo(side="left" if wing.mirrored else "single",
                                           segment=segment, mass_row=n_body + i,
                                           yasim_id=n_weights + i, **common))
                    if wing.mirrored:
                        out.append(SurfaceInfo(side="right", segment=segment, mirror_of=i,
                                               mass_row=n_body + i + 1,
                                               yasim_id=n_weights + i + 1, **common))
                    segment += 1
    for fi, f in enumerate(structure.fuselages):
        for j in range(f.segments):
            i = len(out)
            out.append(SurfaceInfo(
                kind="fuselage", owner=f.owner, side="single", line=f.line, segment=j,
                element=fi, drag_factor_on="cx" if structure.version >= V32 else "c0",
                mass_row=n_body + i, yasim_id=n_weights + i))
    n_aero = len(out)
    for k, p in enumerate(structure.weights):
        out.append(SurfaceInfo(kind="weight", owner=p.owner, side="single", line=p.line,
                               element=k, yasim_id=k))
    for k, p in enumerate(structure.gear):
        out.append(SurfaceInfo(kind="gear", owner=p.owner, side="single", line=p.line,
                               element=k, extend_output=_last(ctl.outputs_of("gear", k,
                                                                             "EXTEND")),
                               yasim_id=n_weights + n_aero + k))
    return tuple(out)


class AeroSegments(eqx.Module):
    """The wing-like and fuselage segments in YASim's axes (x forward, y left, z up): the
    surfaces that carry mass, in compile order (docs/yasim.md, sections 4-5).

    - `position` (n, 3) m: force and mass point (the chord-midpoint line for wings).
    - `orient` (n, 3, 3): rows = the surface's x, y, z axes (YASim's orientation matrix).
    - `weight` (n,) m^2: the unitless "weight" w (segment chord x width; fuselage: width
      scale x length x width / n); `c0`, `cx`, `cy`, `cz`, `camber_lift` (YASim's cz0),
      `stall_alpha` (n, 4), `stall_width` (n, 4), `stall_peak` (n, 2), `shear` (rad),
      `induced`, `pdrag`, `chord` (m), `flap_lift` (YASim's lift - 1), `flap_drag`,
      `slat_alpha`, `slat_drag`, `spoiler_lift`, `spoiler_drag`, `transonic`, `mcrit`.
    - `info`: the static :class:`SurfaceInfo` of each (the first n of
      :func:`surface_layout`).
    """

    position: Array
    orient: Array
    weight: Array
    c0: Array
    cx: Array
    cy: Array
    cz: Array
    camber_lift: Array
    stall_alpha: Array
    stall_width: Array
    stall_peak: Array
    shear: Array
    induced: Array
    pdrag: Array
    chord: Array
    flap_lift: Array
    flap_drag: Array
    slat_alpha: Array
    slat_drag: Array
    spoiler_lift: Array
    spoiler_drag: Array
    transonic: Array
    mcrit: Array
    info: tuple = eqx.field(static=True)


def _unit(xp, v):
    return v / xp.linalg.norm(v, axis=-1, keepdims=True)


def _wing_axes(xp, sweep, dihedral):
    """Left-half and right-half orientation rows (n, 3, 3) of sections."""
    ey = _unit(xp, xp.stack([-xp.tan(sweep), xp.cos(dihedral), xp.sin(dihedral)], -1))
    zero = xp.zeros_like(sweep)
    ez = _unit(xp, xp.stack([zero, -ey[..., 2], ey[..., 1]], -1))  # x_hat cross ey
    ex = xp.cross(ey, ez)
    left = xp.stack([ex, ey, ez], -2)
    # mirror every axis through the x-z plane, then flip the span axis (right-handed)
    m = xp.asarray([1.0, -1.0, 1.0], left.dtype)
    right = left * m * xp.asarray([1.0, -1.0, 1.0], left.dtype)[:, None]
    return left, right


def _section_roots(xp, structure: Structure, S: dict):
    """Chained roots (n, 3), root chords, section incidences and tips of all sections.

    The first section of a wing is rooted at its x, y, z with its chord and incidence (0,
    0 and 0 with ``append``); section k > 0 at the previous tip, with the previous tip
    chord and the previous incidence + twist (docs/yasim.md, section 4.1).
    """
    n = len(structure.sections)
    left, right = _wing_axes(xp, S["sweep"], S["dihedral"])
    first = np.zeros(n, dtype=int)
    before = np.zeros((n, n), dtype=bool)  # before[k, i]: i is an earlier section of k's wing
    for wing in structure.wings:
        for k, row in enumerate(wing.sections):
            first[row] = wing.sections[0]
            before[row, list(wing.sections[:k])] = True
    own = np.array([not s.append for s in structure.sections], dtype=float)[first]
    base = xp.stack([S["x"], S["y"], S["z"]], -1)[first] * own[:, None]
    step = S["length"][:, None] * left[:, 1]
    root = base + xp.asarray(before, S["x"].dtype) @ step
    chord = (S["chord"][first] * own
             * xp.prod(xp.where(before, S["taper"][None, :], 1.0), axis=1))
    inc = S["incidence"][first] * own + xp.asarray(before, S["x"].dtype) @ S["twist"]
    tip = root + step
    return root, chord, inc, tip, left, right


def _wing_segments(xp, structure: Structure, numbers: Numbers, layout):
    S = numbers.sections
    dtype = S["x"].dtype
    info = [s for s in layout if s.kind in _WING_KINDS]
    n = len(info)
    if n == 0:
        return None
    root, chord_r, inc, tip, left, right = _section_roots(xp, structure, S)
    # each section's boundary vector (BOUNDS); absent controls give 0
    present = np.zeros((len(structure.sections), len(BOUNDS)))
    present[:, 1] = 1.0
    for r, sec in enumerate(structure.sections):
        for c in sec.controls:
            present[r, BOUNDS.index(f"{c}.start")] = present[r, BOUNDS.index(f"{c}.end")] = 1
    cols = [xp.zeros_like(S["x"]), xp.ones_like(S["x"])] + [S[b] for b in BOUNDS[2:]]
    bounds = xp.stack(cols, -1) * xp.asarray(present, dtype)
    sec = np.array([s.section for s in info])
    it = [structure.sections[s.section].intervals[s.interval] for s in info]
    start = xp.asarray(bounds[sec, np.array([i.start for i in it])])
    end = xp.asarray(bounds[sec, np.array([i.end for i in it])])
    j = np.array([s.segment for s in info])
    # index of the segment within its interval: count from the interval's first segment
    first = {}
    jj = np.zeros(n)
    for k, s in enumerate(info):
        key = (s.wing, s.section, s.interval)
        first.setdefault(key, s.segment)
        jj[k] = s.segment - first[key]
    nseg = np.array([i.segments for i in it], dtype=float)
    t = xp.asarray((jj + 0.5) / nseg, dtype)
    frac = start + t * (end - start)
    del j
    pos = root[sec] + frac[:, None] * (tip[sec] - root[sec])
    right_side = np.array([s.side == "right" for s in info])
    pos = pos * xp.asarray(np.where(right_side[:, None], [1.0, -1.0, 1.0], 1.0), dtype)
    orient = xp.where(xp.asarray(right_side)[:, None, None], right[sec], left[sec])
    taper = S["taper"][sec]
    chord = chord_r[sec] * (1.0 - (1.0 - taper) * frac)
    width = S["length"][sec] * (end - start) / xp.asarray(nseg, dtype)
    weight = chord * width
    # stall tables (docs/yasim.md, section 4.2)
    has_stall = np.array([structure.sections[r].stall for r in sec])
    cpos = np.array([structure.sections[r].camber_positive for r in sec])
    m = xp.asarray(has_stall, dtype)
    aoa, swidth, peak = S["stall.aoa"][sec] * m, S["stall.width"][sec] * m, S["stall.peak"][
        sec] * m
    a0 = aoa - swidth / 4.0
    if structure.version >= V2017_2:
        a1_flat, w1_flat = a0, swidth
    else:  # ORIGINAL and 32: the negative stall angle is the width, its width the default
        a1_flat, w1_flat = swidth, xp.full_like(swidth, _DEFAULT_WIDTH)
    a1 = xp.where(cpos, 0.8 * a0, a1_flat)
    w1 = xp.where(cpos, 0.5 * swidth, w1_flat)
    rev = xp.full_like(a0, _REVERSE_STALL)
    dw = xp.full_like(a0, _DEFAULT_WIDTH)
    stall_alpha = xp.stack([a0, a1, rev, rev], -1)
    stall_width = xp.stack([swidth, w1, dw, dw], -1)
    stall_peak = xp.stack([peak, xp.ones_like(peak)], -1)
    camber_lift = S["camber"][sec] * peak
    # controls: flap1's values win where a segment is in both flaps
    f0 = xp.asarray(np.array([s.flap0 and not s.flap1 for s in info]))
    f1 = xp.asarray(np.array([s.flap1 for s in info]))
    sl = xp.asarray(np.array([s.slat for s in info]))
    sp = xp.asarray(np.array([s.spoiler for s in info]))
    one = xp.ones_like(a0)
    flap_lift = xp.where(f1, S["flap1.lift"][sec] - 1.0,
                          xp.where(f0, S["flap0.lift"][sec] - 1.0, 0.0 * one))
    flap_drag = xp.where(f1, S["flap1.drag"][sec], xp.where(f0, S["flap0.drag"][sec], one))
    slat_alpha = xp.where(sl, S["slat.aoa"][sec], 0.0 * one)
    slat_drag = xp.where(sl, S["slat.drag"][sec], one)
    spoiler_lift = xp.where(sp, S["spoiler.lift"][sec], one)
    spoiler_drag = xp.where(sp, S["spoiler.drag"][sec], one)
    # flow regime per wing
    wings = [structure.wings[s.wing] for s in info]
    trans = np.array([w.transonic for w in wings])
    mrow = np.array([w.mcrit_row for w in wings])
    mcrit_wing = xp.where(xp.asarray(mrow >= 0), S["mcrit"][np.maximum(mrow, 0)], one)
    mcrit = xp.where(xp.asarray(trans), mcrit_wing, _SUBSONIC_MCRIT * one)
    return dict(
        position=pos, orient=orient, weight=weight, c0=weight, cx=one, cy=one, cz=one,
        camber_lift=camber_lift, stall_alpha=stall_alpha, stall_width=stall_width,
        stall_peak=stall_peak, shear=inc[sec] + S["twist"][sec] * frac,
        induced=0.7 * S["idrag"][sec], pdrag=S["pdrag"][sec], chord=chord,
        flap_lift=flap_lift, flap_drag=flap_drag, slat_alpha=slat_alpha, slat_drag=slat_drag,
        spoiler_lift=spoiler_lift, spoiler_drag=spoiler_drag,
        transonic=xp.asarray(trans, dtype) * one, mcrit=mcrit)


def _fuselage_segments(xp, structure: Structure, numbers: Numbers, layout):
    F = numbers.fuselages
    info = [s for s in layout if s.kind == "fuselage"]
    if not info:
        return None
    dtype = F["ax"].dtype
    fi = np.array([s.element for s in info])
    nseg = np.array([structure.fuselages[i].segments for i in fi], dtype=float)
    frac = xp.asarray((np.array([s.segment for s in info]) + 0.5) / nseg, dtype)
    a = xp.stack([F["ax"], F["ay"], F["az"]], -1)[fi]
    b = xp.stack([F["bx"], F["by"], F["bz"]], -1)[fi]
    fwd = a - b
    length = xp.linalg.norm(fwd, axis=-1)
    width = F["width"][fi]
    seg_weight = length * width / xp.asarray(nseg, dtype)
    pos = b + frac[:, None] * fwd
    taper, mid = F["taper"][fi], F["midpoint"][fi]
    if structure.version >= V32:
        mid = 1.0 - mid  # the fraction from the back where the full width sits
    front = frac < mid
    safe_mid = xp.where(front, mid, 1.0)
    safe_rest = xp.where(front, 1.0, 1.0 - mid)
    rear_part = (1.0 - taper) * (frac - mid) / safe_rest
    rear = 1.0 - rear_part if structure.version >= V32 else taper + rear_part
    scale = xp.where(front, taper + (1.0 - taper) * frac / safe_mid, rear)
    weight = scale * seg_weight
    x = fwd / length[:, None]
    z = _unit(xp, xp.cross(x, xp.asarray([0.0, 1.0, 0.0], dtype)))
    y = xp.cross(z, x)
    orient = xp.stack([x, y, z], -2)
    one = xp.ones_like(weight)
    if structure.version >= V32:
        c0, cx = weight, F["cx"][fi]
        cy, cz = 0.5 * F["cy"][fi], 0.5 * F["cz"][fi]
    else:
        c0, cx = weight * F["cx"][fi], one
        cy, cz = (length / width) * F["cy"][fi], (length / width) * F["cz"][fi]
    return dict(position=pos, orient=orient, weight=weight, c0=c0, cx=cx, cy=cy, cz=cz,
                induced=F["idrag"][fi], **_plain(xp, one))


def _plain(xp, one):
    """The Surface defaults of YASim for a non-wing surface (no stall, no controls)."""
    zero = 0.0 * one
    dw = xp.full_like(one, _DEFAULT_WIDTH)
    return dict(camber_lift=zero, stall_alpha=xp.stack([zero] * 4, -1),
                stall_width=xp.stack([dw] * 4, -1), stall_peak=xp.stack([one, one], -1),
                shear=zero, pdrag=one, chord=zero, flap_lift=zero, flap_drag=one,
                slat_alpha=zero, slat_drag=one, spoiler_lift=one, spoiler_drag=one,
                transonic=zero, mcrit=_SUBSONIC_MCRIT * one)


_FIELDS = ("position", "orient", "weight", "c0", "cx", "cy", "cz", "camber_lift",
           "stall_alpha", "stall_width", "stall_peak", "shear", "induced", "pdrag", "chord",
           "flap_lift", "flap_drag", "slat_alpha", "slat_drag", "spoiler_lift",
           "spoiler_drag", "transonic", "mcrit")


def _concat(xp, parts: list[dict], fields=_FIELDS) -> dict:
    return {k: xp.concatenate([p[k] for p in parts]) for k in fields}


def aero_segments(structure: Structure, numbers: Numbers) -> AeroSegments:
    """The mass-carrying surfaces (wing-like and fuselage segments) in YASim's axes and
    their coefficients as built, before the solver (:class:`AeroSegments`)."""
    xp = array_namespace(numbers)
    if xp is np:
        numbers = concrete(numbers)
    layout = surface_layout(structure)
    parts = [p for p in (_wing_segments(xp, structure, numbers, layout),
                         _fuselage_segments(xp, structure, numbers, layout)) if p is not None]
    if not parts:  # pragma: no cover (a file has a wing and an hstab)
        raise InputError(f"{structure.source}: no surfaces")
    return AeroSegments(**_concat(xp, parts), info=layout[:structure.n_aero])


class YasimSurfaces(eqx.Module):
    """Every aerodynamic surface of a YASim aircraft in flightjax's conventions, before
    YASim's solver (docs/yasim.md, section 7). Arrays have a leading ``(n,)`` axis.

    Frames: `position_b` (n, 3) m, FRD body axes from the file's origin; `axes_b` (n, 3, 3)
    the surface frame ``R_s`` (columns: the surface's x = chord towards the leading edge, y
    = span, z = up; right-handed). For a flow ``u = R_s^T v`` (v the air velocity at the
    surface, body axes) YASim's four stall cases are: 0 ``u_x < 0, u_z >= 0``, 1 ``u_x < 0,
    u_z < 0``, 2 ``u_x > 0, u_z >= 0``, 3 ``u_x > 0, u_z < 0`` (flightjax's table 3.1).

    Coefficients (neutral value in brackets):

    - `c0` m^2: the force scale before the solver's drag factor and before `pdrag` [-];
      `pdrag` [1]: the section force scale (wings); `cx` [1], `cy` [1], `cz` [1]: YASim's
      per-axis factors, `cz` before the lift ratio; `camber_lift` [0]: YASim's cz0 (camber
      x stall peak, per unit cz); `cz0` [0]: flightjax's zero-angle normal force per unit
      of ``(rho/2) c0 |u|^2``, ``cz * camber_lift`` (recompute once cz is the lift ratio:
      :func:`apply_solution` does).
    - `stall_alpha` (n, 4) rad, `stall_width` (n, 4) rad, `stall_peak` (n, 2): YASim's
      tables (cases as above; peaks forward, reverse). Where ``stall_alpha[0] == 0`` the
      surface never stalls forward and has no flap lift; its forward peak may be 0.
    - `shear` [0] rad: incidence + twist of the segment (YASim stores ``-shear``; the
      solved tail incidence is added by :func:`apply_solution`); `shear_tilt` [1]: 1 for
      version >= YASIM_VERSION_32 (undo the shear with ``X += j Z``), 0 for ORIGINAL
      (``Z -= j X``), with ``j = -shear``.
    - `induced` [0]: YASim's induced-drag multiplier k (0.7 x idrag for wings, idrag for
      fuselages, 1 for gear and weights).
    - `flap_lift` [0] (YASim's flap lift - 1), `flap_drag` [1], `slat_alpha` [0] (the XML
      ``aoa``, unconverted: YASim uses it as radians), `slat_drag` [1], `slat_always` [0]
      (1 for ORIGINAL: the full stall shift whatever the slat position), `spoiler_lift`
      [1], `spoiler_drag` [1], `moment_arm` [0] m (0.1667 chord), `transonic` [0],
      `mcrit` [0.6].
    - Static: `info` (:class:`SurfaceInfo` per surface: kind, owner, side, which outputs
      drive it, what the solver touches).
    """

    position_b: Array
    axes_b: Array
    c0: Array
    pdrag: Array
    cx: Array
    cy: Array
    cz: Array
    camber_lift: Array
    cz0: Array
    stall_alpha: Array
    stall_width: Array
    stall_peak: Array
    shear: Array
    shear_tilt: Array
    induced: Array
    flap_lift: Array
    flap_drag: Array
    slat_alpha: Array
    slat_drag: Array
    slat_always: Array
    spoiler_lift: Array
    spoiler_drag: Array
    moment_arm: Array
    transonic: Array
    mcrit: Array
    info: tuple = eqx.field(static=True)

    @property
    def n(self) -> int:
        """Number of surfaces (the leading axis)."""
        return len(self.info)

    def select(self, kind: str) -> np.ndarray:
        """Indices (numpy) of the surfaces of one kind (``"wing"``, ``"gear"``, ...)."""
        return np.array([i for i, s in enumerate(self.info) if s.kind == kind], dtype=int)

    @property
    def kind(self) -> tuple[str, ...]:
        """Each surface's kind."""
        return tuple(s.kind for s in self.info)

    @property
    def owner(self) -> tuple[str, ...]:
        """Each surface's owner (``"wing"``, ``"vstab[0]"``, ...)."""
        return tuple(s.owner for s in self.info)

    @property
    def side(self) -> tuple[str, ...]:
        """Each surface's side (left, right, single)."""
        return tuple(s.side for s in self.info)


def surfaces(structure: Structure, numbers: Numbers,
             configuration: str = "approach") -> YasimSurfaces:
    """Every surface of the aircraft, in flightjax's frames, before YASim's solver
    (:class:`YasimSurfaces`; docs/yasim.md, sections 4-7). Traceable in `numbers`.

    `configuration` (``"approach"``, ``"cruise"``, ``"empty"``) decides which weights
    carry mass: YASim switches a weight's drag surface off (cx = cy = cz = 0) while its
    mass is exactly 0.
    """
    from ._mass import _check_configuration, weight_masses

    _check_configuration(configuration)
    xp = array_namespace(numbers)
    if xp is np:
        numbers = concrete(numbers)
    layout = surface_layout(structure)
    seg = aero_segments(structure, numbers)
    parts = [{k: getattr(seg, k) for k in _FIELDS}]
    dtype = seg.c0.dtype
    eye = xp.eye(3, dtype=dtype)
    W = numbers.weights
    if structure.weights:
        wm = weight_masses(structure, numbers, configuration)
        on = xp.where(wm != 0, 1.0, 0.0).astype(dtype)
        one = xp.ones_like(W["size"])
        parts.append(dict(position=xp.stack([W["x"], W["y"], W["z"]], -1),
                          orient=xp.broadcast_to(eye, (len(structure.weights), 3, 3)),
                          weight=0.0 * one, c0=W["size"] ** 2, cx=on, cy=on, cz=on,
                          induced=one, **_plain(xp, one)))
    G = numbers.gear
    if structure.gear:
        up = _unit(xp, xp.stack([G["upx"], G["upy"], G["upz"]], -1))
        comp = up * G["compression"][:, None]
        one = xp.ones_like(G["x"])
        parts.append(dict(position=xp.stack([G["x"], G["y"], G["z"]], -1) + 0.5 * comp,
                          orient=xp.broadcast_to(eye, (len(structure.gear), 3, 3)),
                          weight=0.0 * one, c0=9.0 * G["compression"] ** 2, cx=one, cy=one,
                          cz=one, induced=one, **_plain(xp, one)))
    a = _concat(xp, parts)
    c = xp.asarray(YASIM_TO_FRD, dtype)
    n = a["c0"].shape[0]
    tilt = 1.0 if structure.version >= V32 else 0.0
    return YasimSurfaces(
        position_b=a["position"] * c,
        axes_b=xp.swapaxes(a["orient"], -1, -2) * c[:, None],
        c0=a["c0"], pdrag=a["pdrag"], cx=a["cx"], cy=a["cy"], cz=a["cz"],
        camber_lift=a["camber_lift"], cz0=a["cz"] * a["camber_lift"],
        stall_alpha=a["stall_alpha"], stall_width=a["stall_width"],
        stall_peak=a["stall_peak"], shear=a["shear"],
        shear_tilt=xp.full((n,), tilt, dtype), induced=a["induced"],
        flap_lift=a["flap_lift"], flap_drag=a["flap_drag"], slat_alpha=a["slat_alpha"],
        slat_drag=a["slat_drag"], slat_always=xp.full((n,), 1.0 - tilt, dtype),
        spoiler_lift=a["spoiler_lift"], spoiler_drag=a["spoiler_drag"],
        moment_arm=_MOMENT_ARM * a["chord"], transonic=a["transonic"], mcrit=a["mcrit"],
        info=layout)


def apply_solution(s: YasimSurfaces, drag, lift, tail_incidence=0.0, *,
                   tail_incidence_on_surface: bool = True) -> YasimSurfaces:
    """The surfaces with YASim's solution applied (docs/yasim.md, section 7): pure xp.

    - `drag`: the drag factor DF (the printed "Drag Coefficient" / 1000): ``c0 <- c0 pdrag
      DF`` where `drag_factor_on` is ``"c0"`` (wings, stabs, gear, weights, ORIGINAL
      fuselages), ``cx <- cx DF`` where it is ``"cx"`` (fuselages of version >= 32);
    - `lift`: the lift ratio: ``cz <- lift`` for wing-like surfaces; ``cz0 <- cz
      camber_lift`` everywhere;
    - `tail_incidence` (rad): added to the hstab's `shear` when
      `tail_incidence_on_surface` (YASim sets it on the hstab directly when the hstab has
      no INCIDENCE control input; with one, the solved value is a property value that
      reaches the hstab through the control map instead).
    """
    xp = array_namespace(s, drag, lift, tail_incidence)
    on_c0 = xp.asarray(np.array([i.drag_factor_on == "c0" for i in s.info]))
    on_cx = xp.asarray(np.array([i.drag_factor_on == "cx" for i in s.info]))
    wing = xp.asarray(np.array([i.lift_ratio_on for i in s.info]))
    tail = xp.asarray(np.array([i.kind == "hstab" for i in s.info]))
    c0 = xp.where(on_c0, s.c0 * s.pdrag * drag, s.c0)
    cx = xp.where(on_cx, s.cx * drag, s.cx)
    cz = xp.where(wing, lift + 0.0 * s.cz, s.cz)
    shear = s.shear + xp.where(tail & tail_incidence_on_surface, tail_incidence, 0.0)
    return eqx.tree_at(lambda t: (t.c0, t.cx, t.cz, t.cz0, t.shear), s,
                       (c0, cx, cz, cz * s.camber_lift, shear))


class ThrusterFrames(eqx.Module):
    """Where YASim's thrusters push and weigh, FRD body axes (docs/yasim.md, section 8).

    - `force_point_b` (n, 3) m: the ``<actionpt>``; without one, the origin for a
      propeller (YASim's behaviour) and x, y, z for jets and thrusters.
    - `direction_b` (n, 3): the unit thrust direction (``<dir>``; default +x, or ``vx vy
      vz`` for a ``<thruster>``).
    - `mass_point_b` (n, 3) m: x, y, z; `mass` (n,) kg (0 for ``<thruster>``).
    - `kind`: static, propeller / jet / thruster per entry (file order).
    """

    force_point_b: Array
    direction_b: Array
    mass_point_b: Array
    mass: Array
    kind: tuple = eqx.field(static=True)


def _thruster_rows(xp, structure: Structure, numbers: Numbers):
    tables = {"propeller": numbers.propellers, "jet": numbers.jets,
              "thruster": numbers.thrusters}
    rows = []
    for t in structure.thrusters:
        T = tables[t.kind]
        r = t.row
        pos = xp.stack([T["x"][r], T["y"][r], T["z"][r]])
        if t.actionpt:
            force = xp.stack([T["actionpt.x"][r], T["actionpt.y"][r], T["actionpt.z"][r]])
        else:
            force = 0.0 * pos if t.kind == "propeller" else pos
        if t.dir:
            d = xp.stack([T["dir.x"][r], T["dir.y"][r], T["dir.z"][r]])
        elif t.kind == "thruster":
            d = xp.stack([T["vx"][r], T["vy"][r], T["vz"][r]])
        else:
            d = xp.asarray([1.0, 0.0, 0.0], pos.dtype)
        mass = 0.0 * T["x"][r] if t.kind == "thruster" else T["mass"][r]
        rows.append((force, d / xp.linalg.norm(d), pos, mass))
    return rows


def thruster_frames(structure: Structure, numbers: Numbers) -> ThrusterFrames:
    """Force points, directions and masses of the propellers, jets and thrusters, in file
    order (:class:`ThrusterFrames`); traceable in `numbers`."""
    xp = array_namespace(numbers)
    if xp is np:
        numbers = concrete(numbers)
    rows = _thruster_rows(xp, structure, numbers)
    dtype = numbers.airplane["mass"].dtype
    c = xp.asarray(YASIM_TO_FRD, dtype)
    if not rows:
        z3 = xp.zeros((0, 3), dtype)
        return ThrusterFrames(z3, z3, z3, xp.zeros((0,), dtype), ())
    f, d, p, m = (xp.stack(x) for x in zip(*rows, strict=True))
    return ThrusterFrames(f * c, d * c, p * c, m, tuple(t.kind for t in structure.thrusters))
