"""Wall time of the whole `hybrid-planner plan` command on the paper scenario, imports and
report included, against a bare `import hybrid_planner.cli` in the same way.

    python benchmarks/bench_plan.py
"""

import statistics
import subprocess
import sys
import tempfile
import time

from _common import machine


def wall(cmd, repeat=5):
    times = []
    for _ in range(repeat + 1):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t)
    return statistics.median(times[1:])


def main():
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as d:
        plan = wall([sys.executable, "-m", "hybrid_planner", "plan", "--out", d])
    base = wall([sys.executable, "-c", "import hybrid_planner.cli"])
    heavy = wall([sys.executable, "-c", "import cvxpy, casadi, matplotlib.figure, scipy.sparse"])
    print(f"plan (paper, seed 1, report written): median {plan:.2f} s wall")
    print(f"python + import hybrid_planner.cli: {base:.2f} s; python + cvxpy/casadi/matplotlib/scipy "
          f"imports alone: {heavy:.2f} s; so the work itself is about {plan - heavy:.2f} s")


if __name__ == "__main__":
    sys.exit(main())
