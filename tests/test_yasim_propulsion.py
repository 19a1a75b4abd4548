"""YASim's propulsion in flightjax (docs/model.md, sections 4.6-4.10): jets, thrusters, the
propeller-engine procedures (stabilize, integrate), the kernel with YASim's elements, and
the real tools' outputs (yasim-proptest tables, the "max thrust" of ``yasim -test``).

Reference values marked "prototype" were computed once with the numpy prototype of YASim
2020.3's propulsion that was checked against the 2020.3.16 binaries (every stored
proptest cell, 18/18 max thrusts, the -d tables, 28 synthetic experiments); they are frozen
here as numbers. The corpus tests compare with what the real tools printed.
"""

from __future__ import annotations

import math
import os
import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import flightjax as fj
from flightjax._physics import derivative as bk
from flightjax._physics.atmosphere import Air, yasim_atmosphere
from flightjax._physics.engine import (
    EngineControls,
    PistonEngine,
    YasimElectricEngine,
    YasimPistonEngine,
    YasimTurbineEngine,
    shaft_torque,
    stack_engines,
    yasim_charge_target,
    yasim_n2_target,
)
from flightjax._physics.jet import (
    JET_IDLE_STATE,
    Jet,
    JetControls,
    JetState,
    jet_direction,
    jet_step,
    jet_thrust,
    stagnation_air,
)
from flightjax._physics.prop_engine import (
    YasimPropState,
    _evaluate,
    integrate,
    stabilize,
)
from flightjax._physics.propeller import Propeller, propeller_forces, takeoff_thrust_cap
from flightjax._physics.propulsion import ExtraControls, propulsion_loads
from flightjax._physics.thruster import Thruster
from flightjax._validation import InputError
from tests.yasim_xml import FT, HP, INHG, KT, LBF, RPM, read_thrusters

from .helpers import check_grads_compiled

CORPUS = pathlib.Path(os.environ.get(
    "FLIGHTJAX_YASIM_CORPUS", pathlib.Path(__file__).resolve().parents[2] / "shared" / "yasim"))
HAVE_CORPUS = (CORPUS / "out").is_dir() and (CORPUS / "aircraft").is_dir()
needs_corpus = pytest.mark.skipif(
    not HAVE_CORPUS, reason=f"the YASim corpus (aircraft/, out/) is not at {CORPUS}; set "
                            "FLIGHTJAX_YASIM_CORPUS")


def yasim_air(alt_m):
    a = yasim_atmosphere(alt_m)
    return Air(a.density, a.pressure, a.temperature)


def yasim_prop(r, kt, rpm, alt_ft, hp, moment, gear=1.0, gov=None, manual=False, cap=None,
               **kw):
    """A YASim <propeller> from its attributes (YASim units), as the test helper builds it."""
    rho = float(yasim_atmosphere(alt_ft * FT).density)
    base = dict(power_cruise=hp * HP, radius=r, density_cruise=rho,
                inertia=abs(moment) / gear, law="yasim")
    p0 = Propeller.from_cruise(kt * KT, rpm * RPM, **base)
    kw.update(gear_ratio=gear, spin=math.copysign(1.0, moment),
              manual_pitch=1.0 if manual else 0.0)
    if gov:
        kw.update(governor_gain=2.0, omega_target=gov[1] * RPM)
    if cap:
        kw["C_max"] = float(takeoff_thrust_cap(p0, cap[1] * HP, cap[0] * RPM))
    return Propeller.from_cruise(kt * KT, rpm * RPM, **base, **kw)


# ----------------------------------------------------------------------------- jets

# prototype: a jet of thrust 1500 lbf, afterburner 2200 lbf, rotate 20 deg, idle/max
# N1 40/100, N2 60/100, EPR 2.5, spool time 3 s, stepped in sequence from N1, N2 = 55, 73:
# (throttle, reheat, vector, reverse, v m/s, alt m, dt s) -> (F_x, F_z YASim axes, N1, N2)
JET_STEPS = [
    ((1.0, 0.0, 0.0, 0, 0.0, 0.0, 3600.0), (6670.034181928807, 0.0, 99.97935517513798,
                                             99.99347983578846)),
    ((0.6, 0.5, 0.5, 0, 120.0, 3000.0, 1 / 30), (5759.421683384051, -1015.5414360579744,
                                                  99.94450582903622, 99.35692830164558)),
    ((1.0, 1.0, 1.0, 0, 250.0, 8000.0, 3600.0), (3698.4328452502014, -1346.119469103533,
                                                  100.56153523176856, 100.3744561817914)),
    ((0.4, 0.0, 0.0, 1, 40.0, 0.0, 0.5), (-1238.7115712696673, 0.0, 95.54120773635412,
                                          91.20680226433531)),
    ((0.8, 0.0, 0.0, 0, -20.0, 1000.0, 3600.0), (4853.99029849584, 0.0, 89.1513873335059,
                                                 92.766562599084)),
    ((0.9, 0.0, 0.0, 0, 900.0, 1000.0, 3600.0), (5.694734118907511, 0.0, 40.023735658574275,
                                                 60.007912717362736)),
]


def _test_jet():
    return Jet(1500 * LBF, afterburner=2200 * LBF, rotate=20 * math.pi / 180, n1_idle=40.0,
               n1_max=100.0, n2_idle=60.0, n2_max=100.0, epr=2.5, spool_time=3.0)


def test_jet_steps_match_the_prototype():
    jet = _test_jet()
    state = JetState(*JET_IDLE_STATE)
    for (thr, rh, vec, rev, v, alt, dt), (fx, fz, n1, n2) in JET_STEPS:
        c = JetControls(thr, rh, vec, float(rev))
        state, F = jet_step(jet, state, c, v, yasim_air(alt), dt)
        d = jet_direction(jet.axis_b, jet.rotate, vec)
        np.testing.assert_allclose([F * d[0], -F * d[2], state.n1, state.n2],  # FRD z = -z
                                   [fx, fz, n1, n2], rtol=1e-12, atol=1e-9)


def test_quasi_steady_jet_is_the_settled_step():
    """F = T_set (1 + reheat (k_ab - 1)) (4.21) is the fixed point of the spool step (4.22)."""
    jet = _test_jet()
    air = yasim_air(2500.0)
    for thr, rh, rev, v in [(0.7, 0.0, 0, 80.0), (1.0, 0.6, 0, 200.0), (0.3, 0.0, 1, 30.0)]:
        c = JetControls(thr, rh, 0.0, float(rev))
        state = JetState(*JET_IDLE_STATE)
        for _ in range(4):
            state, F = jet_step(jet, state, c, v, air, 1e7)
        np.testing.assert_allclose(F, jet_thrust(jet, c, v, air), rtol=1e-9)
    # by hand at rest at sea level: T_set = thrust rho_t / 1.225 throttle, rho_t = rho
    sl = yasim_air(0.0)
    F = jet_thrust(jet, JetControls(0.5, 1.0), 0.0, sl)
    np.testing.assert_allclose(F, 1500 * LBF * 0.5 * (2200 / 1500), rtol=1e-12)


def test_stagnation_air_and_speed_correction():
    air = yasim_air(3000.0)
    t = stagnation_air(air, 200.0)
    Tt = float(air.temperature) + 200.0**2 * 0.4 / (2 * 287.058 * 1.4)
    np.testing.assert_allclose(t.temperature, Tt, rtol=1e-14)
    np.testing.assert_allclose(t.density, air.density * (Tt / air.temperature) ** 2.5,
                               rtol=1e-13)
    np.testing.assert_allclose(t.pressure, t.density * 287.058 * Tt, rtol=1e-14)
    jet = Jet(1000.0, exhaust_speed=400.0)
    c = JetControls(1.0)
    # vcorr: 1 for v < 0, falls linearly to 0 at the exhaust speed, 0 beyond
    assert float(jet_thrust(jet, c, 400.0, air)) == 0.0
    assert float(jet_thrust(jet, c, 500.0, air)) == 0.0
    sl = yasim_air(0.0)
    np.testing.assert_allclose(jet_thrust(jet, c, -30.0, sl) / stagnation_air(sl, -30.0).density,
                               1000.0 / 1.225, rtol=1e-12)


def test_jet_check_grads():
    def f(thrust, afterburner, throttle, reheat, v, rho, p, T, n1, n2, dt):
        jet = Jet(thrust, afterburner=afterburner, rotate=0.3, spool_time=2.0)
        c = JetControls(throttle, reheat, 0.4)
        air = Air(rho, p, T)
        state, F = jet_step(jet, JetState(n1, n2), c, v, air, dt)
        d = jet_direction(jet.axis_b, jet.rotate, 0.4)
        return jnp.stack([jet_thrust(jet, c, v, air), F * d[0], F * d[2], state.n1, state.n2])

    args = tuple(jnp.asarray(x) for x in (6000.0, 9000.0, 0.7, 0.4, 150.0, 0.9, 70000.0,
                                          262.0, 70.0, 80.0, 0.05))
    check_grads_compiled(f, args, order=1, modes=("fwd", "rev"), eps=1e-5, atol=1e-5,
                         rtol=1e-5)


def test_jet_vectoring_rotates_about_body_y():
    d = jet_direction((1.0, 0.0, 0.0), 0.3, 0.5)
    np.testing.assert_allclose(d, (math.cos(0.15), 0.0, math.sin(0.15)), rtol=1e-15)
    d = jet_direction((0.0, 0.0, 1.0), 0.4, 2.0)  # vector clipped to 1
    np.testing.assert_allclose(d, (-math.sin(0.4), 0.0, math.cos(0.4)), rtol=1e-15)


def test_thruster_force_and_throttle_range():
    t = Thruster(900.0, axis_b=(0.6, 0.0, 0.8))
    F = propulsion_loads(None, None, None, None, jnp.zeros(3), jnp.zeros(3), jnp.zeros(3), 1.0,
                         jnp.array([-1.5]), 0.0, 0.0, thrusters=Thruster.stack([t]))
    np.testing.assert_allclose(F.force_b, [-540.0, 0.0, -720.0], rtol=1e-15)  # throttle -1
    np.testing.assert_allclose(F.thruster_thrust, [-900.0])


# ------------------------------------------------------------------ stabilize, integrate

# prototype (YASim's trim, then 5 runtime steps of 1/30 s with magnetos 3):
# case -> (throttle, v, alt) -> trim (omega_e, J, thrust, engine torque), after the steps
# (omega_e, J, thrust, engine torque, reaction torque, angular momentum, charge, N2)
UNITS = {
    "fixed": lambda: (yasim_prop(1.0, 127, 2700, 8000, 120, 4.0, cap=(2500, 144)),
                      YasimPistonEngine(161 * HP, 2800 * RPM), None),
    "governed": lambda: (yasim_prop(1.39, 280, 1700, 25000, 1200, 8.65, gov=(1400, 1700)),
                         YasimTurbineEngine(1279 * HP, 1700 * RPM, 1250 * HP, altitude_rated=0.0,
                                            n2_low_idle=45, n2_high_idle=65, n2_max=104),
                         (1400, 1700)),
    "manual": lambda: (yasim_prop(0.95, 140, 2400, 6000, 150, 5.0, manual=True),
                       YasimElectricEngine(100.0, 28 * RPM, 0.05), None),
    "geared": lambda: (yasim_prop(0.95, 140, 2400, 6000, 150, -5.0, gear=0.5, gov=(1000, 1300)),
                       YasimPistonEngine(300 * HP, 2600 * RPM, turbo_mul=1.8,
                                         wastegate_mp=38 * INHG, turbo_lag=3.0), (1000, 1300)),
}
TRIMS = [
    ("fixed", (1.0, 0.0, 0.0), (259.1875, 0.34553522031122774, 1848.5362816183354,
                                401.83922901024727),
     (259.1802765210503, 0.34553522031122774, 1848.452865094773, 401.8379223888464,
      -401.8379223888464, 1036.7211060842012, 1.0, 0.0)),
    ("fixed", (0.6, 50.0, 2000.0), (229.5, 0.34553522031122774, 889.0886766426329,
                                    229.6551503869614),
     (229.49998433997217, 0.34553522031122774, 889.0884992196176, 229.65514755703282,
      -229.65514755703282, 917.9999373598887, 1.0, 0.0)),
    ("governed", (1.0, 0.0, 0.0), (162.31562043547262, 0.38623110096212165, 22041.13243668847,
                                   5358.086059278245),
     (162.3156055547014, 0.38623033062195156, 22041.134189621655, 5358.086059278245,
      -5358.086059278245, 1404.029988048167, 1.0, 104.0)),
    ("governed", (0.5, 120.0, 4000.0), (162.31562043547262, 0.7165100073980282,
                                        -602.0786376467674, 1794.03654165543),
     (161.06063456584965, 0.7105080045762479, 33.04992168227898, 1794.03654165543,
      -1794.03654165543, 1393.1744889945996, 1.0, 84.5)),
    ("manual", (1.0, 30.0, 0.0), (127.3125, 0.7460933260975257, 814.3102477472925,
                                  385.93169811785214),
     (127.30349440695261, 0.7460933260975257, 814.1988075101555, 385.9489771625282,
      -385.9489771625282, 636.517472034763, 1.0, 0.0)),
    ("geared", (0.8, 60.0, 1000.0), (120.42771838760873, 1.7140723527249884, 200.18308168369705,
                                     626.712429721038),
     (152.469331844379, 1.7140723527249884, 306.07037739890364, 632.7544749881515,
      632.7544749881515, -381.1733296109475, 1.4058347997648486, 0.0)),
]


def _setting(gov):
    return None if gov is None else (gov[0] + 0.5 * (gov[1] - gov[0])) * RPM


@pytest.mark.parametrize("case", range(len(TRIMS)))
def test_stabilize_and_integrate_match_the_prototype(case):
    name, (thr, v, alt), trim_ref, step_ref = TRIMS[case]
    prop, engine, gov = UNITS[name]()
    air, c = yasim_air(alt), EngineControls(thr, 1.0)
    r = stabilize(prop, engine, c, v, air, speed_setting=_setting(gov), pitch_command=0.3,
                  method="yasim")
    np.testing.assert_allclose([r.omega_engine, r.J, r.thrust, r.engine_torque], trim_ref,
                               rtol=1e-12)
    assert bool(r.converged) == (name != "geared")  # the geared one ends on its coarse stop
    np.testing.assert_allclose(r.prop_omega, prop.gear_ratio * r.omega_engine, rtol=1e-15)
    state = YasimPropState(r.omega_engine, r.J)
    if isinstance(engine, YasimTurbineEngine):
        state = state._replace(n2=yasim_n2_target(engine, c, r.omega_engine, air))
    if isinstance(engine, YasimPistonEngine):
        state = state._replace(charge=yasim_charge_target(
            engine, c._replace(magnetos=3.0), r.omega_engine)[1])
    for _ in range(5):
        state, out = integrate(prop, engine, state, c._replace(magnetos=3.0), v, air, 1 / 30,
                               speed_setting=_setting(gov), pitch_command=0.3)
    got = (state.omega_engine, state.J, out.thrust, out.engine_torque, out.reaction_torque,
           out.angular_momentum, state.charge, state.n2)
    np.testing.assert_allclose(got, step_ref, rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("case", range(len(TRIMS)))
def test_stabilize_solves_the_balance(case):
    """The exact root: zero torque balance (or a stop), within YASim's loop tolerance of the
    loop's point, with the implicit derivatives (checked against finite differences)."""
    name, (thr, v, alt), _, _ = TRIMS[case]
    prop, engine, gov = UNITS[name]()
    air, c = yasim_air(alt), EngineControls(thr, 1.0)
    kw = dict(speed_setting=_setting(gov), pitch_command=0.3)
    s = stabilize(prop, engine, c, v, air, **kw)
    y = stabilize(prop, engine, c, v, air, method="yasim", **kw)
    d = _evaluate(prop, engine, c._replace(magnetos=3.0, starter=0.0), v, air, s.omega_engine,
                  s.J)[0]
    on_stop = bool(jnp.isclose(s.J, prop.J0_fine) | jnp.isclose(s.J, prop.J0_coarse))
    assert bool(s.converged)
    if not on_stop:
        assert abs(float(d)) <= 1e-9 * abs(float(s.engine_torque))
    band = 0.1 * float(prop.inertia * prop.gear_ratio**2)  # YASim's |delta| bound
    if name == "geared":  # on the coarse stop in both
        assert float(s.J) == float(y.J) == float(prop.J0_coarse)
    else:
        dy = _evaluate(prop, engine, c._replace(magnetos=3.0, starter=0.0), v, air,
                       y.omega_engine, y.J)[0]
        assert abs(float(dy)) < band
    np.testing.assert_allclose(s.thrust, y.thrust, rtol=2e-3)
    if case not in (1, 3, 4, 5):  # derivatives: fixed, governed, manual pitch, on a stop
        return

    def thrust(J0, power, throttle, v, rho):
        p = eqx.tree_at(lambda p: (p.J0, p.J0_fine, p.J0_coarse), prop,
                        (J0, J0 * prop.J0_fine / prop.J0, J0 * prop.J0_coarse / prop.J0))
        e = eqx.tree_at(lambda e: e.power, engine, power) if hasattr(engine, "power") else engine
        return stabilize(p, e, c._replace(throttle=throttle), v, air._replace(density=rho),
                         **kw).thrust

    args = tuple(jnp.asarray(x, float) for x in (prop.J0, getattr(engine, "power", 1.0), thr,
                                                 v, air.density))
    check_grads_compiled(thrust, args, order=1, modes=("fwd", "rev"), eps=1e-6, atol=1e-4,
                         rtol=1e-4)


def test_stabilize_readings_and_a_dead_engine():
    prop, engine, gov = UNITS["geared"]()
    air = yasim_air(0.0)
    c = EngineControls(1.0, 1.0)
    setting = 1300 * RPM
    eng = stabilize(prop, engine, c, 0.0, air, speed_setting=setting)
    run = stabilize(prop, engine, c, 0.0, air, speed_setting=setting, reading="propeller")
    assert float(eng.omega_engine) == pytest.approx(setting)
    assert float(run.omega_engine) == pytest.approx(setting / 0.5)  # pitfall 0 of the spec
    assert float(run.prop_omega) == pytest.approx(setting)
    # mixture 0: no balance; the propeller is stopped at the bracket's end, not converged
    fixed, engine, _ = UNITS["fixed"]()
    dead = stabilize(fixed, engine, EngineControls(1.0, 0.0), 0.0, air)
    assert not bool(dead.converged) and float(dead.omega_engine) < 0.02
    g = jax.grad(lambda m: stabilize(fixed, engine, EngineControls(1.0, m), 0.0, air).thrust)
    assert np.isfinite(float(g(0.0)))
    with pytest.raises(InputError, match="reading"):
        stabilize(fixed, engine, c, 0.0, air, reading="crank")


@pytest.mark.parametrize("name", ["fixed", "governed", "geared"])
def test_integrate_check_grads(name):
    prop, engine, gov = UNITS[name]()
    setting = _setting(gov)

    def f(J0, throttle, v, rho, omega_e, J, dt):
        p = eqx.tree_at(lambda p: p.J0, prop, J0)
        air = Air(rho, 80000.0, 270.0)
        st, out = integrate(p, engine, YasimPropState(omega_e, J, 1.2, 85.0),
                            EngineControls(throttle, 1.0), v, air, dt, speed_setting=setting)
        return jnp.stack([st.omega_engine, st.J, st.charge, st.n2, out.thrust,
                          out.engine_torque, out.reaction_torque, out.angular_momentum])

    J = float(prop.J0) * (1.3 if gov else 1.0)
    args = tuple(jnp.asarray(x) for x in (prop.J0, 0.8, 50.0, 1.0, 200.0, J, 0.05))
    check_grads(f, args, order=1, modes=("fwd", "rev"), eps=1e-6, atol=1e-5, rtol=1e-5)


def test_integrate_and_yasim_loop_have_finite_gradients():
    for name in UNITS:
        prop, engine, gov = UNITS[name]()
        air = yasim_air(1000.0)

        def f(x, prop=prop, engine=engine, gov=gov):
            c = EngineControls(x[0], x[1])
            r = stabilize(prop, engine, c, x[2], air, speed_setting=_setting(gov),
                          method="yasim")
            st = YasimPropState(r.omega_engine, r.J, 1.2, 80.0)
            st, out = integrate(prop, engine, st, c, x[2], air, x[3],
                                speed_setting=_setting(gov))
            return r.thrust + out.thrust + st.omega_engine + st.J

        both = jax.jit(lambda x, f=f: (jax.grad(f)(x), jax.jacfwd(f)(x)))
        for x in ([0.7, 1.0, 40.0, 0.05], [0.0, 0.0, 0.0, 0.05], [1.0, 1.0, 0.0, 1e-3]):
            for g in both(jnp.asarray(x)):
                assert np.all(np.isfinite(np.asarray(g)))


# ---------------------------------------------------------------------------- the kernel


def _yasim_aircraft():
    """Two geared YASim propellers (one contra), turbo piston engines, a jet, a thruster."""
    left = yasim_prop(0.95, 140, 2400, 6000, 150, -5.0, gear=0.5, gov=(1000, 1300),
                      position_b=(1.0, -2.0, 0.1))
    right = yasim_prop(0.95, 140, 2400, 6000, 150, 5.0, gear=0.5, gov=(1000, 1300),
                       position_b=(1.0, 2.0, 0.1), axis_b=(0.995, 0.0, 0.0998749217771909))
    right = eqx.tree_at(lambda p: p.spin, right, jnp.asarray(0.0))  # contra
    eng = YasimPistonEngine(300 * HP, 2600 * RPM, turbo_mul=1.8, wastegate_mp=38 * INHG)
    jet = Jet(1500 * LBF, afterburner=2000 * LBF, rotate=0.2, position_b=(-3.0, 0.0, 0.3))
    thr = Thruster(400.0, position_b=(0.5, 0.0, -0.5), axis_b=(-1.0, 0.0, 0.0))
    pos = np.array([[2, 0, 0], [-2, 0, 0], [0, 3, 0], [0, -3, 0], [0, 0, 1.0]])
    return fj.Aircraft.from_masses(
        np.full(5, 300.0), pos, propellers=Propeller.stack([left, right]),
        engines=stack_engines([eng, eng]), jets=Jet.stack([jet]),
        thrusters=Thruster.stack([thr]), propeller_names=("left", "right"), jet_names=("jet",),
        thruster_names=("rcs",))


def test_propulsion_loads_with_yasim_elements_by_hand():
    ac = _yasim_aircraft()
    cg = ac.mass_properties().cg_b
    v_air, omega_b = jnp.array([-70.0, 3.0, 4.0]), jnp.array([0.1, -0.05, 0.2])
    w, s = jnp.array([150.0, 120.0]), jnp.array([0.1, -0.2])
    rho, p, T = 1.0, 80000.0, 270.0
    throttle = jnp.array([0.8, 0.6, 0.9, -0.5])
    extra = ExtraControls(mixture=jnp.array([0.9, 1.0, 1.0, 1.0]), boost=0.8, reheat=0.5,
                          thrust_vector=0.5)
    L = propulsion_loads(ac.propellers, ac.engines, w, s, v_air, omega_b, cg, rho, throttle,
                         0.0, 0.0, jets=ac.jets, thrusters=ac.thrusters, pressure=p,
                         temperature=T, extra=extra)
    air = Air(rho, p, T)
    F, M, h = np.zeros(3), np.zeros(3), np.zeros(3)
    for i in range(2):
        pr = jax.tree.map(lambda x, i=i: x[i], ac.propellers)
        e = jax.tree.map(lambda x, i=i: x[i], ac.engines)
        r = pr.position_b - cg
        va = -jnp.dot(v_air - jnp.cross(omega_b, r), pr.axis_b)
        J0 = fj.effective_J0(pr, s[i], 0.0)
        T_i, Q_i = propeller_forces(pr, va, w[i], rho, J0=J0)
        c = EngineControls(throttle[i], extra.mixture[i], boost=0.8)
        tau_e = shaft_torque(e, c, w[i] / 0.5, air)
        F += np.asarray(T_i * pr.axis_b)
        M += np.asarray(jnp.cross(r, T_i * pr.axis_b) - pr.spin * tau_e / 0.5 * pr.axis_b)
        h += np.asarray(pr.spin * pr.inertia * w[i] * pr.axis_b)
        np.testing.assert_allclose(L.prop_omega_dot[i], (tau_e / 0.5 - Q_i) / pr.inertia,
                                   rtol=1e-12)
        np.testing.assert_allclose(L.engine_torque[i], tau_e, rtol=1e-13)
    jet = jax.tree.map(lambda x: x[0], ac.jets)
    r = jet.position_b - cg
    va = -jnp.dot(v_air - jnp.cross(omega_b, r), jet.axis_b)
    Fj = jet_thrust(jet, JetControls(0.9, 0.5, 0.5), va, air)
    d = jnp.stack(jet_direction(jet.axis_b, jet.rotate, 0.5))
    F += np.asarray(Fj * d)
    M += np.asarray(jnp.cross(r, Fj * d))
    t = jax.tree.map(lambda x: x[0], ac.thrusters)
    F += np.asarray(-200.0 * t.axis_b)
    M += np.asarray(jnp.cross(t.position_b - cg, -200.0 * t.axis_b))
    np.testing.assert_allclose(L.force_b, F, rtol=1e-12)
    np.testing.assert_allclose(L.torque_b, M, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(L.h_b, h, rtol=1e-12)  # the contra propeller adds nothing
    np.testing.assert_allclose(L.jet_thrust, [Fj], rtol=1e-13)


def test_neutral_fields_keep_flightjax_propellers_unchanged():
    """flightjax's own propellers and engines, with the new fields at their neutral values
    (gear 1, no cap, no manual pitch) and any YASim controls, give the loads of the
    one-element oracle, which knows none of them."""
    from tests import oracle

    p = Propeller(J0=0.6, F0=0.05, radius=0.9, inertia=2.0, position_b=(1.0, 0.0, 0.0),
                  governor_gain=1.0, omega_target=180.0)
    props = Propeller.stack([p, eqx.tree_at(lambda q: q.spin, p, jnp.asarray(-1.0))])
    e = PistonEngine.stack([PistonEngine(120e3, friction=0.1)] * 2)
    args = (jnp.array([200.0, 0.0]), jnp.array([0.1, -0.3]), jnp.array([-50.0, 1.0, 2.0]),
            jnp.array([0.1, 0.2, 0.3]), jnp.array([0.1, 0.0, 0.0]), 1.0, 0.7, 150.0, 0.2)
    ref = oracle.propulsion_loads(props, e, *args)
    got = propulsion_loads(props, e, *args, pressure=1e5, temperature=280.0,
                           extra=ExtraControls(mixture=0.0, magnetos=0.0))
    for name in ("force_b", "torque_b", "h_b", "prop_omega_dot", "prop_pitch_dot", "thrust",
                 "prop_torque", "engine_torque"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=1e-14,
                                   atol=1e-12, err_msg=name)


def test_batched_kernel_with_yasim_elements_matches_one_aircraft():
    rng = np.random.default_rng(5)
    ac = _yasim_aircraft()
    B = 12
    scale = jnp.asarray(rng.uniform(0.8, 1.2, B))
    fleet = jax.vmap(lambda k: eqx.tree_at(
        lambda a: (a.jets.thrust, a.engines.power, a.propellers.C_max),
        ac, (ac.jets.thrust * k, ac.engines.power * k, jnp.full(2, 1.5) * k)))(scale)
    states = fj.State(
        p_w=jnp.asarray(np.c_[np.zeros((B, 2)), -rng.uniform(0, 6000, B)]),
        v_w=jnp.asarray(rng.normal(size=(B, 3)) * 20 + [60, 0, 0]),
        q_wb=jnp.tile(jnp.array([1.0, 0, 0, 0]), (B, 1)),
        omega_b=jnp.asarray(rng.normal(size=(B, 3)) * 0.2),
        prop_omega=jnp.asarray(rng.uniform(0, 250, (B, 2))),
        prop_pitch=jnp.asarray(rng.uniform(-0.5, 0.5, (B, 2))))
    u = lambda lo, hi: jnp.asarray(rng.uniform(lo, hi, B))  # noqa: E731
    z = jnp.zeros(B)
    c = fj.Controls(throttle=u(0, 1), elevator=z, aileron=z, rudder=z, flaps=z,
                    prop_feather=z, prop_speed_target=u(100, 200), mixture=u(0.5, 1),
                    boost=u(0.5, 1), magnetos=jnp.asarray(rng.integers(0, 4, B), float),
                    reheat=u(0, 1), thrust_vector=u(0, 1), reverse_thrust=u(0, 1) > 0.7)
    c = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,)), c)  # every channel per aircraft
    ref = jax.jit(jax.vmap(lambda a, s, ci: fj.state_derivative(a, a.mass_properties(), s, ci,
                                                                jnp.zeros(3))))(fleet, states, c)

    @jax.jit
    def batched(fleet, states, c, one):
        prep = bk.prepare(fleet, 1, True, one)
        return bk.derivative(prep, bk.to_lanes(states, 1), bk.frames(prep, c.channels()),
                             jnp.zeros(3))

    d = batched(fleet, states, c, jnp.ones(()))
    for name in ("v_w", "omega_b", "prop_omega", "prop_pitch"):
        np.testing.assert_allclose(jnp.moveaxis(getattr(d, name), -1, 0), getattr(ref, name),
                                   rtol=1e-11, atol=1e-9, err_msg=name)


@pytest.mark.slow  # the suite's time; YASim aircraft fly in test_yasim_flight.py (default)
def test_simulate_an_aircraft_with_yasim_elements():
    ac = _yasim_aircraft()
    st = fj.State(p_w=jnp.array([0.0, 0.0, -1500.0]), v_w=jnp.array([60.0, 0.0, 0.0]),
                  q_wb=jnp.array([1.0, 0.0, 0.0, 0.0]), omega_b=jnp.zeros(3),
                  prop_omega=jnp.array([120.0, 120.0]), prop_pitch=jnp.zeros(2))
    n = 20
    c = fj.Controls(throttle=0.8, prop_speed_target=110.0, mixture=jnp.linspace(1.0, 0.6, n),
                    reheat=1.0)
    traj = fj.simulate(ac, st, 0.01, n, controls=c)  # a control series of a YASim control
    assert np.all(np.isfinite(np.asarray(traj.v_w)))
    held = fj.simulate(ac, st, 0.01, n, controls=c.at(0))
    assert float(traj.v_w[-1, 0]) != float(held.v_w[-1, 0])
    mp = ac.mass_properties()
    deriv = jax.jit(lambda c: fj.state_derivative(ac, mp, st, c, jnp.zeros(3)))
    default = deriv(fj.Controls(throttle=0.8, prop_speed_target=110.0))  # None: the defaults
    explicit = deriv(fj.Controls(
        throttle=0.8, prop_speed_target=110.0, mixture=1.0, condition=1.0, boost=1.0,
        wastegate=1.0, magnetos=3.0, starter=0.0, pitch_command=0.0, reheat=0.0,
        thrust_vector=0.0, reverse_thrust=0.0))
    for x, y in zip(jax.tree.leaves(default), jax.tree.leaves(explicit), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-14)
    g = eqx.filter_jit(eqx.filter_grad(
        lambda a: fj.simulate_step(a, st, 0.01, c.at(0)).v_w[0]))(ac)
    assert all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(g))
    # the config form holds every YASim element (a contra pair, gears, turbo engines, the
    # jet, the thruster): saved and loaded, the same aircraft leaf for leaf
    back = fj.parse_aircraft(fj.format_aircraft(ac)).aircraft
    assert jax.tree.structure(back) == jax.tree.structure(ac)
    for x, y in zip(jax.tree.leaves(back), jax.tree.leaves(ac), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_the_kernels_check_grads_in_both_modes():
    ac = _yasim_aircraft()
    cg = ac.mass_properties().cg_b

    def f(v_air, w, throttle, rho, p, T, power, thrust):
        a = eqx.tree_at(lambda a: (a.engines.power, a.jets.thrust), ac,
                        (jnp.stack([power, power * 1.1]), thrust[None]))
        L = propulsion_loads(a.propellers, a.engines, w, jnp.array([0.05, -0.1]), v_air,
                             jnp.array([0.1, 0.0, -0.1]), cg, rho,
                             jnp.stack([throttle, throttle, throttle, -throttle]), 0.0, 0.0,
                             jets=a.jets, thrusters=a.thrusters, pressure=p, temperature=T,
                             extra=ExtraControls(reheat=0.3, thrust_vector=0.4))
        return jnp.concatenate([L.force_b, L.torque_b / 10, L.prop_omega_dot, L.h_b])

    args = tuple(jnp.asarray(x, float) for x in
                 ([-60.0, 2.0, 3.0], [180.0, 150.0], 0.7, 0.9, 70000.0, 260.0, 300 * HP,
                  1500 * LBF))
    check_grads_compiled(f, args, order=1, modes=("fwd", "rev"), eps=1e-4, atol=1e-4, rtol=1e-4)


def test_finite_gradients_at_the_singular_points():
    """omega = 0 and below YASim's 0.001 floor, v <= 0, lambda = 1 and 1.2, the take-off
    cap's edge, throttle and mixture at their limits, a piston engine at rest and at its
    running threshold, the turbine's condition lever at 0, the flat rating's edge, a jet at
    rest, at its exhaust speed and backwards."""
    prop, piston, _ = UNITS["fixed"]()
    turbine = UNITS["governed"]()[1]
    J0 = float(prop.J0)
    air = yasim_air(500.0)
    w_flat = float(turbine.flat_rating / (turbine.power / turbine.omega_rated
                                          * air.pressure / (287.058 * air.temperature)
                                          / turbine.density_rated))
    pts = [  # (v, omega_p, throttle, mixture, condition)
        (0.0, 0.0, 0.0, 0.0, 0.0), (30.0, 0.0, 1.0, 1.0, 1.0), (30.0, 5e-4, 0.5, 0.5, 0.5),
        (30.0, -2.0, 0.5, 1.0, 1.0), (-10.0, 100.0, 1.0, 1.0, 1.0),
        (100.0 * J0, 100.0, 0.5, 1.0, 1.0), (120.0 * J0, 100.0, 0.5, 1.0, 1.0),
        (0.0, 60.0 * math.pi / 30.0, 1.0, 1.0, 1.0), (0.0, 2800 * RPM, 1.0, 1.0, 1e-3),
        (0.0, w_flat, 1.0, 1.0, 1.0), (1e-300, 1e-300, 1.0, 1.0, 1.0)]
    jet = _test_jet()

    def total(x):
        v, w, thr, mix, cond = x
        c = EngineControls(thr, mix, cond)
        T, Q = propeller_forces(prop, v, w, air.density)
        return (T + Q + shaft_torque(piston, c, w, air) + shaft_torque(turbine, c, w, air)
                + jet_thrust(jet, JetControls(thr, mix, cond), v * 10, air))

    for x in pts:
        x = jnp.asarray(x)
        for g in (jax.grad(total)(x), jax.jacfwd(total)(x)):
            assert np.all(np.isfinite(np.asarray(g))), x
        gp = eqx.filter_grad(lambda p, x=x: sum(propeller_forces(p, x[0], x[1], 1.0)))(prop)
        assert all(np.all(np.isfinite(np.asarray(leaf))) for leaf in jax.tree.leaves(gp)), x
    # the jet at its exhaust speed and beyond
    for v in (0.0, 800.0, 900.0, -50.0):
        g = jax.grad(lambda v: jet_thrust(jet, JetControls(1.0, 1.0, 0.5, 1.0), v, air))(v)
        assert np.isfinite(float(g))


# ------------------------------------------------------------------------ the corpus


def _read_proptest(path):
    lines = path.read_text().split("\n")
    alt, spd = float(lines[0].split()[1]), float(lines[1].split()[1])
    tables, mode = ([], []), 0
    for ln in lines[2:]:
        if ln.startswith("Propeller"):
            mode = 1
            continue
        f = ln.split()
        try:
            row = [float(x) for x in f]
        except ValueError:
            continue
        if len(row) >= 5:
            tables[mode].append(row)
    return alt, spd, np.array(tables[0]), np.array(tables[1])


@jax.jit
def _proptest_rows(prop, engine, alt_m, v, setting):
    """yasim-proptest: thruster 0 trimmed at throttle i/99 (mixture, boost 1; advance and
    prop pitch 0), then the bare propeller at 3000 i/99 rpm with the last trim's pitch."""
    air = yasim_air(alt_m)
    thr = jnp.arange(100) / 99.0
    c = EngineControls(thr, 1.0, 1.0, 1.0, 1.0)
    out = {}
    for method in ("yasim", "solve"):
        r = stabilize(prop, engine, c, v, air, speed_setting=setting, method=method)
        pw = r.omega_engine * r.engine_torque
        eff = 100 * jnp.abs(r.thrust) * v / pw
        w = 3000.0 * jnp.arange(100) / 99.0 * RPM
        T, Q = propeller_forces(prop, v, w, air.density, J0=r.J[-1])
        eff2 = 100 * T * v / (Q * w)
        out[method] = (jnp.stack([r.omega_engine / RPM, jnp.abs(r.thrust) / LBF, pw / HP, eff,
                                  r.engine_torque], 1),
                       jnp.stack([T / LBF, Q * w / HP, eff2, Q], 1), r)
    return out


PROPTEST_FILES = sorted(p.name for p in (CORPUS / "out").glob("*.proptest*.txt")
                        if "stderr" not in p.name) if HAVE_CORPUS else []


def _cell_tolerance(ref):
    return np.maximum(0.5 * 0.1 + 2e-3, 0.005 * np.abs(ref))  # half a print unit, or 0.5 %


# in the default run (both altitudes each): a fixed-pitch unboosted piston with the take-off
# cap (J3Cub), a manual-pitch motor glider (ask21mi), a governed direct-drive piston
# (dhc2W), a governed geared supercharged piston with the cap (F4U), a governed turboprop
# (b1900d); the other aircraft (the same engine classes and governor paths) in the slow set
PROPTEST_DEFAULT = ("J3Cub__Cub_FDM", "flightgear-ask21__ask21mi", "dhc2__dhc2W",
                    "F4U__f4u-yasim", "b1900d__b1900d")


@needs_corpus
@pytest.mark.parametrize("fname", [
    f if f.split(".")[0] in PROPTEST_DEFAULT else pytest.param(f, marks=pytest.mark.slow)
    for f in PROPTEST_FILES] or ["(no corpus)"])
def test_proptest_tables_match_the_tool(fname):
    """Every cell of both yasim-proptest tables within half a print unit or 0.5 %, with
    YASim's trim loop (method="yasim"); the exact balance (method="solve") within the band
    YASim's loop leaves (|delta| < 0.1 inertia gear^2) of it."""
    name = fname.split(".")[0]
    alt, spd, t1, t2 = _read_proptest(CORPUS / "out" / fname)
    unit = read_thrusters(CORPUS / "aircraft" / f"{name}.xml").items[0]
    setting = unit.omega_min if unit.omega_min is not None else 0.0
    out = _proptest_rows(unit.propeller, unit.engine, alt * FT, spd * KT, setting)
    m1, m2, loop = out["yasim"]
    for ref, mine in ((t1[:, 1:], np.asarray(m1)), (t2[:, 1:], np.asarray(m2))):
        ok = np.isfinite(ref)
        bad = ok & ~(np.abs(np.where(ok, ref, 0) - mine) <= _cell_tolerance(ref))
        assert not bad.any(), (fname, np.argwhere(bad)[:5], ref[bad][:5], mine[bad][:5])
    # the exact root against the loop's point: within the loop's stopping band
    s1, _, exact = out["solve"]
    inertia = float(unit.propeller.inertia * unit.propeller.gear_ratio**2)
    governed = unit.omega_min is not None
    air = yasim_air(alt * FT)
    c = EngineControls(jnp.arange(100) / 99.0, 1.0, 1.0, 1.0, 1.0, 3.0, 0.0)

    def delta(x):
        w, J = (exact.omega_engine, x) if governed else (x, exact.J)
        return _evaluate(unit.propeller, unit.engine, c, spd * KT, air, w, J)[0]

    x_exact = exact.J if governed else exact.omega_engine
    x_loop = loop.J if governed else loop.omega_engine
    slope = jax.jvp(delta, (x_exact,), (jnp.ones_like(x_exact),))[1]
    conv = np.asarray(loop.converged)
    bound = 0.1 * inertia / np.abs(np.asarray(slope))
    diff = np.abs(np.asarray(x_loop - x_exact))
    assert np.all(diff[conv] <= 1.5 * bound[conv] + 1e-9 * np.abs(np.asarray(x_exact))[conv])
    # where the loop gave up, both sit on the same pitch stop
    np.testing.assert_allclose(np.asarray(x_loop)[~conv], np.asarray(x_exact)[~conv],
                               rtol=1e-12)
    assert np.all(np.asarray(exact.converged))


# The solver's end state (the approach configuration) that "max thrust" starts from: each
# propeller's (mixture, advance, boost) and each jet's (N1, N2), from the prototype's
# emulation of YASim's control map and solver run (condition, wastegate 1; reheat, vector
# and reverser off; prop pitch 0). Throttle is then forced to 1 on every thruster.
MAX_THRUST_STATE = {
    "Aerostar-700__aerostar-yasim": [(1.0, 1.0, 1.0)] * 2,
    "Citation-Bravo__fdm-y": [(48.470686704964365, 49.04835533411955)] * 2,
    "Douglas-Dc3__dc-3-yasim": [(1.0, 1.0, 1.0)] * 2,
    "F4U__f4u-yasim": [(1.0, 1.0, 0.3)],
    "Horsa__horsa-yasim": [],
    "J3Cub__Cub_FDM": [(1.0, 0.0, 1.0)],
    "Spitfire__spitfireIIa": [(1.0, 1.0, 1.0), None, None],
    "a4__a4": [(64.68560367435161, 78.68984411941156)],
    "a4__a4f": [(65.98442221772699, 66.716604798029)],
    "b1900d__b1900d": [(0.0, 1.0, 1.0)] * 2,
    "c310__c310-yasim": [(1.0, 0.5, 1.0)] * 2,
    "dhc2__dhc2W": [(1.0, 1.0, 1.0)],
    "dhc6__dhc6": [(0.0, 1.0, 1.0)] * 2 + [None] * 2,
    "flightgear-ask21__ask21": [None] * 4,
    "flightgear-ask21__ask21mi": [(1.0, 0.0, 1.0)] + [None] * 4,
    "mosquito__mosquito-yasim": [(1.0, 1.0, 0.693)] * 2,
    "pa24-250__pa24-250": [(1.0, 1.0, 1.0)],
    "pa28-161__pa28-161": [(1.0, 0.0, 1.0)],
}


def _max_thrust(name, method):
    """Airplane::getMaxThrust: every thruster at sea level, still air, throttle 1, trimmed
    (a jet: one 3600 s step), the x components summed (kN)."""
    ts = read_thrusters(CORPUS / "aircraft" / f"{name}.xml")
    air = yasim_air(0.0)
    total = 0.0
    for kind, item, st in zip(ts.kinds, ts.items, MAX_THRUST_STATE[name], strict=True):
        if kind == "propeller":
            mixture, advance, boost = st
            setting = (None if item.omega_min is None
                       else item.omega_min + advance * (item.omega_max - item.omega_min))
            r = stabilize(item.propeller, item.engine, EngineControls(1.0, mixture, 1.0, boost),
                          0.0, air, speed_setting=setting, method=method)
            total += float(r.thrust * item.propeller.axis_b[0])
        elif kind == "jet":
            _, F = jet_step(item, JetState(*st), JetControls(1.0), 0.0, air, 3600.0)
            total += float(F * item.axis_b[0])
        else:
            total += float(item.thrust * item.axis_b[0])
    return total / 1000.0


# in the default run: a fixed-pitch piston (pa28-161), a governed piston (dhc2W), a geared
# supercharged twin at part boost (mosquito), a turboprop twin (b1900d), a jet twin
# (Citation-Bravo), a governed propeller with thrusters (Spitfire), a manual-pitch motor
# glider with thrusters (ask21mi), a glider without thrusters (Horsa); the other aircraft
# (the same kinds of thruster) in the slow set
MAX_THRUST_DEFAULT = ("pa28-161__pa28-161", "dhc2__dhc2W", "mosquito__mosquito-yasim",
                      "b1900d__b1900d", "Citation-Bravo__fdm-y", "Spitfire__spitfireIIa",
                      "flightgear-ask21__ask21mi", "Horsa__horsa-yasim")


@needs_corpus
@pytest.mark.parametrize("name", [
    n if n in MAX_THRUST_DEFAULT else pytest.param(n, marks=pytest.mark.slow)
    for n in sorted(MAX_THRUST_STATE)])
@pytest.mark.parametrize("method", ["solve", "yasim"])
def test_max_thrust_matches_yasim_test(name, method):
    """The "max thrust" line of ``yasim -test`` to its printed 0.01 kN for all 18 aircraft
    (8 in the default run, the rest in the slow set; the Spitfire's -0.43 kN: a governed
    propeller trimmed at its max-rpm read as ENGINE rpm, 4.02 kN, plus its two opposed
    thrusters)."""
    text = (CORPUS / "out" / f"{name}.test.txt").read_text()
    line = next(ln for ln in text.splitlines() if ln.startswith("max thrust"))
    tool = float(line.split(":")[1].split()[0])
    assert round(_max_thrust(name, method), 2) == pytest.approx(tool, abs=1e-9)


def test_validation_of_yasim_elements():
    with pytest.raises(InputError, match=r"p\.C_max: a take-off thrust cap is part of YASim"):
        Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, C_max=2.0, name="p")
    Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, spin=0.0)  # contra: allowed
    with pytest.raises(InputError, match=r"p\.law: must be one of"):
        Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, law="jsbsim", name="p")
    with pytest.raises(InputError, match=r"p\.gear_ratio: must be > 0"):
        Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, gear_ratio=0.0, name="p")
    a = Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0)
    b = Propeller(J0=0.5, F0=1.0, radius=1.0, inertia=1.0, law="yasim", n=8)
    with pytest.raises(InputError, match="share the law"):
        Propeller.stack([a, b])
    with pytest.raises(InputError, match="same engine class"):
        stack_engines([PistonEngine(1e5), YasimElectricEngine(100.0, 3.0, 0.1)])
    with pytest.raises(InputError, match="same engine class"):
        YasimPistonEngine.stack([YasimPistonEngine(1e5, 250.0), PistonEngine(1e5)])
    with pytest.raises(InputError, match="one engine class"):
        fj.Aircraft.from_masses(np.ones(3), np.eye(3), propellers=Propeller.stack([a]),
                                engines=[PistonEngine(1e5)])
    with pytest.raises(InputError, match=r"jet\.n1_max: must exceed n1_idle"):
        Jet(1000.0, n1_idle=60.0, n1_max=50.0)
    with pytest.raises(InputError, match=r"thruster\.axis_b: must be a unit vector"):
        Thruster(100.0, axis_b=(1.0, 1.0, 0.0))
    with pytest.raises(InputError, match=r"jet\.axis_b: must be a unit vector, got norm 2"):
        Jet(1000.0, axis_b=(2.0, 0.0, 0.0))
    a = Propeller(J0=0.5, F0=0.1, radius=0.9, inertia=2.0)
    for cls, one, what, noun in ((Jet, Jet(1000.0), "jets", "jet"),
                                 (Thruster, Thruster(100.0), "thrusters", "thruster"),
                                 (Propeller, a, "propellers", "propeller")):
        with pytest.raises(InputError, match=f"{what}: need at least one {noun} to stack"):
            cls.stack([])
        with pytest.raises(InputError, match=f"{what}: all must be {cls.__name__}, got"):
            cls.stack([one, PistonEngine(1e5)])
        assert jax.tree.leaves(cls.stack([one, one]))[0].shape[0] == 2
    with pytest.raises(InputError, match="propellers: all must share the exponent n"):
        Propeller.stack([a, Propeller(J0=0.5, F0=0.1, radius=0.9, inertia=2.0, n=4)])
    with pytest.raises(InputError, match="pressure and temperature"):
        propulsion_loads(None, None, None, None, jnp.zeros(3), jnp.zeros(3), jnp.zeros(3), 1.0,
                         1.0, 0.0, 0.0, jets=Jet.stack([Jet(1000.0)]))
