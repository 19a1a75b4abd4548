"""The propeller slipstream (docs/model.md, section 3.10, a flightjax extension): the
neutral default, momentum theory by hand, the tail's dynamic pressure, gradients (both
modes, and finite at the singular points), batches, fitting the coefficient from 0, and
the config's checks. The kernel against the oracle with the term on is in
tests/test_kernel_oracle.py."""

import functools
import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax import manoeuvres as mn
from flightjax._identification.fit import fit
from flightjax._identification.parameters import Param
from flightjax._identification.twin import SENSOR_NOISE, synthetic_flight
from flightjax._physics import derivative as bk
from flightjax._physics.engine import stack_engines
from flightjax._physics.propeller import slipstream_speed
from flightjax._physics.surface import with_slipstream_term

from .helpers import assert_identical_trees, check_grads_compiled
from .test_parallel import _assert_close

ROOT = pathlib.Path(__file__).resolve().parents[1]
TAIL = ("htail", "fin")


@pytest.fixture(scope="module")
def c172():
    return fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft


def _washed(ac, htail=0.8, fin=0.5):
    """`ac` with the slipstream term on and coefficients on the tail surfaces."""
    is_h = jnp.asarray([n.startswith("htail") for n in ac.surface_names])
    is_f = jnp.asarray([n.startswith("fin") for n in ac.surface_names])
    k = jnp.where(is_h, htail, jnp.where(is_f, fin, 0.0))
    ac = eqx.tree_at(lambda a: a.surfaces, ac, with_slipstream_term(ac.surfaces))
    return eqx.tree_at(lambda a: a.surfaces.slipstream, ac, k)


def _deriv(ac, s, c, wind=None):
    return fj.state_derivative(ac, ac.mass_properties(), s, c,
                               jnp.zeros(3) if wind is None else wind)


def test_neutral_default_leaves_the_derivative_unchanged(c172):
    """A config without `slipstream` has no term (nothing is prepared for it); with the
    term on at coefficient 0 the derivative equals it to rounding; a coefficient changes
    it."""
    assert not c172.surfaces.slipstream_term
    assert np.all(np.asarray(c172.surfaces.slipstream) == 0)
    assert bk.prepare(c172).surfaces.wash is None
    r = fj.trim(c172, 55.0, 1000.0)
    zero = _washed(c172, 0.0, 0.0)
    assert bk.prepare(zero).surfaces.wash is not None
    d0, d1 = _deriv(c172, r.state, r.controls), _deriv(zero, r.state, r.controls)
    _assert_close(d1, d0, rtol=1e-14, what="slipstream 0")
    d2 = _deriv(_washed(c172), r.state, r.controls)
    # the washed tail pitches the nose down by degrees per second squared at cruise
    assert abs(float(d2.omega_b[1] - d0.omega_b[1])) > np.radians(1.0)


def test_induced_velocity_is_momentum_theory():
    """``T = 2 rho A v_i (V + v_i)``, ``A = pi (r / 0.75)^2``: static and in forward
    flight, by hand; no slipstream from negative thrust; a negative axial speed is
    static."""
    rho, r = 1.225, 0.71
    A = np.pi * (r / 0.75) ** 2
    T = 1500.0
    v_static = np.sqrt(T / (2 * rho * A))              # V = 0: T = 2 rho A v_i^2
    assert float(slipstream_speed(T, 0.0, rho, r)) == pytest.approx(2 * v_static, rel=1e-14)
    V, T = 50.0, 800.0
    v_i = (-V + np.sqrt(V**2 + 2 * T / (rho * A))) / 2  # the root of the quadratic
    assert 2 * rho * A * v_i * (V + v_i) == pytest.approx(T, rel=1e-12)
    assert float(slipstream_speed(T, V, rho, r)) == pytest.approx(2 * v_i, rel=1e-13)
    assert float(slipstream_speed(-300.0, V, rho, r)) == 0.0     # windmilling
    assert float(slipstream_speed(0.0, V, rho, r)) == 0.0
    assert float(slipstream_speed(T, -5.0, rho, r)) == pytest.approx(
        2 * np.sqrt(T / (2 * rho * A)), rel=1e-14)
    # tiny thrust in fast flight: no cancellation (the relative error of the textbook
    # form would be ~V eps / (2 v_i) = 1e-5 here)
    t = 1e-9
    assert float(slipstream_speed(t, V, rho, r)) == pytest.approx(t / (rho * A * V), rel=1e-12)


def _tail_aircraft(**tail_coefficients):
    """Masses, a propeller at the nose and one flat tail surface on its axis (with
    `tail_coefficients`, e.g. its ``slipstream``)."""
    prop = fj.Propeller.from_cruise(50.0, 250.0, power_cruise=40e3, radius=0.6,
                                    density_cruise=1.225, inertia=1.0,
                                    position_b=(2.0, 0.0, 0.0))
    tail = fj.Surface.from_axes((-4.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, -1.0), c0=0.2,
                                cz=5.0, **tail_coefficients)
    return fj.Aircraft.from_masses(
        [300.0, 300.0, 100.0], [[1.0, 0.0, 0.0], [-1.0, 0.5, 0.0], [0.0, -0.5, 0.3]],
        surfaces=fj.Surface.stack([tail]), propellers=fj.Propeller.stack([prop]),
        engines=stack_engines([fj.PistonEngine(power_sl=60e3)]))


#: The airspeed of :func:`tail_force`'s state, m/s.
TAIL_V = 40.0


def tail_force(ac, controls):
    """(the force on `ac`'s surfaces N (3,), its propeller's thrust N, the density) in
    level flight at :data:`TAIL_V` m/s, 500 m, its propeller at 240 rad/s: the loads less
    the propulsion's (same throttle as `controls`)."""
    state = fj.State(p_w=jnp.array([0.0, 0.0, -500.0]), v_w=jnp.array([TAIL_V, 0.0, 0.0]),
                     q_wb=jnp.array([1.0, 0.0, 0.0, 0.0]), omega_b=jnp.zeros(3),
                     prop_omega=jnp.array([240.0]), prop_pitch=jnp.zeros(1))
    mp = ac.mass_properties()
    total = fj.aircraft_loads(ac, mp, state, controls, jnp.zeros(3))
    pl = fj.propulsion_loads(ac.propellers, ac.engines, state.prop_omega, state.prop_pitch,
                             jnp.array([-TAIL_V, 0.0, 0.0]), jnp.zeros(3), mp.cg_b,
                             total.density, controls.throttle, 0.0, 0.0)
    return np.asarray(total.force_b - pl.force_b), float(pl.thrust[0]), float(total.density)


def test_a_washed_tail_gains_the_slipstreams_dynamic_pressure():
    """At zero angle on the propeller axis the tail's force scales with ``((V + 2 v_i) /
    V)^2`` at its point, ``2 v_i`` from the propeller's own thrust; half the coefficient
    gains half the velocity."""
    V, c = TAIL_V, fj.Controls(throttle=0.8)
    f0, thrust, rho = tail_force(_tail_aircraft(), c)
    assert thrust > 100
    dv = float(slipstream_speed(thrust, V, rho, 0.6))
    assert dv > 1.0
    f1, _, _ = tail_force(_tail_aircraft(slipstream=1.0), c)
    f_half, _, _ = tail_force(_tail_aircraft(slipstream=0.5), c)
    assert f0[0] < 0 and np.allclose(f0[1:], 0, atol=1e-12)
    assert f1[0] / f0[0] == pytest.approx(((V + dv) / V) ** 2, rel=1e-13)
    assert f_half[0] / f0[0] == pytest.approx(((V + dv / 2) / V) ** 2, rel=1e-13)


def _flight_state(ac, v_b=(50.0, 1.0, 3.0), omega=(0.05, -0.03, 0.02), prop=230.0):
    return fj.State(p_w=jnp.array([0.0, 0.0, -800.0]), v_w=jnp.asarray(v_b),
                    q_wb=jnp.array([1.0, 0.0, 0.0, 0.0]), omega_b=jnp.asarray(omega),
                    prop_omega=jnp.full(ac.n_propellers, prop),
                    prop_pitch=jnp.zeros(ac.n_propellers))


def test_check_grads_through_the_slipstream_in_both_modes(c172):
    """First-order gradients (forward and reverse) against finite differences in float64,
    with respect to the slipstream coefficients, the velocity and the propeller speed."""
    ac = _washed(c172)
    c = fj.Controls(throttle=0.7, elevator=-0.1, rudder=0.05)
    base = _flight_state(ac)

    def f(k_tail, v_b, prop):
        a = eqx.tree_at(lambda a: a.surfaces.slipstream, ac,
                        ac.surfaces.slipstream.at[12:20].set(k_tail))
        s = eqx.tree_at(lambda s: (s.v_w, s.prop_omega), base, (v_b, prop))
        d = _deriv(a, s, c)
        return jnp.concatenate([d.v_w, d.omega_b, d.prop_omega])

    k = jnp.asarray(np.linspace(0.3, 0.9, 8))
    check_grads_compiled(f, (k, base.v_w, base.prop_omega), order=1, modes=("fwd", "rev"),
                         atol=1e-6, rtol=1e-6, eps=1e-5)
    g = jax.jit(jax.jacrev(lambda k: f(k, base.v_w, base.prop_omega)))(k)
    assert np.all(np.isfinite(g)) and np.max(np.abs(g)) > 1e-3


@pytest.mark.parametrize("thrust, v", [(0.0, 30.0), (-200.0, 30.0), (800.0, 0.0),
                                       (0.0, 0.0), (-200.0, 0.0), (800.0, -5.0),
                                       (1e-300, 0.0)])
def test_the_induced_velocity_has_finite_gradients_at_its_singular_points(thrust, v):
    args = (jnp.asarray(thrust), jnp.asarray(v), jnp.asarray(1.1), jnp.asarray(0.71))
    for g in (jax.grad(slipstream_speed, argnums=(0, 1, 2, 3))(*args),
              jax.jacfwd(slipstream_speed, argnums=(0, 1, 2, 3))(*args)):
        assert all(np.isfinite(float(x)) for x in g), (thrust, v, g)


#: The slipstream's singular points (docs/model.md, section 7): body velocity m/s,
#: propeller speed rad/s, throttle.
SINGULAR_POINTS = {"at rest, stopped": ((0.0, 0.0, 0.0), 0.0, 0.0),
                   "static run-up": ((0.0, 0.0, 0.0), 250.0, 1.0),
                   "windmilling": ((60.0, 0.0, 2.0), 30.0, 0.0),
                   "tail first": ((-20.0, 0.0, 0.0), 200.0, 0.5)}


@functools.partial(jax.jit, static_argnames="field")
def _singular_point_derivatives(ac, s, c, field):
    """Reverse-mode derivatives with respect to the surfaces' `field` coefficients
    (``"slipstream"`` or ``"control_slipstream"``) and the state, and forward mode with
    respect to the coefficients, of the derivative's summed rates: one compiled program
    for every case of a term."""
    def scalar(k, s):
        a = eqx.tree_at(lambda a: getattr(a.surfaces, field), ac, k)
        d = _deriv(a, s, c)
        return jnp.sum(d.v_w) + jnp.sum(d.omega_b) + jnp.sum(d.prop_omega)

    k = getattr(ac.surfaces, field)
    return (*jax.grad(scalar, argnums=(0, 1))(k, s), jax.jacfwd(scalar)(k, s))


@pytest.mark.parametrize("case", list(SINGULAR_POINTS))
def test_the_derivative_has_finite_gradients_at_the_singular_points(c172, case):
    """Zero thrust at zero airspeed, a static run-up (V = 0), a windmilling propeller
    (negative thrust), flying backwards: the state derivative's gradients with respect
    to the state and the slipstream coefficients are finite in both modes."""
    ac = _washed(c172)
    v, prop, throttle = SINGULAR_POINTS[case]
    s = _flight_state(ac, v, (0.0, 0.0, 0.0), prop)
    g_k, g_s, f_k = _singular_point_derivatives(ac, s, fj.Controls(throttle=throttle),
                                                "slipstream")
    for x in [g_k, f_k, *jax.tree.leaves(g_s)]:
        assert np.all(np.isfinite(np.asarray(x))), case


# in the slow set (the suite's time): the two layouts' derivatives against the oracle are
# test_kernel_oracle's slipstream tests
@pytest.mark.slow
def test_a_batch_of_slipstream_coefficients_equals_one_at_a_time(c172):
    """Per-aircraft coefficients (the elementwise path), and a shared washed aircraft
    with shared controls (the matrix-product path), against one aircraft at a time; and
    simulate_batch against simulate."""
    rng = np.random.default_rng(5)
    B = 4
    ks = rng.uniform(0.0, 1.4, (B, 2))
    fleet = jax.vmap(lambda k: _washed(c172, k[0], k[1]))(jnp.asarray(ks))
    r = fj.trim(c172, 50.0, 1000.0)
    states = jax.tree.map(lambda x: jnp.stack([x] * B), r.state)
    states = eqx.tree_at(lambda s: s.omega_b, states,
                         jnp.asarray(rng.normal(size=(B, 3)) * 0.1))
    c = r.controls

    @functools.partial(jax.jit, static_argnums=2)
    def batched(acs, states, fleet_layout):
        prep = bk.prepare(acs, 1, fleet_layout, jnp.ones(()))
        d = bk.derivative(prep, bk.to_lanes(states, 1), bk.frames(prep, c.channels()),
                          jnp.zeros(3))
        return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), d)

    deriv = jax.jit(_deriv)
    one = [deriv(_washed(c172, *ks[i]), jax.tree.map(lambda x, i=i: x[i], states), c)
           for i in range(B)]
    ref = jax.tree.map(lambda *x: jnp.stack(x), *one)
    _assert_close(batched(fleet, states, True), ref, what="per aircraft")
    shared = _washed(c172, *ks[0])
    ref0 = jax.tree.map(lambda *x: jnp.stack(x), *[
        deriv(shared, jax.tree.map(lambda x, i=i: x[i], states), c) for i in range(B)])
    _assert_close(batched(shared, states, False), ref0, what="shared")

    n = 10
    out = fj.simulate_batch(fleet, states, 0.02, n, controls=c, devices=1)
    for i in (0, 3):
        t = fj.simulate(_washed(c172, *ks[i]), jax.tree.map(lambda x, i=i: x[i], states),
                        0.02, n, controls=c)
        np.testing.assert_allclose(out.p_w[i], t.p_w, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(out.q_wb[i], t.q_wb, rtol=1e-10, atol=1e-12)


def test_the_slipstream_coefficient_is_fitted_from_zero(c172):
    """Synthetic flights of a C172 whose tail has slipstream 0.6; the fit starts from the
    config (no term, coefficient 0: selecting `htail*.slipstream` turns the term on) and
    recovers the coefficient."""
    truth = _washed(c172, 0.6, 0.0)
    r = fj.trim(c172, 50.0, 1000.0)
    m = (mn.input_3211("elevator", 0.08, 0.5, 0.7) + mn.throttle_step(-0.25, 5.0)
         + mn.doublet("elevator", -0.08, 7.0, 1.0))
    data = synthetic_flight(truth, r.state, r.controls, m, 8.0, 0.02,
                            key=jax.random.PRNGKey(4))
    res = fit(c172, data, [Param("htail*.slipstream", bounds=(0.0, 1.5))], steps=20,
              segment_seconds=4.0, weights=SENSOR_NOISE)
    assert res.aircraft.surfaces.slipstream_term
    assert res.initial[0] == 0.0
    # output error: unbiased with sensor noise; within three standard errors
    assert res.std_errors[0] < 0.02, res.table()
    assert res.values[0] == pytest.approx(0.6, abs=3 * res.std_errors[0]), res.table()
    k = np.asarray(res.aircraft.surfaces.slipstream)
    htail = np.array([n.startswith("htail") for n in c172.surface_names])
    assert np.all(k[~htail] == 0.0) and np.all(k[htail] == res.values[0])


def test_config_slipstream_keys_errors_and_round_trip(c172):
    text = (ROOT / "configs" / "c172.toml").read_text()
    tail = text.replace("lift_slope = 2.6 ", "slipstream = 0.8\nlift_slope = 2.6 ")
    ac = fj.parse_aircraft(tail).aircraft
    assert ac.surfaces.slipstream_term
    k = np.asarray(ac.surfaces.slipstream)
    htail = np.array([n.startswith("htail") for n in ac.surface_names])
    assert np.all(k[htail] == 0.8) and np.all(k[~htail] == 0.0)
    assert_identical_trees(fj.parse_aircraft(fj.format_aircraft(ac)).aircraft, ac)
    # given as 0: the term is on (so that it can be fitted), the dynamics are the config's
    zero = fj.parse_aircraft(text.replace("lift_slope = 2.6 ", "slipstream = 0.0\n"
                                          "lift_slope = 2.6 ")).aircraft
    assert zero.surfaces.slipstream_term and not c172.surfaces.slipstream_term
    for bad, msg in (("-0.5", r"wing\[1\]\.slipstream: must be >= 0, got -0\.5"),
                     ("nan", r"wing\[1\]\.slipstream: must be finite, got nan"),
                     ('"a lot"', r"wing\[1\]\.slipstream: expected a number")):
        with pytest.raises(fj.ConfigError, match=msg):
            fj.parse_aircraft(tail.replace("slipstream = 0.8", f"slipstream = {bad}"))
    raw = text + '\n[[surface]]\nname = "vane"\nposition = [-4.0, 0.0, 0.0]\nc0 = 0.1\n' \
        'slipstream = -1.0\n'
    with pytest.raises(fj.ConfigError, match=r"surface\[2\]\.slipstream: must be >= 0"):
        fj.parse_aircraft(raw)
    for bad, msg in ((-1.0, r"tail\.slipstream: must be >= 0, got -1\.0"),
                     (float("nan"), r"tail\.slipstream: .*finite")):
        with pytest.raises(fj.InputError, match=msg):
            fj.Surface(np.zeros(3), np.eye(3), c0=1.0, slipstream=bad, name="tail")
