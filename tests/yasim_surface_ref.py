"""Test reference: YASim 2020.3's surface force law, one surface at a time, in numpy.

Written independently of the kernel (flightjax._physics.surface) from the behaviour of
YASim's Surface::calcForce (its own structure and names; no YASim code): the kernel's
extended law (docs/model.md, section 3.8) must agree with it to rounding. YASim's axes:
x forward, y left, z up; SI units; angles in radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

V_ORIGINAL, V_32 = 0, 1  # YASim's version levels that change the surface law

_PG_POLY = (-1.7671, 0.4495, 10.3423, -6.9237)   # ascending powers of Mach


@dataclass
class SurfaceSet:
    """Coefficients of N YASim surfaces (arrays of length N unless noted).

    incidence/twist are in the XML sense (positive = leading edge up); YASim
    stores their negatives, which is what the equations below use.
    """
    orient: np.ndarray          # (N,3,3) rows = surface x,y,z axes in body axes
    pos: np.ndarray             # (N,3)
    chord: np.ndarray
    c0: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    cz: np.ndarray
    cz0: np.ndarray
    peaks: np.ndarray           # (N,2)
    stalls: np.ndarray          # (N,4)
    widths: np.ndarray          # (N,4)
    incidence: np.ndarray
    twist: np.ndarray
    idrag: np.ndarray
    flap_lift: np.ndarray
    flap_drag: np.ndarray
    flap_eff: np.ndarray
    slat_alpha: np.ndarray
    slat_drag: np.ndarray
    spoiler_lift: np.ndarray
    spoiler_drag: np.ndarray
    transonic: np.ndarray       # bool
    mcrit: np.ndarray
    flap_pos: np.ndarray
    slat_pos: np.ndarray
    spoiler_pos: np.ndarray

    @property
    def n(self):
        return len(self.c0)


@np.errstate(all="ignore")
def _stall_multiplier(ss: SurfaceSet, u: np.ndarray, version: int) -> np.ndarray:
    """Stall function: the factor on the plain lift u_z (u in surface axes,
    after the incidence shift)."""
    ux, uz = u[:, 0], u[:, 2]
    n = len(ux)
    out = np.ones(n)
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.abs(uz / ux)
    back = (ux > 0).astype(int)
    neg = (uz < 0).astype(int)
    case = 2 * back + neg
    idx = np.arange(n)
    a_s = ss.stalls[idx, case].copy()
    w_s = ss.widths[idx, case]
    active = (ux != 0) & (a_s != 0)
    # slats move only the forward, positive-AoA stall angle
    slat_shift = ss.slat_pos * ss.slat_alpha if version >= V_32 else ss.slat_alpha
    a_s = np.where(case == 0, a_s + slat_shift, a_s)
    a_pos = ss.stalls[idx, 2 * back]          # positive stall of the same direction, no slat
    peak = ss.peaks[idx, back]
    with np.errstate(divide="ignore", invalid="ignore"):
        pre = 0.5 * peak / a_pos
        t = (alpha - a_s) / w_s
    t = np.clip(t, 0.0, 1.0)
    smooth = t * t * (3 - 2 * t)
    inside = pre * (1 - smooth) + smooth
    val = np.where(alpha <= a_s, pre, np.where(alpha > a_s + w_s, 1.0, inside))
    return np.where(active, val, out)


def _flap_lift(ss: SurfaceSet, uz: np.ndarray) -> np.ndarray:
    """Flap lift increment (already times cz), faded out past the stall.
    NB: compares |u_z| (not |u_z/u_x|) with the unshifted forward stall angle."""
    fl = ss.cz * ss.flap_pos * (ss.flap_lift - 1) * ss.flap_eff
    a0, w0 = ss.stalls[:, 0], ss.widths[:, 0]
    a = np.abs(uz)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip((a - a0) / w0, 0.0, 1.0)
    fade = 1 - t * t * (3 - 2 * t)
    val = np.where(a < a0, fl, np.where(a > a0 + w0, 0.0, fl * fade))
    return np.where(a0 == 0, 0.0, val)


def _control_drag(ss: SurfaceSet, lift: np.ndarray, drag: np.ndarray) -> np.ndarray:
    fp = ss.flap_pos.copy()
    neg = fp < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        fpn = -fp - ss.cz0 / (ss.flap_lift - 1)
    fp = np.where(neg, np.maximum(fpn, 0.0), fp)
    flap_drag_aoa = (ss.flap_lift - 1 - ss.cz0) * ss.stalls[:, 0]
    fd = np.abs(lift * flap_drag_aoa * fp)
    fd = np.where(drag < 0, -fd, fd)
    d = drag + fd
    d = d * (1 + fp * (ss.flap_drag - 1))
    d = d * (1 + ss.spoiler_pos * (ss.spoiler_drag - 1))
    d = d * (1 + ss.slat_pos * (ss.slat_drag - 1))
    return d


def surface_forces(ss: SurfaceSet, v: np.ndarray, rho: float, version: int,
                   mach: float = 0.0, return_parts: bool = False):
    """Force and torque (body axes, N and N m) of every surface.

    v: (N,3) or (3,) air velocity relative to the surface, body axes
       (YASim's "local wind" = wind - aircraft velocity - omega x r).
    Returns (force (N,3), torque (N,3)); the torque is the surface's own pitching
    moment (about its y axis) only; the r x F part is for the caller.
    """
    v = np.broadcast_to(np.asarray(v, dtype=float), (ss.n, 3))
    vel = np.linalg.norm(v, axis=1)
    alive = (vel > 0) & ~((ss.cx == 0) & (ss.cy == 0) & (ss.cz == 0))
    safe = np.where(vel > 0, vel, 1.0)
    u = np.einsum("nij,nj->ni", ss.orient, v / safe[:, None])
    inc = -(ss.incidence + ss.twist)          # YASim's internal (negated) angle
    u[:, 2] = u[:, 2] + inc * u[:, 0]         # small-angle "rotation": z only
    lw = u.copy()
    smul = _stall_multiplier(ss, u, version)
    smul = smul * (1 + ss.spoiler_pos * (ss.spoiler_lift - 1))
    stall_lift = (smul - 1) * ss.cz * u[:, 2]
    flap_lift = _flap_lift(ss, u[:, 2])
    fz = ss.cz * u[:, 2] + ss.cz * ss.cz0 + stall_lift + flap_lift
    fx = u[:, 0].copy()
    if np.any(ss.transonic):
        pg = np.ones(ss.n)
        if mach < 0.8:
            pgv = 1.0 / math.sqrt(1.0 - mach * mach)
        elif mach < 1.2:
            pgv = sum(c * mach ** k for k, c in enumerate(_PG_POLY))
        else:
            pgv = 2.0 / ((mach * mach - 1.0) * math.pi)
        pg = np.where(ss.transonic, pgv, 1.0)
        fz = fz * pg
        m1 = min(mach, 1.0)
        with np.errstate(invalid="ignore"):
            wave = np.where(ss.transonic & (mach > ss.mcrit),
                            9.5 * np.power(np.maximum(m1 - ss.mcrit, 0.0), 2.8) + 0.00193, 0.0)
        fx = fx + wave                        # added to u_x (sic), before the cx scaling
    torque_y = 0.1667 * ss.chord * (flap_lift - (ss.cz * ss.cz0 + stall_lift))
    fx = _control_drag(ss, fz, ss.cx * fx)
    fy = ss.cy * u[:, 1]
    f = np.stack([fx, fy, fz], axis=1)
    f = f + (-ss.idrag * fz * lw[:, 2])[:, None] * lw      # "induced drag" term
    if version >= V_32:
        f[:, 0] = f[:, 0] + inc * f[:, 2]
    else:
        f[:, 2] = f[:, 2] - inc * f[:, 0]
    fb = np.einsum("nji,nj->ni", ss.orient, f)
    tb = ss.orient[:, 1, :] * torque_y[:, None]
    scale = 0.5 * rho * vel * vel * ss.c0
    fb = fb * scale[:, None]
    tb = tb * scale[:, None]
    fb[~alive] = 0.0
    tb[~alive] = 0.0
    if return_parts:
        return fb, tb, dict(u=u, stall_mul=smul, fz_coef=fz, flap_lift=flap_lift)
    return fb, tb
