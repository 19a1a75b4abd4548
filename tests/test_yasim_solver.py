"""YASim's solver (flightjax.yasim.solve) against FlightGear's `yasim` tool, its failures,
its derivatives and its batches.

Tolerances are the issue's: the drag coefficient and the lift ratio within 1 %, the cruise
angle of attack and the tail incidence within 0.05 deg, the approach elevator within 0.01.
The tool's answer is its damped fixed point stopped at accelerations below 1e-4 m/s^2 and
steps below 1.7e-5 rad, printed to 3 decimals (the angles to 0.01 deg), and its propeller
trim stops at its torque tolerance (flightjax's is the exact balance): measured, flightjax's
roots are within 0.22 % and 0.005 deg of the printed answers (docs/yasim.md, 14.4).
"""

from __future__ import annotations

import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import flightjax.yasim as fy

from .yasim_helpers import CORPUS, NAMES, SYNTHETIC, load, load_text, needs_corpus, stored

DRAG_LIFT_RTOL = 0.01
ANGLE_TOL_DEG = 0.05
ELEVATOR_TOL = 0.01

#: in the default run: a piston single with a constant-speed propeller (dhc2W, also the
#: derivative, batch and table tests' aircraft); the other 16 (jets, gliders, twins,
#: turboprops) and the Spitfire in the slow set (each compiles its own solver, ~30 s)
DEFAULT = ("dhc2__dhc2W",)
SPITFIRE = "Spitfire__spitfireIIa"

_models: dict = {}


def model_of(name, folder="aircraft"):
    """One parsed model per file for the module (the solver compiles once per file)."""
    key = (folder, name)
    if key not in _models:
        _models[key] = load(CORPUS / folder / f"{name}.xml")
    return _models[key]


def assert_matches_tool(sol: fy.Solution, tool: fy.Solution, what: str):
    f = lambda x: float(np.asarray(x))  # noqa: E731
    assert abs(f(sol.drag) / f(tool.drag) - 1) <= DRAG_LIFT_RTOL, (what, "drag", f(sol.drag))
    assert abs(f(sol.lift) / f(tool.lift) - 1) <= DRAG_LIFT_RTOL, (what, "lift", f(sol.lift))
    assert abs(math.degrees(f(sol.aoa) - f(tool.aoa))) <= ANGLE_TOL_DEG, (what, "aoa")
    assert abs(math.degrees(f(sol.tail) - f(tool.tail))) <= ANGLE_TOL_DEG, (what, "tail")
    assert abs(f(sol.elevator) - f(tool.elevator)) <= ELEVATOR_TOL, (what, "elevator")


@needs_corpus
@pytest.mark.parametrize("name", [n if n in DEFAULT else pytest.param(n, marks=pytest.mark.slow)
                                  for n in NAMES if n != SPITFIRE])
def test_solution_matches_the_tool(name):
    """Every corpus aircraft the tool solves: flightjax's root against its printed answer,
    and the root is a root (all five conditions met to the tolerance)."""
    model = model_of(name)
    res = fy.solve(model)
    assert bool(res.converged), (name, np.asarray(res.residuals))
    assert np.max(np.abs(np.asarray(res.residuals))) <= 1e-10
    assert fy.failure(model, res) is None
    assert_matches_tool(res.solution, fy.Solution.from_test_output(stored(name, "test")), name)


@needs_corpus
@pytest.mark.slow
def test_spitfire_is_reported_with_the_cause_and_solves_with_the_in_flight_reading():
    """The Spitfire IIa: YASim's iteration fails ("dragFactor < 0") because its solver holds
    the geared Merlin's ENGINE at max-rpm; flightjax's first phase of YASim's iteration
    fails the same way, the diagnosis names the propeller reading, and with the in-flight
    reading the file solves to the tool's answer for the file rewritten that way."""
    model = model_of(SPITFIRE)
    tool_text = stored(SPITFIRE, "test")
    assert "SOLUTION FAILURE: dragFactor < 0 (drag > thrust)" in tool_text
    path = fy.yasim_path(model)
    assert path.message == "dragFactor < 0 (drag > thrust)"
    tool_iterations = int(tool_text.split("Iterations        :")[1].split()[0])
    assert abs(path.iterations - tool_iterations) <= 3  # float32 vs float64 along the path
    tool_at_failure = fy.Solution.from_test_output(tool_text)
    assert abs(path.drag / float(tool_at_failure.drag) - 1) < 0.05
    lines = fy.diagnose(model, fy.solve(model))
    assert any("ENGINE at 1431 rpm" in line and "rpm_reading='propeller'" in line
               for line in lines), lines
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fy.load(CORPUS / "aircraft" / f"{SPITFIRE}.xml")
    assert any("reads max-rpm 1431 as the ENGINE speed" in str(w.message) for w in caught)
    # the in-flight reading: the tool's answer for the file with min/max-rpm rewritten
    res = fy.solve(model, rpm_reading="propeller")
    assert bool(res.converged)
    variant = CORPUS / "out" / "rpm-variants" / f"{SPITFIRE}.engine-rpm.test.txt"
    assert_matches_tool(res.solution, fy.Solution.from_test_output(variant.read_text()),
                        "Spitfire, propeller reading")
    assert fy.yasim_path(model, rpm_reading="propeller").message is None


@needs_corpus
@pytest.mark.slow
def test_f4u_in_flight_reading_matches_the_rewritten_file():
    model = model_of("F4U__f4u-yasim")
    res = fy.solve(model, rpm_reading="propeller")
    variant = CORPUS / "out" / "rpm-variants" / "F4U__f4u-yasim.engine-rpm.test.txt"
    assert_matches_tool(res.solution, fy.Solution.from_test_output(variant.read_text()), "F4U")


def _replace(numbers, group, d):
    import dataclasses

    return dataclasses.replace(numbers, **{group: d})


def _solution_vector(res):
    s = res.solution
    return jnp.stack([s.drag, s.lift, s.aoa, s.tail, s.elevator])


#: The file's numbers the derivative test varies: (group, key, index or None).
FIGURES = (("cruise", "speed", None), ("cruise", "alt", None), ("approach", "speed", None),
           ("approach", "aoa", None), ("airplane", "mass", None),
           ("sections", "chord", 0), ("sections", "stall.peak", 0))


def _with_figures(n0, values):
    for (group, key, i), v in zip(FIGURES, values, strict=True):
        d = dict(getattr(n0, group))
        d[key] = v if i is None else d[key].at[i].set(v)
        n0 = _replace(n0, group, d)
    return n0


def _solution_derivatives(*modes):
    """The solve of dhc2W as a function of the file numbers of :data:`FIGURES`, and its
    Jacobians: for each of `modes` (``jax.jacrev``, ``jax.jacfwd``) one compiled program
    returns the solution and its Jacobian in that mode; the central differences (step 1e-4
    of each number) evaluate the first program's solution, so that the whole check
    compiles one program per mode (the solve's own compile, and its derivative's, each
    take ~10 s on 2 cores). Returns the Jacobians, the differences and the elasticity
    scales (rows, columns)."""
    model = model_of("dhc2__dhc2W")
    n0 = jax.tree.map(jnp.asarray, model.numbers)

    def vec(values):
        return _solution_vector(fy.solve(model, _with_figures(n0, values)))

    programs = [jax.jit(lambda v, d=d: (vec(v), d(vec)(v))) for d in modes]
    v0 = jnp.stack([getattr(n0, g)[k] if i is None else getattr(n0, g)[k][i]
                    for g, k, i in FIGURES])
    at_v0 = [p(v0) for p in programs]
    x0 = np.asarray(at_v0[0][0])
    J_ad = [np.asarray(J) for _, J in at_v0]
    first = lambda v: np.asarray(programs[0](v)[0])  # noqa: E731
    h = 1e-4 * np.abs(np.asarray(v0))
    J_fd = np.stack([(first(v0.at[k].add(h[k])) - first(v0.at[k].add(-h[k]))) / (2 * h[k])
                     for k in range(len(FIGURES))], axis=1)
    row = np.array([abs(x0[0]), abs(x0[1]), 1.0, 1.0, 1.0])[:, None]
    col = np.abs(np.asarray(v0))[None, :]
    return J_ad, J_fd, row, col


@needs_corpus
def test_gradients_of_the_solution_match_finite_differences():
    """d(solution)/d(file numbers) by reverse mode (jacrev: the solver's implicit-function
    custom_jvp, linearised and transposed) against central differences of the solve: the
    cruise speed and altitude, the approach speed and angle of attack, the empty mass, the
    wing root's chord (its area) and its stall peak. Compared as elasticities (each
    input's relative change; the drag factor and the lift ratio relative, the angles and
    the elevator absolute). The step, 1e-4 of each number, keeps the truncation error near
    1e-8 and the root's error (residuals ~1e-13 times a condition number ~1e3) far below;
    the derivatives agree to 2e-4 of the largest. Forward mode against reverse mode:
    :func:`test_forward_and_reverse_derivatives_of_the_solution_agree` (slow set)."""
    (J_rev,), J_fd, row, col = _solution_derivatives(jax.jacrev)
    E_rev, E_fd = (J * col / row for J in (J_rev, J_fd))
    assert np.all(np.isfinite(E_rev))
    np.testing.assert_allclose(E_rev, E_fd, atol=2e-4 * np.abs(E_fd).max())
    # physics: a faster published cruise needs less drag for the same thrust, and less AoA;
    # a heavier aircraft needs more lift (the lift ratio rises)
    assert J_fd[0, 0] < 0 and J_fd[2, 0] < 0 and J_fd[1, 4] > 0
    # every number moves the solution (each column is a real dependence)
    assert np.all(np.abs(E_fd).max(axis=0) > 1e-6)


@needs_corpus
@pytest.mark.slow  # the suite's time: the derivative compiled in both modes (~40 s)
def test_forward_and_reverse_derivatives_of_the_solution_agree():
    """jacfwd (the custom_jvp rule itself) against central differences and against
    jacrev, to rounding (the same linear map evaluated in the two modes)."""
    (J_fwd, J_rev), J_fd, row, col = _solution_derivatives(jax.jacfwd, jax.jacrev)
    E_fwd, E_fd, E_rev = (J * col / row for J in (J_fwd, J_fd, J_rev))
    assert np.all(np.isfinite(E_fwd))
    np.testing.assert_allclose(E_fwd, E_fd, atol=2e-4 * np.abs(E_fd).max())
    np.testing.assert_allclose(E_rev, E_fwd, rtol=1e-9, atol=1e-12 * np.abs(E_fwd).max())


@needs_corpus
@pytest.mark.slow
def test_a_batch_of_variants_solves_in_one_call():
    """vmap over cruise speeds: each lane equals the single solve of that variant."""
    model = model_of("dhc2__dhc2W")
    n0 = jax.tree.map(jnp.asarray, model.numbers)
    speeds = n0.cruise["speed"] * jnp.array([0.9, 1.0, 1.1])

    def one(v):
        return fy.solve(model, _replace(n0, "cruise", {**n0.cruise, "speed": v}))

    batch = jax.vmap(one)(speeds)
    assert np.asarray(batch.converged).all()
    for k in range(3):
        single = _solution_vector(one(speeds[k]))
        np.testing.assert_allclose(np.asarray(_solution_vector(batch))[:, k],
                                   np.asarray(single), rtol=1e-8, atol=1e-11)
    drag = np.asarray(batch.solution.drag)
    assert drag[0] > drag[1] > drag[2]


def test_no_root_is_reported_with_the_unmet_condition(tmp_path):
    """The importer's synthetic aircraft windmills its propeller at the cruise throttle
    (its thrust is negative): FlightGear's tool stops at iteration 1 with "dragFactor < 0
    (drag > thrust)" (run live: 2020.3.16). flightjax finds no root, the drag factor ends
    on its lower bound, the diagnosis sizes the unmet cruise x-force and names the
    negative thrust, YASim's first phase gives YASim's message, and load() refuses it."""
    model = load_text(SYNTHETIC)
    res = fy.solve(model)
    assert not bool(res.converged)
    assert fy.failure(model, res) == "Solution failed to converge!"
    lines = fy.diagnose(model, res)
    assert any(line.startswith("cruise x-force not met") and " N of net force" in line
               for line in lines), lines
    assert any(line.startswith("on its bound: drag factor") for line in lines), lines
    assert any("cruise thrust is not positive" in line for line in lines), lines
    path = fy.yasim_path(model)
    assert path.message == "dragFactor < 0 (drag > thrust)" and path.iterations == 1
    p = tmp_path / "synthetic.xml"
    p.write_text(SYNTHETIC)
    with pytest.raises(fy.SolveError, match="(?s)cruise x-force not met.*YASim's own "
                       "iteration stops after 1 iteration.*dragFactor < 0") as info:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", fy.YasimWarning)
            fy.load(p)
    assert info.value.result is not None
    # the aircraft can still be built with given numbers
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fy.YasimWarning)
        ya = fy.load(p, solution="drag=0.01,lift=50")
    assert ya.solve_result is None


@needs_corpus
@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in NAMES if n != SPITFIRE])
def test_tables_with_flightjax_solution_match_the_tool(name):
    """``-g`` and ``-d`` of the aircraft as load() builds it with flightjax's own solution,
    within the import's tolerances (tests/test_yasim_tables.py)."""
    from flightjax.yasim import _tables

    from .test_yasim_tables import D_TOL, assert_g_close, tool_rows

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", fy.YasimWarning)
        ya = fy.load(CORPUS / "aircraft" / f"{name}.xml")
    assert ya.solve_result is not None and bool(ya.solve_result.converged)
    assert_g_close(_tables.g_table(ya), tool_rows(stored(name, "g")), f"{name} -g")
    d, ref = _tables.d_table(ya), tool_rows(stored(name, "d"))
    np.testing.assert_array_equal(d[:, 0], ref[:, 0])
    assert np.abs(d[:, 1] - ref[:, 1]).max() <= D_TOL, name
    report = _tables.format_test_report(ya)
    iterations = int(report.split("Iterations        :")[1].split()[0])
    assert 1 <= iterations <= 60


@needs_corpus
@pytest.mark.slow  # the suite's time; the CLI's layout: test_yasim_tables
def test_the_cli_test_report_prints_flightjax_solution():
    """``flightjax yasim FILE -test`` without ``--solution``: the tool's report layout with
    flightjax's solution (within the tolerances of the tool's) and its iterations."""
    import subprocess
    import sys

    name = "dhc2__dhc2W"
    out = subprocess.run([sys.executable, "-m", "flightjax", "yasim",
                          str(CORPUS / "aircraft" / f"{name}.xml"), "-test"],
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "reads max-rpm" not in out.stderr  # dhc2W's propeller is direct drive
    ours = fy.Solution.from_test_output(out.stdout)
    assert_matches_tool(ours, fy.Solution.from_test_output(stored(name, "test")), "cli")
    iterations = int(out.stdout.split("Iterations        :")[1].split()[0])
    assert 1 <= iterations <= 60
    tool_labels = [ln.split(":")[0] for ln in stored(name, "test").splitlines()[:9]]
    assert [ln.split(":")[0] for ln in out.stdout.splitlines()[:9]] == tool_labels
