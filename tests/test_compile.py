"""fj.COMPILER_OPTIONS (flightjax/_compile.py): a user's jit over a fixed aircraft with
them agrees with a strict compile to rounding and keeps NaN, infinity and division. And
the test session's own compile level (tests/conftest.py: LLVM at -O0 in this process, XLA's
default in the processes it starts) computes what the default level computes."""

import os
import pathlib

import jax
import jax.numpy as jnp
import numpy as np

import flightjax as fj

CONFIGS = pathlib.Path(__file__).resolve().parents[1] / "configs"


def _rollout(compiler_options=None):
    """4 s of the C172-like config, float64, compiled with `compiler_options`."""
    ac = fj.load_aircraft(CONFIGS / "c172.toml").aircraft
    st = fj.State.create(p_w=[0.0, 0.0, -1000.0], v_w=[55.0, 0.0, 3.0],
                         omega_b=[0.05, -0.1, 0.02], prop_omega=[230.0])
    c = fj.Controls(throttle=0.7, elevator=-0.05, aileron=0.1)

    def run(s):
        return fj.simulate(ac, s, 0.01, 400, controls=c)

    return jax.jit(run, compiler_options=compiler_options)(st)


def _assert_agree_to_rounding(a, b):
    # float64: reassociation and fused multiply-adds change each operation by about an
    # ulp (1.1e-16 relative); 4 s of a stable aircraft amplify such perturbations by far
    # less than 1e4, so 1e-12 of each channel's scale bounds the difference
    for name in ("p_w", "v_w", "q_wb", "omega_b", "prop_omega"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        scale = max(float(np.max(np.abs(y))), 1.0)
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * scale, err_msg=name)


def test_a_rollout_with_the_options_agrees_with_a_strict_compile():
    _assert_agree_to_rounding(_rollout(fj.COMPILER_OPTIONS), _rollout())


def test_the_sessions_compile_level_computes_what_the_default_level_does():
    """This process compiles with LLVM at -O0 (tests/conftest.py); a program compiled at
    XLA's default backend level (2, set per program here) agrees with it to rounding, and
    the environment the tests' subprocesses inherit asks for no level of its own."""
    from . import conftest

    if conftest.LLVM_O0:
        assert "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", "")
    _assert_agree_to_rounding(_rollout(), _rollout({"xla_backend_optimization_level": 2}))


def test_nans_infinities_and_division_are_honoured():
    """What the kept guarantees promise, in a program compiled with the options."""
    opts = fj.COMPILER_OPTIONS
    assert opts["xla_cpu_enable_fast_math"] is True
    for guarantee in ("nans", "infs", "division", "functions"):
        assert opts[f"xla_cpu_fast_math_honor_{guarantee}"] is True
    x = jnp.array([jnp.nan, 0.0, 3.0, jnp.inf])
    out = jax.jit(lambda x: (jnp.isnan(x), x != x, jnp.minimum(x, 1.0), 1.0 / x, x / 3.0,
                             jnp.exp(x), jnp.isfinite(x)), compiler_options=opts)(x)
    np.testing.assert_array_equal(out[0], [True, False, False, False])
    np.testing.assert_array_equal(out[1], [True, False, False, False])
    assert np.isnan(out[2][0]) and out[2][3] == 1.0
    np.testing.assert_array_equal(out[3][1:], [np.inf, 1.0 / 3.0, 0.0])
    assert out[4][2] == 1.0  # 3 / 3 exactly: no approximate reciprocal
    assert out[5][1] == 1.0 and out[5][3] == np.inf
    np.testing.assert_allclose(out[5][2], np.exp(3.0), rtol=4e-16)  # accurate exp: ~1 ulp
    np.testing.assert_array_equal(out[6], [False, True, True, False])
