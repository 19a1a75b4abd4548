"""flightjax's compiler options (flightjax/_compile.py): per program, IEEE-safe where it
changes what is computed, within rounding of a strict compile, and switched off by
FLIGHTJAX_STRICT_IEEE."""

import os
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np

import flightjax as fj

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


def test_fast_math_agrees_with_a_strict_compile_and_keeps_nans():
    ac = fj.load_aircraft(CONFIGS / "c172.toml").aircraft
    st = fj.State.create(p_w=[0.0, 0.0, -1000.0], v_w=[55.0, 0.0, 3.0],
                         omega_b=[0.05, -0.1, 0.02], prop_omega=[230.0])
    c = fj.Controls(throttle=0.7, elevator=-0.05, aileron=0.1)
    fast = fj.simulate(ac, st, 0.01, 400, controls=c)  # flightjax's own program
    # the same rollout inside a plain jax.jit: strict IEEE evaluation
    strict = jax.jit(lambda a, s: fj.simulate(a, s, 0.01, 400, controls=c))(ac, st)
    # float64: reassociation and fused multiply-adds change each operation by about an
    # ulp (1.1e-16 relative); 4 s of a stable aircraft amplify such perturbations by far
    # less than 1e4, so 1e-12 of each channel's scale bounds the difference
    for name in ("p_w", "v_w", "q_wb", "omega_b", "prop_omega"):
        a, b = np.asarray(getattr(fast, name)), np.asarray(getattr(strict, name))
        scale = max(float(np.max(np.abs(b))), 1.0)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * scale, err_msg=name)


def test_nans_infinities_and_division_are_honoured():
    """What the kept guarantees promise, in a program compiled with the options."""
    from flightjax._compile import jit

    x = jnp.array([jnp.nan, 0.0, 3.0, jnp.inf])
    isnan = jit(lambda x: (jnp.isnan(x), x != x, jnp.minimum(x, 1.0), 1.0 / x, x / 3.0,
                           jnp.exp(x), jnp.isfinite(x)))(x)
    np.testing.assert_array_equal(isnan[0], [True, False, False, False])
    np.testing.assert_array_equal(isnan[1], [True, False, False, False])
    assert np.isnan(isnan[2][0]) and isnan[2][3] == 1.0
    np.testing.assert_array_equal(isnan[3][1:], [np.inf, 1.0 / 3.0, 0.0])
    assert isnan[4][2] == 1.0  # 3 / 3 exactly: no approximate reciprocal
    assert isnan[5][1] == 1.0 and isnan[5][3] == np.inf
    np.testing.assert_allclose(isnan[5][2], np.exp(3.0), rtol=4e-16)  # accurate exp: ~1 ulp
    np.testing.assert_array_equal(isnan[6], [False, True, True, False])


def test_the_options_keep_ieee_guarantees_and_strict_ieee_turns_them_off():
    opts = fj.COMPILER_OPTIONS
    assert opts["xla_cpu_enable_fast_math"] is True
    for guarantee in ("nans", "infs", "division", "functions"):
        assert opts[f"xla_cpu_fast_math_honor_{guarantee}"] is True
    # importing flightjax configures nothing in JAX, with or without the switch
    code = ("import jax; before = dict(jax.config.values); import flightjax as fj;"
            "print(fj.COMPILER_OPTIONS == {}, dict(jax.config.values) == before)")
    for env, strict in (({"FLIGHTJAX_STRICT_IEEE": "1"}, "True"), ({}, "False")):
        environ = {k: v for k, v in os.environ.items() if k != "FLIGHTJAX_STRICT_IEEE"}
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             env={**environ, **env}, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        assert out.stdout.split() == [strict, "True"]
