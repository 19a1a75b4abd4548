"""Devices for the batched entry points: the CPU device count and the batch mesh.

Importing flightjax changes nothing in JAX. XLA:CPU splits every loop over all cores of the
process (intra-op threads), which for batched rollouts costs more in synchronisation than it
gains; one host ("CPU") device per core, each running its share of the batch, does better
(about 3x on 2 cores at batch 8192, docs/performance.md). To get that, ask for it once,
before JAX runs anything:

    import flightjax as fj
    fj.configure_cpu_devices()        # one per usable core, or FLIGHTJAX_CPU_DEVICES=N

or configure JAX yourself (``jax.config.update("jax_num_cpu_devices", n)``,
``XLA_FLAGS=--xla_force_host_platform_device_count=n``); flightjax uses whatever devices JAX
has. The ``flightjax`` command line calls :func:`configure_cpu_devices` at start-up.
"""

from __future__ import annotations

import os

import jax
import numpy as np
from jax.sharding import Mesh

from .._validation import InputError

__all__ = ["usable_cores", "configure_cpu_devices", "batch_mesh", "MIN_AIRCRAFT_PER_DEVICE"]

#: ``devices=None``: split a batch over at most ``B // MIN_AIRCRAFT_PER_DEVICE`` devices.
#: Measured on 2 cores (``docs/performance.md``, "Forward rollouts"): 8 aircraft per
#: device ran at 0.78x one device, 12 per device 1.39x, 16 and 32 per device 2.0x.
MIN_AIRCRAFT_PER_DEVICE = 12


def usable_cores() -> int:
    """The number of cores this process may run on (its CPU affinity)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _chosen_by_user() -> bool:
    """Whether the CPU device count was chosen already: ``jax_num_cpu_devices`` set, or
    ``--xla_force_host_platform_device_count`` in ``XLA_FLAGS``."""
    return (jax.config.jax_num_cpu_devices > 0
            or "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""))


def configure_cpu_devices(n: int | None = None) -> int | None:
    """Ask JAX for `n` CPU ("host") devices; call before JAX runs anything.

    **Arguments:** `n`: number of devices (a scalar int); None reads
    ``FLIGHTJAX_CPU_DEVICES``, and where that is unset or empty leaves a count the user
    chose already (``jax_num_cpu_devices``, ``--xla_force_host_platform_device_count``)
    and otherwise asks for one per usable core (:func:`usable_cores`).

    **Returns:** the number of CPU devices JAX will use, or None where it was left as the
    user chose. If JAX has already started, this changes nothing: it returns the count JAX
    has when that is the one asked for, or when none was asked for (no `n`, no
    ``FLIGHTJAX_CPU_DEVICES``: one per core is only a preference), and raises
    :class:`flightjax.InputError` otherwise (the count can only be chosen before JAX
    starts).
    """
    asked = n is not None
    if n is None:
        env = os.environ.get("FLIGHTJAX_CPU_DEVICES", "").strip()
        if not env:
            if _chosen_by_user():
                return None
            n = usable_cores()
        else:
            asked = True
            try:
                n = int(env)
            except ValueError:
                raise InputError(f"FLIGHTJAX_CPU_DEVICES: must be an integer, got {env!r}"
                                 ) from None
            if n < 1:
                raise InputError(f"FLIGHTJAX_CPU_DEVICES: must be >= 1, got {env!r}")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise InputError(f"n: must be a positive integer, got {n!r}")
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # JAX has started: its device count is fixed
        have = len(jax.devices("cpu"))
        if have != n and asked:
            raise InputError(f"configure_cpu_devices: JAX has already started with {have} "
                             f"CPU device(s); call this (or set FLIGHTJAX_CPU_DEVICES={n} and "
                             "call it) before any JAX computation") from None
        return have
    return n


def batch_mesh(devices=None, n_batch: int | None = None) -> Mesh:
    """A one-axis mesh named ``"batch"`` over `devices`: an int (the first that many of
    :func:`jax.devices`), a sequence of devices, or None: every device of every process
    under :mod:`jax.distributed`; on one process the first
    ``min(n_devices, n_batch // MIN_AIRCRAFT_PER_DEVICE)`` (at least one; all of them
    when `n_batch` is None)."""
    if devices is None:
        devs = jax.devices()
        if n_batch is not None and jax.process_count() == 1:
            devs = devs[:max(1, min(len(devs), n_batch // MIN_AIRCRAFT_PER_DEVICE))]
    elif isinstance(devices, int | np.integer):
        all_devs = jax.devices()
        if not 1 <= devices <= len(all_devs):
            raise InputError(f"devices: must be between 1 and {len(all_devs)}, got {devices}")
        devs = all_devs[:devices]
    else:
        devs = list(devices)
        if not devs:
            raise InputError("devices: got an empty sequence")
    return Mesh(np.array(devs), ("batch",))
