"""What FlightGear's ``yasim`` tool prints, computed by flightjax from the imported aircraft
(flightjax.yasim._tables), against the tool's stored outputs (the corpus's `out/`) and, where
the tool is installed, against the tool run live at other conditions.

The tolerances are the issue's: lift and drag within 0.01 g from -15 to 20 deg and 0.05 g
beyond (YASim computes in float32 and prints 4 decimals; the measured differences are below
0.005 g, docs/yasim-comparison.md), the -d drag within 0.005 g.
"""

from __future__ import annotations

import subprocess
import warnings

import numpy as np
import pytest

import flightjax.yasim as fy
from flightjax._cli import main
from flightjax.yasim import _tables

from .yasim_helpers import CORPUS, NAMES, needs_corpus, stored, yasim_tool

LIFT_DRAG_TOL = (0.01, 0.05)   # g: -15..20 deg, 21..90 deg
D_TOL = 0.005                  # g


def tool_rows(text: str) -> np.ndarray:
    """The numeric rows of a -g or -d output (headers and # lines skipped)."""
    rows = []
    for line in text.splitlines():
        p = line.split()
        if not p or p[0].startswith("#") or p[0] == "aoa":
            continue
        try:
            rows.append([float(x) for x in p])
        except ValueError:
            continue
    return np.array(rows)


def _loaded(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fy.YasimWarning)
        sol = fy.Solution.from_test_output(stored(name, "test"))
        return fy.load(CORPUS / "aircraft" / f"{name}.xml", solution=sol)


def _solved(name) -> bool:
    return "SOLUTION FAILURE" not in stored(name, "test")


def assert_g_close(ours: np.ndarray, ref: np.ndarray, what: str):
    assert ours.shape == ref.shape, what
    np.testing.assert_array_equal(ours[:, 0], ref[:, 0])
    low = ours[:, 0] <= 20
    for tol, rows in zip(LIFT_DRAG_TOL, (low, ~low), strict=True):
        diff = np.abs(ours[rows, 1:] - ref[rows, 1:])
        assert diff.max() <= tol, (what, diff.max(), ours[rows][np.argmax(diff.max(1))])


# in the default run: a fixed-pitch single, a twin turboprop with thrusters, a business jet,
# a glider; the other aircraft in the slow set
DEFAULT = ("pa28-161__pa28-161", "dhc6__dhc6", "Citation-Bravo__fdm-y", "Horsa__horsa-yasim")


@needs_corpus
@pytest.mark.parametrize("name", [n if n in DEFAULT else pytest.param(n, marks=pytest.mark.slow)
                                  for n in NAMES])
def test_g_and_d_tables_match_the_tool(name):
    """``-g`` (5000 m, 100 kt, the tool's "Config 0") and ``-d`` (2000 m) of every corpus
    aircraft, the tool's printed solution plugged in."""
    if not _solved(name):
        pytest.skip(f"{name}: the tool's solver failed (it printed no tables)")
    ya = _loaded(name)
    assert_g_close(_tables.g_table(ya), tool_rows(stored(name, "g")), f"{name} -g")
    d, ref = _tables.d_table(ya), tool_rows(stored(name, "d"))
    np.testing.assert_array_equal(d[:, 0], ref[:, 0])
    assert np.abs(d[:, 1] - ref[:, 1]).max() <= D_TOL, name


@needs_corpus
@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("configuration", ["approach", "cruise"])
def test_g_tables_of_the_configurations_match_the_tool(name, configuration):
    if not _solved(name):
        pytest.skip(f"{name}: the tool's solver failed (it printed no tables)")
    ya = _loaded(name)
    assert_g_close(_tables.g_table(ya, configuration=configuration),
                   tool_rows(stored(name, f"g-{configuration}")), f"{name} -{configuration}")


@needs_corpus
def test_the_cli_prints_the_tools_layout(capsys):
    """``flightjax yasim FILE -g|-d|-m`` print the tool's layout: the same header, the same
    row labels, numbers within the tolerances, the same summary lines' labels. (The
    command's own main, in this process: `python -m flightjax` as a program is run by
    tests/test_parallel.py, tests/test_resume.py and tests/test_yasim_solver.py.)"""
    name = "pa28-161__pa28-161"
    path = str(CORPUS / "aircraft" / f"{name}.xml")
    test_out = str(CORPUS / "out" / f"{name}.test.txt")
    for flag in ("-g", "-d", "-m"):
        with warnings.catch_warnings():
            warnings.simplefilter("default", fy.YasimWarning)  # the command prints them
            code = main(["yasim", path, flag, "--solution-from", test_out])
        out = capsys.readouterr()
        assert code == 0, out.err[-2000:]
        assert "flightjax yasim: YasimWarning:" in out.err  # one line each, named
        ref = stored(name, flag[1:])
        ours_lines, ref_lines = out.out.strip().splitlines(), ref.strip().splitlines()
        assert len(ours_lines) == len(ref_lines), flag
        assert ours_lines[0] == ref_lines[0]
        assert [ln.split()[0] for ln in ours_lines] == [ln.split()[0] for ln in ref_lines]
        if flag == "-m":
            a, b = tool_rows(out.out), tool_rows(ref)
            np.testing.assert_allclose(a, b, atol=1.5e-3)  # printed to 3 decimals
        elif flag == "-g":
            assert_g_close(tool_rows(out.out), tool_rows(ref), "cli -g")
        else:
            assert np.abs(tool_rows(out.out)[:, 1] - tool_rows(ref)[:, 1]).max() <= D_TOL


@needs_corpus
def test_test_report_has_the_tools_lines():
    """``-test``: the same lines as the tool's report, the numbers it prints equal to its
    printed precision (the iteration count aside: the solver is not run), the table and
    the mass distribution."""
    name = "pa28-161__pa28-161"
    ours = _tables.format_test_report(_loaded(name)).splitlines()
    ref = stored(name, "test").splitlines()
    assert len(ours) == len(ref)
    for a, b in zip(ours, ref, strict=True):
        if ":" in b:  # a labelled line: the same label
            assert a.split(":")[0] == b.split(":")[0], (a, b)
        elif b.strip()[:1].isdigit() or b.strip()[:1] == "-":  # a row: its first column
            assert a.split()[0] == b.split()[0], (a, b)
        elif b.startswith("# "):  # "# cl_max 3.5777 at 17 deg": the words, the number close
            wa, wb = a.split(), b.split()
            assert wa[:2] + wa[3:] == wb[:2] + wb[3:], (a, b)
            assert abs(float(wa[2]) - float(wb[2])) <= 0.01 * max(1.0, abs(float(wb[2])))
        else:  # headers and blank lines as the tool's
            assert a == b, (a, b)
    table = slice(ref.index("aoa\tlift\tdrag") + 1, ref.index("aoa\tlift\tdrag") + 107)
    assert_g_close(tool_rows("\n".join(ours[table])), tool_rows("\n".join(ref[table])),
                   "-test table")
    for label in ("CG    ", "Wing MAC", "max thrust", "wing span", "wing area", "tail area",
                  "Drag Coefficient", "Lift Ratio"):
        a = next(x for x in ours if x.startswith(label))
        b = next(x for x in ref if x.startswith(label))
        assert a == b, (a, b)


def _live(tool, path, args, cwd):
    out = subprocess.run([tool, str(path), *args], capture_output=True, text=True,
                         timeout=300, cwd=cwd)
    return out.stdout


@pytest.mark.slow
@pytest.mark.skipif(yasim_tool() is None,
                    reason="FlightGear's yasim tool is not installed (the corpus's "
                           "get-yasim.sh, or FLIGHTJAX_YASIM_TOOL)")
@needs_corpus
@pytest.mark.parametrize("name", [n for n in NAMES if n.startswith(("pa28", "Citation", "dhc6",
                                                                   "Horsa"))])
@pytest.mark.parametrize("altitude, speed", [(1000.0, 80.0), (8000.0, 160.0)])
def test_g_table_matches_the_live_tool_at_other_conditions(name, altitude, speed, tmp_path):
    """The real tool at other altitudes and speeds: a single, a jet, a twin turboprop with
    thrusters, a glider."""
    path = CORPUS / "aircraft" / f"{name}.xml"
    ref = tool_rows(_live(yasim_tool(), path, ["-g", "-a", str(altitude), "-s", str(speed)],
                          tmp_path))
    ya = _loaded(name)
    assert_g_close(_tables.g_table(ya, altitude, speed), ref, f"{name} {altitude} {speed}")

