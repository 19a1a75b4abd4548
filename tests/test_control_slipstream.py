"""The control slipstream (docs/model.md, equation 3.16a): the force of a control
deflection alone evaluated in the propeller's washed flow. Checked against an independent
construction from the whole-surface slipstream (section 3.10, itself checked in
tests/test_slipstream.py), the exact scaling on the propeller's axis, neutrality, both
autodiff modes, the singular points, batches, YASim's control map, configs and a fit.
The kernel against the test oracle: tests/test_kernel_oracle.py."""

import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
import flightjax.yasim as fy
from flightjax import manoeuvres as mn
from flightjax._identification.fit import fit
from flightjax._identification.parameters import Param, ParameterSpace
from flightjax._identification.twin import SENSOR_NOISE, synthetic_flight
from flightjax._physics import derivative as bk
from flightjax._physics.controls import SURFACE_CHANNELS
from flightjax._physics.propeller import slipstream_speed
from flightjax._physics.surface import with_control_slipstream_term, with_slipstream_term

from .helpers import assert_identical_trees, check_grads_compiled
from .test_parallel import _assert_close
from .test_slipstream import (
    SINGULAR_POINTS,
    TAIL_V,
    _deriv,
    _flight_state,
    _singular_point_derivatives,
    _tail_aircraft,
    tail_force,
)
from .yasim_helpers import SYNTHETIC, load_text

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def c172():
    return fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft


def _is(ac, *prefixes):
    return np.array([n.startswith(prefixes) for n in ac.surface_names])


def _with(ac, *, slipstream=None, control=None, prefixes=("htail", "fin")):
    """`ac` with the whole-surface slipstream (`slipstream`: per-surface values, the term
    on) and/or the control slipstream (`control`, a value on the surfaces named by
    `prefixes`, the term on for those)."""
    s = ac.surfaces
    if slipstream is not None:
        s = with_slipstream_term(s)
        s = eqx.tree_at(lambda x: x.slipstream, s, jnp.asarray(slipstream, s.c0.dtype))
    if control is not None:
        on = _is(ac, *prefixes)
        s = with_control_slipstream_term(s, np.flatnonzero(on))
        s = eqx.tree_at(lambda x: x.control_slipstream, s,
                        jnp.where(jnp.asarray(on), control, 0.0).astype(s.c0.dtype))
    return eqx.tree_at(lambda a: a.surfaces, ac, s)


def _loads(ac, state, controls):
    ld = fj.aircraft_loads(ac, ac.mass_properties(), state, controls, jnp.zeros(3))
    return np.concatenate([np.asarray(ld.force_b), np.asarray(ld.torque_b)])


#: The flight state's body velocity in this file's checks, m/s (sideslip and an angle).
V_B = (50.0, 1.5, 4.0)


def _scale(x):
    return 1e-12 * max(1.0, float(np.max(np.abs(x))))


@pytest.mark.parametrize("k_s, k_c", [(0.0, 0.9), (0.4, 0.5)])
def test_the_increment_is_the_deflections_force_in_the_washed_flow(c172, k_s, k_c):
    """The loads with the term equal an independent construction from the whole-surface
    slipstream: the aircraft with its controls at rest in the flow washed by ``k_s``,
    plus the change that the deflection makes to an aircraft whose controlled tail is
    washed by ``k_s + k_c`` (the elevator and rudder move only the tail, so nothing
    else changes between the two): ``L(delta) = L_ks(0) + L_ks+kc(delta) - L_ks+kc(0)``.
    Sideslip, rates and a stalled-free angle of attack make the surfaces' flows differ
    from the propeller axis; float64, so agreement to rounding."""
    tail = _is(c172, "htail", "fin")
    s = _flight_state(c172, V_B)
    deflected = fj.Controls(throttle=0.8, elevator=-0.3, rudder=0.4, aileron=0.0)
    rest = fj.Controls(throttle=0.8)
    on = _with(c172, slipstream=np.where(tail, k_s, 0.0), control=k_c)
    base = _with(c172, slipstream=np.where(tail, k_s, 0.0))
    more = _with(c172, slipstream=np.where(tail, k_s + k_c, 0.0))
    want = _loads(base, s, rest) + _loads(more, s, deflected) - _loads(more, s, rest)
    got = _loads(on, s, deflected)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=_scale(want))
    # and it is not the whole-surface slipstream: the tail's incidence lift is unwashed
    whole = _loads(more, s, deflected)
    assert np.max(np.abs(got - whole)) > 1.0
    # at rest the increment is zero: the loads are the base's
    np.testing.assert_allclose(_loads(on, s, rest), _loads(base, s, rest), rtol=1e-12,
                               atol=_scale(want))


def test_on_the_axis_the_deflection_gains_the_slipstreams_dynamic_pressure():
    """JSBSim's c172p structure: at zero angle on the propeller's axis the undeflected
    tail's force is unchanged and the deflection's increment scales with
    ``((V + k 2 v_i) / V)^2`` (the force law is homogeneous of degree 2 in the flow)."""
    V = TAIL_V
    rest, up = fj.Controls(throttle=0.8), fj.Controls(throttle=0.8, elevator=0.5)

    def tail_with(k):
        return _tail_aircraft(control_gain=(0.3, 0.0, 0.0, 0.0), control_slipstream=k)

    f_rest, thrust, rho = tail_force(tail_with(None), rest)
    dv = float(slipstream_speed(thrust, V, rho, 0.6))
    assert dv > 1.0
    f_up, _, _ = tail_force(tail_with(None), up)
    assert abs(f_up[2] - f_rest[2]) > 10.0            # the elevator makes a normal force
    for k in (1.0, 0.5):
        np.testing.assert_allclose(tail_force(tail_with(k), rest)[0], f_rest, rtol=1e-13,
                                   atol=1e-12)
        inc = tail_force(tail_with(k), up)[0] - f_rest
        np.testing.assert_allclose(inc, (f_up - f_rest) * ((V + k * dv) / V) ** 2,
                                   rtol=1e-12, atol=1e-10)


def test_neutral_at_zero_and_nothing_prepared_without_it(c172):
    """Without the term nothing is prepared for it; on at 0 (with or without the
    whole-surface slipstream) the derivative equals the term-off one to rounding."""
    assert c172.surfaces.control_slipstream_term == ()
    assert bk.prepare(c172).surfaces.increments is None
    r = fj.trim(c172, 55.0, 1000.0)
    c = eqx.tree_at(lambda c: c.rudder, r.controls, 0.2)
    zero = _with(c172, control=0.0)
    prep = bk.prepare(zero)
    n, m = c172.n_surfaces, int(_is(c172, "htail", "fin").sum())
    assert prep.surfaces.increments.n == n and prep.surfaces.half_c0.shape[0] == n + 2 * m
    _assert_close(_deriv(zero, r.state, c), _deriv(c172, r.state, c), rtol=1e-13,
                  what="control slipstream 0")
    k = np.where(_is(c172, "htail"), 0.7, 0.0)
    _assert_close(_deriv(_with(c172, slipstream=k, control=0.0), r.state, c),
                  _deriv(_with(c172, slipstream=k), r.state, c), rtol=1e-13,
                  what="with the whole-surface slipstream")
    # the trimmed elevator deflection is washed by a coefficient: the pitch changes
    d = _deriv(_with(c172, control=1.0), r.state, r.controls)
    assert abs(float(d.omega_b[1] - _deriv(c172, r.state, r.controls).omega_b[1])) > 0.01


def test_check_grads_in_both_modes(c172):
    """First-order gradients (forward and reverse) against finite differences in float64
    with respect to the control slipstream coefficients, the elevator gain, the velocity
    and the propeller speed."""
    ac = _with(c172, control=0.6)
    tail = jnp.asarray(np.flatnonzero(_is(c172, "htail", "fin")))
    c = fj.Controls(throttle=0.7, elevator=-0.2, rudder=0.1)
    base = _flight_state(ac, V_B)

    def f(k, gain, v_b, prop):
        a = eqx.tree_at(lambda a: (a.surfaces.control_slipstream, a.surfaces.control_gain),
                        ac, (ac.surfaces.control_slipstream.at[tail].set(k),
                             ac.surfaces.control_gain.at[tail, 0].set(
                                 ac.surfaces.control_gain[tail, 0] * gain)))
        s = eqx.tree_at(lambda s: (s.v_w, s.prop_omega), base, (v_b, prop))
        d = _deriv(a, s, c)
        return jnp.concatenate([d.v_w, d.omega_b, d.prop_omega])

    k = jnp.asarray(np.linspace(0.3, 0.9, len(tail)))
    args = (k, jnp.asarray(1.1), base.v_w, base.prop_omega)
    check_grads_compiled(f, args, order=1, modes=("fwd", "rev"), atol=1e-6, rtol=1e-6, eps=1e-5)
    g = jax.jit(jax.jacrev(f))(*args)
    assert np.all(np.isfinite(g)) and np.max(np.abs(g)) > 1e-3


@pytest.mark.parametrize("case", list(SINGULAR_POINTS))
def test_finite_gradients_at_the_singular_points(c172, case):
    """The slipstream's singular points (docs/model.md, section 7: zero thrust at zero
    airspeed, V = 0, negative thrust, V < 0), with the elevator deflected: the
    derivative's gradients with respect to the state and the coefficients are finite in
    both modes."""
    ac = _with(c172, control=0.8)
    v, prop, throttle = SINGULAR_POINTS[case]
    s = _flight_state(ac, v, (0.0, 0.0, 0.0), prop)
    c = fj.Controls(throttle=throttle, elevator=0.3, rudder=-0.2)
    g_k, g_s, f_k = _singular_point_derivatives(ac, s, c, "control_slipstream")
    for x in [g_k, f_k, *jax.tree.leaves(g_s)]:
        assert np.all(np.isfinite(np.asarray(x))), case


def test_a_batch_equals_one_aircraft_at_a_time(c172):
    """Per-aircraft coefficients and per-lane controls (the elementwise path) and a shared
    aircraft (the matrix-product path), in the batch layout, against one aircraft at a
    time."""
    rng = np.random.default_rng(3)
    B = 3
    ks = jnp.asarray(rng.uniform(0.0, 1.2, B))
    fleet = jax.vmap(lambda k: _with(c172, control=k))(ks)
    r = fj.trim(c172, 50.0, 1000.0)
    states = jax.tree.map(lambda x: jnp.stack([x] * B), r.state)
    states = eqx.tree_at(lambda s: s.omega_b, states, jnp.asarray(rng.normal(size=(B, 3))) * 0.1)
    elev = jnp.asarray(rng.uniform(-0.4, 0.4, B))
    c = eqx.tree_at(lambda c: c.elevator, r.controls, elev)

    def batched(acs, fleet_layout):
        prep = bk.prepare(acs, 1, fleet_layout, jnp.ones(()))
        channels = {k: (jnp.broadcast_to(v, (B,)) if k in SURFACE_CHANNELS else v)
                    for k, v in c.channels().items()}
        d = bk.derivative(prep, bk.to_lanes(states, 1), bk.frames(prep, channels),
                          jnp.zeros(3))
        return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), d)

    def one(a, i):
        ci = eqx.tree_at(lambda c: c.elevator, r.controls, elev[i])
        return _deriv(a, jax.tree.map(lambda x: x[i], states), ci)

    ref = jax.tree.map(lambda *x: jnp.stack(x), *[
        one(_with(c172, control=ks[i]), i) for i in range(B)])
    _assert_close(batched(fleet, True), ref, rtol=1e-12, what="per aircraft")
    shared = _with(c172, control=ks[0])
    ref0 = jax.tree.map(lambda *x: jnp.stack(x), *[one(shared, i) for i in range(B)])
    _assert_close(batched(shared, False), ref0, rtol=1e-12, what="shared")


def test_yasim_flaps_take_their_increment_from_the_control_map():
    """On a YASim aircraft the deflection is the control map's flap (the elevator is a
    flap on the hstab, docs/model.md, section 3.9): the same construction as above holds
    with YASim's extended law, and with the elevator at 0 the term changes nothing."""
    ac = fy.build(load_text(SYNTHETIC), fy.Solution(drag=0.02, lift=80.0), "cruise")
    stab = np.array([n.startswith("hstab") for n in ac.surface_names])
    assert stab.any() and ac.surfaces.extended
    s = _flight_state(ac, (60.0, 1.0, 3.0))
    rest, up = fj.Controls(throttle=0.7), fj.Controls(throttle=0.7, elevator=0.5)
    on = _with(ac, slipstream=np.zeros(ac.n_surfaces), control=0.8, prefixes=("hstab",))
    off = _with(ac, slipstream=np.zeros(ac.n_surfaces))
    more = _with(ac, slipstream=np.where(stab, 0.8, 0.0))
    want = _loads(off, s, rest) + _loads(more, s, up) - _loads(more, s, rest)
    got = _loads(on, s, up)
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=_scale(want))
    assert np.max(np.abs(got - _loads(off, s, up))) > 1.0
    np.testing.assert_allclose(_loads(on, s, rest), _loads(off, s, rest), rtol=1e-12,
                               atol=_scale(want))


def test_selecting_it_turns_it_on_for_those_surfaces_only(c172):
    space = ParameterSpace(c172, ["htail*.control_slipstream"])
    assert space.aircraft.surfaces.control_slipstream_term == tuple(
        np.flatnonzero(_is(c172, "htail")))
    assert not space.aircraft.surfaces.slipstream_term
    lo, hi = space.theta_bounds()
    assert lo[0] == 0.0 and hi[0] == np.inf    # kept >= 0: a fitted aircraft loads
    more = ParameterSpace(space.aircraft, ["fin*.control_slipstream"])
    assert more.aircraft.surfaces.control_slipstream_term == tuple(
        np.flatnonzero(_is(c172, "htail", "fin")))
    ac = more.apply(jnp.array([0.4]))
    assert np.all(np.asarray(ac.surfaces.control_slipstream)[_is(c172, "fin")] == 0.4)


def test_config_keys_errors_and_round_trip(c172):
    """``control_slipstream`` on a [[wing]] applies to its segments only; a saved aircraft
    writes it for those surfaces and loads back identical; bad values name the field."""
    text = (ROOT / "configs" / "c172.toml").read_text()
    tail = text.replace("lift_slope = 2.6 ", "control_slipstream = 0.9\nlift_slope = 2.6 ")
    ac = fj.parse_aircraft(tail).aircraft
    htail = _is(ac, "htail")
    assert ac.surfaces.control_slipstream_term == tuple(np.flatnonzero(htail))
    k = np.asarray(ac.surfaces.control_slipstream)
    assert np.all(k[htail] == 0.9) and np.all(k[~htail] == 0.0)
    saved = fj.format_aircraft(ac)
    assert saved.count("control_slipstream = ") == htail.sum()
    assert_identical_trees(fj.parse_aircraft(saved).aircraft, ac)
    for bad, msg in (("-0.5", r"wing\[1\]\.control_slipstream: must be >= 0, got -0\.5"),
                     ("nan", r"wing\[1\]\.control_slipstream: must be finite, got nan")):
        with pytest.raises(fj.ConfigError, match=msg):
            fj.parse_aircraft(tail.replace("control_slipstream = 0.9",
                                           f"control_slipstream = {bad}"))
    with pytest.raises(fj.InputError, match=r"tail\.control_slipstream: must be >= 0"):
        fj.Surface(np.zeros(3), np.eye(3), c0=1.0, control_slipstream=-1.0, name="tail")


# in the slow set (the suite's time): the fit's handling of a term it turns on is
# tests/test_slipstream.py's fit from zero (default run), and the selection and bounds
# are test_selecting_it_turns_it_on_for_those_surfaces_only above
@pytest.mark.slow
def test_the_coefficient_is_fitted_from_zero(c172):
    """Synthetic flights of a C172 whose elevator's deflection gains 0.8 of the
    slipstream; the fit starts from the config (no term) and recovers it."""
    truth = _with(c172, control=0.8, prefixes=("htail",))
    r = fj.trim(c172, 50.0, 1000.0)
    m = (mn.input_3211("elevator", 0.08, 0.5, 0.7) + mn.throttle_step(-0.25, 5.0)
         + mn.doublet("elevator", -0.08, 7.0, 1.0))
    data = synthetic_flight(truth, r.state, r.controls, m, 8.0, 0.02,
                            key=jax.random.PRNGKey(7))
    res = fit(c172, data, [Param("htail*.control_slipstream", bounds=(0.0, 2.0))], steps=20,
              segment_seconds=4.0, weights=SENSOR_NOISE)
    assert res.initial[0] == 0.0
    assert res.std_errors[0] < 0.05, res.table()
    assert res.values[0] == pytest.approx(0.8, abs=3 * res.std_errors[0]), res.table()
