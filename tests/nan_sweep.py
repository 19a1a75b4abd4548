"""The NaN/inf sweep: random and corner-case states of an aircraft, checked in chunks.

Used by ``tests/test_nan_sweep.py`` (float64, in process) and runnable on its own, e.g. in
float32 (the library default)::

    python -m tests.nan_sweep 20000 configs/c172.toml configs/glider.toml configs/uav.toml

For every state the check evaluates, in one jitted ``vmap``:

- the loads (:func:`flightjax.loads`: force, torque, rotor momentum, propeller rates),
- the state derivative (:func:`flightjax.state_derivative`),

and the gradient of a random positive weighting ``w . d(state)/dt`` with respect to the
state, the controls, the wind and every coefficient leaf of the :class:`flightjax.Aircraft`.
A NaN or inf anywhere in a Jacobian reaches that gradient (``0 * nan`` is nan; ``inf - inf``
is nan), so one reverse pass per state checks the whole Jacobian's finiteness. The loads'
gradients are covered by it: the derivative is ``R F / m + g``, ``I^-1 (tau - omega x
(I omega + h))`` and the propeller rates, so a non-finite partial of a force, torque or
rotor momentum is a non-finite partial of the derivative (even where ``R`` or ``omega``
has exact zeros, since ``0 * nan`` is nan).

The corner grid is a full factorial over the hard cases of issue 9: zero airspeed (and
airspeeds of 1e-300, 1e-160 and 1e-20 m/s, whose squares underflow in float64 or float32),
tail-first flight, vertical flight (air along body z: the wing sees edgewise flow),
knife-edge flight, inverted and vertical attitudes, spin rates of 10 rad/s about each axis,
propellers stopped, slightly negative (integrator overshoot), windmilling, at lambda = 1 (to
rounding) and at the envelope's speed limit, altitude 0 and 20 km, controls at their
limits, feathered and governed propellers. :func:`edgewise_cases` adds exactly edgewise
flow (``u_x = 0`` bit for bit) on every surface.
"""

from __future__ import annotations

import itertools
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import flightjax as fj

CHUNK = 4096

# The envelope the sweep covers: flightjax.Envelope's defaults (docs/reliability.md).
_ENV = fj.Envelope()
MAX_AIRSPEED = float(_ENV.max_airspeed)  # m/s
MAX_RATE = float(_ENV.max_rate)  # rad/s
ALT_RANGE = (float(_ENV.min_altitude), float(_ENV.max_altitude))  # m
MAX_PROP_SPEED = float(_ENV.max_prop_speed)  # rad/s
PITCH_RANGE = (-float(_ENV.max_pitch), float(_ENV.max_pitch))  # prop_pitch state

def _euler_q(roll, pitch, yaw):
    """``q_wb`` of aerospace Euler angles (numpy float64; as flightjax.rotations)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _quat_rotate(q, v):
    """Rotate body vectors v (n, 3) to world with q (n, 4), numpy float64."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], 1)
    return np.einsum("nij,nj->ni", R, v)


def _prop_info(ac):
    if ac.propellers is None:
        return 0, None, None
    p = ac.propellers
    return ac.n_propellers, np.asarray(p.J0, np.float64), np.asarray(p.axis_b, np.float64)


def _assemble(ac, alt, v_rel_b, q, omega_b, wind_w, prop_kind, pitch, controls, rng):
    """Batch arrays -> (State, Controls, wind). `v_rel_b` (n, 3): the aircraft's velocity
    relative to the air, body axes; `prop_kind` (n,) codes 0 stopped, 1 slightly negative,
    2 windmilling, 3 lambda = 1, 4 normal, 5 at the speed limit, 6 random."""
    n = alt.shape[0]
    n_p, J0, axis = _prop_info(ac)
    v_w = wind_w + _quat_rotate(q, v_rel_b)
    p_w = np.zeros((n, 3))
    p_w[:, 0] = rng.uniform(-1e4, 1e4, n)
    p_w[:, 1] = rng.uniform(-1e4, 1e4, n)
    p_w[:, 2] = -alt
    if n_p:
        v_axial = v_rel_b @ axis.T  # (n, n_p), ignoring omega x r (corners use omega = 0)
        J0_eff = J0[None, :] * np.exp(pitch)  # pitch within the stops for these kinds
        u = rng.uniform(0.0, 1.0, (n, n_p))
        kind = prop_kind[:, None]
        lam1 = np.where(v_axial > 0, v_axial / J0_eff, 0.0)
        prop_omega = np.select(
            [kind == 0, kind == 1, kind == 2, kind == 3, kind == 4, kind == 5],
            [np.zeros((n, n_p)), np.full((n, n_p), -1e-3), u * lam1, lam1,
             rng.uniform(50.0, 800.0, (n, n_p)), np.full((n, n_p), MAX_PROP_SPEED)],
            rng.uniform(0.0, MAX_PROP_SPEED, (n, n_p)))
        prop_pitch = np.broadcast_to(pitch, (n, n_p)).copy()
    else:
        prop_omega = np.zeros((n, 0))
        prop_pitch = np.zeros((n, 0))
    dtype = jnp.result_type(float)
    state = fj.State(*(jnp.asarray(a, dtype) for a in (p_w, v_w, q, omega_b, prop_omega,
                                                         prop_pitch)))
    ctrl = fj.Controls(**{k: jnp.asarray(v, dtype) for k, v in controls.items()})
    # every channel per state (the trims, spoilers, ... at 0), so the batch maps over all
    ctrl = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,)), ctrl)
    return state, ctrl, jnp.asarray(wind_w, dtype)


def _controls(rng, n, extreme):
    """Random controls; where `extreme` (n,) bool, every channel at one of its limits."""
    def pick(lo, hi, limits):
        x = rng.uniform(lo, hi, n)
        return np.where(extreme, rng.choice(limits, n), x)

    return dict(
        throttle=pick(0, 1, [0.0, 1.0]),
        elevator=pick(-1, 1, [-1.0, 1.0]),
        aileron=pick(-1, 1, [-1.0, 1.0]),
        rudder=pick(-1, 1, [-1.0, 1.0]),
        flaps=pick(0, 1, [0.0, 1.0]),
        prop_speed_target=np.where(rng.uniform(size=n) < 0.5, 0.0,
                                   rng.uniform(0.0, MAX_PROP_SPEED, n)),
        prop_feather=pick(0, 1, [0.0, 1.0]),
    )


#: The corner grid's categories (each a list of names; the grid is their product).
SPEEDS = (0.0, 1e-300, 1e-160, 1e-20, 1e-9, 1.0, 30.0, MAX_AIRSPEED)
DIRECTIONS = ("forward", "tail_first", "vertical_down", "vertical_up", "knife_edge",
              "random")
ATTITUDES = ("upright", "inverted", "nose_up_90", "nose_down_90", "random")
RATES = ("none", "spin_x", "spin_y", "spin_z", "spin_random")
PROPS = ("stopped", "negative", "windmilling", "lambda_one", "normal", "max_speed")
ALTITUDES = (0.0, 20000.0, "random")


def corner_grid(ac, seed: int = 0):
    """The full-factorial corner grid (8 * 6 * 5 * 5 * 6 * 3 = 21600 states).

    **Returns:** ``(state, controls, wind_w, labels)``: batched pytrees and a list of
    per-state tuples naming the categories (for failure messages).
    """
    rng = np.random.default_rng(seed)
    combos = list(itertools.product(SPEEDS, DIRECTIONS, ATTITUDES, RATES, PROPS, ALTITUDES))
    n = len(combos)
    dirs = {"forward": (1, 0, 0), "tail_first": (-1, 0, 0), "vertical_down": (0, 0, 1),
            "vertical_up": (0, 0, -1), "knife_edge": (0, 1, 0)}
    atts = {"upright": (0, 0, 0), "inverted": (np.pi, 0, 0), "nose_up_90": (0, np.pi / 2, 0),
            "nose_down_90": (0, -np.pi / 2, 0)}
    rates = {"none": (0, 0, 0), "spin_x": (10, 0, 0), "spin_y": (0, 10, 0),
             "spin_z": (0, 0, 10)}
    v_rel_b = np.zeros((n, 3))
    q = np.zeros((n, 4))
    omega = np.zeros((n, 3))
    alt = np.zeros(n)
    prop_kind = np.zeros(n, int)
    rand_q = _random_quats(rng, n)
    for i, (speed, d, att, rate, prop, a) in enumerate(combos):
        if d == "random":
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
        else:
            u = np.asarray(dirs[d], float)
        v_rel_b[i] = speed * u
        q[i] = rand_q[i] if att == "random" else _euler_q(*atts[att])
        if rate == "spin_random":
            w = rng.normal(size=3)
            omega[i] = 10.0 * w / np.linalg.norm(w)
        else:
            omega[i] = rates[rate]
        alt[i] = rng.uniform(*ALT_RANGE) if a == "random" else a
        prop_kind[i] = PROPS.index(prop)
    wind = np.where(rng.uniform(size=(n, 1)) < 0.7, 0.0, rng.normal(size=(n, 3)) * 10.0)
    pitch = np.where(rng.uniform(size=(n, 1)) < 0.5, 0.0, rng.uniform(-1.0, 1.0, (n, 1)))
    ctrl = _controls(rng, n, extreme=rng.uniform(size=n) < 0.5)
    state, ctrl, wind = _assemble(ac, alt, v_rel_b, q, omega, wind, prop_kind, pitch, ctrl,
                                  rng)
    return state, ctrl, wind, combos


def random_states(ac, n: int, seed: int):
    """`n` random states spread over the whole envelope (log-uniform speeds from 1e-6 m/s,
    random attitude, rates, propeller speeds and pitch), with random controls and wind.

    **Returns:** ``(state, controls, wind_w)``, batched pytrees with a leading ``(n,)``.
    """
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    speed = np.where(rng.uniform(size=n) < 0.2, 10 ** rng.uniform(-6, 1, n),
                     rng.uniform(0, MAX_AIRSPEED, n))
    speed = np.where(rng.uniform(size=n) < 0.02, 0.0, speed)
    w = rng.normal(size=(n, 3))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    omega = w * rng.uniform(0, MAX_RATE, (n, 1))
    alt = rng.uniform(*ALT_RANGE, n)
    wind = np.where(rng.uniform(size=(n, 1)) < 0.5, 0.0,
                    rng.normal(size=(n, 3)) * rng.uniform(0, 20, (n, 1)))
    pitch = rng.uniform(*PITCH_RANGE, (n, 1))
    ctrl = _controls(rng, n, extreme=rng.uniform(size=n) < 0.1)
    return _assemble(ac, alt, speed[:, None] * u, _random_quats(rng, n), omega, wind,
                     np.full(n, 6), pitch, ctrl, rng)[:3]


def _derivative(ac, state, ctrl, wind):
    d = fj.state_derivative(ac, ac.mass_properties(), state, ctrl, wind)
    return jnp.concatenate([jnp.ravel(x) for x in jax.tree.leaves(d)])


def _all_finite(tree):
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.bool_(True)


@jax.jit
def _check_chunk(ac, state, ctrl, wind, weights):
    """Per state: (values finite, d/d state, d/d controls, d/d wind, d/d aircraft finite)."""

    def one(s, c, w):
        def scalar(a, s, c, w):
            return _derivative(a, s, c, w) @ weights

        ld = fj.aircraft_loads(ac, ac.mass_properties(), s, c, w)
        val, grads = jax.value_and_grad(scalar, argnums=(0, 1, 2, 3))(ac, s, c, w)
        ga, gs, gc, gw = grads
        return jnp.stack([_all_finite((ld, val)), _all_finite(gs), _all_finite(gc),
                          _all_finite(gw), _all_finite(ga)])

    return jax.vmap(one)(state, ctrl, wind)


CHECKS = ("values", "grad_state", "grad_controls", "grad_wind", "grad_aircraft")


def check_states(ac, state, ctrl, wind, chunk: int = CHUNK):
    """Run the check over a batch in chunks of `chunk` (the last one padded, so every
    chunk has the same shape and one compilation serves them all).

    **Returns:** ``(n, 5)`` bool numpy array, columns :data:`CHECKS`.
    """
    n = state.p_w.shape[0]
    dtype = jnp.result_type(float)
    n_out = _derivative(ac, *jax.tree.map(lambda x: x[0], (state, ctrl, wind))).shape[0]
    weights = jnp.asarray(np.random.default_rng(1).uniform(0.5, 1.5, n_out), dtype)
    out = []
    for i in range(0, n, chunk):
        part = jax.tree.map(lambda x, i=i: x[i:i + chunk], (state, ctrl, wind))
        m = part[0].p_w.shape[0]
        if m < chunk:  # pad with copies of the first state
            part = jax.tree.map(
                lambda x, m=m: jnp.concatenate([x, jnp.repeat(x[:1], chunk - m, 0)]), part)
        out.append(np.asarray(_check_chunk(ac, *part, weights))[:m])
    return np.concatenate(out)


def describe_failures(ok, labels=None, limit: int = 5) -> str:
    """A readable list of the first failing states and checks."""
    bad = np.argwhere(~ok)
    lines = []
    for i, k in bad[:limit]:
        where = f" {labels[i]}" if labels is not None else ""
        lines.append(f"state {i}{where}: {CHECKS[k]} not finite")
    return f"{len(bad)} failures; " + "; ".join(lines)


def edgewise_cases(surface_stack):
    """Per-surface flow cases with EXACT edgewise flow and exact stall boundaries.

    Every surface of the stack gets identity axes (so the surface-frame air velocity is the
    given vector bit for bit) and is evaluated at a grid of air velocities: ``u_x`` in
    {0, +-5e-324, +-1e-300, +-tiny**(1/4) (the edgewise threshold) and just above it,
    +-1e-10, +-1}, ``u_y`` in {0, 1, -50}, ``u_z`` in {0, +-1e-300, +-1, +-50}; plus, for
    each stall case, ``|u_z / u_x|`` exactly at the stall angle and at angle + width.

    **Returns:** ``(surfaces, velocities)``: a stacked :class:`flightjax.Surface` and
    ``(m, 3)`` velocities, one row per case.
    """
    dtype = jnp.result_type(float)
    tiny4 = float(jnp.finfo(dtype).tiny) ** 0.25
    sub = float(jnp.finfo(dtype).smallest_subnormal)
    uxs = [0.0, sub, -sub, 1e-300, -1e-300, tiny4, -tiny4, tiny4 * 1.001, -tiny4 * 1.001,
           1e-10, -1e-10, 1.0, -1.0]
    grid = [(ux, uy, uz) for ux in uxs for uy in (0.0, 1.0, -50.0)
            for uz in (0.0, 1e-300, -1e-300, 1.0, -1.0, 50.0, -50.0)]
    n_s = int(surface_stack.c0.shape[0])
    sa = np.asarray(surface_stack.stall_alpha, np.float64)
    sw = np.asarray(surface_stack.stall_width, np.float64)
    idx, vel = [], []
    for k in range(n_s):
        rows = list(grid)
        for case, (sx, sz) in enumerate([(-1, 1), (-1, -1), (1, 1), (1, -1)]):
            for a in (sa[k, case], sa[k, case] + sw[k, case]):
                rows.append((float(sx), 0.3, sz * a))
        idx += [k] * len(rows)
        vel += rows
    idx = np.asarray(idx)
    surfaces = jax.tree.map(lambda x: jnp.asarray(x)[idx], surface_stack)
    surfaces = eqx.tree_at(lambda s: s.axes_b, surfaces,
                           jnp.broadcast_to(jnp.eye(3, dtype=dtype), (len(idx), 3, 3)))
    return surfaces, jnp.asarray(np.asarray(vel), dtype)


@jax.jit
def check_surfaces(surfaces, velocities):
    """``(m, 2)`` bool: force finite, gradient (surface coefficients, velocity, density,
    control inputs) finite, for each case of :func:`edgewise_cases`."""

    def one(surface, v):
        def scalar(surface, v, rho, ctrl):
            return jnp.sum(fj.surface_force(surface, v, rho, ctrl) * jnp.array([1.0, 2.0, 3.0],
                                                                           v.dtype))

        rho = jnp.asarray(1.0, v.dtype)
        ctrl = jnp.zeros(4, v.dtype)
        f = fj.surface_force(surface, v, rho, ctrl)
        g = jax.grad(scalar, argnums=(0, 1, 2, 3))(surface, v, rho, ctrl)
        return jnp.stack([_all_finite(f), _all_finite(g)])

    return jax.vmap(one)(surfaces, velocities)


def sweep_config(path, n_random: int, seed: int = 0) -> dict:
    """The whole sweep of one config file; returns counts and failure descriptions."""
    ac = fj.load_aircraft(path).aircraft
    t = time.perf_counter()
    s, c, w, labels = corner_grid(ac, seed)
    ok_c = check_states(ac, s, c, w)
    ok_r = (check_states(ac, *random_states(ac, n_random, seed)) if n_random
            else np.ones((0, len(CHECKS)), bool))
    ok_e = (np.asarray(check_surfaces(*edgewise_cases(ac.surfaces)))
            if ac.surfaces is not None else np.ones((0, 2), bool))
    return dict(config=str(path), dtype=str(jnp.result_type(float)),
                corner_states=ok_c.shape[0], random_states=ok_r.shape[0],
                edgewise_cases=ok_e.shape[0], seconds=time.perf_counter() - t,
                ok=bool(ok_c.all() and ok_r.all() and ok_e.all()),
                corner_failures=describe_failures(ok_c, labels),
                random_failures=describe_failures(ok_r),
                edgewise_failures=int((~ok_e).sum()))


def main(argv):
    """``python -m tests.nan_sweep N_RANDOM CONFIG...``: prints one JSON line per config."""
    import json

    n = int(argv[0])
    results = [sweep_config(p, n) for p in argv[1:]]
    for r in results:
        print(json.dumps(r))
    return int(not all(r["ok"] for r in results))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
