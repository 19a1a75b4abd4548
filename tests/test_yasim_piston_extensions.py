"""The fitted extensions of YASim's piston engine (docs/model.md, equations 4.27 and 4.28,
flightjax's own): the throttle law enters the kernel as the throttle would (one aircraft
and a batch), it is fitted from YASim's line as log-scaled slopes, the friction from 0 as
an offset, and the config reads, writes and checks both. The laws themselves (values,
monotonicity, derivatives, bad input) are in tests/test_engine.py."""

import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._physics.engine import yasim_throttle_law

from .helpers import assert_identical_trees

ROOT = pathlib.Path(__file__).resolve().parents[1]
SLOPES = [1.6, 1.2, 0.8, 0.6]
N_STEPS, DT = 120, 1.0 / 60.0

YASIM_ENGINE = """[propeller.yasim_piston]
power = 119000.0
omega_rated = 282.74
min_throttle = 0.1
"""


def _text(extra=""):
    text = (ROOT / "configs" / "c172.toml").read_text()
    start = text.index("[propeller.engine]")
    end = text.index("\n\n", start) if "\n\n" in text[start:] else len(text)
    return text[:start] + YASIM_ENGINE + extra + text[end:]


def _with_slopes(ac, slopes):
    e = ac.engines
    return eqx.tree_at(lambda a: a.engines.throttle_slopes, ac,
                       jnp.broadcast_to(jnp.asarray(slopes, e.power.dtype),
                                        e.power.shape + (len(slopes),)))


@pytest.fixture(scope="module")
def c172():
    ac = fj.parse_aircraft(_text()).aircraft
    assert isinstance(ac.engines, fj.YasimPistonEngine)
    return ac, fj.trim(ac, 50.0, 1000.0)


def _throttle_series():
    # a ramp over most of the range, across the knots at 0.25, 0.5 and 0.75
    return jnp.linspace(0.15, 0.95, N_STEPS)


def test_the_law_acts_as_the_throttle_in_one_aircraft_and_a_batch(c172):
    """The aircraft with slopes flown at throttle t is the default aircraft flown at
    g(t) (the law enters nothing else), for one aircraft and for a batch whose aircraft
    have different slopes; 4 equal slopes are the default. Different compiled programs:
    rounding only (1e-16 per operation over 120 steps of a damped flight)."""
    ac, r = c172
    t = _throttle_series()
    controls = eqx.tree_at(lambda c: c.throttle, r.controls, t)
    ref = fj.simulate(ac, r.state, DT, N_STEPS, controls=controls)
    batch_slopes = [SLOPES, [1.0, 1.0, 1.0, 1.0], [0.5, 0.9, 1.3, 2.0]]
    singles = []
    for s in batch_slopes:
        got = fj.simulate(_with_slopes(ac, s), r.state, DT, N_STEPS, controls=controls)
        g = yasim_throttle_law(jnp.asarray(s), t)
        want = fj.simulate(ac, r.state, DT, N_STEPS,
                           controls=eqx.tree_at(lambda c: c.throttle, r.controls, g))
        for name in ("p_w", "v_w", "prop_omega"):
            np.testing.assert_allclose(getattr(got, name), getattr(want, name), rtol=1e-11,
                                       atol=1e-9)
        singles.append(got)
    # the law changes the flight: 0.3 rad/s and more of propeller speed
    assert np.max(np.abs(singles[0].prop_omega - ref.prop_omega)) > 0.3
    np.testing.assert_allclose(singles[1].prop_omega, ref.prop_omega, rtol=1e-12)
    acs = jax.tree.map(lambda *x: jnp.stack(x),
                       *[_with_slopes(ac, s) for s in batch_slopes])
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (3,) + x.shape), r.state)
    cb = jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x), (3, N_STEPS)), controls)
    out = fj.simulate_batch(acs, states, DT, N_STEPS, controls=cb)
    for b, single in enumerate(singles):
        for name in ("p_w", "v_w", "prop_omega"):
            np.testing.assert_allclose(getattr(out, name)[b], getattr(single, name),
                                       rtol=1e-11, atol=1e-9)


def test_the_slopes_are_fitted_from_yasims_line(c172):
    """Selecting `prop.engine.throttle_slopes[k]` fits log-scaled slopes from 1 (the flight
    unchanged); the derivative of the propeller's acceleration agrees in both modes and
    with central differences (step 1e-6 in the log: O(1e-12) truncation)."""
    ac, r = c172
    ac4 = _with_slopes(ac, [1.0] * 4)
    names = fj.coefficient_names(ac4)
    assert [n for n in names if "throttle_slopes" in n] == [
        f"prop.engine.throttle_slopes[{k}]" for k in range(4)]
    sp = fj.ParameterSpace(ac4, ["prop.engine.throttle_slopes[0]",
                                 "prop.engine.throttle_slopes[1]"])
    assert sp.transforms == ["log", "log"] and list(sp.nominal_values) == [1.0, 1.0]
    # YASim's line (one slope) has nothing to fit, and says how to get a law that has
    assert not any("throttle_slopes" in n for n in fj.coefficient_names(ac))
    with pytest.raises(fj.InputError, match=r"throttle_slopes = \[1\.0, 1\.0, 1\.0, 1\.0\]"):
        fj.ParameterSpace(ac, ["prop.engine.throttle_slopes*"])
    controls = eqx.tree_at(lambda c: c.throttle, r.controls, 0.4)

    @jax.jit
    def omega_rate(theta):
        a = sp.apply(theta)
        return fj.state_derivative(a, a.mass_properties(), r.state, controls,
                                   jnp.zeros(3)).prop_omega[0]

    theta = jnp.log(jnp.asarray([1.3, 0.8]))
    np.testing.assert_allclose(sp.values(theta), [1.3, 0.8], rtol=1e-15)
    fwd, rev = jax.jacfwd(omega_rate)(theta), jax.jacrev(omega_rate)(theta)
    np.testing.assert_allclose(fwd, rev, rtol=1e-10)
    eye = np.eye(2)
    fd = [(omega_rate(theta + 1e-6 * e) - omega_rate(theta - 1e-6 * e)) / 2e-6 for e in eye]
    np.testing.assert_allclose(fwd, fd, rtol=1e-6)
    # throttle 0.4 lies in the second interval: a steeper first interval raises g there,
    # a steeper second one too (both below 0.4), relative to the two above
    assert float(fwd[0]) > 0 and float(fwd[1]) > 0


def test_config_keys_round_trip_and_errors(c172):
    ac = fj.parse_aircraft(_text(f"throttle_slopes = {SLOPES}\n")).aircraft
    np.testing.assert_array_equal(ac.engines.throttle_slopes, [SLOPES])
    assert_identical_trees(fj.parse_aircraft(fj.format_aircraft(ac)).aircraft, ac)
    assert "throttle_slopes = [1.6, 1.2, 0.8, 0.6]" in fj.format_aircraft(ac)
    # the default is YASim's line and is not written
    assert "throttle_slopes" not in fj.format_aircraft(c172[0])
    np.testing.assert_array_equal(c172[0].engines.throttle_slopes, [[1.0]])
    for bad, msg in (("[]", r"throttle_slopes: expected a non-empty list of numbers"),
                     ("[1.0, -0.5]", r"throttle_slopes\[1\]: must be > 0, got -0\.5"),
                     ("[1.0, nan]", r"throttle_slopes\[1\]: must be finite, got nan"),
                     ("0.5", r"throttle_slopes: expected a non-empty list of numbers"),
                     (str([1.0] * 17), r"throttle_slopes: expected 1 to 16 numbers")):
        with pytest.raises(fj.ConfigError, match=msg):
            fj.parse_aircraft(_text(f"throttle_slopes = {bad}\n"))


def test_the_friction_is_fitted_from_zero_and_round_trips(c172):
    """`prop.engine.friction` is an offset from 0 kept >= 0 (YASim's engine unchanged); its
    derivative of the propeller's acceleration is -omega / I in both modes (the torque is
    linear in it); the config writes it only when it is not 0 and names a bad value."""
    ac, r = c172
    sp = fj.ParameterSpace(ac, ["prop.engine.friction"])
    assert sp.transforms == ["offset"] and list(sp.nominal_values) == [0.0]
    assert_identical_trees(sp.apply(jnp.zeros(1)), ac)

    def omega_rate(theta):
        a = sp.apply(theta)
        return fj.state_derivative(a, a.mass_properties(), r.state, r.controls,
                                   jnp.zeros(3)).prop_omega[0]

    theta = jnp.asarray([0.05])
    fwd, rev = jax.jacfwd(omega_rate)(theta), jax.jacrev(omega_rate)(theta)
    np.testing.assert_allclose(fwd, rev, rtol=1e-12)
    inertia = float(ac.propellers.inertia[0])
    omega = float(r.state.prop_omega[0])
    # the propeller's acceleration is the net torque over the rotor's inertia: -omega / I
    # (the engine's speed is the propeller's here: no gear ratio in the config)
    np.testing.assert_allclose(fwd, [-omega / inertia], rtol=1e-10)
    rubbing = sp.apply(theta)
    text = fj.format_aircraft(rubbing)
    assert "friction = 0.05" in text
    assert_identical_trees(fj.parse_aircraft(text).aircraft, rubbing)
    assert "friction" not in fj.format_aircraft(ac).split("[propeller.yasim_piston]")[1]
    for bad, msg in (("-0.5", r"friction: must be >= 0, got -0\.5"),
                     ("nan", r"friction: must be finite, got nan"),
                     ('"x"', r"friction: expected a number")):
        with pytest.raises(fj.ConfigError, match=msg):
            fj.parse_aircraft(_text(f"friction = {bad}\n"))
