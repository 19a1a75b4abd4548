"""The notebooks run top to bottom in a fresh kernel, and their figures render.

Each notebook is executed with nbclient (kernel ``python3``, cwd ``notebooks/``) with its
default (FAST) settings, writing its PNGs into a temporary ``FLIGHTJAX_NB_OUT``. The checks:
every figure the notebook promises exists, is a non-trivial PNG, and is also displayed
inline; and for the stall notebook (the cheapest) a second run with another
``FLIGHTJAX_NB_SEED`` changes exactly the figures drawn from the seeded data while the others
come out byte-identical, so a change of hash means a change of data, not rendering noise.
"""

import hashlib
import pathlib
import re
import time

import nbclient
import nbformat
import pytest

pytestmark = [pytest.mark.slow, pytest.mark.filterwarnings("ignore::DeprecationWarning")]

ROOT = pathlib.Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
FIGURES = {
    "batched_rollouts": ["trajectory_spread", "sensitivity", "throughput"],
    "parameter_identification": ["training_flight", "loss_curve", "held_out"],
    "stall_sweeps": ["lift_curve_families", "cl_max_and_gradient", "c172_polars",
                     "c172_stall_speed"],
    "yasim_solver": ["solution_gradients", "variant_flights", "lift_curve_vs_tool"],
}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def run_notebook(name: str, out_dir: pathlib.Path, monkeypatch, seed: int = 0):
    """Execute ``notebooks/{name}.ipynb``; returns the executed notebook and its runtime (s)."""
    monkeypatch.setenv("FLIGHTJAX_NB_OUT", str(out_dir))
    monkeypatch.setenv("FLIGHTJAX_NB_SEED", str(seed))
    monkeypatch.delenv("FLIGHTJAX_NB_FULL", raising=False)
    monkeypatch.delenv("FLIGHTJAX_NB_TWIN", raising=False)
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(NOTEBOOKS)}})
    t0 = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - t0
    print(f"{name}: {elapsed:.1f} s")
    return nb, elapsed


def check_figures(name: str, nb, out_dir: pathlib.Path) -> dict[str, str]:
    """Every promised PNG exists, is a real image, and is displayed inline; their hashes."""
    hashes = {}
    for fig in FIGURES[name]:
        path = out_dir / f"{fig}.png"
        assert path.exists(), f"{name} did not write {path.name}"
        data = path.read_bytes()
        assert data.startswith(PNG_SIGNATURE), f"{path.name} is not a PNG"
        assert len(data) > 5000, f"{path.name} is nearly empty ({len(data)} bytes)"
        hashes[fig] = hashlib.sha256(data).hexdigest()
    inline = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert len(inline) >= len(FIGURES[name]), f"{name}: only {len(inline)} inline images"
    return hashes


def test_notebooks_are_committed_without_outputs():
    for name in FIGURES:
        nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.outputs and cell.execution_count is None, (
                    f"{name}.ipynb is committed with outputs; clear them before committing")
    assert "/notebooks/_out/" in (ROOT / ".gitignore").read_text()


def test_batched_rollouts_notebook(tmp_path, monkeypatch):
    nb, _ = run_notebook("batched_rollouts", tmp_path, monkeypatch)
    check_figures("batched_rollouts", nb, tmp_path)
    # its two batched paths fly the same fleet: equal to float32 rounding of positions
    # ~1.2 km from the origin (7e-5 m each), accumulated over 1000 RK4 steps: between
    # 2e-3 m (a random walk) and 0.07 m (every rounding the same way)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))
    diff = float(re.search(r"largest position difference ([0-9.e+-]+) m", text).group(1))
    assert diff < 0.07, text


def test_parameter_identification_notebook(tmp_path, monkeypatch):
    nb, _ = run_notebook("parameter_identification", tmp_path, monkeypatch)
    check_figures("parameter_identification", nb, tmp_path)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))
    assert "RMS error on the held-out manoeuvre" in text and "std error" in text


def test_stall_sweeps_notebook_figures_change_with_the_data(tmp_path, monkeypatch):
    runs = []
    for seed in (0, 1):
        out = tmp_path / f"seed{seed}"
        nb, _ = run_notebook("stall_sweeps", out, monkeypatch, seed=seed)
        runs.append(check_figures("stall_sweeps", nb, out))
    # sections 1-3 do not use the seed; section 4 draws its wings from it
    for fig in ("lift_curve_families", "cl_max_and_gradient"):
        assert runs[0][fig] == runs[1][fig], f"{fig}.png differs between identical data"
    for fig in ("c172_polars", "c172_stall_speed"):
        assert runs[0][fig] != runs[1][fig], f"{fig}.png did not change with the data"



def test_yasim_solver_notebook(tmp_path, monkeypatch):
    from .yasim_helpers import AIRCRAFT, CORPUS

    if not AIRCRAFT:
        pytest.skip(f"the YASim corpus is not at {CORPUS}")
    monkeypatch.setenv("FLIGHTJAX_YASIM_CORPUS", str(CORPUS))
    nb, _ = run_notebook("yasim_solver", tmp_path, monkeypatch)
    check_figures("yasim_solver", nb, tmp_path)
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))
    assert "converged True" in text, text
    # the -g table with flightjax's own solution: within the import's 0.05 g everywhere
    lift, drag = (float(v) for v in re.search(r"largest difference: lift ([0-9.]+) g, drag "
                                               r"([0-9.]+) g", text).groups())
    assert lift <= 0.05 and drag <= 0.05, text
