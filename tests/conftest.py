"""Test configuration: the physics is tested in float64 (float32 is the library default)."""

import os

import jax

# The CLI turns on JAX's persistent compilation cache by default (~/.cache/flightjax);
# tests must neither read a warm cache left by earlier runs (their timings and behaviour
# would depend on the machine's history) nor fill the user's. Subprocesses inherit this;
# the cache's own tests clear it and pass an explicit --cache-dir.
os.environ["FLIGHTJAX_NO_CACHE"] = "1"

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_platforms", "cpu")


def pytest_terminal_summary(terminalreporter):
    """Print the reliability counts (docs/reliability.md) that the tests recorded."""
    from tests.helpers import RELIABILITY_COUNTS

    if RELIABILITY_COUNTS:
        terminalreporter.section("reliability counts")
        for name, n in sorted(RELIABILITY_COUNTS.items()):
            terminalreporter.write_line(f"{name}: {n}")
