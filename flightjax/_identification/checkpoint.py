"""Checkpoints of long computations (fits): atomic, self-checking, refusing the wrong problem.

A checkpoint is one ``.npz`` file (``allow_pickle=False``: nothing in it is executed) with

- the arrays of the saved state, under names ``tree/leaf`` (e.g. ``theta/0``), and
- ``__header__``: a JSON string with the format tag and version, the iteration, the
  *problem fingerprint* (a SHA-256 of everything that defines the problem: config text,
  data files, fit options), free-form metadata (the loss history, ...), and for every array
  its shape, dtype and a SHA-256 of its bytes.

Writes are atomic: the file is written to a temporary file in the same directory, flushed
and ``fsync``-ed, then renamed over the old checkpoint with ``os.replace`` (atomic on POSIX
and Windows), and the directory is ``fsync``-ed. A process killed at any instant leaves
either the old checkpoint or the new one, never a mixture; a stray temporary file from a
killed writer is removed by the next save. Loading verifies the header, the fingerprint and
every array's checksum, and raises :class:`CheckpointError` (an :class:`InputError`) with
the reason, never a traceback from numpy or zipfile.

One writer per checkpoint path at a time.
"""

from __future__ import annotations

import glob
import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from typing import Any

import jax
import numpy as np

from .._validation import InputError

__all__ = ["CheckpointError", "Checkpoint", "FORMAT", "VERSION", "fingerprint",
           "save_checkpoint", "load_checkpoint", "restore_like", "FitCheckpointer"]

FORMAT = "flightjax-checkpoint"
VERSION = 1


class CheckpointError(InputError):
    """A checkpoint that cannot be used: missing, corrupt, another version or problem."""


@dataclass
class Checkpoint:
    """A loaded checkpoint.

    - `iteration`: int, the iteration it was written at.
    - `problem`: str, the problem fingerprint (:func:`fingerprint`).
    - `arrays`: dict name -> numpy array (trees stored as ``name/i`` leaves).
    - `meta`: dict of JSON values.
    """

    iteration: int
    problem: str
    arrays: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def leaves(self, tree: str) -> list[np.ndarray]:
        """The leaves stored for `tree` (``tree/0``, ``tree/1``, ...), in order."""
        n = int(self.meta.get("trees", {}).get(tree, -1))
        if n < 0:
            raise CheckpointError(f"checkpoint: no saved tree {tree!r} "
                                  f"(has {sorted(self.meta.get('trees', {}))})")
        return [self.arrays[f"{tree}/{i}"] for i in range(n)]


def fingerprint(*parts: Any) -> str:
    """SHA-256 (hex) of `parts`: bytes are hashed as they are, str as UTF-8, anything else
    as its canonical JSON; each part is length-prefixed so that boundaries count."""
    h = hashlib.sha256(f"{FORMAT}/{VERSION}".encode())
    for p in parts:
        if isinstance(p, bytes | bytearray | memoryview):
            b = bytes(p)
        elif isinstance(p, str):
            b = p.encode("utf-8")
        else:
            b = json.dumps(p, sort_keys=True, separators=(",", ":")).encode()
        h.update(len(b).to_bytes(8, "little"))
        h.update(b)
    return h.hexdigest()


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


def _remove_stale_temporaries(path: str) -> None:
    """Remove temporary files of this checkpoint left by writers that no longer run."""
    d, base = os.path.split(path)
    for tmp in glob.glob(os.path.join(d or ".", f".{glob.escape(base)}.*.tmp")):
        try:
            pid = int(os.path.basename(tmp)[len(base) + 2:].split(".", 1)[0])
        except ValueError:
            continue
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)  # alive (or not ours to signal): leave its file alone
        except ProcessLookupError:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        except PermissionError:
            pass


def save_checkpoint(path, *, iteration: int, problem: str, arrays: dict | None = None,
                    trees: dict | None = None, meta: dict | None = None) -> None:
    """Write a checkpoint atomically (see the module docstring).

    **Arguments:**

    - `path`: the checkpoint file (``.npz``); its directory must exist.
    - `iteration`: int >= 0.
    - `problem`: the problem fingerprint (:func:`fingerprint`).
    - `arrays`: dict name -> array-like (names without ``/``).
    - `trees`: dict name -> pytree of arrays (stored leaf by leaf; restore with
      :func:`restore_like` and the same pytree structure).
    - `meta`: dict of JSON-serialisable values (floats are stored exactly: JSON ``repr``).
    """
    path = os.fspath(path)
    out: dict[str, np.ndarray] = {}
    for name, a in (arrays or {}).items():
        if "/" in name or name.startswith("__"):
            raise InputError(f"checkpoint array name {name!r}: no '/' and no leading '__'")
        out[name] = np.asarray(a)
    tree_sizes = {}
    for name, tree in (trees or {}).items():
        leaves = jax.tree.leaves(tree)
        tree_sizes[name] = len(leaves)
        for i, leaf in enumerate(leaves):
            out[f"{name}/{i}"] = np.asarray(leaf)
    for name, a in out.items():
        if a.dtype.kind not in "biuf":
            raise InputError(f"checkpoint array {name!r}: numeric arrays only, got {a.dtype}")
    header = {"format": FORMAT, "version": VERSION, "iteration": int(iteration),
              "problem": str(problem), "meta": dict(meta or {}, trees=tree_sizes),
              "arrays": {k: [list(a.shape), a.dtype.str, _digest(a)] for k, a in out.items()}}
    text = json.dumps(header)
    _remove_stale_temporaries(path)
    d, base = os.path.split(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{base}.{os.getpid()}.", suffix=".tmp", dir=d)
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, __header__=np.array(text), **out)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:  # make the rename itself durable
        dfd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)


def load_checkpoint(path, *, problem: str | None = None) -> Checkpoint:
    """Read and verify a checkpoint.

    **Arguments:** `path`; `problem`: the expected fingerprint (None: accept any).

    **Raises:** :class:`CheckpointError` for a missing or unreadable file, a wrong format
    or version, a checksum mismatch (corruption) or a different problem.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise CheckpointError(f"{path}: no such checkpoint")
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile, numpy, OS errors: all mean "not a usable file"
        raise CheckpointError(f"{path}: not a readable checkpoint ({type(e).__name__}: "
                              f"{e})") from None
    try:
        header = json.loads(str(raw.pop("__header__")))
        fmt, version = header["format"], header["version"]
    except Exception:
        raise CheckpointError(f"{path}: no valid checkpoint header") from None
    if fmt != FORMAT:
        raise CheckpointError(f"{path}: not a flightjax checkpoint (format {fmt!r})")
    if version != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {version!r}; this flightjax "
                              f"reads version {VERSION}")
    try:
        iteration, fp = int(header["iteration"]), str(header["problem"])
        meta, specs = dict(header["meta"]), dict(header["arrays"])
    except Exception:
        raise CheckpointError(f"{path}: incomplete checkpoint header") from None
    if set(specs) != set(raw):
        raise CheckpointError(f"{path}: arrays {sorted(set(specs) ^ set(raw))} do not match "
                              "the header")
    for name, (shape, dtype, digest) in specs.items():
        a = raw[name]
        if list(a.shape) != list(shape) or a.dtype.str != dtype or _digest(a) != digest:
            raise CheckpointError(f"{path}: array {name!r} is corrupt (checksum, shape or "
                                  "dtype differs from the header)")
    if problem is not None and fp != problem:
        raise CheckpointError(
            f"{path}: written for a different problem (the config, the data or the fit "
            f"options changed: fingerprint {fp[:12]} != {problem[:12]}); delete it or use "
            "another checkpoint path")
    return Checkpoint(iteration=iteration, problem=fp, arrays=raw, meta=meta)


def restore_like(template, leaves, name: str = "tree"):
    """Rebuild a pytree with the structure, shapes and dtypes of `template` from saved
    `leaves`; raises :class:`CheckpointError` if they do not fit."""
    t_leaves, treedef = jax.tree.flatten(template)
    if len(t_leaves) != len(leaves):
        raise CheckpointError(f"checkpoint: {name} has {len(leaves)} arrays, expected "
                              f"{len(t_leaves)} (a different optimizer or problem?)")
    out = []
    for i, (t, x) in enumerate(zip(t_leaves, leaves, strict=True)):
        t_shape, t_dtype = np.shape(t), np.asarray(t).dtype
        if tuple(np.shape(x)) != tuple(t_shape) or np.asarray(x).dtype != t_dtype:
            raise CheckpointError(
                f"checkpoint: {name}[{i}] has shape {np.shape(x)} and dtype "
                f"{np.asarray(x).dtype}, expected {t_shape} and {t_dtype} (written in "
                "another precision, e.g. with/without --x64?)")
        out.append(jax.numpy.asarray(x, dtype=t_dtype))
    return jax.tree.unflatten(treedef, out)


class FitCheckpointer:
    """Writes the state that :func:`flightjax.fit` hands its `checkpoint` callback, every
    `every` iterations, to `path`; and loads it back for ``fit(..., resume=...)``.

    **Arguments:** `path` (``.npz``); `problem`: the fingerprint of the fit problem;
    `every`: iterations between checkpoints (a checkpoint is written at the first chunk
    boundary at least `every` iterations after the previous one).

    The state is a dict ``{"iteration": int, "history": [float], "best_loss": float,
    "trees": {name: pytree}}``; :meth:`load` returns it with each tree as its list of
    leaves (the fit rebuilds them with :func:`restore_like`).
    """

    def __init__(self, path, problem: str, every: int = 10):
        if not isinstance(every, int) or every < 1:
            raise InputError(f"checkpoint every: must be a positive integer, got {every!r}")
        self.path, self.problem, self.every = os.fspath(path), problem, every
        self.last = None
        self.written = 0

    def __call__(self, state: dict) -> None:
        it = int(state["iteration"])
        if self.last is not None and it - self.last < self.every:
            return
        save_checkpoint(self.path, iteration=it, problem=self.problem, trees=state["trees"],
                        meta={"history": [float(x) for x in state["history"]],
                              "best_loss": float(state["best_loss"])})
        self.last = it
        self.written += 1

    def load(self) -> dict:
        """The saved state (see the class docstring); raises :class:`CheckpointError`."""
        ck = load_checkpoint(self.path, problem=self.problem)
        try:
            history = [float(x) for x in ck.meta["history"]]
            best_loss = float(ck.meta["best_loss"])
        except (KeyError, TypeError, ValueError):
            raise CheckpointError(f"{self.path}: not a fit checkpoint (no loss history)"
                                  ) from None
        self.last = ck.iteration
        return {"iteration": ck.iteration, "history": history, "best_loss": best_loss,
                "trees": {name: ck.leaves(name) for name in ck.meta.get("trees", {})}}
