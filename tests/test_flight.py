"""Whole aircraft: trim, linearised modes, 60 s flights, control signs, stall, batches."""

import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._physics.rotations import quat_to_euler

ROOT = pathlib.Path(__file__).resolve().parents[1]

# Usual ranges of the longitudinal modes' periods (s) for each class of aircraft; the
# phugoid of a conventional aircraft is close to Lanchester's pi sqrt(2) V / g.
MODE_RANGES = {
    "c172": {"phugoid": (20.0, 45.0), "short_period": (0.5, 4.0)},
    "glider": {"phugoid": (10.0, 25.0), "short_period": (0.5, 5.0)},
    "uav": {"phugoid": (4.0, 15.0), "short_period": (0.15, 2.0)},
}


@pytest.fixture(scope="module", params=["c172", "glider", "uav"])
def trimmed(request):
    cfg = fj.load_aircraft(ROOT / "configs" / f"{request.param}.toml")
    glide = cfg.aircraft.n_propellers == 0
    result = fj.trim(cfg.aircraft, cfg.cruise_speed, cfg.cruise_altitude,
                     None if glide else 0.0, stall_alpha=cfg.stall_alpha)
    return request.param, cfg, result


def test_trim_residuals_and_level_flight(trimmed):
    name, cfg, r = trimmed
    assert bool(r.converged)
    assert np.max(np.abs(np.asarray(r.residuals))) < 1e-8
    v = np.asarray(r.state.v_w)
    assert np.linalg.norm(v) == pytest.approx(cfg.cruise_speed, rel=1e-12)
    if name == "glider":
        # a glider of its class glides at 1:20 .. 1:45
        assert 1 / 45 < -np.tan(float(r.climb_angle)) < 1 / 20
    else:
        assert abs(v[2]) < 1e-12
        assert 0.05 < float(r.controls.throttle) < 0.95
    assert abs(float(r.controls.elevator)) < 0.5
    assert abs(np.degrees(float(r.alpha))) < 8


def test_linearised_mode_periods_in_class_ranges(trimmed):
    name, cfg, r = trimmed
    m = fj.modes(fj.linearize(cfg.aircraft, r.state, r.controls))
    for mode, (lo, hi) in MODE_RANGES[name].items():
        assert lo < m[mode].period < hi, (mode, m[mode])
    assert m["short_period"].damping > 0.2
    lanchester = np.pi * np.sqrt(2) * cfg.cruise_speed / 9.80665
    assert 0.7 < m["phugoid"].period / lanchester < 1.6


def test_linearisation_matches_known_derivatives(trimmed):
    name, cfg, r = trimmed
    lin = fj.linearize(cfg.aircraft, r.state, r.controls)
    i = {s: k for k, s in enumerate(lin.states)}
    theta = float(quat_to_euler(r.state.q_wb)[1])
    # gravity: du/dt depends on theta as -g cos(theta); dtheta/dt = q exactly
    assert lin.A[i["u"], i["theta"]] == pytest.approx(-9.80665 * np.cos(theta), rel=1e-9)
    assert lin.A[i["theta"], i["q"]] == pytest.approx(1.0, rel=1e-12)
    assert lin.A[i["h"], i["w"]] == pytest.approx(-np.cos(theta), rel=1e-9)


def test_linearize_compiles_once_per_aircraft_structure(trimmed):
    """A new point, new coefficients and a wind reuse the compiled Jacobians (a sweep of
    trims does not recompile); another choice of variables is another program. The
    Jacobians follow the values: a heavier drag changes the speed's damping."""
    from flightjax._analysis.linearize import _jacobians

    name, cfg, r = trimmed
    ac = cfg.aircraft
    first = fj.linearize(ac, r.state, r.controls)
    n = eqx.debug.get_num_traces(_jacobians)
    draggy = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * 1.5)
    moved = eqx.tree_at(lambda s: s.v_w, r.state, r.state.v_w * 1.1)
    other = fj.linearize(draggy, moved, r.controls, wind_w=[1.0, 2.0, 0.0])
    assert eqx.debug.get_num_traces(_jacobians) == n
    i = first.states.index("u")
    assert other.A[i, i] < first.A[i, i] < 0
    fj.linearize(ac, r.state, r.controls, states=("u", "w", "q", "theta"))
    assert eqx.debug.get_num_traces(_jacobians) == n + 1


def test_sixty_seconds_without_diverging(trimmed):
    name, cfg, r = trimmed
    traj = fj.simulate(cfg.aircraft, r.state, 0.01, 6000, controls=r.controls)
    speed = np.linalg.norm(np.asarray(traj.v_w), axis=1)
    assert np.all(np.isfinite(speed))
    assert np.max(np.abs(speed / cfg.cruise_speed - 1)) < 0.05
    climb = -np.asarray(traj.v_w)[:, 2]
    expected = -cfg.cruise_speed * np.sin(float(r.climb_angle)) * -1
    assert np.max(np.abs(climb - expected)) < 0.5  # steady: the trim holds


def _response(cfg, r, seconds=1.0, **inputs):
    c = r.controls
    changed = fj.Controls(**{**{k: getattr(c, k) for k in c.__dataclass_fields__}, **{
        k: getattr(c, k) + v for k, v in inputs.items()}})
    n = int(seconds / 0.01)
    return fj.simulate(cfg.aircraft, r.state, 0.01, n, controls=changed)


def test_control_signs_a_pilot_expects(trimmed):
    name, cfg, r = trimmed
    up = _response(cfg, r, elevator=0.1)
    assert float(up.omega_b[-1, 1]) > 0.01, "positive elevator pitches the nose up"
    right = _response(cfg, r, aileron=0.1)
    assert float(right.omega_b[-1, 0]) > 0.01, "positive aileron rolls right"
    assert float(quat_to_euler(right.q_wb[-1])[0]) > 0
    yaw = _response(cfg, r, seconds=0.5, rudder=0.1)
    assert float(yaw.omega_b[-1, 2]) > 0.005, "positive rudder yaws right"
    if cfg.aircraft.n_propellers:
        base = _response(cfg, r, seconds=20.0)
        more = _response(cfg, r, seconds=20.0, throttle=0.2)
        assert float(-more.p_w[-1, 2]) > float(-base.p_w[-1, 2]) + 10.0, "throttle climbs"


def test_stall_near_configured_angle(trimmed):
    """Lift of the whole aircraft against body angle of attack peaks near the wing's
    configured stall (body alpha + the wing's incidence), then falls."""
    name, cfg, r = trimmed
    ac = cfg.aircraft
    mp = ac.mass_properties()
    alphas = jnp.radians(jnp.linspace(-5.0, 30.0, 351))

    def lift(alpha):
        v_air_b = -jnp.stack([jnp.cos(alpha), 0.0, jnp.sin(alpha)])
        state = fj.State(jnp.zeros(3), -v_air_b, jnp.array([1.0, 0, 0, 0]), jnp.zeros(3),
                         jnp.zeros(ac.n_propellers), jnp.zeros(ac.n_propellers))
        ld = fj.aircraft_loads(ac, mp, state, fj.Controls(), jnp.zeros(3))
        # lift is perpendicular to the airflow, positive up (-z at alpha = 0)
        return -(ld.force_b[2] * jnp.cos(alpha) - ld.force_b[0] * jnp.sin(alpha))

    L = np.asarray(jax.jit(jax.vmap(lift))(alphas))
    peak = float(np.degrees(alphas[np.argmax(L)]))
    wing = cfg.description["wing"][0]
    incidence = wing["incidence_deg"] + 0.5 * wing["twist_deg"]
    stall_body = np.degrees(np.arctan(np.tan(cfg.stall_alpha))) - incidence
    assert abs(peak - stall_body) < 3.0, (peak, stall_body)
    assert L[-1] < 0.9 * L.max()


def test_trim_failures_are_explained():
    cfg = fj.load_aircraft(ROOT / "configs" / "c172.toml")
    with pytest.raises(fj.TrimError, match="not enough power"):
        fj.trim(cfg.aircraft, 90.0, 1000.0, stall_alpha=cfg.stall_alpha)
    with pytest.raises(fj.TrimError, match="beyond the stall|not enough elevator"):
        fj.trim(cfg.aircraft, 18.0, 1000.0, stall_alpha=cfg.stall_alpha)
    glider = fj.load_aircraft(ROOT / "configs" / "glider.toml")
    with pytest.raises(fj.TrimError, match="no propulsion"):
        fj.trim(glider.aircraft, 27.0, 1000.0, 0.0)
    with pytest.raises(fj.InputError, match="airspeed: must be > 0"):
        fj.trim(cfg.aircraft, 0.0, 1000.0)
    # the failed result is still available for inspection
    try:
        fj.trim(cfg.aircraft, 90.0, 1000.0)
    except fj.TrimError as e:
        assert float(e.result.controls.throttle) > 1.0


def test_trim_gradient_matches_finite_difference():
    cfg = fj.load_aircraft(ROOT / "configs" / "uav.toml")
    ac = cfg.aircraft

    def throttle(scale):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * scale)
        return fj.trim_solve(a, 16.0, 100.0).controls.throttle

    g = jax.jit(jax.grad(throttle))(1.0)
    eps = 1e-5
    f = jax.jit(throttle)
    fd = (f(1.0 + eps) - f(1.0 - eps)) / (2 * eps)
    assert float(g) > 0  # more drag needs more throttle
    np.testing.assert_allclose(g, fd, rtol=1e-5)


def test_batch_of_1024_randomised_aircraft_matches_one_by_one():
    cfg = fj.load_aircraft(ROOT / "configs" / "c172.toml")
    ac = cfg.aircraft
    r = fj.trim(ac, 55.0, 1000.0)
    n, steps = 1024, 100
    key_c0, key_peak, key_w = jax.random.split(jax.random.PRNGKey(0), 3)
    scale_c0 = jax.random.uniform(key_c0, (n,), minval=0.8, maxval=1.2)
    scale_peak = jax.random.uniform(key_peak, (n,), minval=0.9, maxval=1.1)
    omega0 = 0.05 * jax.random.normal(key_w, (n, 3))

    def make(sc, sp, w):
        a = eqx.tree_at(lambda a: (a.surfaces.c0, a.surfaces.stall_peak), ac,
                        (ac.surfaces.c0 * sc, ac.surfaces.stall_peak * sp))
        s = eqx.tree_at(lambda s: s.omega_b, r.state, w)
        return a, s

    def fly(sc, sp, w):
        a, s = make(sc, sp, w)
        return fj.simulate(a, s, 0.01, steps, controls=r.controls)

    batch = jax.jit(jax.vmap(fly))(scale_c0, scale_peak, omega0)
    assert np.all(np.isfinite(np.asarray(batch.p_w)))
    for i in np.linspace(0, n - 1, 8).astype(int):
        one = fly(scale_c0[i], scale_peak[i], omega0[i])
        np.testing.assert_allclose(batch.p_w[i], one.p_w, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(batch.q_wb[i], one.q_wb, rtol=1e-10, atol=1e-12)
    spread = np.ptp(np.asarray(batch.p_w[:, -1, 2]))
    assert spread > 0.01  # the coefficients really differ across the batch


def test_uniform_wind_is_a_galilean_shift_and_time_series_wind_is_used():
    cfg = fj.load_aircraft(ROOT / "configs" / "uav.toml")
    r = fj.trim(cfg.aircraft, 16.0, 100.0)
    wind = jnp.array([3.0, -2.0, 0.0])
    n = 300
    still = fj.simulate(cfg.aircraft, r.state, 0.01, n, controls=r.controls)
    s0 = eqx.tree_at(lambda s: s.v_w, r.state, r.state.v_w + wind)
    windy = fj.simulate(cfg.aircraft, s0, 0.01, n, controls=r.controls, wind_w=wind)
    t = np.arange(n + 1)[:, None] * 0.01
    np.testing.assert_allclose(windy.p_w, still.p_w + t * np.asarray(wind), atol=1e-9)
    np.testing.assert_allclose(windy.v_w, still.v_w + np.asarray(wind), atol=1e-10)
    # a gust in the time series changes the flight, and only after it starts
    gust = jnp.zeros((n, 3)).at[150:, 2].set(-2.0)  # updraft from step 150
    gusty = fj.simulate(cfg.aircraft, r.state, 0.01, n, controls=r.controls, wind_w=gust)
    # constant wind and a wind series are different programs: equal to rounding (150 steps x
    # 4 stage sums x ulp(100 m) ~ 1e-11); a leaked gust would show at O(1e-3) m
    np.testing.assert_allclose(gusty.p_w[:151], still.p_w[:151], atol=1e-10)
    assert float(gusty.omega_b[-1, 1]) != pytest.approx(float(still.omega_b[-1, 1]), abs=1e-4)
