"""Time `fj.trim` of the C172-like config in one checkout (for comparing revisions).

    git worktree add /tmp/old c5cc436
    for i in 1 2 3 4 5; do
        python benchmarks/trim_time.py /tmp/old; python benchmarks/trim_time.py .
    done

Imports flightjax from TREE (a checkout), trims at 55 m/s and 1000 m three times (compile,
warm-up), then times 80 calls and prints the iterations, the best and the median. Run
the two revisions in alternating processes: this machine's speed drifts between
processes by more than the difference being measured.
"""

import pathlib
import sys
import time

tree = str(pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve())
sys.path.insert(0, tree)

import numpy as np  # noqa: E402

import flightjax as fj  # noqa: E402

assert fj.__file__.startswith(tree), f"flightjax came from {fj.__file__}, not {tree}"
ac = fj.load_aircraft(f"{tree}/configs/c172.toml").aircraft
for _ in range(3):
    r = fj.trim(ac, 55.0, 1000.0)
times = []
for _ in range(80):
    t0 = time.perf_counter()
    r = fj.trim(ac, 55.0, 1000.0)
    times.append(time.perf_counter() - t0)
print(f"{tree}: {int(r.iterations)} iterations, best {1e3 * min(times):.3f} ms, median "
      f"{1e3 * np.median(times):.3f} ms")
