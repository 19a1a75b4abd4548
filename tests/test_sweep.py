"""Tests of flightjax.sweep: lift curves, batched sweeps in one compiled call, summaries."""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax._analysis.sweep as sweep_mod
from flightjax._analysis.sweep import Polar, polar, polar_summary, polar_table
from flightjax._physics.surface import Surface, surface_loads
from flightjax._validation import InputError

DEG = np.pi / 180
A15, W2, PEAK, CZ, C0 = 15 * DEG, 2 * DEG, 1.5, 10.0, 1.0


def wing15(**kw):
    """A flat wing at the reference point: stall 15 deg, width 2 deg, peak 1.5."""
    args = dict(c0=C0, cz=CZ, stall_alpha=(A15, A15, 0.2267, 0.2267),
                stall_width=(W2, W2, 0.01, 0.01), stall_peak=(PEAK, 1.0), name="wing15")
    return Surface.from_angles((0.0, 0.0, 0.0), **(args | kw))


# Closed form for this wing (derived from docs/model.md section 3, flat plate, V along -x_w):
# u_x = -cos a, u_z = sin a, the model's angle is tan a; body force
# F = Q c0 (-cos a, 0, -cz f sin a), so CL = c0 sin a cos a (cz f - 1),
# CD = c0 (cos^2 a + cz f sin^2 a).
def f_ref(t_alpha, a=A15, w=W2, peak=PEAK):  # forward positive flow (case 0)
    boost = peak / (2 * a)
    t = np.clip((t_alpha - a) / w, 0, 1)
    phi = 3 * t**2 - 2 * t**3
    return np.where(t_alpha <= a, boost, np.where(t_alpha >= a + w, 1.0, boost * (1 - phi) + phi))


def cl_ref(alpha, cz=CZ, a=A15, w=W2, peak=PEAK):
    return C0 * np.sin(alpha) * np.cos(alpha) * (cz * f_ref(np.tan(alpha), a, w, peak) - 1)


def cl_peak_ref(cz=CZ, a=A15, w=W2, peak=PEAK):
    """Angle and value of the pre-stall maximum of cl_ref: bisection on its derivative.

    The blend starts and ends with zero slope (smoothstep), so the curve keeps rising a
    little past the onset, peaks, falls to a local minimum just before the end of the
    width and then rises again along the flat-plate curve. The peak lies in the first half.
    """
    lo, hi = np.arctan(a), np.arctan(a + w / 2)
    d = lambda x: (cl_ref(x + 1e-8, cz, a, w, peak) - cl_ref(x - 1e-8, cz, a, w, peak))  # noqa: E731
    assert d(lo + 1e-7) > 0 > d(hi)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if d(mid) > 0 else (lo, mid)
    return lo, float(cl_ref(lo, cz, a, w, peak))


def test_lift_curve_of_a_15deg_wing():
    alpha = np.deg2rad(np.arange(-5.0, 90.0 + 1e-9, 0.005))
    p = polar(wing15(), alpha)
    cl = np.asarray(p.CL)
    np.testing.assert_allclose(cl, cl_ref(alpha), rtol=1e-12, atol=1e-14)
    onset, end = np.arctan(A15), np.arctan(A15 + W2)  # 14.67 deg, 16.53 deg (true angles)
    pre, post = (alpha >= 0) & (alpha <= onset), alpha >= end
    j45 = int(np.argmin(np.abs(alpha - 45 * DEG)))
    # rises with the pre-stall slope
    slope0 = C0 * (CZ * PEAK / (2 * A15) - 1)
    _, dcl = jax.jvp(lambda a: polar(wing15(), a).CL, (jnp.zeros(1),), (jnp.ones(1),))
    assert float(dcl[0]) == pytest.approx(slope0, rel=1e-12)
    assert np.all(np.diff(cl[pre]) > 0)
    # peaks just before 15 deg, just after the stall onset (the smoothstep starts flat)
    a_pk, cl_pk = cl_peak_ref()
    i = int(np.argmax(cl))
    assert onset < alpha[i] < 15 * DEG and abs(alpha[i] - a_pk) <= 0.005 * DEG
    assert np.rad2deg(a_pk) == pytest.approx(14.7258, abs=1e-4)
    # falls through the stall width (to a local minimum just before its end, where the
    # smoothstep flattens out), then follows the flat-plate curve with its 45 deg peak
    k = i + int(np.argmin(cl[i:np.searchsorted(alpha, end)]))
    assert np.all(np.diff(cl[i:k + 1]) < 0) and np.all(np.diff(cl[k:j45 + 1]) > 0)
    assert onset + 0.8 * (end - onset) < alpha[k] < end and cl[k] < 0.6 * cl[i]
    np.testing.assert_allclose(cl[post], C0 * (CZ - 1) * np.sin(alpha[post]) * np.cos(alpha[post]),
                               rtol=1e-12)
    j = j45
    assert cl[j] == pytest.approx(C0 * (CZ - 1) / 2, rel=1e-12) and cl[j] == cl[post].max()
    cl45 = C0 * (CZ - 1) / 2
    # Peak ratio. At the stall onset tan a* = A15: sin a* cos a* = A15 / (1 + A15^2), so
    # CL(a*) / CL(45) = (cz c_s - 2 A15) / ((cz - 1)(1 + A15^2)) exactly.
    cl_onset = float(polar(wing15(), jnp.array([onset])).CL[0])
    ratio_onset = (CZ * PEAK - 2 * A15) / ((CZ - 1) * (1 + A15**2))
    assert cl_onset / cl45 == pytest.approx(ratio_onset, rel=1e-12)
    assert ratio_onset == pytest.approx(1.505316, abs=1e-6)
    # the curve's maximum is a little higher (the blend starts with zero slope)
    at_pk = np.asarray(polar(wing15(), jnp.array([a_pk - 1e-4, a_pk, a_pk + 1e-4])).CL)
    assert at_pk[1] == pytest.approx(cl_pk, rel=1e-12) and at_pk[1] > max(at_pk[0], at_pk[2])
    curvature = abs(at_pk[0] - 2 * at_pk[1] + at_pk[2]) / 1e-8
    assert 0 <= cl_pk - cl.max() <= 1.01 * curvature * (0.005 * DEG) ** 2 / 8
    assert cl_pk / cl45 == pytest.approx(1.507866, abs=1e-6)


def test_peak_ratio_small_angle_error():
    """With the lift of the z-force alone (cz -> inf) the ratio is c_s / (1 + tan^2 a*).

    The model compares tan(a) with the stall angle but its force uses sin(a): at the onset
    u_z = sin a* = A15 / sqrt(1 + A15^2) and the lift projection carries cos a*, so the
    pre-stall peak is c_s cos^2(a*) = c_s / (1 + A15^2) times the 45 deg peak: a small-angle
    error of -sin^2(a*) = -6.41 % at 15 deg.
    """
    cz = 1e9
    p = polar(wing15(cz=cz), jnp.array([np.arctan(A15), 45 * DEG]))
    ratio = float(p.CL[0] / p.CL[1])
    error = ratio / PEAK - 1
    assert error == pytest.approx(-A15**2 / (1 + A15**2), abs=1e-8)
    assert error == pytest.approx(-0.0641, abs=1e-4)
    assert cl_peak_ref(cz)[1] / ((cz - 1) / 2) == pytest.approx(1.4062512, abs=2e-6)


def test_lift_curve_continuous_through_zero_with_asymmetric_stall():
    """a_p rule: the negative side (10 deg stall) keeps the positive side's lift slope."""
    w = wing15(stall_alpha=(A15, 10 * DEG, 0.2267, 0.2267))
    h = 1e-6
    cl = np.asarray(polar(w, jnp.array([-h, 0.0, h])).CL)
    assert abs(cl[1]) < 1e-15
    left, right = (cl[1] - cl[0]) / h, (cl[2] - cl[1]) / h
    assert left == pytest.approx(right, rel=1e-6)
    _, d = jax.jvp(lambda a: polar(w, a).CL, (jnp.array([-1e-9, 1e-9]),), (jnp.ones(2),))
    assert float(d[0]) == pytest.approx(float(d[1]), rel=1e-9)
    # and the whole curve is continuous, also through the earlier negative stall
    alpha = np.deg2rad(np.arange(-40, 40, 0.001))
    cl = np.asarray(polar(w, alpha).CL)
    # steepest analytic slope is about 210 /rad (falling through the 15 deg stall)
    assert np.max(np.abs(np.diff(cl))) < 250 * 0.001 * DEG
    neg = (alpha < 0) & (alpha > -np.arctan(10 * DEG))
    np.testing.assert_allclose(cl[neg], -cl_ref(-alpha[neg]), rtol=1e-12)


def aircraft():
    """Right wing + mirror, horizontal tail, fin, fuselage: stacked; CG slightly aft."""
    wing = Surface.from_angles((0.0, 2.0, -0.3), c0=4.0, cz=10.0, incidence=2 * DEG,
                               dihedral=4 * DEG, sweep=5 * DEG, airfoil=True,
                               control_gain=(0, 0.3, 0, 0.2), name="wing")
    tail = Surface.from_angles((-4.0, 0.8, 0.0), c0=1.0, cz=8.0, airfoil=True,
                               control_gain=(0.4, 0, 0, 0), name="htail")
    fin = Surface.from_angles((-4.2, 0.0, -0.6), c0=0.8, cz=8.0, dihedral=np.pi / 2,
                              airfoil=True, control_gain=(0, 0, 0.4, 0), name="fin")
    body = Surface.from_axes((0.5, 0.0, 0.0), (1, 0, 0), (0, 0, -1), c0=0.3, cz=0.1, name="fuse")
    return Surface.stack([wing, wing.mirror(), tail, tail.mirror(), fin, body])


def test_polar_definitions_against_direct_loads():
    stack, cg = aircraft(), np.array([0.3, 0.0, 0.05])
    alpha, beta = np.deg2rad([-10.0, 0.0, 4.0, 30.0]), 6 * DEG
    u = np.array([0.1, 0.2, -0.1, 0.5])
    p = polar(stack, alpha, beta, cg_b=cg, ref_area=10.0, ref_chord=1.5, ref_span=8.0,
              control_inputs=u)
    loads = jax.jit(surface_loads)
    for k, a in enumerate(alpha):
        x_w = np.array([np.cos(a) * np.cos(beta), np.sin(beta), np.sin(a) * np.cos(beta)])
        F, T = loads(stack, -x_w, np.zeros(3), cg, 1.0, u)
        q_s = 0.5 * 10.0
        lift_dir = np.cross([0.0, 1.0, 0.0], x_w)  # perpendicular to flow, in x-z plane, up
        lift_dir /= np.linalg.norm(lift_dir)
        assert lift_dir[2] < 0
        np.testing.assert_allclose(p.CL[k], F @ lift_dir / q_s, rtol=1e-12)
        np.testing.assert_allclose(p.CD[k], -F @ x_w / q_s, rtol=1e-12)
        np.testing.assert_allclose(p.Cm[k], T[1] / (q_s * 1.5), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(p.Cl[k], T[0] / (q_s * 8.0), rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(p.Cn[k], T[2] / (q_s * 8.0), rtol=1e-12, atol=1e-15)
        resid = F - (-p.CD[k] * x_w + p.CL[k] * lift_dir) * q_s
        np.testing.assert_allclose(np.linalg.norm(resid), abs(p.CY[k]) * q_s, rtol=1e-10)


def test_stability_signs_and_sideslip_grid():
    stack, cg = aircraft(), np.array([0.3, 0.0, 0.05])
    beta = np.deg2rad([-4.0, 0.0, 4.0])
    p = polar(stack, np.deg2rad([-2.0, 0.0, 2.0, 4.0]), beta, cg_b=cg)
    assert p.CL.shape == (3, 4)
    assert np.all(np.diff(p.Cm[1]) < 0)  # tail behind the CG: pitch-stable, dCm/dalpha < 0
    assert np.all(np.diff(p.Cn[:, 1]) > 0)  # fin: weathercock-stable, dCn/dbeta > 0
    assert np.all(np.diff(p.CY[:, 1]) < 0)  # side force against the sideslip
    np.testing.assert_allclose(p.CL[0], p.CL[2], rtol=1e-12)  # symmetric aircraft
    np.testing.assert_allclose(p.Cn[0], -p.Cn[2], rtol=1e-12, atol=1e-15)


def test_coefficients_independent_of_airspeed_and_density():
    stack, alpha = aircraft(), np.deg2rad(np.linspace(-30, 60, 19))
    a = polar(stack, alpha, 3 * DEG, cg_b=(0.3, 0, 0.05))
    b = polar(stack, alpha, 3 * DEG, cg_b=(0.3, 0, 0.05), airspeed=83.0, density=0.41)
    for k in ("CL", "CD", "CY", "Cl", "Cm", "Cn"):
        np.testing.assert_allclose(getattr(a, k), getattr(b, k), rtol=1e-11, atol=1e-14,
                                   err_msg=k)


def batch_64x16():
    peaks, widths = jnp.linspace(0.8, 2.0, 64), jnp.linspace(0.5, 4.0, 16) * DEG

    def make(peak, width):
        return Surface.from_angles((0.0, 0.0, 0.0), c0=1.0, cz=10.0, airfoil=True,
                                   stall_peak=jnp.stack([peak, 1.0]),
                                   stall_width=jnp.stack([width, width, 0.01, 0.01]))

    return jax.vmap(jax.vmap(make, (None, 0)), (0, None))(peaks, widths), peaks, widths


def test_sweep_64x16x181_is_one_compiled_call_traced_once(monkeypatch):
    traces = []
    kernel = sweep_mod._polar_one
    monkeypatch.setattr(sweep_mod, "_polar_one", lambda *a: traces.append(1) or kernel(*a))
    batch, peaks, _ = batch_64x16()
    assert batch.batch_shape == (64, 16)
    alpha = jnp.linspace(-90, 90, 181) * DEG
    p = polar(batch, alpha, batch_ndim=2)
    jax.block_until_ready(p.CL)
    assert p.CL.shape == (64, 16, 181) and len(traces) == 1  # one trace for all 1024 sets
    batch2 = jax.tree.map(lambda x: x * 1.01, batch)
    p2 = polar(batch2, alpha * 0.99, batch_ndim=2)
    assert len(traces) == 1  # new values: no retrace
    assert not np.allclose(p.CL, p2.CL)
    # the batched curves are the single-surface curves
    for i, j in [(0, 0), (17, 5), (63, 15)]:
        one = jax.tree.map(lambda x: x[i, j], batch)
        np.testing.assert_allclose(p.CL[i, j], polar(one, alpha).CL, rtol=1e-13, atol=1e-15)
    # summary of the dense batch, consistent with the curves
    s = polar_summary(p)
    assert s.CL_max.shape == (64, 16)
    np.testing.assert_array_equal(s.CL_max, p.CL.max(axis=-1))
    np.testing.assert_array_equal(s.alpha_CL_max, alpha[np.argmax(p.CL, axis=-1)])
    np.testing.assert_array_equal(s.CD_min, p.CD.min(axis=-1))
    # CL_max = max(pre-stall peak, flat-plate 45 deg peak c0 (cz - 1) / 2 = 4.5)
    assert np.all(s.CL_max >= 4.5 - 1e-12) and np.all(np.diff(s.CL_max[:, 0]) >= 0)
    assert np.all(np.diff(s.CL_max[40:, 0]) > 0)
    np.testing.assert_allclose(s.CD_min, 1.0, rtol=1e-12)  # c0 / S at alpha = 0


def test_summary_matches_dense_curve():
    batch, peaks, widths = batch_64x16()
    idx_p, idx_w = np.arange(40, 64, 8), np.arange(0, 16, 5)  # 3 x 4 sets with a stall peak
    batch = jax.tree.map(lambda x: x[idx_p][:, idx_w], batch)
    # numpy grids (the same bits on every machine: jnp.linspace is a compiled program) and
    # slope windows between grid points, so that no point sits on a window's edge
    coarse = polar(batch, np.linspace(-90, 90, 181) * DEG, batch_ndim=2)
    fine = polar(batch, np.linspace(-0.5, 30, 30_501) * DEG, batch_ndim=2)  # 0.001 deg
    sc = polar_summary(coarse, slope_range=2.5 * DEG)
    sf = polar_summary(fine, slope_range=0.0105 * DEG)
    # the coarse grid points from 0 to 30 deg are on the fine grid; both maxima lie there
    np.testing.assert_allclose(coarse.CL[..., 90:121], fine.CL[..., 500::1000], rtol=1e-13,
                               atol=1e-13)
    assert np.all(sc.CL_max <= sf.CL_max + 1e-13)
    # the fine summary finds the analytic pre-stall peak; grid error <= max|CL''| h^2 / 8,
    # with |CL''| <~ CL / w^2 (w >= 0.5 deg): below 1e-6 relative
    for a, ip in enumerate(idx_p):
        for b, iw in enumerate(idx_w):
            a_pk, cl_pk = cl_peak_ref(10.0, 12 * DEG, float(widths[iw]), float(peaks[ip]))
            assert float(sf.CL_max[a, b]) == pytest.approx(cl_pk, rel=1e-6)
            assert abs(float(sf.alpha_CL_max[a, b]) - a_pk) <= 0.001 * DEG
    np.testing.assert_allclose(sc.CD_min, sf.CD_min, rtol=1e-12)
    # slope: exact derivative at 0 from jvp. Pre-stall CL = K sin(a) cos(a), so the +-2.5 deg
    # least-squares fit through (-2, -1, 0, 1, 2) deg is K sum(a sin(2a) / 2) / sum(a^2):
    # relative error ~ -(2/3) <a^4>/<a^2> = -6.9e-4 (the cubic term of sin(2a) / 2)
    _, d = jax.jvp(lambda a: polar(batch, a, batch_ndim=2).CL, (jnp.zeros(1),), (jnp.ones(1),))
    d = np.asarray(d[..., 0])
    expected = 10.0 * np.asarray(peaks[idx_p])[:, None] / (2 * 12 * DEG) - 1
    np.testing.assert_allclose(d, np.broadcast_to(expected, d.shape), rtol=1e-12)
    np.testing.assert_allclose(sf.CL_alpha, d, rtol=1e-7)
    a2 = np.deg2rad(np.arange(-2.0, 2.5, 1.0))
    fit_ratio = np.sum(a2 * np.sin(2 * a2) / 2) / np.sum(a2**2)
    assert fit_ratio - 1 == pytest.approx(-(2 / 3) * np.mean(a2**4) / np.mean(a2**2), rel=1e-3)
    np.testing.assert_allclose(sc.CL_alpha, d * fit_ratio, rtol=1e-12)
    np.testing.assert_allclose(sc.CL_0, 0.0, atol=1e-12)


def test_grad_of_sweep_over_1000_angles_is_finite():
    alpha = jnp.concatenate([jnp.linspace(-np.pi, np.pi, 992),
                             jnp.array([0.0, np.pi / 2, -np.pi / 2, np.arctan(12 * DEG),
                                        -np.arctan(12 * DEG), 2 * DEG, np.pi, -np.pi])])
    stack = aircraft()

    def loss(stack, alpha, cg, u):
        p = polar(stack, alpha, 0.0, cg_b=cg, control_inputs=u)
        return jnp.sum(p.CL**2 + p.CD + p.Cm**2 + p.Cn)

    g = jax.jit(jax.grad(loss, argnums=(0, 1, 2, 3)))(stack, alpha, jnp.array([0.3, 0, 0.05]),
                                                      jnp.zeros(4))
    assert alpha.shape == (1000,)
    for leaf in jax.tree.leaves(g):
        assert bool(jnp.all(jnp.isfinite(leaf)))


def test_polar_table():
    alpha = np.deg2rad(np.arange(-10, 21, 5.0))
    p = polar(wing15(), alpha)
    text = polar_table(p)
    lines = text.splitlines()
    assert lines[0].split() == ["alpha_deg", "CL", "CD", "Cm"] and len(lines) == 1 + len(alpha)
    rows = np.array([[float(x) for x in line.split()] for line in lines[1:]])
    np.testing.assert_allclose(rows[:, 0], np.arange(-10, 21, 5.0))
    np.testing.assert_allclose(rows[:, 1], p.CL, atol=1e-6)
    np.testing.assert_allclose(rows[:, 2], p.CD, atol=1e-6)
    batch, _, _ = batch_64x16()
    pb = polar(jax.tree.map(lambda x: x[:2, :3], batch), alpha, batch_ndim=2)
    with pytest.raises(InputError, match="one curve"):
        polar_table(pb)
    assert polar_table(pb.curve((1, 2))).splitlines()[1:] != lines[1:]


def test_bad_sweep_arguments():
    w = wing15()
    with pytest.raises(InputError, match=r"batch_ndim=1 leaves neither"):
        polar(w, jnp.zeros(3), batch_ndim=1)
    with pytest.raises(InputError, match=r"^ref_area: must be > 0, got 0\.0$"):
        polar(w, jnp.zeros(3), ref_area=0.0)
    with pytest.raises(InputError, match=r"^alpha: expected shape \(N,\)"):
        polar(w, 0.1)
    with pytest.raises(InputError, match=r"^slope_range: need at least two angles"):
        polar_summary(polar(w, jnp.linspace(-1, 1, 5)), slope_range=0.1)


def test_plot_polars(tmp_path, monkeypatch):
    from flightjax._io.plotting import plot_polars

    batch, _, _ = batch_64x16()
    pb = polar(jax.tree.map(lambda x: x[:3, :2], batch), jnp.linspace(-30, 60, 46) * DEG,
               batch_ndim=2)
    out = plot_polars([pb, polar(wing15(), pb.alpha)], tmp_path / "polars.png", title="t")
    with open(out, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert isinstance(pb, Polar)
    with pytest.raises(InputError, match="expected 7 labels"):
        plot_polars([pb, pb.curve((0, 0))], tmp_path / "x.png", labels=["a"])
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    with pytest.raises(ImportError, match=r"flightjax\[plot\]"):
        plot_polars(pb, tmp_path / "y.png")
