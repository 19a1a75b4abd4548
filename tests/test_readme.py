"""The README's Python example runs as written (in a fresh float32 process)."""

import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


# in the slow set (the suite's time: ~3 min of compiles in its fresh float32 process);
# each of its steps has a default test (trim, simulate, grad through simulate, a vmapped
# fleet, simulate_batch against vmap(simulate))
@pytest.mark.slow
def test_readme_example_runs():
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    code += (
        "\nimport numpy as np\n"
        "assert g.shape == ac.surfaces.c0.shape and np.all(np.isfinite(g))\n"
        "gear = ac.surface_names.index('landing_gear')\n"
        "assert float(g[gear]) < 0  # more gear drag (a pure drag surface), lower altitude\n"
        "assert trajs.p_w.shape == (1024, 501, 3) and np.all(np.isfinite(trajs.p_w))\n"
        "np.testing.assert_allclose(fast.p_w, trajs.p_w, rtol=1e-4, atol=1e-2)\n"
        "assert g_fleet.shape == (1024,) and np.all(np.isfinite(g_fleet))\n"
        # the directional derivative along every scale, against a central difference
        # (float32: the rounding of the sum is ~1e-3 m, the step's curvature error ~1e-4)
        "fd = (fleet_altitude(scales + 1e-2) - fleet_altitude(scales - 1e-2)) / 2e-2\n"
        "np.testing.assert_allclose(float(g_fleet.sum()), float(fd), rtol=1e-2)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")


@pytest.mark.slow
def test_readme_fit_example_recovers_the_coefficient():
    """The README's fitting example (a synthetic twin) runs and recovers the true c0."""
    text = (ROOT / "README.md").read_text()
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, re.S) if "fj.fit(" in b]
    assert len(blocks) == 1, "expected one README example that calls fj.fit"
    code = blocks[0] + (
        "\nassert res.status == 'converged', res.message\n"
        "true = float(truth.surfaces.c0[0])\n"
        "assert abs(res.values[0] - true) < 3 * res.std_errors[0], (res.values, true)\n"
        "assert abs(res.initial[0] / true - 1.3) < 1e-6\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "wing*.c0" in out.stdout and out.stdout.strip().endswith("ok")
