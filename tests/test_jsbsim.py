"""The JSBSim recorder: frames, units and sign conventions, checked on short recordings."""

import math
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("jsbsim")

import flightjax as fj  # noqa: E402
from flightjax import jsbsim as fjs  # noqa: E402
from flightjax import manoeuvres as mn  # noqa: E402
from flightjax import rotations as rot  # noqa: E402
from flightjax._io.flight_files import read_csv, write_csv  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
DT = 1 / 120
OMEGA_EARTH = 7.292115e-5  # rad/s


@pytest.fixture(scope="module")
def manoeuvring():
    """4 s: elevator, aileron and rudder doublets one after the other (+ half first)."""
    m = (mn.doublet("elevator", 0.2, 0.5, 1.0) + mn.doublet("aileron", 0.3, 1.5, 1.0)
         + mn.doublet("rudder", 0.3, 2.5, 1.0))
    return fjs.record("c172p", m, seconds=4.0, dt=DT)


@pytest.fixture(scope="module")
def level():
    return fjs.record("c172p", seconds=10.0, dt=DT)


def test_recording_has_every_channel_and_the_trim_in_metadata(manoeuvring):
    d = manoeuvring
    assert d.n_samples == 481 and d.t[-1] == pytest.approx(4.0)
    assert d.channels == ("p_w", "v_w", "q_wb", "omega_b", "prop_omega", "throttle",
                          "elevator", "aileron", "rudder", "flaps", "accel_b", "airspeed",
                          "alpha", "beta")
    md = d.metadata
    assert md["aircraft"] == "c172p" and md["source"].startswith("JSBSim")
    assert 0 < md["trim_throttle"] < 1 and abs(md["trim_alpha_rad"]) < 0.1
    assert md["trim_elevator"] == d.elevator[0]
    assert mn.Manoeuvre.from_json(md["manoeuvre"]).inputs[0].channel == "elevator"
    np.testing.assert_allclose(d.v_w[0], [55.0, 0, 0], atol=1e-3)  # heading north, level
    assert 200 < d.prop_omega[0, 0] < 300  # rad/s: about 2300 rpm


def test_position_is_the_integral_of_velocity(manoeuvring):
    d = manoeuvring
    # trapezoid rule vs JSBSim's third-order Adams-Bashforth: O(dt^2 |da/dt|) per second
    p = d.p_w[0] + np.concatenate([np.zeros((1, 3)),
                                   np.cumsum(0.5 * (d.v_w[1:] + d.v_w[:-1]) * DT, axis=0)])
    assert np.max(np.abs(p - d.p_w)) < 1e-3  # m, over 220 m flown


def test_attitude_is_the_integral_of_body_rates(manoeuvring):
    d = manoeuvring

    def angle(qa, qb):  # rotation angle of qa^-1 qb, accurate near zero
        dq = np.asarray(jax.vmap(lambda a, b: rot.quat_multiply(rot.quat_conjugate(a), b))(
            jnp.asarray(qa), jnp.asarray(qb)))
        return 2 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), np.abs(dq[:, 0]))

    # JSBSim's attitude integrator is forward Euler with the rates of the step's start:
    # reproducing it checks q_wb's frame and ordering to round-off, through 0.5 rad/s rates
    f = jax.jit(jax.vmap(rot.quat_derivative))
    q = d.q_wb[:-1] + DT * np.asarray(f(jnp.asarray(d.q_wb[:-1]), jnp.asarray(d.omega_b[:-1])))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    assert np.max(angle(q, d.q_wb[1:])) < 1e-9  # rad per step
    # integrating from t = 0 only: the drift is the forward-Euler error, ~ T dt |omega|^2 / 2
    def euler_step(q, w):
        q = rot.quat_normalize(q + DT * rot.quat_derivative(q, w))
        return q, q

    _, qs = jax.jit(lambda q0, w: jax.lax.scan(euler_step, q0, w))(
        jnp.asarray(d.q_wb[0]), jnp.asarray(d.omega_b[:-1]))
    assert np.max(angle(np.asarray(qs), d.q_wb[1:])) < 1e-6


def test_air_data_agrees_with_velocity_and_attitude(manoeuvring):
    speed, alpha, beta = manoeuvring.air_data()  # from v_w and q_wb, still air
    np.testing.assert_allclose(speed, manoeuvring.airspeed, atol=1e-6)
    np.testing.assert_allclose(alpha, manoeuvring.alpha, atol=1e-9)
    np.testing.assert_allclose(beta, manoeuvring.beta, atol=1e-9)


def test_accelerometer_is_acceleration_minus_gravity(manoeuvring):
    d = manoeuvring
    R = np.asarray(jax.vmap(rot.quat_to_matrix)(jnp.asarray(d.q_wb)))
    f_w = np.einsum("nij,nj->ni", R, d.accel_b)
    g_w = np.array([0.0, 0.0, d.metadata["gravity_mps2"]])
    # JSBSim's velocity integrator is second-order Adams-Bashforth; matching it makes the
    # check exact up to the rotating Earth (Coriolis <= 2 Omega |v| = 0.008 m/s^2).
    dv = (d.v_w[2:] - d.v_w[1:-1]) / DT
    residual = dv - (1.5 * f_w[1:-1] - 0.5 * f_w[:-2] + g_w)
    assert np.ptp(d.accel_b[:, 2]) > 10  # the doublets load the airframe
    assert np.max(np.abs(residual)) < 2.5 * OMEGA_EARTH * 55 + 1e-3
    # the plain central difference agrees away from the input steps
    central = (d.v_w[2:] - d.v_w[:-2]) / (2 * DT) - f_w[1:-1] - g_w
    assert np.sqrt(np.mean(central**2)) < 0.1


def test_quaternion_sign_is_continuous(manoeuvring):
    q = manoeuvring.q_wb
    assert q[0, 0] > 0 and np.all(np.sum(q[1:] * q[:-1], axis=1) > 0)


def test_pilot_signs(manoeuvring):
    d = manoeuvring
    k = lambda t: int(round(t / DT))  # noqa: E731
    e = np.asarray(d.euler())
    assert d.elevator[k(0.7)] == pytest.approx(d.metadata["trim_elevator"] + 0.2)
    assert d.omega_b[k(0.8), 1] > 0.1 and e[k(1.0), 1] - e[k(0.5), 1] > 0.02  # nose up
    assert d.omega_b[k(1.8), 0] > 0.1 and e[k(2.0), 0] - e[k(1.5), 0] > 0.05  # roll right
    assert d.omega_b[k(2.8), 2] > 0.05  # yaw right
    assert fjs.SIGNS == {"elevator": -1.0, "aileron": 1.0, "rudder": -1.0}


def test_trimmed_flight_holds_altitude(level):
    d = level
    assert np.ptp(d.p_w[:, 2]) < 0.1  # m over 10 s
    assert np.ptp(d.airspeed) < 0.05 and np.max(np.abs(d.omega_b)) < 1e-3
    assert d.p_w[-1, 0] == pytest.approx(550.0, rel=1e-3)  # 55 m/s north


def test_trim_point_matches_the_recording(level):
    trim = fjs.trim_point("c172p", 55.0, 1000.0)
    assert trim["alpha_rad"] == pytest.approx(level.metadata["trim_alpha_rad"], abs=1e-6)
    assert trim["throttle"] == pytest.approx(level.metadata["trim_throttle"], abs=1e-6)
    assert trim["elevator"] == pytest.approx(level.metadata["trim_elevator"], abs=1e-6)
    assert trim["theta_rad"] == pytest.approx(trim["alpha_rad"], abs=1e-4)  # level: gamma = 0
    assert trim["gravity_mps2"] == pytest.approx(9.80665, rel=1e-3)  # latitude 45 deg


def test_csv_round_trip_of_a_recording(level, tmp_path):
    write_csv(level, tmp_path / "level.csv")
    back = read_csv(tmp_path / "level.csv")
    assert back.channels == level.channels and dict(back.metadata) == dict(level.metadata)
    for name, a in level.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), a, err_msg=name)


def test_a_model_file_is_a_model(tmp_path):
    """A model given by its file (a modified copy of c172p): unmodified it trims as the
    named model; with the elevator's pitching moment (``Cmde``) halved, the trim needs
    more than 1.5 times the elevator (2.3: not exactly twice, since the elevator's own lift
    moves alpha and the normalised command maps to unequal travel up and down)."""
    import pathlib

    import jsbsim

    text = (pathlib.Path(jsbsim.__file__).parent / "aircraft/c172p/c172p.xml").read_text()
    (tmp_path / "same.xml").write_text(text)
    assert text.count("<value>-1.1220</value>") == 1
    (tmp_path / "weak.xml").write_text(text.replace("<value>-1.1220</value>",
                                                    "<value>-0.5610</value>"))
    ref = fjs.trim_point("c172p", 55.0, 1000.0)
    same = fjs.trim_point(tmp_path / "same.xml", 55.0, 1000.0)
    weak = fjs.trim_point(str(tmp_path / "weak.xml"), 55.0, 1000.0)
    for k in ("alpha_rad", "throttle", "elevator"):
        assert same[k] == pytest.approx(ref[k], rel=1e-9, abs=1e-12)
    assert weak["elevator"] < 1.5 * ref["elevator"] < 0  # more nose-down elevator
    with pytest.raises(fj.InputError, match="no JSBSim model file"):
        fjs.trim_point(tmp_path / "missing.xml")


def test_stall_entry_stops_past_the_stall_angle():
    d = fjs.record("c172p", mn.stall_entry(rate=0.1, start=0.5), seconds=60.0, dt=1 / 60)
    assert d.metadata["stopped_at_s"] == pytest.approx(d.t[-1]) and d.t[-1] < 30
    assert d.alpha[-1] > 0.28 >= d.alpha[-2] and np.all(d.throttle[d.t >= 0.5] == 0)


def test_noise_is_seeded_and_keeps_quaternions_unit():
    noise = {"q_wb": 1e-3, "airspeed": 0.1, "accel_b": 0.05}
    a = fjs.record(seconds=0.2, noise=noise, seed=1)
    b = fjs.record(seconds=0.2, noise=noise, seed=1)
    np.testing.assert_array_equal(a.q_wb, b.q_wb)
    np.testing.assert_allclose(np.linalg.norm(a.q_wb, axis=1), 1, atol=1e-12)
    with pytest.raises(fj.InputError, match=r"noise: 'elevator' is not a noisy measured"):
        fjs.record(seconds=0.1, noise={"elevator": 0.1})


def test_recorded_properties_are_read_with_each_sample():
    """``properties=``: each value is read with its sample (the specific force JSBSim
    reports is the recording's accelerometer), in JSBSim's units."""
    names = ("forces/fbx-total-lbs", "forces/fbz-total-lbs", "inertia/mass-slugs",
             "propulsion/engine/thrust-lbs")
    d, values = fjs.record("c172p", mn.throttle_step(0.2, 0.3), seconds=1.0, dt=DT,
                           properties=names)
    assert set(values) == set(names) and all(v.shape == (d.n_samples,) for v in values.values())
    ft = 0.3048
    np.testing.assert_allclose(values["forces/fbx-total-lbs"] / values["inertia/mass-slugs"]
                               * ft, d.accel_b[:, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(values["forces/fbz-total-lbs"] / values["inertia/mass-slugs"]
                               * ft, d.accel_b[:, 2], rtol=1e-12, atol=1e-12)
    thrust = values["propulsion/engine/thrust-lbs"]
    assert 150 < thrust[0] < 350 and thrust[-1] > thrust[0] + 20  # the step's thrust
    with pytest.raises(fj.InputError, match=r"properties: 'no/such-property' is not a prop"):
        fjs.record("c172p", seconds=0.1, properties=["no/such-property"])


def test_the_world_origin_is_at_sea_level_so_the_model_flies_in_jsbsims_air():
    """Regression: p_w started at 0, so every fit and prediction of a recording flew at
    sea level whatever its altitude. Now -p_w[2] is the altitude, and the density that
    flightjax's atmosphere gives there is JSBSim's (both the 1976 standard atmosphere)."""
    rho_names = ("atmosphere/rho-slugs_ft3", "position/h-sl-ft")
    d, p = fjs.record("c172p", mn.doublet("elevator", 0.2, 0.2, 1.0), seconds=2.0,
                      altitude_m=1500.0, properties=rho_names)
    ft, slug_ft3 = 0.3048, 515.378818
    np.testing.assert_allclose(-d.p_w[:, 2], p["position/h-sl-ft"] * ft, atol=0.05)
    assert d.initial_state().p_w[2] == pytest.approx(-1500.0, abs=0.01)
    assert float(d.altitude()[0]) == pytest.approx(1500.0, abs=0.01)
    rho = np.asarray(jax.vmap(lambda h: fj.isa(h).density)(-jnp.asarray(d.p_w[:, 2])))
    np.testing.assert_allclose(rho, p["atmosphere/rho-slugs_ft3"] * slug_ft3, rtol=2e-4)
    bad = d.replace(metadata=dict(d.metadata, origin_altitude_m=1500.0))
    with pytest.raises(fj.InputError, match=r"origin_altitude_m.*sea level"):
        bad.initial_state()
    with pytest.raises(fj.InputError, match=r"data\[0\]: metadata\['origin_altitude_m'\]"):
        fj.fit(fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft, [bad],
               ["wing*.c0"], steps=1)


def test_errors_and_benchmark_helper(monkeypatch):
    with pytest.raises(fj.InputError, match=r"aircraft: JSBSim has no model 'no_such_plane'"):
        fjs.trim_point("no_such_plane")
    with pytest.raises(fj.InputError, match=r"airspeed_mps: must be a finite number > 0"):
        fjs.trim_point(airspeed_mps=-1.0)
    with pytest.raises(fj.InputError, match=r"manoeuvre: must be a Manoeuvre"):
        fjs.record(manoeuvre="doublet")
    out = fjs.steps_per_second("c172x", n_steps=200, n_instances=2)
    assert out["single_steps_per_s"] > 100 and out["round_robin_steps_per_s"] > 100
    monkeypatch.setitem(sys.modules, "jsbsim", None)
    with pytest.raises(ImportError, match=r"pip install flightjax\[jsbsim\]"):
        fjs.trim_point()


@pytest.mark.slow
def test_phugoid_period_is_near_lanchester():
    _, fit = fjs.record_phugoid("c172p", 55.0, 1000.0, seconds=150.0)
    # Lanchester's approximation: T = pi sqrt(2) V / g = 24.9 s at 55 m/s
    assert fit["period_s"] == pytest.approx(math.pi * math.sqrt(2) * 55 / 9.80665, rel=0.15)
    assert 0 < fit["damping_ratio"] < 0.3


def test_trim_point_reports_weight_and_balance():
    trim = fjs.trim_point("c172p", 55.0, 1000.0)
    # the c172p file's default loading: 1500 lb empty + a 180 lb pilot + 2 x 100 lb fuel
    assert trim["mass_kg"] == pytest.approx(1880.0 * 0.45359237, rel=1e-6)
    inertia = trim["inertia_b_kgm2"]
    assert inertia.shape == (3, 3) and np.array_equal(inertia, inertia.T)
    # above the empty aircraft's 948, 1346, 1967 slug ft^2: pilot and fuel add to each
    empty = np.array([948.0, 1346.0, 1967.0]) * 14.59390294 * 0.3048**2
    assert np.all(np.diag(inertia) > empty) and np.all(np.linalg.eigvalsh(inertia) > 0)


@pytest.fixture(scope="module")
def small_inputs():
    """5 s of small elevator, aileron and rudder doublets at 55 m/s, 1000 m."""
    m = (mn.doublet("elevator", 0.02, 0.5, 1.0) + mn.doublet("aileron", 0.03, 1.0, 1.0)
         + mn.doublet("rudder", 0.03, 2.0, 1.0))
    return fjs.record("c172p", m, seconds=5.0, dt=DT)


def test_linearization_predicts_jsbsims_small_motions(small_inputs):
    """JSBSim's linearisation, mapped to flightjax's variables, units and signs, predicts
    JSBSim's own response to small inputs: a wrong sign, unit or variable would miss by
    the response itself or more."""
    lin = fjs.linearize("c172p", 55.0, 1000.0)
    assert lin.states == ("u", "v", "w", "p", "q", "r", "phi", "theta", "psi", "h")
    assert lin.inputs == ("throttle", "elevator", "aileron", "rudder")
    d = small_inputs
    R = np.asarray(jax.vmap(rot.quat_to_matrix)(jnp.asarray(d.q_wb)))
    e = np.unwrap(np.asarray(d.euler()), axis=0)
    x = np.concatenate([np.einsum("nji,nj->ni", R, d.v_w), d.omega_b, e,
                        -d.p_w[:, 2:3]], axis=1)
    u = np.stack([d.throttle, d.elevator, d.aileron, d.rudder], axis=1)
    dx, du = x - x[0], u - u[0]
    y = np.zeros_like(dx)  # RK4 of dy/dt = A y + B du, du held over each step
    for k in range(len(dx) - 1):
        f = lambda z: lin.A @ z + lin.B @ du[k]  # noqa: B023, E731
        k1 = f(y[k])
        k2 = f(y[k] + DT / 2 * k1)
        k3 = f(y[k] + DT / 2 * k2)
        k4 = f(y[k] + DT * k3)
        y[k + 1] = y[k] + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    rms = lambda z: np.sqrt(np.mean(z**2, axis=0))  # noqa: E731
    rel = dict(zip(lin.states, rms(y - dx) / rms(dx), strict=True))
    # measured 2-5 % for these (the nonlinearity: it doubles when the inputs double);
    # u is left out: JSBSim's linearisation has no propeller-speed state, and the
    # speed's response (0.05 m/s here) is mostly the propeller's
    for name in ("v", "w", "p", "q", "r", "phi", "psi"):
        assert rel[name] < 0.1, (name, rel[name])
    assert lin.B[4, 1] > 0 and lin.B[3, 2] > 0 and lin.B[5, 3] > 0  # pilot signs


def test_trim_point_climbing():
    level = fjs.trim_point("c172p", 55.0, 1000.0)
    climb = fjs.trim_point("c172p", 55.0, 1000.0, climb_angle_deg=2.0)
    # wings level, no sideslip: theta - alpha is the flight-path angle
    assert climb["theta_rad"] - climb["alpha_rad"] == pytest.approx(math.radians(2.0), abs=1e-4)
    assert climb["throttle"] > level["throttle"] + 0.02  # more throttle to climb:
    # the power rises by about the weight's rate of climb, W V sin(2 deg) (the propeller's
    # efficiency near 0.8 and the drag's change with alpha between them)
    extra = climb["mass_kg"] * 9.8 * 55.0 * math.sin(math.radians(2.0))
    assert 0.9 * extra < climb["power_w"] - level["power_w"] < 1.6 * extra
    # the thrust rises by the weight's component along the path, W sin(2 deg) (plus the
    # drag's change with alpha, a few per cent of it)
    w_sin = climb["mass_kg"] * climb["gravity_mps2"] * math.sin(math.radians(2.0))
    assert 0.9 * w_sin < climb["thrust_n"] - level["thrust_n"] < 1.3 * w_sin
    # and it is about the power over the speed at a propeller efficiency of 0.6-0.9
    assert 0.6 < level["thrust_n"] * 55.0 / level["power_w"] < 0.9
    with pytest.raises(fj.InputError, match="climb_angle_deg: must be a number between"):
        fjs.trim_point("c172p", 55.0, 1000.0, climb_angle_deg=95.0)
