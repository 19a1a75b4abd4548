"""Random valid configs and random corruptions of config text (and of flight-data files),
for the property tests in ``tests/test_config_fuzz.py``; also runnable as a plain fuzzing
loop (e.g. in float32, the library default)::

    python -m tests.config_fuzz 2000 0        # cases, seed

Valid configs are built from the schema's ranges (``flightjax/config_schema.py``) and
written as TOML by :func:`to_toml`. Corruptions (:func:`corrupt`) act on the bytes of a
valid text: deleted, duplicated, swapped and truncated lines, values swapped between keys,
hostile values (wrong types, NaN/inf, huge and tiny numbers, huge integers, deep nesting,
long strings, dates), renamed keys and table headers, and byte garbage (NUL, invalid
UTF-8). The only acceptable outcomes are a loaded aircraft or a :class:`ConfigError`.
"""

from __future__ import annotations

import contextlib
import json
import math
import pathlib
import signal
import sys
import time

import numpy as np

import flightjax as fj
from flightjax._io.config import build_aircraft, parse_config
from flightjax._io.flight_files import csv_string
from flightjax._physics.controls import SURFACE_CHANNELS

ROOT = pathlib.Path(__file__).resolve().parents[1]
BASES = {p.stem: (ROOT / "configs" / f"{p.stem}.toml").read_bytes()
         for p in sorted((ROOT / "configs").glob("*.toml"))}

# ----------------------------------------------------------------------------- TOML


def _str(s: str) -> str:
    """A TOML basic string (control characters escaped)."""
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _val(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, str):
        return _str(x)
    if isinstance(x, list):
        return "[" + ", ".join(_val(v) for v in x) + "]"
    raise TypeError(type(x))


def to_toml(doc: dict) -> str:
    """TOML text of a config document (tables, arrays of tables, one level of nesting)."""
    lines = []

    def body(table, prefix):
        subs = []
        for k, v in table.items():
            if isinstance(v, dict):
                subs.append((k, v, False))
            elif isinstance(v, list) and v and all(isinstance(t, dict) for t in v):
                subs.append((k, v, True))
            else:
                lines.append(f"{k} = {_val(v)}")
        for k, v, array in subs:
            name = f"{prefix}.{k}" if prefix else k
            for t in (v if array else [v]):
                lines.append("")
                lines.append(f"[[{name}]]" if array else f"[{name}]")
                body(t, name)

    body(doc, "")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------- valid configs


class Draw:
    """Draws values from a hypothesis ``data`` object or a numpy Generator, so the same
    builder serves property tests (shrinking) and the plain fuzzing loop (speed)."""

    def __init__(self, source):
        self.source = source
        self.hyp = not isinstance(source, np.random.Generator)

    def float(self, lo, hi):
        if self.hyp:
            from hypothesis import strategies as st

            return self.source.draw(st.floats(lo, hi, allow_nan=False))
        return float(self.source.uniform(lo, hi))

    def int(self, lo, hi):
        if self.hyp:
            from hypothesis import strategies as st

            return self.source.draw(st.integers(lo, hi))
        return int(self.source.integers(lo, hi + 1))

    def bool(self):
        return bool(self.int(0, 1))

    def choice(self, seq):
        return seq[self.int(0, len(seq) - 1)]

    def vec(self, lo, hi, n=3):
        return [self.float(lo, hi) for _ in range(n)]

    def name(self, used: set):
        alphabet = "abcXYZ_-. 0é\"\\\t'#[]="
        n = self.int(1, 8)
        s = "".join(self.choice(alphabet) for _ in range(n))
        if not s.strip():
            s = "n" + s
        while s in used:
            s += "_"
        used.add(s)
        return s


def _rotation(d: Draw):
    q = np.array(d.vec(-1.0, 1.0, 4)) + np.array([1.5, 0.0, 0.0, 0.0])
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _stall(d: Draw, deg: bool):
    scale = 1.0 if deg else math.pi / 180
    alpha = [0.0 if d.bool() else d.float(5.0, 25.0) * scale for _ in range(4)]
    width = [d.float(0.5, 5.0) * scale for _ in range(4)]
    return alpha, width


def valid_config(d: Draw) -> dict:
    """A random config document that the schema accepts and that builds."""
    doc: dict = {"aircraft": {"name": d.name(set())}}
    if d.bool():
        doc["aircraft"]["cruise_speed"] = d.float(5.0, 100.0)
    if d.bool():
        doc["aircraft"]["cruise_altitude"] = d.float(-100.0, 10000.0)
    for key in ("reference_area", "reference_span", "reference_chord"):
        if d.bool():
            doc["aircraft"][key] = d.float(0.1, 50.0)
    names: set = set()
    s = d.float(0.2, 3.0)
    frame = [[s, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s]]  # never collinear
    doc["mass"] = [{"name": d.name(names), "mass": d.float(0.1, 500.0),
                    "position": p} for p in frame]
    for _ in range(d.int(0, 3)):
        doc["mass"].append({"name": d.name(names), "mass": d.float(0.01, 500.0),
                            "position": d.vec(-5.0, 5.0)})
    surf_names: set = set()
    doc["wing"] = []
    for _ in range(d.int(0, 2)):
        w = {"name": d.name(surf_names), "root": d.vec(-3.0, 3.0),
             "root_chord": d.float(0.1, 3.0), "tip_chord": d.float(0.1, 3.0),
             "semispan": d.float(0.3, 10.0), "sweep_deg": d.float(-40.0, 40.0),
             "incidence_deg": d.float(-5.0, 5.0), "twist_deg": d.float(-5.0, 5.0),
             "segments": d.int(1, 4), "cd0": d.float(0.002, 0.05), "cl0": d.float(-0.5, 0.5)}
        if d.bool():
            w["mirror"], w["dihedral_deg"] = False, 90.0
        else:
            w["dihedral_deg"] = d.float(-10.0, 10.0)
        if d.bool():
            w["lift_slope"] = d.float(1.0, 7.0)
        w["stall_alpha_deg"], w["stall_width_deg"] = _stall(d, True)
        w["stall_peak"] = d.vec(0.5, 3.0, 2)
        w["control"] = []
        for _ in range(d.int(0, 2)):
            a, b = sorted([d.float(0.0, 1.0), d.float(0.0, 1.0)])
            if b - a < 1e-3:
                a, b = 0.0, 1.0
            w["control"].append({"channel": d.choice(SURFACE_CHANNELS),
                                 "span_start": a, "span_end": b,
                                 "gain_deg": d.float(-30.0, 30.0)})
        doc["wing"].append(w)
    doc["surface"] = []
    for _ in range(d.int(0, 2)):
        srf = {"name": d.name(surf_names), "position": d.vec(-5.0, 5.0),
               "c0": d.float(0.0, 2.0), "cz": d.float(0.0, 20.0), "cz0": d.float(-1.0, 1.0),
               "stall_peak": d.vec(0.5, 3.0, 2)}
        how = d.int(0, 2)
        R = _rotation(d)
        if how == 0:
            srf["axes"] = R.tolist()
        elif how == 1:
            srf["x_axis"], srf["z_axis"] = R[:, 0].tolist(), R[:, 2].tolist()
        else:
            srf.update(incidence_deg=d.float(-10.0, 10.0), dihedral_deg=d.float(-90.0, 90.0),
                       sweep_deg=d.float(-45.0, 45.0))
        deg = d.bool()
        alpha, width = _stall(d, deg)
        srf["stall_alpha_deg" if deg else "stall_alpha"] = alpha
        srf["stall_width_deg" if deg else "stall_width"] = width
        srf["control"] = []
        for ch in sorted({d.choice(SURFACE_CHANNELS) for _ in range(d.int(0, 2))}):
            key = "gain_deg" if d.bool() else "gain"
            srf["control"].append({"channel": ch, key: d.float(-0.5, 0.5) * (
                180 / math.pi if key == "gain_deg" else 1.0)})
        doc["surface"].append(srf)
    doc["propeller"] = []
    prop_names: set = set()
    n = d.choice([4, 8])  # one exponent per aircraft (Propeller.stack requires it)
    for _ in range(d.int(0, 2)):
        lam_c = (n + 1.0) ** (-1.0 / n)
        p = {"name": d.name(prop_names), "position": d.vec(-3.0, 3.0), "spin": d.choice([1, -1]),
             "inertia": d.float(1e-4, 5.0), "exponent": n, "eta_cruise": d.float(0.5, 1.0)}
        if d.bool():
            ax = np.array(d.vec(-1.0, 1.0)) + np.array([2.0, 0.0, 0.0])
            p["axis"] = (ax / np.linalg.norm(ax)).tolist()
        if d.bool():  # cruise figures
            vc, rpm = d.float(10.0, 80.0), d.float(1000.0, 8000.0)
            J0 = vc / (rpm * 2 * math.pi / 60 * lam_c)
            p.update(cruise_speed=vc, cruise_rpm=rpm, cruise_power=d.float(1e3, 1e5),
                     radius=4 * (1 - lam_c) * J0 * d.float(1.2, 3.0))
            if d.bool():
                p["cruise_altitude"] = d.float(0.0, 3000.0)
            else:
                p["cruise_density"] = d.float(0.5, 1.3)
            J0_ref = J0
        else:
            J0_ref = d.float(0.1, 3.0)
            p.update(J0=J0_ref, F0=d.float(1e-3, 1.0), radius=d.float(0.05, 2.0),
                     omega_target=d.float(10.0, 500.0))
        if d.bool():
            fine = J0_ref * d.float(0.1, 0.9)
            coarse = J0_ref * d.float(1.1, 5.0)
            p.update(J0_fine=fine, J0_coarse=coarse, J0_feather=coarse * d.float(1.0, 50.0))
        if d.bool():
            p["governor_gain"] = d.float(0.1, 5.0)
        p["engine"] = {"power_sl": d.float(100.0, 3e5), "omega_stall": d.float(1.0, 200.0),
                       "idle_fraction": d.float(0.0, 0.99), "friction": d.float(0.0, 1.0),
                       "density_lapse": d.float(0.0, 1.0)}
        doc["propeller"].append(p)
    targets = [w["name"] for w in doc["wing"]] + [s["name"] for s in doc["surface"]]
    doc["control"] = []
    for _ in range(d.int(0, 2) if targets else 0):
        doc["control"].append({"surface": d.choice(targets),
                               "channel": d.choice(SURFACE_CHANNELS),
                               "gain_deg": d.float(-20.0, 20.0)})
    for key in ("wing", "surface", "propeller", "control"):
        if not doc[key]:
            del doc[key]
    return doc


# ---------------------------------------------------------------------- corruptions

HOSTILE = [
    '"text"', '""', "true", "false", "[]", "[1, 2]", '[[1.0, 2.0], "x"]', "{}", "{ a = 1 }",
    "nan", "+nan", "-nan", "inf", "+inf", "-inf", "1e308", "-1e308",
    "1.7976931348623157e308", "1e-320", "5e-324", "0", "0.0", "-0.0", "-1", "1", "2",
    "1e39", "-1e39", "3.5e38", "1e-46", "1e30", "1e-30", "1e12", "100000", "1000000000",
    "99999999999999999999", "9223372036854775807", "-9223372036854775808", "0x7fffffff",
    "1979-05-27", "1979-05-27T07:32:00Z", "07:32:00", '"' + "x" * 100_000 + '"',
    "[" * 100 + "]" * 100, "[" * 5000 + "]" * 5000, "{ a = " * 300 + "1" + " }" * 300,
    '"\\u0000"', '"\\uD800"', "'\\n'", '"é"', '"""multi\nline"""', "[1.0, nan, 2.0]",
    "[1e308, 1e308, 1e308]", "[0.0, 0.0, 0.0]", "[1.0, 0.0]", "[1.0, 2.0, 3.0, 4.0, 5.0]",
]
GARBAGE = [b"\x00", b"\xff\xfe", b"\xc3", b"\xed\xa0\x80", b"[", b"]", b"=", b'"', b"\n",
           b"#", b"[[", b"]]", b"\r", b"\t", b"\\", b"\x7f", b"\xef\xbb\xbf"]
KINDS = ("delete", "duplicate", "swap_lines", "swap_values", "hostile", "garbage",
         "truncate", "rename_key", "header")


def corrupt(text: bytes, edits) -> bytes:
    """Apply `edits`, a list of ``(kind, a, b, k)`` (kind from :data:`KINDS`, non-negative
    ints taken modulo what they index), to config bytes."""
    for kind, a, b, k in edits:
        lines = text.split(b"\n")
        i, j = a % len(lines), b % len(lines)
        if kind == "delete":
            del lines[i]
        elif kind == "duplicate":
            lines.insert(i, lines[i])
        elif kind == "swap_lines":
            lines[i], lines[j] = lines[j], lines[i]
        elif kind in ("swap_values", "hostile"):
            kv = [n for n, line in enumerate(lines) if b"=" in line]
            if not kv:
                continue
            i = kv[a % len(kv)]
            key = lines[i].split(b"=", 1)[0]
            if kind == "swap_values":
                other = lines[kv[b % len(kv)]].split(b"=", 1)[1]
                lines[i] = key + b"=" + other
            else:
                lines[i] = key + b"= " + HOSTILE[k % len(HOSTILE)].encode()
        elif kind == "garbage":
            pos = a % (len(text) + 1)
            text = text[:pos] + GARBAGE[k % len(GARBAGE)] * (1 + b % 3) + text[pos:]
            continue
        elif kind == "truncate":
            text = text[: a % (len(text) + 1)]
            continue
        elif kind == "rename_key":
            kv = [n for n, line in enumerate(lines) if b"=" in line]
            if kv:
                n = kv[a % len(kv)]
                key, val = lines[n].split(b"=", 1)
                key = key.strip()
                new = [key[:-1], key + b"_", key.upper(), b"x" + key][k % 4] or b"x"
                lines[n] = new + b" =" + val
        elif kind == "header":
            hd = [n for n, line in enumerate(lines) if line.startswith(b"[")]
            if hd:
                n = hd[a % len(hd)]
                h = lines[n].strip()
                lines[n] = (h[1:-1] if h.startswith(b"[[") else b"[" + h + b"]",
                            b"[nonsense]", b"[[aircraft]]", b"[" + h.strip(b"[]") + b".x]"
                            )[k % 4]
        text = b"\n".join(lines)
    return text


# ---------------------------------------------------------------------- the check


class Hang(Exception):
    """The loader ran past its time limit."""


@contextlib.contextmanager
def time_limit(seconds: float):
    """Raise :class:`Hang` if the block runs longer than `seconds` (SIGALRM, main thread)."""
    def handler(signum, frame):
        raise Hang(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


class Loader:
    """``parse_aircraft`` with a cache of built descriptions: parsing and validating is
    always done; building (the slow, JAX-array part) is skipped for a description that
    was already built, since building is a deterministic function of it."""

    def __init__(self):
        self.built: dict[str, str] = {}
        self.n_built = 0

    def __call__(self, text: bytes) -> str:
        """``"ok"`` or ``"ConfigError"``; any other exception propagates."""
        try:
            desc = parse_config(text)
            key = repr(desc)
            if key not in self.built:
                try:
                    build_aircraft(desc)
                    self.built[key] = "ok"
                except fj.ConfigError:
                    self.built[key] = "ConfigError"
                self.n_built += 1
            if self.built[key] == "ConfigError":
                raise fj.ConfigError(["(cached)"])
            return "ok"
        except fj.ConfigError:
            return "ConfigError"


def random_edits(rng: np.random.Generator):
    return [(KINDS[rng.integers(len(KINDS))], int(rng.integers(1 << 30)),
             int(rng.integers(1 << 30)), int(rng.integers(1 << 30)))
            for _ in range(int(rng.integers(1, 4)))]


def fuzz(n: int, seed: int, limit: float = 30.0) -> dict:
    """`n` corruptions of the bundled configs and of random valid configs; returns counts.
    Raises on the first outcome other than a loaded aircraft or a ConfigError."""
    rng = np.random.default_rng(seed)
    load = Loader()
    outcomes = {"ok": 0, "ConfigError": 0}
    start = time.perf_counter()
    bases = list(BASES.values())
    for i in range(n):
        base = (bases[i % len(bases)] if i % 4 else
                to_toml(valid_config(Draw(rng))).encode())
        edits = random_edits(rng)
        text = corrupt(base, edits)
        try:
            with time_limit(limit):
                outcomes[load(text)] += 1
        except Exception as e:
            raise AssertionError(f"case {i} (seed {seed}): {type(e).__name__}: {e}\n"
                                 f"edits: {edits}") from e
    return dict(cases=n, seed=seed, builds=load.n_built, seconds=time.perf_counter() - start,
                **outcomes)


# ------------------------------------------------------------------- flight data


def random_flight(rng: np.random.Generator) -> fj.FlightData:
    """A valid flight with a random subset of channels (1 .. 12 samples)."""
    n = int(rng.integers(1, 13))
    q = rng.normal(size=(n, 4))
    full = dict(
        p_w=rng.normal(size=(n, 3)) * 100, v_w=rng.normal(size=(n, 3)) * 30,
        q_wb=q / np.linalg.norm(q, axis=1, keepdims=True), omega_b=rng.normal(size=(n, 3)),
        prop_omega=rng.uniform(0, 300, (n, int(rng.integers(1, 3)))),
        throttle=rng.uniform(0, 1, n), elevator=rng.uniform(-1, 1, n),
        aileron=rng.uniform(-1, 1, n), rudder=rng.uniform(-1, 1, n),
        flaps=rng.uniform(0, 1, n), accel_b=rng.normal(size=(n, 3)),
        airspeed=rng.uniform(0, 60, n), alpha=rng.normal(size=n), beta=rng.normal(size=n))
    keep = {k: v for k, v in full.items() if rng.uniform() < 0.6}
    meta = {"source": "fuzz", "n": n} if rng.uniform() < 0.5 else {}
    return fj.FlightData(t=np.cumsum(rng.uniform(1e-3, 1.0, n)), **keep, metadata=meta)


CELLS = ["", "nan", "NaN", "inf", "-inf", "1e309", "-1e309", "1e308", "5e-324", "-0.0",
         "x", "1,2", "0x10", "1_000", " 1 ", "1e", "--1", "+", "é", "\x00", "2", "-2",
         "1" * 400, "0.5", "0"]
CSV_KINDS = ("delete", "duplicate", "swap_lines", "cell", "garbage", "truncate", "header")


def corrupt_csv(text: bytes, edits) -> bytes:
    """Like :func:`corrupt`, for flight-data CSV: ``cell`` replaces one cell with a hostile
    token, ``header`` renames or re-units one header column."""
    for kind, a, b, k in edits:
        lines = text.split(b"\n")
        i = a % len(lines)
        if kind == "cell":
            cells = lines[i].split(b",")
            cells[b % len(cells)] = CELLS[k % len(CELLS)].encode()
            lines[i] = b",".join(cells)
            text = b"\n".join(lines)
        elif kind == "header":
            hd = next((n for n, line in enumerate(lines) if line.startswith(b"t [s]")), None)
            if hd is not None:
                cols = lines[hd].split(b",")
                j = b % len(cols)
                cols[j] = [cols[j].replace(b"[", b"[k"), cols[j].replace(b" [", b"_x ["),
                           cols[j].split(b" ")[0], b"t [s]"][k % 4]
                lines[hd] = b",".join(cols)
                text = b"\n".join(lines)
        else:
            text = corrupt(text, [(kind, a, b, k)])
    return text


def fuzz_data(n: int, seed: int, directory, limit: float = 30.0) -> dict:
    """`n` corrupted flight files (CSV: text edits; NPZ: byte flips and truncations),
    read from disk by path with and without ``repair``. Raises on any outcome other than a
    :class:`FlightData` or an :class:`InputError`."""
    import warnings

    rng = np.random.default_rng(seed)
    directory = pathlib.Path(directory)
    outcomes = {"ok": 0, "InputError": 0}
    for i in range(n):
        flight = random_flight(rng)
        if i % 3:
            path = directory / "f.csv"
            text = corrupt_csv(csv_string(flight).encode(),
                               [(CSV_KINDS[rng.integers(len(CSV_KINDS))],
                                 *map(int, rng.integers(1 << 30, size=3)))
                                for _ in range(int(rng.integers(1, 4)))])
            path.write_bytes(text)
        else:
            path = directory / "f.npz"
            fj.write_npz(flight, path)
            raw = bytearray(path.read_bytes())
            for _ in range(int(rng.integers(1, 4))):
                if rng.uniform() < 0.2:
                    raw = raw[: int(rng.integers(len(raw) + 1))]
                elif raw:
                    raw[int(rng.integers(len(raw)))] = int(rng.integers(256))
            path.write_bytes(bytes(raw))
        try:
            with time_limit(limit), warnings.catch_warnings():
                warnings.simplefilter("ignore", fj.DataRepairWarning)
                fj.load_flight(path, repair=bool(rng.integers(2)))
            outcomes["ok"] += 1
        except fj.InputError:
            outcomes["InputError"] += 1
        except Exception as e:
            raise AssertionError(f"data case {i} (seed {seed}, {path.suffix}): "
                                 f"{type(e).__name__}: {e}") from e
    return dict(cases=n, seed=seed, **outcomes)


if __name__ == "__main__":
    print(json.dumps(fuzz(int(sys.argv[1]), int(sys.argv[2]))))
