"""The rate factor (docs/model.md, section 3.12, a flightjax extension): the neutral
default, what it scales (the rotation's flow at a surface, not the torque's lever arm),
the damping derivatives it moves, fitting it from 1, and the config's keys. The kernel
against the oracle with the term on is in tests/test_kernel_oracle.py."""

import pathlib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._physics import derivative as bk
from flightjax._physics.surface import with_rate_term

from .helpers import assert_identical_trees

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def c172():
    ac = fj.load_aircraft(ROOT / "configs" / "c172.toml").aircraft
    return ac, fj.trim(ac, 55.0, 1000.0)


def _rated(ac, tail=1.0, wing=1.0):
    k = jnp.asarray([tail if n.startswith(("htail", "fin")) else wing if n.startswith("wing")
                     else 1.0 for n in ac.surface_names])
    ac = eqx.tree_at(lambda a: a.surfaces, ac, with_rate_term(ac.surfaces))
    return eqx.tree_at(lambda a: a.surfaces.rate_factor, ac, k)


def _deriv(ac, s, c):
    return fj.state_derivative(ac, ac.mass_properties(), s, c, jnp.zeros(3))


def test_neutral_default_leaves_the_dynamics_unchanged(c172):
    """A config without `rate_factor` prepares nothing for it; the term on at factors of 1
    gives the same derivative to rounding, at a state that rotates."""
    ac, r = c172
    assert not ac.surfaces.rate_term and np.all(np.asarray(ac.surfaces.rate_factor) == 1)
    assert bk.prepare(ac).surfaces.rate is None
    s = eqx.tree_at(lambda s: s.omega_b, r.state, jnp.array([0.3, -0.2, 0.1]))
    a, b = _deriv(ac, s, r.controls), _deriv(_rated(ac), s, r.controls)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-12)


def test_it_scales_the_rotations_flow_not_the_lever_arm(c172):
    """Without rotation nothing changes; a rate factor k on every surface gives the
    forces of the unrated aircraft at k times the rate (the flow is the rotation's only
    way in), while the torque keeps the true lever arms (the same forces, the same
    moments): so the loads at (omega, k) equal the unrated loads at k omega."""
    ac, r = c172
    mp = ac.mass_properties()
    still = eqx.tree_at(lambda s: s.omega_b, r.state, jnp.zeros(3))
    k = 0.7
    rated = eqx.tree_at(lambda a: a.surfaces.rate_factor, _rated(ac),
                        jnp.full(ac.n_surfaces, k))
    no_props = rated.replace(propellers=None, engines=None, propeller_names=())
    plain = ac.replace(propellers=None, engines=None, propeller_names=())
    la = fj.aircraft_loads(no_props, mp, still, r.controls, jnp.zeros(3))
    lb = fj.aircraft_loads(plain, mp, still, r.controls, jnp.zeros(3))
    np.testing.assert_allclose(la.force_b, lb.force_b, rtol=1e-13)
    w = jnp.array([0.4, -0.3, 0.2])
    spin = eqx.tree_at(lambda s: s.omega_b, still, w)
    slow = eqx.tree_at(lambda s: s.omega_b, still, k * w)
    la = fj.aircraft_loads(no_props, mp, spin, r.controls, jnp.zeros(3))
    lb = fj.aircraft_loads(plain, mp, slow, r.controls, jnp.zeros(3))
    np.testing.assert_allclose(la.force_b, lb.force_b, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(la.torque_b, lb.torque_b, rtol=1e-12, atol=1e-9)


def test_tail_and_wing_factors_move_the_damping_derivatives(c172):
    """A tail factor raises the pitch damping M_q and leaves the static stability M_w; a
    wing factor below 1 lowers the roll damping L_p and the adverse yaw N_p."""
    ac, r = c172
    idx = {n: i for i, n in enumerate(fj.linearize(ac, r.state, r.controls).states)}

    def d(a, row, col):
        return fj.linearize(a, r.state, r.controls).A[idx[row], idx[col]]

    base = {rc: d(ac, *rc) for rc in (("q", "q"), ("q", "w"), ("p", "p"), ("r", "p"))}
    tail = _rated(ac, tail=1.6)
    assert d(tail, "q", "q") < 1.4 * base[("q", "q")] < 0  # more damping
    assert d(tail, "q", "w") == pytest.approx(base[("q", "w")], rel=1e-12)
    wing = _rated(ac, wing=0.6)
    assert 0.7 * base[("p", "p")] < d(wing, "p", "p") < 0  # less damping
    assert abs(d(wing, "r", "p")) < 0.7 * abs(base[("r", "p")])


def test_the_rate_factor_is_fitted_from_one(c172):
    """Selecting `htail*.rate_factor` turns the term on at 1 (the dynamics unchanged) and
    moves it as a scale factor; its derivative agrees in both autodiff modes."""
    ac, r = c172
    sp = fj.ParameterSpace(ac, ["htail*.rate_factor"])
    assert sp.aircraft.surfaces.rate_term and sp.transforms == ["log"]
    assert sp.nominal_values[0] == 1.0
    s = eqx.tree_at(lambda s: s.omega_b, r.state, jnp.array([0.0, 0.2, 0.0]))

    @jax.jit
    def pitch_accel(t):
        a = sp.apply(t)
        return _deriv(a, s, r.controls).omega_b[1]

    t = jnp.array([np.log(1.5)])
    assert sp.values(t)[0] == pytest.approx(1.5)
    fwd, rev = jax.jacfwd(pitch_accel)(t), jax.jacrev(pitch_accel)(t)
    fd = (pitch_accel(t + 1e-6) - pitch_accel(t - 1e-6)) / 2e-6
    assert float(fwd[0]) < 0  # more damping against the pitch rate
    np.testing.assert_allclose(fwd, rev, rtol=1e-10)
    np.testing.assert_allclose(fwd, fd, rtol=1e-6)


def test_config_rate_factor_keys_errors_and_round_trip(c172):
    text = (ROOT / "configs" / "c172.toml").read_text()
    tail = text.replace("lift_slope = 2.6 ", "rate_factor = 1.5\nlift_slope = 2.6 ")
    ac = fj.parse_aircraft(tail).aircraft
    assert ac.surfaces.rate_term
    k = np.asarray(ac.surfaces.rate_factor)
    htail = np.array([n.startswith("htail") for n in ac.surface_names])
    assert np.all(k[htail] == 1.5) and np.all(k[~htail] == 1.0)
    assert_identical_trees(fj.parse_aircraft(fj.format_aircraft(ac)).aircraft, ac)
    for bad, msg in (("-0.5", r"wing\[1\]\.rate_factor: must be >= 0, got -0\.5"),
                     ("nan", r"wing\[1\]\.rate_factor: must be finite, got nan")):
        with pytest.raises(fj.ConfigError, match=msg):
            fj.parse_aircraft(tail.replace("rate_factor = 1.5", f"rate_factor = {bad}"))
    with pytest.raises(fj.InputError, match=r"tail\.rate_factor: must be >= 0, got -1\.0"):
        fj.Surface(np.zeros(3), np.eye(3), c0=1.0, rate_factor=-1.0, name="tail")
