"""The one physics kernel against the test oracle (``tests/oracle.py``, the readable
one-element formulation), in float64: for one aircraft and for batches of shared and
per-aircraft coefficients, in value and in both autodiff modes; and forward-mode autodiff
(``jax.jvp``, ``jax.jacfwd``) through :func:`flightjax.simulate_batch`.

Tolerances: the kernel and the oracle are different programs (components-first sums and
hand-written products against ``@`` and ``vmap``): they agree to a few ulps per operation,
~1e-14 of each channel's scale after the ~100 operations of a derivative; 1e-12 leaves two
orders of margin and still fails on any wrong term.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._physics import derivative as bk
from flightjax._physics.surface import YASIM_TERMS

from . import oracle
from .test_parallel import RTOL, _assert_close, _config, _controls, _fleet, _states, _with_governor

FIELDS = ("p_w", "v_w", "q_wb", "omega_b", "prop_omega", "prop_pitch")


def _kernel_one(ac, s, c, w):
    return fj.state_derivative(ac, ac.mass_properties(), s, c, w)


def _oracle_one(ac, s, c, w):
    return oracle.state_derivative(ac, ac.mass_properties(), s, c, w)


def _direction(ac, rng):
    """A random tangent of every inexact coefficient of `ac`, zero along YASim's surface
    terms and propeller fields: the oracle has the note's law only."""
    dac = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape)) * 0.01 * (1 + abs(x)),
                       eqx.filter(ac, eqx.is_inexact_array))
    dac = eqx.tree_at(lambda a: [getattr(a.surfaces, k) for k in YASIM_TERMS], dac,
                      [jnp.zeros_like(getattr(ac.surfaces, k)) for k in YASIM_TERMS])
    if ac.propellers is not None:  # YASim's propeller fields (its law's, the gear)
        extra = ("C_max", "gear_ratio", "manual_pitch")
        dac = eqx.tree_at(lambda a: [getattr(a.propellers, k) for k in extra], dac,
                          [jnp.zeros_like(getattr(ac.propellers, k)) for k in extra])
    return dac


def _batched(acs, states, controls, wind, fleet):
    """The kernel in the batch layout (lanes last; `fleet`: per-aircraft coefficients),
    returned batch first as the oracle's ``vmap``."""
    prep = bk.prepare(acs, 1, fleet)
    d = bk.derivative(prep, bk.to_lanes(states, 1), bk.frames(prep, controls.channels()),
                      wind.T)
    return jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), d)


def _tangents(f, ac, dac, states, c, wind, ds):
    """Per state: the jvp of ``f(ac, s, c, wind)`` along ``(dac, ds)``."""
    def one(s, ci, w, d_s):
        return jax.jvp(lambda a, s: f(a, s, ci, w), (ac, s), (dac, d_s))[1]
    return jax.jit(jax.vmap(one))(states, c, wind, ds)


def _cotangents(f, ac, states, c, wind, proj, pick):
    """Per state: the gradient of the projection ``sum(f(ac, s, c, wind) * proj)`` with
    respect to the aircraft (what ``pick`` takes of it) and the state."""
    def one(s, ci, w, p):
        def scalar(a, s):
            d = f(a, s, ci, w)
            return sum(jnp.sum(getattr(d, k) * getattr(p, k)) for k in FIELDS)
        g_a, g_s = jax.grad(scalar, argnums=(0, 1))(ac, s)
        return pick(g_a), g_s
    return jax.jit(jax.vmap(one))(states, c, wind, proj)


# the UAV in the slow set (the suite's time): its terms are the C172's (a propeller and
# surfaces); the glider is the case without propulsion
@pytest.mark.parametrize("name", ["c172", "glider", pytest.param("uav", marks=pytest.mark.slow)])
def test_one_aircraft_equals_the_oracle_in_value_and_both_modes(name):
    rng = np.random.default_rng(11)
    ac = _with_governor(_config(name))
    B = 24
    states = _states(ac, B, rng)
    c = jax.tree.map(lambda x: x[:, 0], _controls(B, rng))
    wind = jnp.asarray(rng.normal(size=(B, 3)) * 5.0)
    kern = jax.jit(jax.vmap(_kernel_one, in_axes=(None, 0, 0, 0)))
    orac = jax.jit(jax.vmap(_oracle_one, in_axes=(None, 0, 0, 0)))
    _assert_close(kern(ac, states, c, wind), orac(ac, states, c, wind), what=name)

    # both modes: the tangent along a random direction of the state and of every surface
    # coefficient (jvp), and the gradient of a random projection (vjp), for each state
    ds = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape)), states)
    dac = _direction(ac, rng)
    proj = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape)), states)
    _assert_close(*(_tangents(f, ac, dac, states, c, wind, ds) for f in (_kernel_one,
                                                                        _oracle_one)),
                  what=f"{name} jvp")
    (gk_c0, gk_s), (go_c0, go_s) = (
        _cotangents(f, ac, states, c, wind, proj, lambda g: g.surfaces.c0)
        for f in (_kernel_one, _oracle_one))
    _assert_close(gk_s, go_s, what=f"{name} vjp state")
    np.testing.assert_allclose(gk_c0, go_c0, rtol=RTOL,
                               atol=RTOL * float(np.max(np.abs(go_c0))))


# the shared layout in the slow set (the suite's time): its values against the one-aircraft
# kernel are tests/test_parallel.py's, its gradients through simulate_batch against
# simulate's test_parallel.py's checkpointing test and the forward-mode test below
@pytest.mark.parametrize("fleet", [pytest.param(False, marks=pytest.mark.slow), True])
def test_batched_kernel_equals_the_oracle_in_value_and_both_modes(fleet):
    """The kernel in the batch layout (lanes last; the aircraft shared or per aircraft)
    against ``vmap`` of the oracle, in value, jvp and vjp with respect to the states."""
    rng = np.random.default_rng(12)
    ac = _with_governor(_config("c172"))
    B = 16
    acs = _fleet(ac, B, rng) if fleet else ac
    states = _states(ac, B, rng)
    c = jax.tree.map(lambda x: x[:, 0], _controls(B, rng))
    wind = jnp.asarray(rng.normal(size=(B, 3)) * 5.0)
    ref = jax.vmap(_oracle_one, in_axes=(0 if fleet else None, 0, 0, 0))

    def batched(acs, states):
        return _batched(acs, states, c, wind, fleet)

    _assert_close(jax.jit(batched)(acs, states), jax.jit(ref)(acs, states, c, wind),
                  what="value")
    ds = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape)), states)
    t_k = jax.jit(lambda s, d: jax.jvp(lambda s: batched(acs, s), (s,), (d,))[1])(states, ds)
    t_o = jax.jit(lambda s, d: jax.jvp(lambda s: ref(acs, s, c, wind), (s,), (d,))[1])(
        states, ds)
    _assert_close(t_k, t_o, what="jvp")
    proj = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape)), states)

    def grad_of(f):
        def scalar(s):
            d = f(s)
            return sum(jnp.sum(getattr(d, k) * getattr(proj, k)) for k in FIELDS)
        return jax.jit(jax.grad(scalar))(states)

    _assert_close(grad_of(lambda s: batched(acs, s)), grad_of(lambda s: ref(acs, s, c, wind)),
                  what="vjp")


def test_forward_mode_through_simulate_batch_matches_grad_and_finite_differences():
    """``jax.jvp`` and ``jax.jacfwd`` through :func:`flightjax.simulate_batch` (a shared
    C172-like aircraft, constant controls, 4 aircraft) equal ``jax.jacrev`` and central
    differences of the final altitudes with respect to the wing's c0 scale."""
    ac = _config("c172")
    r = fj.trim(ac, 55.0, 1000.0)
    B, n, dt = 4, 40, 0.01
    dv = jnp.asarray(np.random.default_rng(3).normal(size=(B, 3)))
    states = jax.vmap(lambda d: eqx.tree_at(lambda s: s.v_w, r.state, r.state.v_w + d))(dv)

    def heights(k):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * k)
        return -fj.simulate_batch(a, states, dt, n, controls=r.controls,
                                  devices=1).p_w[:, -1, 2]

    _, t = jax.jvp(heights, (1.0,), (1.0,))
    jf = jax.jacfwd(heights)(1.0)
    jr = jax.jacrev(heights)(1.0)
    h = 1e-5
    fd = (heights(1.0 + h) - heights(1.0 - h)) / (2 * h)
    np.testing.assert_allclose(t, jf, rtol=1e-12)
    np.testing.assert_allclose(jf, jr, rtol=1e-10)
    # central differences: O(h^2) truncation and ~1e-16 |height| / h rounding (~1e-8)
    np.testing.assert_allclose(jf, fd, rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(np.asarray(jf)) > 1e-3)


def _washed(ac):
    """`ac` with the propeller slipstream (docs/model.md, section 3.10) on the tail."""
    from flightjax._physics.surface import with_slipstream_term

    k = jnp.asarray([0.8 if n.startswith("htail") else 0.5 if n.startswith("fin") else 0.0
                     for n in ac.surface_names])
    ac = eqx.tree_at(lambda a: a.surfaces, ac, with_slipstream_term(ac.surfaces))
    return eqx.tree_at(lambda a: a.surfaces.slipstream, ac, k)


def _term_equals_oracle(ac, without, field, seed, what, other):
    """A surface term of `ac` (its coefficient `surfaces.<field>`) against the oracle:
    values (and that `without` the term they differ), the tangent along the state and
    every coefficient (the term's included), and the gradient with respect to the term's
    coefficients, `other`'s pick of the aircraft and the state."""
    rng = np.random.default_rng(seed)
    B = 24
    states = _states(ac, B, rng)
    c = jax.tree.map(lambda x: x[:, 0], _controls(B, rng))
    wind = jnp.asarray(rng.normal(size=(B, 3)) * 5.0)
    kern = jax.jit(jax.vmap(_kernel_one, in_axes=(None, 0, 0, 0)))
    orac = jax.jit(jax.vmap(_oracle_one, in_axes=(None, 0, 0, 0)))
    d_k, d_o = kern(ac, states, c, wind), orac(ac, states, c, wind)
    _assert_close(d_k, d_o, what=what)
    assert not np.allclose(d_o.omega_b, orac(without, states, c, wind).omega_b)

    ds = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape)), states)
    dac = eqx.tree_at(lambda a: getattr(a.surfaces, field), _direction(ac, rng),
                      jnp.asarray(rng.normal(size=ac.n_surfaces)))
    _assert_close(*(_tangents(f, ac, dac, states, c, wind, ds) for f in (_kernel_one,
                                                                        _oracle_one)),
                  what=f"{what} jvp")
    proj = jax.tree.map(lambda x: jnp.asarray(rng.normal(size=x.shape)), states)
    ((gk_k, gk_r), gk_s), ((go_k, go_r), go_s) = (
        _cotangents(f, ac, states, c, wind, proj,
                    lambda g: (getattr(g.surfaces, field), other(g)))
        for f in (_kernel_one, _oracle_one))
    _assert_close(gk_s, go_s, what=f"{what} vjp state")
    for a, b in ((gk_k, go_k), (gk_r, go_r)):
        assert np.all(np.isfinite(a)) and np.max(np.abs(b)) > 0
        np.testing.assert_allclose(a, b, rtol=RTOL, atol=RTOL * float(np.max(np.abs(b))))


# in the slow set (the suite's time): the default run's control-slipstream test below has
# this washed tail too (values, the tangent along every coefficient, the slipstream's
# included, the gradient with respect to the state), and tests/test_slipstream.py's
# check_grads covers the gradient with respect to the slipstream coefficients
@pytest.mark.slow
def test_the_slipstream_kernel_equals_the_oracle_in_value_and_both_modes():
    """The C172-like with a washed tail: values, the tangent along the state and every
    coefficient the oracle has (the slipstream coefficients included), and the gradient
    with respect to the slipstream coefficients, the propeller radius and the state."""
    plain = _with_governor(_config("c172"))
    _term_equals_oracle(_washed(plain), plain, "slipstream", 13, "slipstream",
                        lambda g: g.propellers.radius)


def _rated(ac):
    """`ac` with the rate factor (docs/model.md, section 3.12) on: 1.6 on the tail, 0.6 on
    the wing, 1 elsewhere."""
    from flightjax._physics.surface import with_rate_term

    k = jnp.asarray([1.6 if n.startswith(("htail", "fin")) else 0.6 if n.startswith("wing")
                     else 1.0 for n in ac.surface_names])
    ac = eqx.tree_at(lambda a: a.surfaces, ac, with_rate_term(ac.surfaces))
    return eqx.tree_at(lambda a: a.surfaces.rate_factor, ac, k)


# in the slow set (the suite's time): the default run's control-slipstream test below has
# these rate factors too (values, the tangent along every coefficient, the gradient with
# respect to the rate factors and the state)
@pytest.mark.slow
def test_the_rate_factor_kernel_equals_the_oracle_in_value_and_both_modes():
    """The C172-like with rate factors (and the slipstream: both columns of the surface
    matrix at once): values, the tangent along the state and every coefficient (the rate
    factors included), and the gradient with respect to the rate factors, the drag areas
    and the state."""
    washed = _washed(_with_governor(_config("c172")))
    _term_equals_oracle(_rated(washed), washed, "rate_factor", 15, "rate factor",
                        lambda g: g.surfaces.c0)


def _controlled(ac):
    """`ac` with the control slipstream (docs/model.md, equation 3.16a) on the tail: 1.0
    on the horizontal tail's deflection, 0.6 on the rudder's."""
    from flightjax._physics.surface import with_control_slipstream_term

    k = [1.0 if n.startswith("htail") else 0.6 if n.startswith("fin") else 0.0
         for n in ac.surface_names]
    on = [i for i, x in enumerate(k) if x]
    ac = eqx.tree_at(lambda a: a.surfaces, ac,
                     with_control_slipstream_term(ac.surfaces, on))
    return eqx.tree_at(lambda a: a.surfaces.control_slipstream, ac, jnp.asarray(k))


def test_the_control_slipstream_kernel_equals_the_oracle_in_value_and_both_modes():
    """The C172-like with every surface term of flightjax at once: the whole-surface
    slipstream, the rate factors and the control slipstream on the tail (the kernel's
    extra elements): values, the tangent along the state and every coefficient (the
    terms' included), and the gradient with respect to the control slipstream
    coefficients, the rate factors and the state."""
    rated = _rated(_washed(_with_governor(_config("c172"))))
    _term_equals_oracle(_controlled(rated), rated, "control_slipstream", 17,
                        "control slipstream", lambda g: g.surfaces.rate_factor)


@pytest.mark.parametrize("fleet", [False, True])
def test_the_batched_rate_factor_kernel_equals_the_oracle(fleet):
    """The batch layout with rate factors: shared (the matrix-product path) and per
    aircraft (the elementwise path), against the oracle."""
    rng = np.random.default_rng(16)
    ac = _rated(_with_governor(_config("c172")))
    B = 16
    acs = ac
    if fleet:
        acs = jax.vmap(lambda k: eqx.tree_at(lambda a: a.surfaces.rate_factor, ac,
                                             ac.surfaces.rate_factor * k))(
            jnp.asarray(rng.uniform(0.5, 1.5, (B, 1))))
    states = _states(ac, B, rng)
    shared_c = fj.Controls(throttle=0.6, elevator=-0.2, aileron=0.1, rudder=0.05, flaps=0.3)
    ci = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,)), shared_c)
    wind = jnp.asarray(rng.normal(size=(B, 3)) * 5.0)
    ref = jax.vmap(_oracle_one, in_axes=(0 if fleet else None, 0, 0, 0))
    _assert_close(jax.jit(lambda a, s: _batched(a, s, shared_c, wind, fleet))(acs, states),
                  jax.jit(ref)(acs, states, ci, wind), what="rate factor batch")


@pytest.mark.parametrize("fleet", [False, True])
def test_the_batched_slipstream_kernel_equals_the_oracle(fleet):
    """The batch layout with the slipstream (shared aircraft: the matrix-product path with
    the slipstream's columns; per aircraft: the elementwise path) against the oracle."""
    rng = np.random.default_rng(14)
    ac = _washed(_with_governor(_config("c172")))
    B = 16
    acs = _fleet(ac, B, rng) if fleet else ac
    if fleet:
        acs = eqx.tree_at(lambda a: a.surfaces.slipstream, acs, acs.surfaces.slipstream
                          * jnp.asarray(rng.uniform(0.5, 1.5, (B, 1))))
    states = _states(ac, B, rng)
    c = jax.tree.map(lambda x: x[:, 0], _controls(B, rng))
    shared_c = fj.Controls(throttle=0.6, elevator=-0.2, aileron=0.1, rudder=0.05, flaps=0.3)
    wind = jnp.asarray(rng.normal(size=(B, 3)) * 5.0)
    for controls, what in ((c, "per-aircraft controls"), (shared_c, "shared controls")):
        ci = controls if controls is c else jax.tree.map(
            lambda x: jnp.broadcast_to(x, (B,)), controls)
        ref = jax.vmap(_oracle_one, in_axes=(0 if fleet else None, 0, 0, 0))

        def batched(acs, states, controls=controls):
            return _batched(acs, states, controls, wind, fleet)

        _assert_close(jax.jit(batched)(acs, states), jax.jit(ref)(acs, states, ci, wind),
                      what=f"slipstream {what}")
