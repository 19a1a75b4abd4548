"""Batched kernel, simulate_batch, sharding over devices, the compilation cache.

Equality with the oracle (``tests/oracle.py``) and across layouts (one aircraft, a batch of
lanes, chunks, devices) is checked in float64 to 1e-12 relative: these are different
compiled programs (matrix products over the batch, precomputed stall constants,
exp(y log x) for the atmosphere's power law, other partitions and fusions), which agree to
rounding, not bitwise; XLA promises no more (docs/reliability.md, "Determinism").
"""

import functools
import os
import pathlib
import re
import subprocess
import sys
import textwrap

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax as fj
from flightjax._analysis.sweep import _polar_traced
from flightjax._physics import derivative as bk
from flightjax._rollout.rollout import rollout

ROOT = pathlib.Path(__file__).resolve().parents[1]
RTOL = 1e-12


def _config(name):
    return fj.load_aircraft(ROOT / "configs" / f"{name}.toml").aircraft


def _with_governor(ac):
    """The aircraft with a constant-speed propeller (exercises the governor and pitch)."""
    if ac.propellers is None:
        return ac
    p = ac.propellers
    return eqx.tree_at(lambda a: (a.propellers.governor_gain, a.propellers.omega_target), ac,
                       (jnp.full_like(p.J0, 0.5), jnp.where(p.omega_target > 0,
                                                            p.omega_target, 200.0)))


def _fleet(ac, B, rng):
    """B variants of `ac`: drag/lift scales, stall angles and masses perturbed."""
    def one(sc0, scz, sa, sm):
        a = eqx.tree_at(lambda a: (a.surfaces.c0, a.surfaces.cz, a.surfaces.stall_alpha,
                                   a.masses), ac,
                        (ac.surfaces.c0 * sc0, ac.surfaces.cz * scz,
                         ac.surfaces.stall_alpha * sa, ac.masses * sm))
        return a
    n_s, n_m = ac.n_surfaces, ac.n_masses
    return jax.vmap(one)(jnp.asarray(rng.uniform(0.7, 1.3, (B, n_s))),
                         jnp.asarray(rng.uniform(0.7, 1.3, (B, n_s))),
                         jnp.asarray(rng.uniform(0.5, 1.5, (B, n_s, 1))),
                         jnp.asarray(rng.uniform(0.8, 1.2, (B, n_m))))


def _states(ac, B, rng):
    """Every regime: forward flight, stall, sideslip, reverse and edgewise flow, zero wind,
    spinning, stopped and windmilling propellers, pitch states off their reference."""
    speed = rng.uniform(0.0, 70.0, B)
    d = rng.normal(size=(B, 3))
    d[: B // 2] = [1.0, 0.0, 0.0] + 0.6 * d[: B // 2]       # mostly forward, up to stall
    v = d / np.linalg.norm(d, axis=1, keepdims=True) * speed[:, None]
    v[0] = 0.0                                                 # at rest in still air
    v[1] = [0.0, 0.0, 12.0]                                    # edgewise for level surfaces
    v[2] = [-30.0, 0.0, 2.0]                                   # tail first
    q = rng.normal(size=(B, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[:3] = [1.0, 0.0, 0.0, 0.0]
    n_p = ac.n_propellers
    omega_p = rng.uniform(0.0, 300.0, (B, n_p))
    omega_p[3:6] = 0.0                                         # stopped (windmilling start)
    return fj.State(p_w=jnp.asarray(np.c_[rng.normal(size=(B, 2)), -rng.uniform(0, 9000, B)]),
                    v_w=jnp.asarray(v), q_wb=jnp.asarray(q),
                    omega_b=jnp.asarray(rng.normal(size=(B, 3))),
                    prop_omega=jnp.asarray(omega_p),
                    prop_pitch=jnp.asarray(rng.uniform(-0.5, 0.5, (B, n_p))))


def _controls(B, rng, n_steps=None):
    shape = (B, 1) if n_steps is None else (B, n_steps)
    u = lambda lo, hi: jnp.asarray(rng.uniform(lo, hi, shape))  # noqa: E731
    c = fj.Controls(throttle=u(0, 1), elevator=u(-1, 1), aileron=u(-1, 1),
                    rudder=u(-1, 1), flaps=u(0, 1), prop_speed_target=u(-50, 250),
                    prop_feather=u(0, 0.3))
    return jax.tree.map(lambda x: jnp.broadcast_to(x, shape), c)  # trims etc. per aircraft


def _assert_close(a, b, rtol=RTOL, what=""):
    for name in ("p_w", "v_w", "q_wb", "omega_b", "prop_omega", "prop_pitch"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.shape == y.shape, (what, name, x.shape, y.shape)
        scale = np.max(np.abs(y)) if y.size else 1.0
        np.testing.assert_allclose(x, y, rtol=rtol, atol=rtol * max(scale, 1.0),
                                   err_msg=f"{what} {name}")


# in the default run: the C172-like in both layouts (coefficients shared by the batch and
# per aircraft), the glider (no propeller) shared, the UAV (electric motor) per aircraft;
# the other two combinations in the slow set (each config's own terms and each layout are
# covered by the default run; tests/test_kernel_oracle.py checks all three configs too)
_DERIVATIVE_SLOW = {("glider", True), ("uav", False)}


@pytest.mark.parametrize("name, fleet", [
    pytest.param(n, f, marks=pytest.mark.slow) if (n, f) in _DERIVATIVE_SLOW else (n, f)
    for f in (False, True) for n in ("c172", "glider", "uav")])
def test_batched_derivative_matches_state_derivative(name, fleet):
    rng = np.random.default_rng(1)
    ac = _with_governor(_config(name))
    B = 48
    acs = _fleet(ac, B, rng) if fleet else ac
    states = _states(ac, B, rng)
    c = _controls(B, rng)
    c1 = jax.tree.map(lambda x: x[:, 0], c)
    wind = jnp.asarray(rng.normal(size=(B, 3)) * 5.0)

    def ref_one(a, s, ci, w):
        return fj.state_derivative(a, a.mass_properties(), s, ci, w)

    ref = jax.jit(jax.vmap(ref_one, in_axes=(0 if fleet else None, 0, 0, 0)))(
        acs, states, c1, wind)

    @jax.jit  # one compiled program each (op-by-op dispatch of the kernel is slow)
    def batched(acs, states, c1, wind, one):
        prep = bk.prepare(acs, 1, fleet, one)
        return bk.derivative(prep, bk.to_lanes(states, 1), bk.frames(prep, c1.channels()),
                             wind.T)

    d = batched(acs, states, c1, wind, jnp.ones(()))
    _assert_close(jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), d), ref, what=name)


def test_batched_derivative_shared_frames_and_single_aircraft():
    """The matrix-product path (frames shared by the batch) and the one-aircraft layout
    (surfaces as the lanes) agree with the reference too."""
    rng = np.random.default_rng(2)
    ac = _with_governor(_config("c172"))
    states = _states(ac, 16, rng)
    c = fj.Controls(throttle=0.6, elevator=-0.2, aileron=0.1, rudder=0.05, flaps=0.3)
    mp = ac.mass_properties()
    ref = jax.jit(jax.vmap(lambda s: fj.state_derivative(ac, mp, s, c, jnp.zeros(3))))(states)

    @functools.partial(jax.jit, static_argnums=2)
    def batched(s, one, n_lanes):
        prep = bk.prepare(ac, n_lanes, False, one)
        return bk.derivative(prep, s, bk.frames(prep, c.channels()), jnp.zeros(3))

    d = batched(bk.to_lanes(states, 1), jnp.ones(()), 1)
    _assert_close(jax.tree.map(lambda x: jnp.moveaxis(x, -1, 0), d), ref, what="shared")
    for i in (0, 2, 7):
        s = jax.tree.map(lambda x, i=i: x[i], states)
        d0 = batched(s, jnp.ones(()), 0)
        _assert_close(d0, jax.tree.map(lambda x, i=i: x[i], ref), what=f"single {i}")


def test_density_matches_isa():
    h = jnp.linspace(-500.0, 90000.0, 4001)
    np.testing.assert_allclose(bk.density(h), fj.isa(h).density, rtol=1e-13)


def test_simulate_batch_matches_simulate():
    rng = np.random.default_rng(3)
    ac = _config("c172")
    r = fj.trim(ac, 55.0, 1000.0)
    B, n = 6, 120
    d = jnp.asarray(rng.normal(size=(B, 3)))
    states = jax.vmap(lambda dv, dw: eqx.tree_at(lambda s: (s.v_w, s.omega_b), r.state,
                                                 (r.state.v_w + dv, dw * 0.2)))(d, d)
    # per-aircraft control series around the trim, a gust per aircraft
    base = jax.tree.map(lambda x: jnp.broadcast_to(x, (B, n)), r.controls)
    controls = eqx.tree_at(lambda c: c.elevator, base,
                           base.elevator + 0.1 * jnp.sin(jnp.arange(n) / 10.0)[None])
    wind = jnp.asarray(rng.normal(size=(B, n, 3)))
    out = fj.simulate_batch(ac, states, 0.01, n, controls=controls, wind_w=wind)
    ref = jax.vmap(lambda s, c, w: fj.simulate(ac, s, 0.01, n, controls=c, wind_w=w))(
        states, controls, wind)
    _assert_close(out, ref, rtol=1e-11, what="series")
    # recorded every 5th step; a batch of aircraft; constant controls shared by the batch
    fleet = _fleet(ac, B, rng)
    out = fj.simulate_batch(fleet, states, 0.01, n, controls=r.controls, save_every=5,
                            aircraft_per_chunk=4)
    ref = jax.vmap(lambda a, s: fj.simulate(a, s, 0.01, n, controls=r.controls))(fleet, states)
    _assert_close(out, jax.tree.map(lambda x: x[:, ::5], ref), rtol=1e-11, what="fleet")
    # one aircraft: the single-lane layout
    out1 = fj.simulate_batch(ac, jax.tree.map(lambda x: x[:1], states), 0.01, n,
                             controls=r.controls)
    ref1 = fj.simulate(ac, jax.tree.map(lambda x: x[0], states), 0.01, n, controls=r.controls)
    _assert_close(jax.tree.map(lambda x: x[0], out1), ref1, rtol=1e-11, what="single")


def _c172_batch_and_target(B=3, n=60):
    ac = _config("c172")
    r = fj.trim(ac, 55.0, 1000.0)
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), r.state)
    target = fj.simulate(ac, r.state, 0.01, n, controls=r.controls).p_w + 0.5
    return ac, r, states, target


def test_gradient_with_checkpointing_matches_simulate():
    n = 60
    ac, r, states, target = _c172_batch_and_target(n=n)

    def loss_batch(c0, every):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, c0)
        t = fj.simulate_batch(a, states, 0.01, n, controls=r.controls, checkpoint_every=every)
        return jnp.mean((t.p_w - target[None]) ** 2)

    def loss_ref(c0):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, c0)
        t = fj.simulate(a, r.state, 0.01, n, controls=r.controls)
        return jnp.mean((t.p_w - target) ** 2)

    g_ref = jax.grad(loss_ref)(ac.surfaces.c0)
    # checkpointed every 10 steps (the gradient through simulate_batch without
    # checkpointing is test_kernel_oracle's forward-mode/grad/finite-difference test)
    g = jax.grad(loss_batch)(ac.surfaces.c0, 10)
    np.testing.assert_allclose(g, g_ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(g_ref)))


def _assert_last_state_gradients(ac, r, states, target, n, everies):
    """The gradient of a loss on the last state (save_every = n) through simulate_batch,
    checkpointed every `everies` steps, equals simulate's."""
    def last_batch(c0, every):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, c0)
        t = fj.simulate_batch(a, states, 0.01, n, controls=r.controls, save_every=n,
                              checkpoint_every=every)
        return jnp.mean((t.p_w[:, -1] - target[-1]) ** 2)

    def last_ref(c0):
        a = eqx.tree_at(lambda a: a.surfaces.c0, ac, c0)
        return jnp.mean((fj.simulate(a, r.state, 0.01, n, controls=r.controls).p_w[-1]
                         - target[-1]) ** 2)

    g_ref = jax.grad(last_ref)(ac.surfaces.c0)
    for every in everies:
        g = jax.grad(last_batch)(ac.surfaces.c0, every)
        np.testing.assert_allclose(g, g_ref, rtol=1e-10, atol=1e-12 * np.max(np.abs(g_ref)))


@pytest.mark.slow  # the suite's time (two more compiled gradients of simulate_batch)
def test_gradient_of_the_last_state_with_checkpoint_segments_inside_the_interval():
    """A loss on the last state only (save_every = n_steps): segments of 6 steps inside
    the one recorded interval, and one segment of the whole horizon."""
    n = 60
    _assert_last_state_gradients(*_c172_batch_and_target(n=n), n, (6, n))


@pytest.mark.slow  # the suite's time: four compiled gradients (about 100 s on 2 cores)
def test_checkpointed_gradient_memory_grows_like_the_root_of_the_horizon():
    """XLA's temporary memory of the compiled gradient of a loss on the last state: with
    segments of K ~ sqrt(n) steps it grows like n / K + K (x4 from 64 to 1024 steps),
    without them like n (x16); the bound between, x8, separates the two."""
    ac = _config("uav")
    r = fj.trim(ac, 16.0, 100.0)
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (2,) + x.shape), r.state)

    def temp(n, every):
        def loss(c0):
            a = eqx.tree_at(lambda a: a.surfaces.c0, ac, c0)
            t = fj.simulate_batch(a, states, 0.01, n, controls=r.controls, save_every=n,
                                  checkpoint_every=every)
            return jnp.sum(t.p_w[:, -1] ** 2)

        compiled = jax.jit(jax.grad(loss)).lower(ac.surfaces.c0).compile()
        return compiled.memory_analysis().temp_size_in_bytes

    assert temp(1024, 32) / temp(64, 8) < 8
    assert temp(1024, None) / temp(64, None) > 8


def test_no_retrace_for_new_values():
    ac = _config("uav")
    r = fj.trim(ac, 16.0, 100.0)
    states = jax.tree.map(lambda x: jnp.broadcast_to(x, (8,) + x.shape), r.state)
    fj.simulate_batch(ac, states, 0.01, 7, controls=r.controls)
    n = eqx.debug.get_num_traces(rollout)
    moved = eqx.tree_at(lambda s: s.p_w, states, states.p_w + 1.0)
    fj.simulate_batch(ac, moved, 0.02, 7, controls=fj.Controls(throttle=0.3))
    assert eqx.debug.get_num_traces(rollout) == n


def test_polar_batch_equals_polar_and_does_not_retrace_for_new_values():
    ac = _config("uav")
    s = jax.vmap(lambda p: eqx.tree_at(lambda s: s.stall_peak, ac.surfaces,
                                       ac.surfaces.stall_peak * p))(jnp.linspace(0.8, 1.2, 5))
    alpha = jnp.radians(jnp.linspace(-10.0, 30.0, 21))
    cg = ac.mass_properties().cg_b
    fj.polar_batch(s, alpha, cg_b=cg, ref_area=2.0)
    cg5 = cg + jnp.linspace(-0.1, 0.1, 5)[:, None] * jnp.array([1.0, 0.0, 0.0])
    for kw in (dict(cg_b=cg, ref_area=3.0), dict(cg_b=cg5, ref_area=3.0)):
        n = eqx.debug.get_num_traces(_polar_traced)
        pb = fj.polar_batch(s, alpha + 0.01, 0.05, **kw)
        # new values retrace nothing; a per-config cg_b (new shapes) is one new trace
        assert eqx.debug.get_num_traces(_polar_traced) == n + (kw["cg_b"] is cg5)
        p1 = fj.polar(s, alpha + 0.01, 0.05, batch_ndim=1, **kw)
        for k in ("CL", "CD", "Cm", "CY", "Cl", "Cn"):
            np.testing.assert_allclose(getattr(pb, k), getattr(p1, k), rtol=1e-12, atol=1e-14)
    with pytest.raises(fj.InputError, match="ref_area: must be > 0"):
        fj.polar_batch(s, alpha, ref_area=-1.0)
    with pytest.raises(fj.InputError, match="alpha"):
        fj.polar_batch(s, alpha.at[3].set(jnp.nan))
    with pytest.raises(fj.InputError, match="batch_ndim: must be >= 1"):
        fj.polar_batch(s, alpha, batch_ndim=0)


def test_default_controls_are_those_of_an_empty_controls():
    """No controls means ``Controls()``: the surface channels 0, YASim's engine controls at
    their defaults (mixture 1, magnetos 3, ...), as NumPy arrays (no eager JAX work)."""
    from flightjax._rollout.batch import _CONTROL_FIELDS, _controls_2d
    none = _controls_2d(None, 4, 10, np.float64)
    empty = _controls_2d(fj.Controls(), 4, 10, np.float64)
    for a, b in zip(none, empty, strict=True):
        assert isinstance(a, np.ndarray) and a.shape == (1, 1)
        np.testing.assert_array_equal(a, b)
    assert {n: float(x[0, 0]) for n, x in zip(_CONTROL_FIELDS, none, strict=True)
            if float(x[0, 0]) != 0.0} == {"mixture": 1.0, "condition": 1.0, "boost": 1.0,
                                           "wastegate": 1.0, "magnetos": 3.0}


@pytest.mark.parametrize("kwargs,match", [
    (dict(n_steps=0), "n_steps: must be a positive integer"),
    (dict(save_every=3), r"save_every: must divide n_steps \(10\)"),
    (dict(checkpoint_every=4), r"checkpoint_every: must divide n_steps \(10\)"),
    (dict(save_every=5, checkpoint_every=2), "a multiple or a divisor of save_every"),
    (dict(controls=fj.Controls(throttle=jnp.ones(3))), r"controls.throttle: expected shape"),
    (dict(wind_w=jnp.ones((2, 3))), r"wind_w: expected shape"),
    (dict(dt=-0.1), "dt: must be > 0"),
    (dict(devices=0), "devices: must be between 1"),
    (dict(controls={"throttle": 1.0}), "controls: expected a Controls, got dict"),
    (dict(controls=fj.Controls(elevator=np.full((4, 10), np.inf))),
     r"controls.elevator\[0, 0\]: must be finite, got inf"),
])
def test_bad_inputs_raise(kwargs, match):
    ac = _config("uav")
    s = jax.tree.map(lambda x: jnp.broadcast_to(x, (4,) + x.shape),
                     fj.State.create(v_w=[16.0, 0, 0], prop_omega=[500.0]))
    args = dict(dt=0.01, n_steps=10) | kwargs
    with pytest.raises(fj.InputError, match=match):
        fj.simulate_batch(ac, s, **args)


def _other_xla_flags() -> str:
    """This process's XLA_FLAGS without a host device count: subprocesses keep the flags a
    run was started with (e.g. ``--xla_cpu_max_isa=AVX``, to test another x86-64 CPU)."""
    return " ".join(f for f in os.environ.get("XLA_FLAGS", "").split()
                    if "xla_force_host_platform_device_count" not in f)


_SHARDED = textwrap.dedent("""
    import os, sys
    import jax
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp, numpy as np, equinox as eqx
    import flightjax as fj
    assert len(jax.devices()) == 4, jax.devices()
    ac = fj.load_aircraft(sys.argv[1]).aircraft
    r = fj.trim(ac, 55.0, 1000.0)
    B, n = 64, 50
    rng = np.random.default_rng(0)
    dv = jnp.asarray(rng.normal(size=(B, 3)))
    states = jax.vmap(lambda d: eqx.tree_at(lambda s: s.v_w, r.state, r.state.v_w + d))(dv)
    fleet = jax.vmap(lambda s: eqx.tree_at(lambda a: a.surfaces.c0, ac, ac.surfaces.c0 * s))(
        jnp.asarray(rng.uniform(0.8, 1.2, B)))
    def part(tree, i):
        return tree if tree is ac else jax.tree.map(lambda x: x[16 * i:16 * (i + 1)], tree)

    for a in (ac, fleet):
        four = fj.simulate_batch(a, states, 0.01, n, controls=r.controls, devices=4)
        assert len(four.p_w.sharding.device_set) == 4
        # each device's 16 aircraft, alone on one device (a differently partitioned
        # program: equal to rounding, not bit for bit; XLA promises no more)
        alone = [fj.simulate_batch(part(a, i), part(states, i), 0.01, n, controls=r.controls,
                                   devices=1) for i in range(4)]
        # all 64 on one device (chunks of 16 in a loop: a different program)
        other = fj.simulate_batch(a, states, 0.01, n, controls=r.controls, devices=1,
                                  aircraft_per_chunk=16)
        for k in ("p_w", "v_w", "q_wb", "omega_b", "prop_omega"):
            x = np.asarray(getattr(four, k))
            y = np.concatenate([np.asarray(getattr(t, k)) for t in alone])
            z = np.asarray(getattr(other, k))
            # the programs differ in how sums are associated and fused: a few ulp per
            # operation (float64 eps 2.2e-16), over 50 steps of 10 ms whose errors grow at
            # most like exp(10/s t): 1e-12 of each channel's scale (measured: 4e-16)
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12 * np.abs(y).max())
            np.testing.assert_allclose(x, z, rtol=1e-12, atol=1e-12 * np.abs(z).max())
    # devices=None: as many devices as keep MIN_AIRCRAFT_PER_DEVICE aircraft on each
    from flightjax._rollout.batch import MIN_AIRCRAFT_PER_DEVICE as M, batch_mesh
    assert [batch_mesh(None, b).devices.size for b in (1, M - 1, M, 2 * M, 3 * M + 1, 100 * M)
            ] == [1, 1, 1, 2, 3, 4]
    assert batch_mesh().devices.size == 4
    default = fj.simulate_batch(ac, states, 0.01, n, controls=r.controls)
    assert len(default.p_w.sharding.device_set) == 4
    # inputs from anywhere: host (NumPy) arrays are left to the compiled call, arrays
    # committed to another device are moved to the mesh; the same rollout (to rounding:
    # other partitions are other programs, as above)
    host = jax.tree.map(np.asarray, states)
    elsewhere = jax.device_put(states, jax.devices()[3])
    for s_in, devs in ((host, 4), (host, 1), (elsewhere, 2), (elsewhere, [jax.devices()[1]])):
        o = fj.simulate_batch(ac, s_in, 0.01, n, controls=r.controls, devices=devs)
        assert len(o.p_w.sharding.device_set) == (devs if isinstance(devs, int) else 1)
        np.testing.assert_allclose(o.p_w, default.p_w, rtol=1e-12,
                                   atol=1e-12 * np.abs(default.p_w).max())
    # an odd batch is padded to the devices and cut back
    odd = fj.simulate_batch(ac, jax.tree.map(lambda x: x[:13], states), 0.01, n,
                            controls=r.controls, devices=4)
    assert odd.p_w.shape == (13, n + 1, 3)
    # a stall sweep over 4 devices equals the single-device polar
    s = jax.vmap(lambda p: eqx.tree_at(lambda s: s.stall_peak, ac.surfaces,
                                       ac.surfaces.stall_peak * p))(jnp.linspace(0.8, 1.2, 10))
    alpha = jnp.radians(jnp.linspace(-10, 30, 41))
    p4 = fj.polar_batch(s, alpha, batch_ndim=1, cg_b=ac.mass_properties().cg_b, devices=4)
    assert len(p4.CL.sharding.device_set) == 4
    # devices=None on a CPU host: one device (XLA threads the sweep's loops already)
    assert len(fj.polar_batch(s, alpha).CL.sharding.device_set) == 1
    p1 = fj.polar(s, alpha, batch_ndim=1, cg_b=ac.mass_properties().cg_b)
    for k in ("CL", "CD", "Cm"):
        np.testing.assert_allclose(getattr(p4, k), getattr(p1, k), rtol=1e-12, atol=1e-14)
    # an output-error fit with its 3 segments split over 4 devices (uneven: padded by the
    # partitioner), and a steady start, equals the single-device solver to rounding, and
    # really is partitioned
    import re
    from flightjax import manoeuvres as mn
    from flightjax._identification.fit import fit, lm_solve, make_problem
    from flightjax._identification.problem import sharded as _sharded
    from flightjax._identification.twin import synthetic_flight
    d = synthetic_flight(ac, r.state, r.controls, mn.input_3211("elevator", 0.1, 1.0, 0.7),
                         6.0, 0.02, key=jax.random.PRNGKey(3))
    sel, th0 = ["wing*.c0", "wing*.cz"], jnp.asarray([0.1, -0.1])
    # (with a steady start: its residuals, of theta alone, stay on every device)
    kw = dict(steady_start=True)
    f4 = fit(ac, d, sel, steps=5, iterations_per_call=5, devices=4, theta0=th0, **kw)
    pb1, pb4 = make_problem(ac, d, sel, **kw), _sharded(make_problem(ac, d, sel, **kw), 4)
    assert pb1.sharding is None and pb4.n_segments == 3 and pb4.sharding is not None
    th1, _, _, losses1, _ = jax.jit(lambda th, loc, arr: lm_solve(pb1, th, loc, arr, 5))(
        th0, pb1.initial_locals(), pb1.arrays)
    # the normal equations summed in another order, through 5 LM steps (condition ~1e3):
    # 1e-10 (measured 2e-16 in the values, 3e-15 in the losses)
    np.testing.assert_allclose(f4.values, pb1.space.values(th1), rtol=1e-10)
    n_common = len(f4.loss_history) - 1  # the fit stops where it converged
    np.testing.assert_allclose(f4.loss_history[1:],
                               np.asarray(losses1)[:n_common] / pb1.n_residuals, rtol=1e-10)
    assert not np.allclose(f4.values, f4.initial)  # the fit moved
    hlo = jax.jit(lambda th, loc, arr: lm_solve(pb4, th, loc, arr, 0)).lower(
        th0, pb4.initial_locals(), pb4.arrays).compile().as_text()
    assert "all-reduce" in hlo                       # the normal equations are summed
    assert re.search(r"f64\\[1,101,3\\]", hlo), "segments not split"  # 1 per device
    print("ok")
""")


@pytest.mark.slow  # scale-out: four host devices in a subprocess (the suite's time)
def test_sharded_over_four_host_devices_equals_one_device():
    env = dict(os.environ, JAX_PLATFORMS="cpu",
               XLA_FLAGS=_other_xla_flags() + " --xla_force_host_platform_device_count=4")
    out = subprocess.run([sys.executable, "-c", _SHARDED, str(ROOT / "configs" / "c172.toml")],
                         capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")


def _cli_compile_seconds(args, env):
    """Run the CLI in a fresh process; the summed XLA compile (or cache load) times that
    ``jax_log_compiles`` reports."""
    out = subprocess.run([sys.executable, "-m", "flightjax", *args], capture_output=True,
                         text=True, env=env, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    times = [float(t) for t in
             re.findall(r"Finished XLA compilation of .* in ([0-9.e-]+) sec", out.stderr)]
    assert times, out.stderr[-2000:]
    return sum(times)


@pytest.mark.slow  # the suite's time (two CLI processes); the cache switch: next test
def test_second_cli_run_loads_compiled_programs_from_the_cache(tmp_path):
    env = dict(os.environ, JAX_LOG_COMPILES="1", JAX_PLATFORMS="cpu")
    env.pop("FLIGHTJAX_NO_CACHE", None)
    args = ["--cache-dir", str(tmp_path / "cache"), "simulate", str(ROOT / "configs" /
            "uav.toml"), "--seconds", "0.5", "--chunk", "0.5", "--no-plot",
            "--out", str(tmp_path / "uav.csv")]
    first = _cli_compile_seconds(args, env)
    second = _cli_compile_seconds(args, env)
    assert any((tmp_path / "cache").iterdir())
    assert second < 0.25 * first, (first, second)


def test_cache_can_be_disabled(tmp_path, monkeypatch):
    from flightjax._io import cache

    monkeypatch.setenv("FLIGHTJAX_NO_CACHE", "1")
    assert cache.cache_disabled()
    assert cache.enable_compilation_cache(tmp_path / "x") is None
    assert not (tmp_path / "x").exists()
    monkeypatch.setenv("FLIGHTJAX_NO_CACHE", "0")
    assert not cache.cache_disabled()


def _fresh_interpreter(env_update, code):
    env = dict(os.environ, JAX_PLATFORMS="cpu", XLA_FLAGS=_other_xla_flags())
    for k in ("FLIGHTJAX_CPU_DEVICES", "JAX_NUM_CPU_DEVICES"):
        env.pop(k, None)
    env.update({k: (_other_xla_flags() + " " + v if k == "XLA_FLAGS" else v)
                for k, v in env_update.items()})
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, timeout=120)


_IMPORT_CHANGES_NOTHING = """
import jax
before = dict(jax.config.values)
import flightjax
after = dict(jax.config.values)
changed = sorted(k for k in before if before[k] != after[k])
assert not changed, changed
assert flightjax.__name__ == "flightjax"
print(len(jax.devices()))
"""


@pytest.mark.parametrize("env", [{}, {"FLIGHTJAX_CPU_DEVICES": "3"},
                                 {"XLA_FLAGS": "--xla_force_host_platform_device_count=3"}])
def test_import_leaves_jax_config_and_devices_as_they_were(env):
    """`import flightjax` changes no JAX option and no device count, whatever the
    environment says (FLIGHTJAX_CPU_DEVICES takes effect only through the explicit call)."""
    out = _fresh_interpreter(env, _IMPORT_CHANGES_NOTHING)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == ("3" if "XLA_FLAGS" in env else "1")


@pytest.mark.parametrize("env, code, expect", [
    # the explicit call: one CPU device per usable core
    ({}, "import flightjax as fj, jax; fj.configure_cpu_devices()",
     str(fj._rollout.devices.usable_cores())),
    ({}, "import flightjax as fj, jax; fj.configure_cpu_devices(3)", "3"),
    ({"FLIGHTJAX_CPU_DEVICES": "3"}, "import flightjax as fj, jax; fj.configure_cpu_devices()",
     "3"),
    ({"FLIGHTJAX_CPU_DEVICES": "1"}, "import flightjax as fj, jax; fj.configure_cpu_devices()",
     "1"),
    # a count the user chose already is kept by the call without a number
    ({"XLA_FLAGS": "--xla_force_host_platform_device_count=3"},
     "import flightjax as fj, jax; fj.configure_cpu_devices()", "3"),
    ({}, "import jax; jax.config.update('jax_num_cpu_devices', 2); import flightjax as fj; "
         "fj.configure_cpu_devices()", "2"),
    # JAX's own settings, with flightjax imported first: respected
    ({}, "import flightjax, jax; jax.config.update('jax_num_cpu_devices', 3)", "3"),
    # JAX started before the call, with the count asked for: nothing to do, no error
    ({}, "import flightjax as fj, jax; jax.numpy.ones(1).block_until_ready(); "
         "fj.configure_cpu_devices(1)", "1"),
    # JAX started before the call, no count asked for (one per core is a preference):
    # JAX's count is kept, no error (the CLI's main() run inside a program that has
    # started JAX)
    ({}, "import flightjax as fj, jax; jax.numpy.ones(1).block_until_ready(); "
         "assert fj.configure_cpu_devices() == 1", "1"),
])
def test_every_documented_way_to_pick_cpu_devices(env, code, expect):
    out = _fresh_interpreter(env, code + "; print(len(jax.devices()))")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == expect


def test_the_command_line_takes_one_cpu_device_per_core_and_respects_the_environment(tmp_path):
    """The `flightjax` program calls configure_cpu_devices at start-up (a program, not a
    library import); FLIGHTJAX_CPU_DEVICES overrides the core count."""
    code = ("import sys, jax; from flightjax._cli import main; "
            "main(['info', sys.argv[1]]); print(len(jax.devices()))")
    cfg = str(ROOT / "configs" / "uav.toml")
    for env, expect in (({}, fj._rollout.devices.usable_cores()),
                        ({"FLIGHTJAX_CPU_DEVICES": "3"}, 3)):
        out = subprocess.run([sys.executable, "-c", code, cfg], capture_output=True,
                             text=True, env=dict(os.environ, JAX_PLATFORMS="cpu",
                                                 FLIGHTJAX_NO_CACHE="1", **env), timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        assert out.stdout.strip().splitlines()[-1] == str(expect)


def test_flightjax_cpu_devices_environment_variable_errors(monkeypatch):
    out = _fresh_interpreter({"FLIGHTJAX_CPU_DEVICES": "two"},
                             "import flightjax as fj; fj.configure_cpu_devices()")
    assert out.returncode != 0 and "FLIGHTJAX_CPU_DEVICES: must be an integer, got 'two'" \
        in out.stderr
    # checked before JAX is asked anything, so in this (started) process too
    monkeypatch.setenv("FLIGHTJAX_CPU_DEVICES", "0")
    with pytest.raises(fj.InputError, match="FLIGHTJAX_CPU_DEVICES: must be >= 1, got '0'"):
        fj.configure_cpu_devices()
    with pytest.raises(fj.InputError, match="n: must be a positive integer, got True"):
        fj.configure_cpu_devices(True)
    # JAX has started here: asking for another count is an error naming the way to do it
    monkeypatch.delenv("FLIGHTJAX_CPU_DEVICES")
    have = len(jax.devices("cpu"))
    assert fj.configure_cpu_devices(have) == have
    with pytest.raises(fj.InputError, match="before any JAX computation"):
        fj.configure_cpu_devices(have + 1)
    monkeypatch.setenv("FLIGHTJAX_CPU_DEVICES", str(have + 1))  # asked through the env
    with pytest.raises(fj.InputError, match="before any JAX computation"):
        fj.configure_cpu_devices()
    monkeypatch.delenv("FLIGHTJAX_CPU_DEVICES")
    assert fj.configure_cpu_devices() == have  # not asked: JAX's count kept


_MULTIPROCESS = textwrap.dedent("""
    import sys
    import jax
    rank, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(coordinator_address=f"localhost:{port}", num_processes=2,
                               process_id=rank)
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp, numpy as np, equinox as eqx
    from jax.experimental import multihost_utils
    import flightjax as fj
    assert jax.process_count() == 2 and len(jax.devices()) == 2, jax.devices()
    ac = fj.load_aircraft(sys.argv[4]).aircraft
    r = fj.trim(ac, 55.0, 1000.0)
    dv = jnp.asarray(np.random.default_rng(0).normal(size=(8, 3)))
    states = jax.vmap(lambda d: eqx.tree_at(lambda s: s.v_w, r.state, r.state.v_w + d))(dv)
    traj = fj.simulate_batch(ac, states, 0.01, 20, controls=r.controls)
    # each process holds its half of the batch; gather the global array on every host
    assert len(traj.p_w.addressable_shards) == 1
    full = multihost_utils.process_allgather(traj, tiled=True)
    res = {k: np.asarray(getattr(full, k)) for k in ("p_w", "v_w", "q_wb")}
    # a stall sweep over both hosts (every device under jax.distributed)
    s = jax.vmap(lambda p: eqx.tree_at(lambda s: s.stall_peak, ac.surfaces,
                                       ac.surfaces.stall_peak * p))(jnp.linspace(0.8, 1.2, 5))
    pb = fj.polar_batch(s, jnp.radians(jnp.linspace(-10, 30, 41)))
    assert len(pb.CL.sharding.device_set) == 2
    res["CL"] = np.asarray(multihost_utils.process_allgather(pb.CL, tiled=True))
    # an output-error fit with its segments split over both hosts
    from flightjax import manoeuvres as mn
    from flightjax._identification.twin import synthetic_flight
    d = synthetic_flight(ac, r.state, r.controls, mn.input_3211("elevator", 0.1, 1.0, 0.7),
                         6.0, 0.02, key=jax.random.PRNGKey(3))
    f = fj.fit(ac, d, ["wing*.c0"], steps=3, devices=2)
    res["fit_values"], res["fit_losses"] = f.values, np.asarray(f.loss_history)
    if rank == 0:
        np.savez(out, **res)
    print("ok", rank)
""")


@pytest.mark.slow  # scale-out: two processes under jax.distributed (the suite's time)
def test_two_processes_with_jax_distributed_equal_one_process(tmp_path):
    """The multi-host path: two processes (jax.distributed, CPU collectives over gloo), one
    device each; a batched rollout, a stall sweep and a fit split across them equal this
    process's single-device results."""
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = str(s.getsockname()[1])
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env["XLA_FLAGS"] = _other_xla_flags()
    env.pop("FLIGHTJAX_CPU_DEVICES", None)  # one device per process: JAX's default
    cfg = str(ROOT / "configs" / "c172.toml")
    procs = [subprocess.Popen([sys.executable, "-c", _MULTIPROCESS, str(rank), port,
                               str(tmp_path / "traj.npz"), cfg], env=env, cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for rank in (0, 1)]
    try:
        outs = [p.communicate(timeout=300) for p in procs]
    finally:  # a hung peer must not outlive the test
        for p in procs:
            if p.poll() is None:
                p.kill()
    for rank, (p, (stdout, stderr)) in enumerate(zip(procs, outs, strict=True)):
        assert p.returncode == 0, stderr[-3000:]
        assert stdout.strip().endswith(f"ok {rank}")
    ac = _config("c172")
    r = fj.trim(ac, 55.0, 1000.0)
    dv = jnp.asarray(np.random.default_rng(0).normal(size=(8, 3)))
    states = jax.vmap(lambda d: eqx.tree_at(lambda s: s.v_w, r.state, r.state.v_w + d))(dv)
    one = fj.simulate_batch(ac, states, 0.01, 20, controls=r.controls, devices=1)
    got = np.load(tmp_path / "traj.npz")
    for k in ("p_w", "v_w", "q_wb"):
        np.testing.assert_allclose(got[k], np.asarray(getattr(one, k)), rtol=1e-12,
                                   atol=1e-12 * np.abs(np.asarray(getattr(one, k))).max())
    s = jax.vmap(lambda p: eqx.tree_at(lambda s: s.stall_peak, ac.surfaces,
                                       ac.surfaces.stall_peak * p))(jnp.linspace(0.8, 1.2, 5))
    cl = fj.polar(s, jnp.radians(jnp.linspace(-10, 30, 41)), batch_ndim=1).CL
    np.testing.assert_allclose(got["CL"], cl, rtol=1e-12, atol=1e-14)
    from flightjax import manoeuvres as mn
    from flightjax._identification.twin import synthetic_flight
    d = synthetic_flight(ac, r.state, r.controls, mn.input_3211("elevator", 0.1, 1.0, 0.7),
                         6.0, 0.02, key=jax.random.PRNGKey(3))
    f = fj.fit(ac, d, ["wing*.c0"], steps=3)
    # the split normal equations are summed in another order: equal to rounding
    np.testing.assert_allclose(got["fit_values"], f.values, rtol=1e-10)
    np.testing.assert_allclose(got["fit_losses"], f.loss_history, rtol=1e-10)
    assert f.loss_history[-1] < 0.9 * f.loss_history[0]  # the fit moved
