"""The persistent compilation cache: compiled XLA programs kept on disk between runs.

A rollout or a trim compiles in seconds; with the cache enabled a second process that runs
the same computation (same shapes, dtypes, JAX version and flags) loads the compiled
program from disk instead. :func:`enable_compilation_cache` turns JAX's persistent cache on
(``jax_compilation_cache_dir``) and lowers its thresholds so that every program is stored,
not only the ones that took more than a second to compile. The command line enables it by
default (``flightjax --cache-dir DIR``; ``--no-cache`` or ``FLIGHTJAX_NO_CACHE=1`` turn it
off).

The cache is safe to share between runs and to delete at any time; JAX keys each entry by
a hash of the program, the compile options and the JAX/XLA versions.
"""

from __future__ import annotations

import os

__all__ = ["enable_compilation_cache", "default_cache_dir", "cache_disabled"]

#: Set (to anything but ``""`` or ``"0"``) to turn the cache off.
ENV_DISABLE = "FLIGHTJAX_NO_CACHE"
#: Overrides the default directory.
ENV_DIR = "FLIGHTJAX_CACHE_DIR"


def default_cache_dir() -> str:
    """``$FLIGHTJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/flightjax/jax``, else
    ``~/.cache/flightjax/jax``."""
    if os.environ.get(ENV_DIR):
        return os.path.expanduser(os.environ[ENV_DIR])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "flightjax", "jax")


def cache_disabled() -> bool:
    """True when ``FLIGHTJAX_NO_CACHE`` is set to anything but ``""`` or ``"0"``."""
    return os.environ.get(ENV_DISABLE, "").strip() not in ("", "0")


def enable_compilation_cache(path: str | os.PathLike | None = None, *,
                             min_compile_time_secs: float = 0.0) -> str | None:
    """Store every compiled program in `path` and reuse it in later runs.

    **Arguments:**

    - `path`: the cache directory (created if missing); default :func:`default_cache_dir`.
    - `min_compile_time_secs`: store only programs that took at least this long to compile
      (JAX's default is 1 s; flightjax's rollouts and trims take less, so 0).

    **Returns:** the directory used, or None when ``FLIGHTJAX_NO_CACHE`` disables the
    cache. Call it before the first computation of the process (JAX reads the setting when
    it first compiles).
    """
    if cache_disabled():
        return None
    import jax

    path = os.path.abspath(os.path.expanduser(os.fspath(path) if path is not None
                                              else default_cache_dir()))
    os.makedirs(path, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", float(min_compile_time_secs))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    return path
