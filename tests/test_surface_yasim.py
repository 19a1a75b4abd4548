"""YASim's surface terms (docs/model.md, section 3.8): at their neutral values the extended
law is the note's law (3.5); away from them it is YASim's Surface::calcForce, checked
against an independent per-surface numpy transcription (tests/yasim_surface_ref.py)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._physics import surface as S

from . import yasim_surface_ref as ref

# YASim's body axes (x forward, y left, z up) to flightjax's FRD
C = np.diag([1.0, -1.0, -1.0])
# float64 throughout: the two codes order their sums differently (a few ulps per
# operation, ~30 operations per force), so they agree to ~1e-14 of the force's size;
# 1e-12 leaves two orders of margin and still fails on any wrong term (the smallest term
# checked, the induced drag at small angles, is ~1e-4 of the force)
RTOL = 1e-12


def _rotations(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.stack([np.asarray(fj.rotations.quat_to_matrix(jnp.asarray(x))) for x in q])


def _random_set(rng, n, transonic=False):
    """n random surfaces with every YASim term away from neutral (YASim's conventions)."""
    stalls = np.abs(rng.normal(0.2, 0.05, (n, 4)))
    stalls[rng.random(n) < 0.2] = 0.0  # some surfaces without a stall
    u = lambda lo, hi: rng.uniform(lo, hi, n)  # noqa: E731
    return ref.SurfaceSet(
        orient=np.swapaxes(_rotations(rng, n), 1, 2), pos=np.zeros((n, 3)), chord=u(0.5, 2),
        c0=u(0.5, 3), cx=u(0.5, 2), cy=u(0.5, 2), cz=u(1, 100), cz0=rng.normal(0, 0.1, n),
        peaks=np.abs(rng.normal(1.5, 0.2, (n, 2))), stalls=stalls,
        widths=np.abs(rng.normal(0.05, 0.02, (n, 4))) + 0.005,
        incidence=rng.normal(0, 0.05, n), twist=rng.normal(0, 0.02, n), idrag=u(0, 1.5),
        flap_lift=u(1, 1.6), flap_drag=u(1, 3), flap_eff=u(1, 2), slat_alpha=u(0, 0.1),
        slat_drag=u(1, 1.5), spoiler_lift=u(0, 1), spoiler_drag=u(1, 3),
        transonic=np.full(n, transonic), mcrit=np.full(n, 0.6), flap_pos=u(-1, 1),
        slat_pos=u(0, 1), spoiler_pos=u(0, 1))


def _kernel_surfaces(ss: ref.SurfaceSet, version: int) -> fj.Surface:
    """The same surfaces as flightjax's (FRD axes, flightjax's fields, docs/yasim.md)."""
    n = ss.n
    axes_b = np.einsum("ij,nkj->nik", C, ss.orient)  # columns: the surface axes in FRD
    return fj.Surface.stack([
        fj.Surface(np.zeros(3), axes_b[i], c0=ss.c0[i], cz=ss.cz[i], cz0=ss.cz[i] * ss.cz0[i],
                   stall_alpha=ss.stalls[i], stall_width=ss.widths[i],
                   stall_peak=ss.peaks[i], cx=ss.cx[i], cy=ss.cy[i],
                   shear=ss.incidence[i] + ss.twist[i],
                   shear_tilt=1.0 if version >= ref.V_32 else 0.0, induced=ss.idrag[i],
                   flap_lift=ss.flap_lift[i] - 1.0, flap_drag=ss.flap_drag[i],
                   flap_effectiveness=ss.flap_eff[i], slat_alpha=ss.slat_alpha[i],
                   slat_drag=ss.slat_drag[i],
                   slat_always=0.0 if version >= ref.V_32 else 1.0,
                   spoiler_lift=ss.spoiler_lift[i], spoiler_drag=ss.spoiler_drag[i],
                   moment_arm=0.1667 * ss.chord[i], transonic=float(ss.transonic[i]),
                   mcrit=ss.mcrit[i], extended=True, name=f"s{i}")
        for i in range(n)])


def _kernel_forces(surf, v_frd, rho, act, speed_of_sound=None):
    """Force and own pitching moment of each surface, FRD body axes: ``(n, 3)`` each."""
    sc = S.prepare_surfaces(surf, jnp.zeros(3))
    e = np.asarray(sc.axes)  # (3 surface axes j, 3 body components i, n)
    u = jnp.asarray(np.stack([np.sum(e[j] * v_frd.T, axis=0) for j in range(3)]))
    F, M = S.surface_force_s(sc, u, rho, act, speed_of_sound=speed_of_sound)
    F = np.asarray(F)
    Fb = np.stack([sum(e[j][i] * F[j] for j in range(3)) for i in range(3)]).T
    Mb = (e[1] * (np.zeros(F.shape[1]) if M is None else np.asarray(M))).T
    return Fb, Mb


@pytest.mark.parametrize("version", [ref.V_ORIGINAL, ref.V_32])
def test_extended_law_equals_yasim_calcforce(version):
    rng = np.random.default_rng(1 + version)
    ss = _random_set(rng, 300)
    v = rng.normal(size=(ss.n, 3)) * 50  # YASim axes
    rho = 0.9
    f_ref, t_ref = ref.surface_forces(ss, v, rho, version)
    act = S.SurfaceActuators(jnp.asarray(ss.flap_pos), jnp.asarray(ss.slat_pos),
                             jnp.asarray(ss.spoiler_pos), jnp.zeros(ss.n))
    Fb, Mb = _kernel_forces(_kernel_surfaces(ss, version), v @ C.T, rho, act)
    scale = np.abs(f_ref).max(axis=1, keepdims=True)
    np.testing.assert_allclose(Fb / scale, (f_ref @ C.T) / scale, rtol=0, atol=RTOL)
    np.testing.assert_allclose(Mb / scale, (t_ref @ C.T) / scale, rtol=0, atol=RTOL)


@pytest.mark.parametrize("mach", [0.5, 0.7, 0.95, 1.3])
def test_transonic_terms_equal_yasim(mach):
    """Prandtl-Glauert below 0.8, YASim's cubic to 1.2, the supersonic factor above, and
    the wave drag above mcrit (equation 3.12); every flow at one speed, so YASim's
    aircraft Mach number and the kernel's per-surface one are the same."""
    rng = np.random.default_rng(7)
    ss = _random_set(rng, 100, transonic=True)
    d = rng.normal(size=(ss.n, 3))
    a = 320.0
    v = d / np.linalg.norm(d, axis=1, keepdims=True) * mach * a
    f_ref, _ = ref.surface_forces(ss, v, 0.5, ref.V_32, mach=mach)
    act = S.SurfaceActuators(jnp.asarray(ss.flap_pos), jnp.asarray(ss.slat_pos),
                             jnp.asarray(ss.spoiler_pos), jnp.zeros(ss.n))
    Fb, _ = _kernel_forces(_kernel_surfaces(ss, ref.V_32), v @ C.T, 0.5, act,
                           speed_of_sound=jnp.asarray(a))
    scale = np.abs(f_ref).max(axis=1, keepdims=True)
    np.testing.assert_allclose(Fb / scale, (f_ref @ C.T) / scale, rtol=0, atol=RTOL)


def test_neutral_terms_are_the_note_law():
    """Every YASim term at its neutral value (forced through the extended law) gives the
    note's law (3.5) for random surfaces and flows, and no pitching moment."""
    rng = np.random.default_rng(3)
    n = 200
    R = _rotations(rng, n)
    stalls = np.abs(rng.normal(0.2, 0.05, (n, 4)))
    kw = [dict(c0=rng.uniform(0.5, 3), cz=rng.uniform(1, 50), cz0=rng.normal(0, 0.1),
               stall_alpha=stalls[i], stall_width=np.abs(rng.normal(0.05, 0.02, 4)) + 0.005,
               stall_peak=np.abs(rng.normal(1.5, 0.2, 2)))
          for i in range(n)]
    note = fj.Surface.stack([fj.Surface(np.zeros(3), R[i], **kw[i]) for i in range(n)])
    ext = fj.Surface.stack([fj.Surface(np.zeros(3), R[i], extended=True, **kw[i])
                            for i in range(n)])
    assert not note.extended and ext.extended
    assert all(float(np.max(np.abs(np.asarray(getattr(ext, f)) - v))) == 0.0
               for f, v in S.YASIM_TERMS.items())
    v = rng.normal(size=(n, 3)) * 40
    v[:10] *= 1e-3  # slow flows too
    F0, M0 = _kernel_forces(note, v, 1.1, None)
    F1, M1 = _kernel_forces(ext, v, 1.1, None)
    scale = np.abs(F0).max(axis=1, keepdims=True)
    np.testing.assert_allclose(F1 / scale, F0 / scale, rtol=0, atol=RTOL)
    np.testing.assert_array_equal(M0, 0.0)
    np.testing.assert_allclose(M1, 0.0, atol=0)


def test_extended_law_gradients_at_zero_wind_are_finite():
    """The unit flow direction is singular at zero wind (docs/model.md, section 7): the
    extended law's value and gradients there are finite (zero force)."""
    ss = _random_set(np.random.default_rng(5), 4)
    surf = _kernel_surfaces(ss, ref.V_32)
    sc = S.prepare_surfaces(surf, jnp.zeros(3))
    act = S.SurfaceActuators(*(jnp.asarray(x) for x in (ss.flap_pos, ss.slat_pos,
                                                        ss.spoiler_pos)), jnp.zeros(4))

    def total(u):
        F, M = S.surface_force_s(sc, u, 1.0, act)
        return jnp.sum(F) + jnp.sum(M)

    u0 = jnp.zeros((3, 4))
    assert float(total(u0)) == 0.0
    for g in (jax.grad(total)(u0), jax.jacfwd(total)(u0)):
        assert np.all(np.isfinite(np.asarray(g)))


def test_surface_fields_are_dataclass_fields():
    """Every YASim term is an array leaf of Surface (so a fit can differentiate it)."""
    names = {f.name for f in dataclasses.fields(fj.Surface)}
    assert set(S.YASIM_TERMS) <= names
