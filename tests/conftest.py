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
jax.config.update("jax_compilation_cache_dir", SESSION_CACHE)
# store every program, not only those over JAX's default 1 s of compile: the notebooks and
# CLI runs compile many small programs again in each fresh interpreter
os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")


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
