"""Reading and writing flight data: one CSV schema and an NPZ equivalent.

The schema (every column, unit, and what is required) is documented in
``docs/data-format.md``. In short: a header of ``name [unit]`` columns (``t [s]`` required,
every other channel optional, vectors all-or-nothing), SI units only (a different unit is an
error, never converted), metadata as ``# key: value`` lines before the header with
JSON-encoded values, and ``repr`` floats, so a written file reads back bit for bit. Nothing
from a file is ever executed: no ``eval``, no pickle (``allow_pickle=False``).
"""

from __future__ import annotations

import io
import json
import os
import re
import warnings
from collections.abc import Sequence

import numpy as np

from .._validation import InputError
from .dataset import FlightDataSet
from .flight_data import FlightData
from .flight_schema import CHANNELS, Metadata, channel_problem

__all__ = ["read_csv", "write_csv", "read_npz", "write_npz", "load_flight", "load_flights",
           "csv_columns", "csv_string", "DataRepairWarning", "FORMAT"]

#: The format tag written to every file (``# format: ...`` in CSV, ``__format__`` in NPZ).
FORMAT = "flightjax-flight-data/1"

_HEADER_COL = re.compile(r"(.*?)\s*\[(.*)\]\Z")
_META_LINE = re.compile(r"([A-Za-z_][A-Za-z0-9_.\-]*):\s?(.*)\Z")
_PROP_COL = re.compile(r"prop_omega_(0|[1-9][0-9]{0,3})\Z")


class DataRepairWarning(UserWarning):
    """A reader repaired the data (``repair=True``): the message says what it dropped."""


def _column_names(channel: str, n_propellers: int = 0) -> list[str]:
    comps, unit = CHANNELS[channel]
    if channel == "prop_omega":
        comps = tuple(f"prop_omega_{i}" for i in range(n_propellers))
    return [f"{c} [{unit}]" for c in (comps if comps is not None else (channel,))]


def csv_columns(n_propellers: int = 0) -> list[str]:
    """Every CSV column name, in file order, for a flight with `n_propellers` propeller
    speeds recorded; e.g. ``["t [s]", "p_n [m]", ..., "beta [rad]"]``."""
    cols = ["t [s]"]
    for c in CHANNELS:
        cols += _column_names(c, n_propellers)
    return cols


# name (without unit) -> (channel, component index, unit)
_KNOWN = {"t": ("t", None, "s")}
for _ch, (_comps, _unit) in CHANNELS.items():
    if _comps is None:
        _KNOWN[_ch] = (_ch, None, _unit)
    else:
        for _i, _c in enumerate(_comps):
            _KNOWN[_c] = (_ch, _i, _unit)


# --- CSV ------------------------------------------------------------------------------


def write_csv(data: FlightData, target) -> None:
    """Write one flight as CSV (``repr`` floats: reading it back is bit-exact).

    **Arguments:**

    - `data`: a :class:`FlightData` (one flight, concrete arrays).
    - `target`: a path, or a text file object.
    """
    if "format" in data.metadata:
        raise InputError("metadata['format']: the key 'format' is reserved for the file format")
    lines = [f"# format: {json.dumps(FORMAT)}"]
    lines += [f"# {k}: {json.dumps(v)}" for k, v in data.metadata.items()]
    header, columns = ["t [s]"], [np.asarray(data.t)]
    for c in data.channels:
        a = np.asarray(getattr(data, c), dtype=np.float64)
        header += _column_names(c, data.n_propellers)
        columns += [a] if a.ndim == 1 else list(a.T)
    lines.append(",".join(header))
    cells = [list(map(repr, col.tolist())) for col in columns]
    lines += [",".join(row) for row in zip(*cells, strict=True)]
    text = "\n".join(lines) + "\n"
    if hasattr(target, "write"):
        target.write(text)
    else:
        with open(target, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)


def _meta_value(raw: str):
    try:
        v = json.loads(raw)
    except (ValueError, RecursionError):
        return raw.strip()
    return v if isinstance(v, str | int | float | bool) else raw.strip()


def _parse_header(line: str, ln: int, where: str):
    """Columns -> list of (channel, component, label)."""
    cols, seen = [], set()
    for k, col in enumerate(c.strip() for c in line.split(",")):
        m = _HEADER_COL.match(col)
        if not m:
            raise InputError(f"{where}line {ln}: header column {k + 1} {col!r}: must be "
                             f"'name [unit]', e.g. 't [s]' (see docs/data-format.md)")
        name, unit = m.group(1), m.group(2)
        pm = _PROP_COL.match(name)
        if pm:
            channel, comp, want = "prop_omega", int(pm.group(1)), "rad/s"
        elif name in _KNOWN:
            channel, comp, want = _KNOWN[name]
        else:
            raise InputError(f"{where}column {col!r}: unknown column; known: "
                             f"{', '.join(csv_columns(1))} (see docs/data-format.md)")
        if unit != want:
            raise InputError(f"{where}column {col!r}: unit must be [{want}], got [{unit}] "
                             f"(units are not converted: convert to SI first)")
        if name in seen:
            raise InputError(f"{where}column {col!r}: appears more than once")
        seen.add(name)
        cols.append((channel, comp, col))
    if "t" not in seen:
        raise InputError(f"{where}header: the time column 't [s]' is required")
    for channel, (comps, _) in CHANNELS.items():
        got = sorted(c for ch, c, _ in cols if ch == channel)
        want = list(range(len(got))) if channel == "prop_omega" else (
            [] if comps is None else list(range(len(comps))))
        if got and want and got != want:
            missing = sorted(set(want) - set(got))
            names = _column_names(channel, max(got) + 1)
            raise InputError(f"{where}header: {channel} is partly recorded: column(s) "
                             f"{', '.join(repr(names[i]) for i in missing)} missing")
    return cols


def _parse_csv(text: str, where: str, repair: bool) -> FlightData:
    meta, cols, rows, lines = {}, None, [], []
    for ln, line in enumerate(text.splitlines(), 1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            if cols is not None:
                raise InputError(f"{where}line {ln}: comment lines must come before the header")
            body = s[1:].strip()
            if not body:
                continue
            m = _META_LINE.match(body)
            if not m:
                raise InputError(f"{where}line {ln}: a comment must be metadata "
                                 f"'# key: value', got {s[:60]!r}")
            key = m.group(1)
            if key in meta:
                raise InputError(f"{where}line {ln}: metadata key {key!r} appears twice")
            meta[key] = _meta_value(m.group(2))
        elif cols is None:
            cols = _parse_header(s, ln, where)
        else:
            cells = s.split(",")
            if len(cells) != len(cols):
                raise InputError(f"{where}line {ln}: expected {len(cols)} values, "
                                 f"got {len(cells)}")
            row = []
            for cell, (_, _, label) in zip(cells, cols, strict=True):
                cell = cell.strip()
                try:
                    row.append(float(cell) if cell else np.nan)
                except ValueError:
                    raise InputError(f"{where}line {ln}, column {label!r}: not a number: "
                                     f"{cell[:40]!r}") from None
            rows.append(row)
            lines.append(ln)
    if cols is None:
        raise InputError(f"{where}no header line (expected e.g. 't [s],p_n [m],...')")
    if not rows:
        raise InputError(f"{where}no data rows after the header")
    fmt = meta.pop("format", FORMAT)
    if fmt != FORMAT:
        raise InputError(f"{where}format: expected {FORMAT!r}, got {fmt!r}")
    table = np.array(rows, dtype=np.float64).reshape(len(rows), len(cols))
    line_no = np.array(lines, dtype=int)
    table, line_no = _drop_nan_rows(table, line_no, [c[2] for c in cols], where, repair)
    arrays = {}
    for channel in ["t", *CHANNELS]:
        idx = sorted((comp or 0, k) for k, (ch, comp, _) in enumerate(cols) if ch == channel)
        if not idx:
            continue
        block = table[:, [k for _, k in idx]]
        scalar = channel == "t" or CHANNELS[channel][0] is None
        arrays[channel] = block[:, 0] if scalar else block
        problem = channel_problem(channel, arrays[channel])
        if problem is not None:
            i, c, msg = problem
            label = (cols[idx[c][1]][2] if c is not None else
                     cols[idx[0][1]][2] if len(idx) == 1 else
                     f"{cols[idx[0][1]][2]} .. {cols[idx[-1][1]][2]}")
            raise InputError(f"{where}line {line_no[i]}, column {label!r}: {msg}")
    return FlightData(**arrays, metadata=Metadata(meta))


def _drop_nan_rows(table, line_no, labels, where, repair):
    nan = np.isnan(table)
    if not nan.any():
        return table, line_no
    bad_rows = nan.any(axis=1)
    if not repair:
        i, k = (int(j) for j in np.argwhere(nan)[0])
        raise InputError(f"{where}line {line_no[i]}, column {labels[k]!r}: NaN (or empty); "
                         f"{int(bad_rows.sum())} row(s) contain NaN; pass repair=True to "
                         f"drop them")
    dropped = line_no[bad_rows]
    shown = ", ".join(map(str, dropped[:10])) + (", ..." if len(dropped) > 10 else "")
    warnings.warn(f"{where}dropped {len(dropped)} row(s) containing NaN (line {shown})",
                  DataRepairWarning, stacklevel=4)
    if bad_rows.all():
        raise InputError(f"{where}every row contains NaN; nothing left after repair")
    return table[~bad_rows], line_no[~bad_rows]


def read_csv(source, *, repair: bool = False) -> FlightData:
    """Read one flight from CSV (schema: ``docs/data-format.md``).

    **Arguments:**

    - `source`: a path, or a text file object.
    - `repair`: if True, rows containing NaN (or empty cells) are dropped with a
      :class:`DataRepairWarning` giving their count and line numbers; by default they are
      an error. Non-monotonic time is always an error.

    **Returns:** a validated :class:`FlightData`; absent columns are absent channels (see
    ``.channels``).

    **Raises:** :class:`flightjax.InputError` naming the line and column for unknown
    columns, wrong units, malformed numbers, NaN, out-of-range controls, non-unit
    quaternions or non-increasing time.
    """
    where = "" if hasattr(source, "read") else f"{os.fspath(source)}: "
    try:
        if hasattr(source, "read"):
            text = source.read()
        else:
            with open(source, encoding="utf-8") as f:
                text = f.read()
    except UnicodeDecodeError as e:
        raise InputError(f"{where}not UTF-8 text ({e.reason} at byte {e.start})") from None
    if isinstance(text, bytes):
        raise InputError(f"{where}expected a text file object, got bytes")
    return _parse_csv(text, where, repair)


# --- NPZ ------------------------------------------------------------------------------


def write_npz(data: FlightData, target) -> None:
    """Write one flight as an uncompressed ``.npz`` of float64 arrays named like the
    :class:`FlightData` fields, plus ``__format__`` and ``__metadata__`` (a JSON string);
    no pickled objects.

    **Arguments:** `data`: a :class:`FlightData`; `target`: a path or binary file object.
    """
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in data.arrays().items()}
    np.savez(target, __format__=np.array(FORMAT),
             __metadata__=np.array(json.dumps(dict(data.metadata))), **arrays)


def read_npz(source, *, repair: bool = False) -> FlightData:
    """Read one flight written by :func:`write_npz` (``allow_pickle=False``).

    **Arguments:** `source`: a path or binary file object; `repair`: drop samples with NaN
    in any channel (with a :class:`DataRepairWarning`) instead of raising.

    **Returns:** a validated :class:`FlightData`.
    """
    where = "" if hasattr(source, "read") else f"{os.fspath(source)}: "
    try:
        if hasattr(source, "read"):
            with np.load(source, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
        else:  # our own handle: np.load leaks its file when the archive is corrupt
            with open(source, "rb") as f, np.load(f, allow_pickle=False) as z:
                raw = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise
    except Exception as e:  # any failure to parse the archive is bad input
        raise InputError(f"{where}not a readable .npz file ({type(e).__name__}: {e})") from None
    fmt = raw.pop("__format__", np.array(FORMAT))
    if fmt.shape != () or str(fmt) != FORMAT:
        raise InputError(f"{where}__format__: expected {FORMAT!r}, got {fmt!r}")
    meta = raw.pop("__metadata__", np.array("{}"))
    try:
        meta = json.loads(str(meta)) if meta.shape == () else None
    except (ValueError, RecursionError):
        meta = None
    if not isinstance(meta, dict):
        raise InputError(f"{where}__metadata__: must be a JSON object string")
    unknown = sorted(set(raw) - {"t", *CHANNELS})
    if unknown:
        raise InputError(f"{where}unknown array(s) {unknown}; known: t, {', '.join(CHANNELS)}")
    if "t" not in raw:
        raise InputError(f"{where}the time array 't' is required")
    if raw["t"].ndim != 1:
        raise InputError(f"{where}t: expected shape (n,), got {raw['t'].shape}")
    for k, a in raw.items():
        if a.dtype.kind not in "fiu":
            raise InputError(f"{where}{k}: must be a numeric array, got dtype {a.dtype}")
        if a.ndim == 0 or a.shape[0] != raw["t"].shape[0]:
            raise InputError(f"{where}{k}: expected a leading time axis of length "
                             f"{raw['t'].shape[0]}, got shape {a.shape}")
    raw = {k: a.astype(np.float64) for k, a in raw.items()}
    bad = np.zeros(raw["t"].shape[0], bool)
    for a in raw.values():
        bad |= np.isnan(a.reshape(a.shape[0], -1)).any(axis=1)
    if bad.any():
        first = next(k for k, a in raw.items() if np.isnan(a[np.argmax(bad)]).any())
        if not repair:
            raise InputError(f"{where}{first}[{int(np.argmax(bad))}]: NaN; {int(bad.sum())} "
                             f"sample(s) contain NaN; pass repair=True to drop them")
        warnings.warn(f"{where}dropped {int(bad.sum())} sample(s) containing NaN",
                      DataRepairWarning, stacklevel=2)
        if bad.all():
            raise InputError(f"{where}every sample contains NaN; nothing left after repair")
        raw = {k: a[~bad] for k, a in raw.items()}
    try:
        return FlightData(**raw, metadata=Metadata(meta))
    except InputError as e:
        raise InputError(f"{where}{e}") from None


# --- several files --------------------------------------------------------------------


def load_flight(path, *, repair: bool = False) -> FlightData:
    """Read a ``.csv`` or ``.npz`` flight file (by extension); see :func:`read_csv`."""
    ext = os.path.splitext(os.fspath(path))[1].lower()
    if ext == ".csv":
        return read_csv(path, repair=repair)
    if ext == ".npz":
        return read_npz(path, repair=repair)
    raise InputError(f"{os.fspath(path)}: unknown file type {ext!r}; expected .csv or .npz")


def load_flights(paths: Sequence, *, dt=None, n_samples: int | None = None,
                 channels: str = "same", repair: bool = False) -> FlightDataSet:
    """Read several flight files into one :class:`FlightDataSet` (names: the paths).

    **Arguments:** `paths`: a sequence of ``.csv`` / ``.npz`` paths; `dt`, `n_samples`,
    `channels`: as in :meth:`FlightDataSet.stack` (resample, crop to equal length, which
    channels to keep); `repair`: as in :func:`read_csv`.

    **Returns:** a :class:`FlightDataSet` with a leading flight axis.
    """
    if isinstance(paths, str | bytes | os.PathLike):
        raise InputError("paths: must be a sequence of paths, got a single path; "
                         "use [path] or sorted(glob.glob(pattern))")
    paths = list(paths)
    flights = [load_flight(p, repair=repair) for p in paths]
    return FlightDataSet.stack(flights, dt=dt, n_samples=n_samples, channels=channels,
                               names=[os.fspath(p) for p in paths])


def csv_string(data: FlightData) -> str:
    """The CSV text of :func:`write_csv`."""
    buf = io.StringIO()
    write_csv(data, buf)
    return buf.getvalue()
