"""Test configuration: the physics is tested in float64 (float32 is the library default)."""

import os
import shutil
import tempfile

import jax

# JAX's persistent compilation cache, in a fresh directory that lives for this test session
# only: tests never read a cache left by earlier runs (their timings and behaviour would
# depend on the machine's history) nor fill the user's (~/.cache/flightjax), but a program
# compiled once in this run (the same trim or rollout in the CLI, the notebooks and the
# scripts the tests start as subprocesses) is loaded, not recompiled, the next time. The
# determinism test takes its fresh interpreters off the cache (it checks compilation too);
# the cache's own test passes its own --cache-dir.
# With pytest-xdist the controller makes the directory and its workers share it (they
# inherit the environment), so a program one worker compiled is loaded by the other.
_OWNS_CACHE = "FLIGHTJAX_TEST_SESSION_CACHE" not in os.environ
if _OWNS_CACHE:
    os.environ["FLIGHTJAX_TEST_SESSION_CACHE"] = tempfile.mkdtemp(prefix="flightjax-test-cache-")
SESSION_CACHE = os.environ["FLIGHTJAX_TEST_SESSION_CACHE"]
os.environ.pop("FLIGHTJAX_NO_CACHE", None)
os.environ["FLIGHTJAX_CACHE_DIR"] = SESSION_CACHE       # the CLI (`flightjax ...`)
os.environ["JAX_COMPILATION_CACHE_DIR"] = SESSION_CACHE  # library code in subprocesses
# store every program, not only those over JAX's default 1 s of compile: the notebooks and
# CLI runs compile many small programs again in each fresh interpreter
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")

# This process's programs are compiled with LLVM at -O0 (XLA's own graph optimisations
# all still run): the same IEEE arithmetic (XLA's CPU backend does not use fast-math
# either way), a quarter less compile time, and compiling is most of what the suite does
# (docs/performance.md, "The test suite's time"). The programs run up to twice as slowly,
# which the suite's short rollouts do not notice. XLA reads XLA_FLAGS once, at the first
# compile, so the flag is set for that compile and the environment then restored: the
# subprocesses the tests start (the CLI, the notebooks, the determinism and float32
# runs: the path a user's programs take) compile at XLA's default level. JAX keys its
# persistent cache by the XLA_FLAGS in the environment, so these programs get their own
# cache directory and never mix with the subprocesses'. FLIGHTJAX_TEST_FULL_OPT=1, or an
# optimisation level of one's own in XLA_FLAGS, compiles at that level instead.
_XLA_FLAGS = os.environ.get("XLA_FLAGS")
LLVM_O0 = (os.environ.get("FLIGHTJAX_TEST_FULL_OPT", "").strip() in ("", "0")
           and "xla_backend_optimization_level" not in (_XLA_FLAGS or ""))
jax.config.update("jax_compilation_cache_dir",
                  os.path.join(SESSION_CACHE, "llvm-O0") if LLVM_O0 else SESSION_CACHE)
if LLVM_O0:
    os.environ["XLA_FLAGS"] = f"{_XLA_FLAGS or ''} --xla_backend_optimization_level=0".strip()
    jax.jit(lambda x: x + 1).lower(1.0).compile()
    if _XLA_FLAGS is None:
        del os.environ["XLA_FLAGS"]
    else:
        os.environ["XLA_FLAGS"] = _XLA_FLAGS


#: The test files with the longest tests (gradient compiles, fits), collected first: the
#: run ends when its slowest worker does, and a long test left for the end keeps one
#: worker busy while the other idles (longest first). Each file's own order is kept.
_LONGEST_FIRST = ("test_parallel.py", "test_kernel_oracle.py", "test_fit.py",
                  "test_yasim_propulsion.py", "test_control_slipstream.py", "test_flight.py",
                  "test_yasim_solver.py", "test_cli.py", "test_nan_sweep.py")


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable


def _merge_counts(into, counts):
    for name, n in counts.items():
        into[name] = into.get(name, 0) + int(n)


def pytest_testnodedown(node, error):
    """pytest-xdist (controller): add up the counts a worker recorded."""
    from tests.helpers import RELIABILITY_COUNTS

    counts = getattr(node, "workeroutput", {}).get("reliability_counts", {})
    _merge_counts(RELIABILITY_COUNTS, counts)


def pytest_terminal_summary(terminalreporter):
    """Print the reliability counts (docs/reliability.md) that the tests recorded."""
    from tests.helpers import RELIABILITY_COUNTS

    if RELIABILITY_COUNTS:
        terminalreporter.section("reliability counts")
        for name, n in sorted(RELIABILITY_COUNTS.items()):
            terminalreporter.write_line(f"{name}: {n}")


def pytest_sessionfinish(session, exitstatus):
    workeroutput = getattr(session.config, "workeroutput", None)
    if workeroutput is not None:  # a pytest-xdist worker: hand the counts to the controller
        from tests.helpers import RELIABILITY_COUNTS

        workeroutput["reliability_counts"] = dict(RELIABILITY_COUNTS)
    if _OWNS_CACHE:
        shutil.rmtree(SESSION_CACHE, ignore_errors=True)
