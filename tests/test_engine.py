"""Piston engine: power law, low-speed torque, validation, derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from flightjax._physics.engine import (
    RHO_SEA_LEVEL,
    PistonEngine,
    engine_power_available,
    engine_torque,
)
from flightjax._validation import InputError

ENGINE = PistonEngine(power_sl=150e3, omega_stall=60.0, idle_fraction=0.05, friction=0.0)


def test_constant_power_above_stall_speed():
    for w in [60.0, 150.0, 280.0]:
        tau = float(engine_torque(ENGINE, 1.0, w, RHO_SEA_LEVEL))
        np.testing.assert_allclose(tau * w, 150e3, rtol=1e-14)


def test_gagg_ferrar_altitude_and_throttle_laws():
    rho = 0.9
    sigma = rho / RHO_SEA_LEVEL
    P = float(engine_power_available(ENGINE, 0.4, rho))
    expect = 150e3 * (sigma - (1 - sigma) / 7.55) * (0.05 + 0.95 * 0.4)
    np.testing.assert_allclose(P, expect, rtol=1e-14)
    assert float(engine_power_available(ENGINE, 0.0, RHO_SEA_LEVEL)) == pytest.approx(7500.0)
    assert float(engine_power_available(ENGINE, 1.7, RHO_SEA_LEVEL)) == pytest.approx(150e3)
    assert float(engine_power_available(ENGINE, 1.0, 0.0)) == 0.0  # no air, no power


def test_negative_idle_fraction_is_a_dead_band_not_a_brake():
    """Below 0 the throttle law is steeper: no power up to -idle / (1 - idle), the same
    full power at 1, never negative (a stopped propeller is not driven backwards)."""
    e = PistonEngine(power_sl=150e3, idle_fraction=-0.6)
    t0 = 0.6 / 1.6
    P = lambda t: float(engine_power_available(e, t, RHO_SEA_LEVEL))  # noqa: E731
    assert P(1.0) == pytest.approx(150e3, rel=1e-14)
    assert P(0.0) == 0.0 and P(t0 * 0.99) == 0.0
    assert P(0.7) == pytest.approx(150e3 * (-0.6 + 1.6 * 0.7), rel=1e-14)
    assert float(engine_torque(e, 0.0, 0.0, RHO_SEA_LEVEL)) == 0.0
    # the slope is 1 - idle above the dead band, 0 inside it
    g = jax.grad(lambda t: engine_power_available(e, t, RHO_SEA_LEVEL))
    assert float(g(0.7)) == pytest.approx(150e3 * 1.6, rel=1e-14)
    assert float(g(0.2)) == 0.0
    check_grads(lambda idle, t: engine_torque(PistonEngine(150e3, 60.0, idle), t, 150.0, 1.0),
                (jnp.asarray(-0.6), jnp.asarray(0.7)), order=1, modes=("fwd", "rev"), eps=1e-6)


def test_torque_finite_and_c1_at_low_speed():
    def tau(w):
        return engine_torque(ENGINE, 1.0, w, RHO_SEA_LEVEL)

    np.testing.assert_allclose(float(tau(0.0)), 1.5 * 150e3 / 60.0, rtol=1e-14)
    # flat at rest: -P/ws^2 + (P/(2 ws^3)) 2 ws cancel to rounding
    assert abs(float(jax.grad(tau)(0.0))) <= 4 * 2.2e-16 * 150e3 / 60.0**2
    assert float(tau(-5.0)) == float(tau(0.0))  # omega < 0 treated as 0
    ws = 60.0
    d_lo = jax.grad(tau)(ws * (1 - 1e-12))
    d_hi = jax.grad(tau)(ws * (1 + 1e-12))
    np.testing.assert_allclose(d_lo, d_hi, rtol=1e-9)
    np.testing.assert_allclose(d_hi, -150e3 / ws**2, rtol=1e-9)
    np.testing.assert_allclose(tau(ws * (1 - 1e-12)), tau(ws * (1 + 1e-12)), rtol=1e-10)
    w = jnp.linspace(0.0, 300.0, 3001)
    t = jax.vmap(tau)(w)
    assert np.all(np.diff(np.asarray(t)) <= 0)  # monotone: the stall torque is the maximum


def test_friction_opposes_rotation_and_vanishes_at_rest():
    e = PistonEngine(power_sl=150e3, friction=0.2)
    assert float(engine_torque(e, 0.5, 200.0, 1.0)) == pytest.approx(
        float(engine_torque(ENGINE, 0.5, 200.0, 1.0)) - 40.0)
    assert float(engine_torque(e, 0.5, 0.0, 1.0)) == float(engine_torque(ENGINE, 0.5, 0.0, 1.0))


@pytest.mark.parametrize("w", [20.0, 150.0])
def test_check_grads(w):
    def f(power, ws, idle, fric, throttle, omega, rho):
        e = PistonEngine(power, ws, idle, fric)
        return engine_torque(e, throttle, omega, rho)

    args = tuple(jnp.asarray(x) for x in (150e3, 60.0, 0.05, 0.1, 0.6, w, 1.0))
    check_grads(f, args, order=1, modes=("fwd", "rev"), eps=1e-6)


@pytest.mark.parametrize("field,value,message", [
    ("power_sl", 0.0, r"engine\.power_sl: must be > 0"),
    ("omega_stall", -1.0, r"engine\.omega_stall: must be > 0"),
    ("idle_fraction", 1.0, r"engine\.idle_fraction: must be < 1\.0, got 1"),
    ("idle_fraction", float("nan"), r"engine\.idle_fraction"),
    ("friction", -0.1, r"engine\.friction: must be >= 0"),
])
def test_bad_input_is_a_clear_input_error(field, value, message):
    kw = dict(power_sl=1e5, omega_stall=60.0, idle_fraction=0.05, friction=0.0)
    kw[field] = value
    with pytest.raises(InputError, match=message):
        PistonEngine(**kw)


def test_stack():
    s = PistonEngine.stack([ENGINE, PistonEngine(power_sl=80e3)])
    assert s.power_sl.shape == (2,)
    t = jax.vmap(engine_torque, in_axes=(0, None, None, None))(s, 1.0, 200.0, RHO_SEA_LEVEL)
    np.testing.assert_allclose(t, [150e3 / 200.0, 80e3 / 200.0], rtol=1e-14)


def test_density_lapse_zero_is_an_electric_motor():
    from flightjax._physics.engine import PistonEngine, engine_power_available

    piston = PistonEngine(1000.0)
    electric = PistonEngine(1000.0, density_lapse=0.0, idle_fraction=0.0)
    rho_3km = 0.909
    assert float(engine_power_available(electric, 1.0, rho_3km)) == 1000.0
    p = float(engine_power_available(piston, 1.0, rho_3km))
    sigma = rho_3km / 1.225
    assert abs(p - 1000.0 * (sigma - (1 - sigma) / 7.55)) < 1e-9
    import pytest

    import flightjax as fj

    with pytest.raises(fj.InputError, match=r"engine.density_lapse: must be in \[0.0, 1.0\]"):
        PistonEngine(1000.0, density_lapse=2.0)


# --------------------------------------------------------------------------------------
# YASim's engines (docs/model.md, section 4.7).

from flightjax._physics.atmosphere import Air, yasim_atmosphere  # noqa: E402
from flightjax._physics.engine import (  # noqa: E402
    EngineControls,
    YasimElectricEngine,
    YasimPistonEngine,
    YasimTurbineEngine,
    shaft_torque,
    yasim_charge_step,
    yasim_n2_step,
    yasim_piston_torque,
    yasim_throttle_law,
    yasim_turbine_torque,
)

HP, RPM, INHG = 745.7, np.pi / 30.0, 3386.389


def _air(alt):
    a = yasim_atmosphere(alt)
    return Air(a.density, a.pressure, a.temperature)


YASIM_PISTONS = {
    "plain": lambda: YasimPistonEngine(200 * HP, 2700 * RPM),
    "turbo": lambda: YasimPistonEngine(300 * HP, 2600 * RPM, turbo_mul=1.8,
                                       wastegate_mp=38 * INHG, turbo_lag=3.0),
    "super": lambda: YasimPistonEngine(880 * HP, 3000 * RPM, turbo_mul=3.15,
                                       wastegate_mp=55.3715 * INHG, supercharger=True,
                                       min_throttle=0.2),
}
# (throttle, mixture, boost, wastegate, magnetos, starter, omega rad/s, altitude m)
PISTON_CASES = [(1.0, 1.0, 1.0, 1.0, 3, 0, 280.0, 0.0),
                (0.5, 1.0, 1.0, 1.0, 3, 0, 230.0, 3000.0),
                (1.0, 0.6, 1.0, 1.0, 3, 0, 250.0, 1000.0),
                (0.3, 0.4, 0.7, 0.8, 2, 0, 150.0, 6000.0),
                (0.0, 1.0, 1.0, 1.0, 3, 1, 5.0, 0.0),
                (0.8, 1.0, 0.5, 1.0, 0, 1, 100.0, 2000.0)]
# prototype (YASim 2020.3's piston engine, checked against the tools): per case the settled
# torque (N m), the torque with charge 1.3 and the charge after a 0.1 s step from 1.3
PISTON_REF = {
    "plain": [(526.6426293282608, 661.4224407883571, 1.2690582959641257),
              (238.6170160647724, 291.0440707993377, 1.2690582959641257),
              (468.96801381364673, 495.7722718508124, 1.2690582959641257),
              (84.90817432862363, 110.57560748901287, 1.2690582959641257),
              (36.92323944201709, 36.92323944201709, 1.2690582959641257),
              (36.92323944201709, 36.92323944201709, 1.2690582959641257)],
    "turbo": [(821.6435150558747, 821.6435150558747, 1.3365653511314872),
              (467.3600307357155, 380.79002685061846, 1.3291230134633714),
              (760.9130487180415, 740.9737912484197, 1.332291044657457),
              (141.39905974397334, 136.4750827989228, 1.30328027100279),
              (57.515046053911234, 57.515046053911234, 1.2788110177761978),
              (57.515046053911234, 57.515046053911234, 1.2815940666800032)],
    "super": [(2052.461184950432, 2052.461184950432, 2.9822639317513095),
              (1301.5454765169409, 1301.5454765169409, 2.702952198604713),
              (1893.4940112636873, 1893.4940112636873, 2.8202434176231352),
              (372.7749605622861, 372.7749605622861, 1.8123474989863506),
              (146.21602819038762, 146.21602819038762, 1.0219125063485672),
              (146.21602819038762, 146.21602819038762, 1.384261500829674)],
}


@pytest.mark.parametrize("name", sorted(YASIM_PISTONS))
def test_yasim_piston_matches_the_prototype(name):
    e = YASIM_PISTONS[name]()
    for (thr, mix, boost, gate, mag, start, w, alt), ref in zip(PISTON_CASES, PISTON_REF[name],
                                                                strict=True):
        c = EngineControls(thr, mix, 1.0, boost, gate, float(mag), float(start))
        air = _air(alt)
        got = (shaft_torque(e, c, w, air), yasim_piston_torque(e, c, w, air, charge=1.3),
               yasim_charge_step(e, c, w, 1.3, 0.1))
        np.testing.assert_allclose(got, ref, rtol=1e-12)


# prototype: turbines (b1900d's and a synthetic one, rated at 0 and 8000 ft), per
# (throttle, condition, omega, altitude) the settled torque, N2 after 0.1 s from 80 % and
# the torque at that N2
TURBINES = {
    "b1900d": (lambda: YasimTurbineEngine(1279 * HP, 1700 * RPM, 1250 * HP, altitude_rated=0.0,
                                          n2_low_idle=45.0, n2_high_idle=65.0, n2_max=104.0),
               [(5236.6573033707855, 82.38417734631162, 2388.3568792639217),
                (1990.4803984481314, 80.46412556053812, 1578.5148106354795),
                (5358.086059278245, 82.47533632286995, 3004.3921739908305),
                (-3709.653707497823, 71.74887892376681, 2205.0906193547094),
                (0.0, 78.45291479820628, 1848.2532112032582)]),
    "synthetic": (lambda: YasimTurbineEngine(600 * HP, 2000 * RPM, 500 * HP,
                                             altitude_rated=8000 * 0.3048, n2_low_idle=52.0,
                                             n2_high_idle=68.0, n2_max=101.0),
                  [(2094.6629213483143, 81.38714768068287, 1101.859787827663),
                   (1009.0215455065751, 80.46412556053812, 762.2164385746777),
                   (2663.214285714286, 82.08351973435641, 1462.9741631443974),
                   (-2616.5116129791318, 71.74887892376681, 993.7148278337436),
                   (0.0, 78.76233183856502, 885.818320603396)]),
}
TURBINE_CASES = [(1.0, 1.0, 178.0, 0.0), (0.5, 1.0, 150.0, 3000.0), (1.0, 0.5, 140.0, 0.0),
                 (0.7, 0.0, 160.0, 1000.0), (0.0, 1.0, 170.0, 0.0)]


@pytest.mark.parametrize("name", sorted(TURBINES))
def test_yasim_turbine_matches_the_prototype(name):
    make, refs = TURBINES[name]
    e = make()
    for (thr, cond, w, alt), ref in zip(TURBINE_CASES, refs, strict=True):
        c, air = EngineControls(thr, condition=cond), _air(alt)
        n2 = yasim_n2_step(e, c, w, air, 80.0, 0.1)
        got = (shaft_torque(e, c, w, air), n2, yasim_turbine_torque(e, c, w, air, n2=n2))
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_yasim_electric_matches_the_prototype():
    e = YasimElectricEngine(100.0, 28 * RPM, 0.05)
    for (thr, w), ref in zip([(1.0, 200.0), (0.5, 100.0), (0.04, 50.0), (0.8, 400.0)],
                             [216.84228019942898, 90.47133448784662, 0.0, -392.0064977470651],
                             strict=True):
        np.testing.assert_allclose(shaft_torque(e, EngineControls(thr), w, None), ref,
                                   rtol=1e-13)


def test_yasim_piston_rules():
    e = YASIM_PISTONS["plain"]()
    air = _air(0.0)
    full = EngineControls(1.0, 1.0)
    unit = float(e.power / e.omega_rated)
    # rated: full power at the rated speed, sea level, full rich (times YASim's manifold
    # density at sea level, 101325 / (287.1 * 288.11), over its rated 1.225)
    np.testing.assert_allclose(shaft_torque(e, full, e.omega_rated, air),
                               unit * 101325.0 / (287.1 * 288.11) / 1.225, rtol=1e-12)
    # below 60 rpm it does not run: the friction, plus the starter when cranking
    w = 6.0
    friction = 0.08 * unit
    np.testing.assert_allclose(shaft_torque(e, full, w, air), -friction, rtol=1e-12)
    np.testing.assert_allclose(shaft_torque(e, full._replace(starter=1.0), w, air),
                               0.15 * unit - friction, rtol=1e-12)
    assert float(shaft_torque(e, full._replace(magnetos=0.0), 200.0, air)) < 0  # off
    np.testing.assert_allclose(shaft_torque(e, full._replace(mixture=0.0), 200.0, air),
                               -0.08 * unit * min(1.0, 2 - 2 * 200.0 / float(e.omega_rated)),
                               rtol=1e-12)  # no fuel, no power
    assert float(shaft_torque(e, full, 0.0, air)) == 0.0  # at rest: nothing
    # a negative throttle counts as closed (YASim: a NaN)
    assert float(shaft_torque(e, full._replace(throttle=-0.5), 200.0, air)) == float(
        shaft_torque(e, full._replace(throttle=0.0), 200.0, air))
    # turbo-mul recomputes the rated manifold density (with the boost of load time, 1)
    t = YASIM_PISTONS["turbo"]()
    p_star = min(101325.0 * 1.8, 38 * INHG)
    np.testing.assert_allclose(
        t.rho_rated, p_star / (287.1 * 288.11 * (p_star / 101325.0) ** (2 / 7)), rtol=1e-14)


def test_yasim_piston_min_throttle_below_zero_is_a_dead_band():
    """``min_throttle < 0`` (a fitted law, not YASim's range): no manifold pressure, so
    nothing burnt, up to the throttle -m / (1 - m); full throttle as at any m; finite
    gradients in the band and above it. ``min_throttle >= 1`` is refused."""
    air = _air(1000.0)
    low = YasimPistonEngine(200 * HP, 2700 * RPM, min_throttle=-0.5)
    plain = YASIM_PISTONS["plain"]()
    friction = float(shaft_torque(low, EngineControls(1.0, 1.0, magnetos=0.0), 250.0, air))
    assert friction < 0  # what a windmilling engine that burns nothing costs
    for thr in (0.0, 0.3):  # m = -0.5 - 0.008 turbo: the band ends at throttle 0.34
        assert float(shaft_torque(low, EngineControls(thr, 1.0), 250.0, air)) == friction
    np.testing.assert_allclose(shaft_torque(low, EngineControls(1.0, 1.0), 250.0, air),
                               shaft_torque(plain, EngineControls(1.0, 1.0), 250.0, air),
                               rtol=1e-12)
    assert float(shaft_torque(low, EngineControls(0.6, 1.0), 250.0, air)) > 0
    for thr in (0.2, 0.7):
        check_grads(lambda m, t: shaft_torque(
            YasimPistonEngine(200 * HP, 2700 * RPM, min_throttle=m), EngineControls(t, 1.0),
            250.0, air), (jnp.asarray(-0.5), jnp.asarray(thr)), order=1, modes=("fwd", "rev"),
            eps=1e-6)
    with pytest.raises(InputError, match=r"min_throttle: must be < 1\.0"):
        YasimPistonEngine(200 * HP, 2700 * RPM, min_throttle=1.0)


@pytest.mark.parametrize("kind", ["piston", "turbo", "turbine", "electric"])
def test_yasim_engines_check_grads(kind):
    air = (1.0, 85000.0, 275.0)

    def f(power, thr, mix, w, p, T):
        c = EngineControls(thr, mix, 0.9, 0.9)
        a = Air(air[0], p, T)
        if kind == "piston":
            return shaft_torque(YasimPistonEngine(power, 280.0), c, w, a)
        if kind == "turbo":
            return shaft_torque(YasimPistonEngine(power, 280.0, turbo_mul=2.0), c, w, a)
        if kind == "turbine":
            return shaft_torque(YasimTurbineEngine(power, 180.0, 0.9 * power,
                                                   density_rated=1.0), c, w, a)
        return shaft_torque(YasimElectricEngine(power / 1000.0, 2.9, 0.05), c, w, a)

    for thr, mix in ((0.7, 1.0), (0.9, 0.55)):  # rich, and the mixture's middle branch
        args = tuple(jnp.asarray(x) for x in (150e3, thr, mix, 230.0, air[1], air[2]))
        check_grads(f, args, order=1, modes=("fwd", "rev"), eps=1e-6)


# --------------------------------------------------------------------------------------
# The fitted throttle law (docs/model.md, equation 4.27): a flightjax extension.


def test_the_throttle_law_is_yasims_line_by_default_and_monotone_with_any_slopes():
    """``g(t) = sum_k s_k clip(K t - k, 0, 1) / sum_k s_k``: the default (one slope) is the
    throttle itself, equal slopes the same line to rounding, any positive slopes an
    increasing curve from g(0) = 0 to g(1) = 1 through the knots' partial sums."""
    t = np.linspace(-0.2, 1.2, 141)
    np.testing.assert_array_equal(yasim_throttle_law(jnp.ones(1), t), np.clip(t, 0, 1))
    np.testing.assert_allclose(yasim_throttle_law(jnp.ones(5), t), np.clip(t, 0, 1),
                               rtol=0, atol=4e-16)
    rng = np.random.default_rng(7)
    for k in (2, 3, 6):
        s = jnp.asarray(rng.uniform(0.2, 5.0, k))
        g = np.asarray(yasim_throttle_law(s, t))
        assert g[0] == 0.0 and np.isclose(g[-1], 1.0, rtol=0, atol=1e-15)
        assert np.all(np.diff(g) >= 0) and np.all(np.diff(g[20:121]) > 0)
        knots = np.asarray(yasim_throttle_law(s, np.arange(k + 1) / k))
        np.testing.assert_allclose(knots, np.concatenate([[0], np.cumsum(s) / np.sum(s)]),
                                   rtol=1e-15, atol=1e-16)
    # by hand: slopes (2, 1, 1, 0.5), t = 0.2 is 0.8 of the first interval: 1.6 / 4.5
    np.testing.assert_allclose(yasim_throttle_law(jnp.asarray([2.0, 1.0, 1.0, 0.5]), 0.2),
                               1.6 / 4.5, rtol=1e-15)
    # the kernel layout: slopes first, (K, n_engines, B), against one engine at a time
    sk = jnp.asarray(rng.uniform(0.2, 5.0, (4, 2, 3)))
    tk = jnp.asarray(rng.uniform(0, 1, (2, 3)))
    for i in range(2):
        for b in range(3):
            np.testing.assert_allclose(yasim_throttle_law(sk, tk)[i, b],
                                       yasim_throttle_law(sk[:, i, b], tk[i, b]), rtol=1e-15)


def test_the_throttle_law_sets_the_manifold_pressure():
    """The engine with slopes at throttle t is YASim's engine at throttle g(t) (the law
    enters nothing else); full and closed throttle are unchanged."""
    air = _air(1000.0)
    slopes = [2.0, 1.0, 0.6, 0.4]
    shaped = YasimPistonEngine(200 * HP, 2700 * RPM, throttle_slopes=slopes)
    plain = YASIM_PISTONS["plain"]()
    for thr in (0.0, 0.15, 0.5, 0.62, 1.0):
        g = float(yasim_throttle_law(jnp.asarray(slopes), thr))
        np.testing.assert_allclose(shaft_torque(shaped, EngineControls(thr, 1.0), 250.0, air),
                                   shaft_torque(plain, EngineControls(g, 1.0), 250.0, air),
                                   rtol=1e-14)
    assert float(shaft_torque(shaped, EngineControls(0.3, 1.0), 250.0, air)) > float(
        shaft_torque(plain, EngineControls(0.3, 1.0), 250.0, air))


@pytest.mark.parametrize("thr", [0.3, 0.5, 0.0, 1.0])  # inside, a knot, both clips
def test_the_throttle_law_check_grads(thr):
    """Derivatives in both modes with respect to the slopes and the throttle; at a knot and
    at the clips (kinks) finite, one-sided values."""
    air = _air(500.0)

    def f(slopes, t):
        e = YasimPistonEngine(180 * HP, 2700 * RPM, min_throttle=-0.2, throttle_slopes=slopes)
        return shaft_torque(e, EngineControls(t, 1.0), 250.0, air)

    args = (jnp.asarray([1.4, 1.0, 0.8, 1.1]), jnp.asarray(thr))
    if 0.0 < thr < 1.0 and thr != 0.5:
        check_grads(f, args, order=1, modes=("fwd", "rev"), eps=1e-6)
    for g in jax.grad(f, argnums=(0, 1))(*args) + jax.jacfwd(f, argnums=(0, 1))(*args):
        assert np.all(np.isfinite(g))
    # at full throttle g = 1 for any slopes: a zero derivative, to rounding of the torque
    np.testing.assert_allclose(jax.grad(f)(*args), jax.jacfwd(f)(*args), rtol=1e-12,
                               atol=1e-14 * abs(float(f(*args))))


@pytest.mark.parametrize("slopes, message", [
    ([1.0, 0.0], r"prop\.engine\.throttle_slopes\[1\]: must be > 0, got 0\.0"),
    ([1.0, float("nan")], r"throttle_slopes"),
    ([], r"throttle_slopes: expected 1 to 16 numbers, got shape \(0,\)"),
    ([1.0] * 17, r"throttle_slopes: expected 1 to 16 numbers, got shape \(17,\)"),
    ([[1.0, 2.0]], r"throttle_slopes: expected 1 to 16 numbers, got shape \(1, 2\)"),
])
def test_bad_throttle_slopes_name_the_field(slopes, message):
    with pytest.raises(InputError, match=message):
        YasimPistonEngine(200 * HP, 2700 * RPM, throttle_slopes=slopes, name="prop.engine")


# --------------------------------------------------------------------------------------
# The fitted friction of YASim's piston engine (docs/model.md, equation 4.28): a flightjax
# extension.


def test_the_fitted_friction_is_a_viscous_torque_on_yasims_engine():
    """``tau_e - f omega_e`` at every speed, running or not, with the charge's lag too;
    nothing at rest; the default 0 is YASim's engine bit for bit."""
    air = _air(1000.0)
    f = 0.35
    plain = YASIM_PISTONS["plain"]()
    rubbing = YasimPistonEngine(200 * HP, 2700 * RPM, friction=f)
    assert float(YasimPistonEngine(200 * HP, 2700 * RPM).friction) == 0.0
    for thr, mag, w in ((0.6, 3.0, 250.0), (1.0, 3.0, 300.0), (0.0, 0.0, 120.0),
                        (0.5, 3.0, 5.0)):  # running, above rated, off, below 60 rpm
        c = EngineControls(thr, 1.0, magnetos=mag)
        for charge in (None, 1.1):
            np.testing.assert_allclose(shaft_torque(rubbing, c, w, air, charge=charge),
                                       shaft_torque(plain, c, w, air, charge=charge) - f * w,
                                       rtol=1e-14, atol=1e-12)
    assert float(shaft_torque(rubbing, EngineControls(1.0, 1.0), 0.0, air)) == 0.0


@pytest.mark.parametrize("w", [0.0, 250.0])  # at rest (the friction's zero) and running
def test_the_fitted_friction_check_grads(w):
    air = _air(500.0)

    def f(friction, omega, thr):
        e = YasimPistonEngine(180 * HP, 2700 * RPM, friction=friction)
        return shaft_torque(e, EngineControls(thr, 1.0), omega, air)

    args = tuple(jnp.asarray(x) for x in (0.2, w, 0.7))
    if w > 0:
        check_grads(f, args, order=1, modes=("fwd", "rev"), eps=1e-6)
        np.testing.assert_allclose(jax.grad(f)(*args), -w, rtol=1e-14)
    for g in jax.grad(f, argnums=(0, 1, 2))(*args) + jax.jacfwd(f, argnums=(0, 1, 2))(*args):
        assert np.all(np.isfinite(g))


@pytest.mark.parametrize("friction, message", [
    (-0.1, r"prop\.engine\.friction: must be >= 0, got -0\.1"),
    (float("nan"), r"prop\.engine\.friction: must be finite, got nan"),
    ([0.1, 0.2], r"prop\.engine\.friction"),
])
def test_bad_friction_names_the_field(friction, message):
    with pytest.raises(InputError, match=message):
        YasimPistonEngine(200 * HP, 2700 * RPM, friction=friction, name="prop.engine")
