"""Wall time of the whole `hybrid-planner plan` command on the paper scenario (fresh process,
imports and report included), its fixed costs, and the same command at another git revision.

    python benchmarks/bench_plan.py                 # this tree
    python benchmarks/bench_plan.py --baseline REF  # and REF (a temporary git worktree), ratio

Runs alternate between the trees so that the machine's drift hits both alike.
"""

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import machine

ROOT = Path(__file__).resolve().parents[1]
PLAN = ["-m", "hybrid_planner", "plan", "--out"]


def wall(cmd, cwd) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, cwd=cwd)
    return time.perf_counter() - t


def plan_times(trees: dict[str, Path], repeat: int) -> dict[str, list[float]]:
    times = {name: [] for name in trees}
    with tempfile.TemporaryDirectory() as d:
        for k in range(repeat + 1):
            for name, tree in trees.items():
                t = wall([sys.executable, *PLAN, f"{d}/{name}-{k}"], tree)
                if k:  # the first round warms the disk cache and the .pyc files
                    times[name].append(t)
    return times


def import_times(repeat: int) -> dict[str, float]:
    snippets = {
        "python + import hybrid_planner.cli": "import hybrid_planner.cli",
        "import cvxpy (plain)": "import cvxpy",
        "import cvxpy (hybrid_planner's load_cvxpy)":
            "from hybrid_planner.refine.cvxpy_import import load_cvxpy; load_cvxpy()",
        "import matplotlib.figure + Agg": "import matplotlib.figure, matplotlib.backends.backend_agg",
        "import casadi": "import casadi",
    }
    return {label: statistics.median(wall([sys.executable, "-c", code], ROOT)
                                     for _ in range(repeat))
            for label, code in snippets.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", help="git revision to time beside this tree")
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    print(f"machine: {machine()}")
    trees = {"this tree": ROOT}
    with tempfile.TemporaryDirectory() as wt:
        if args.baseline:
            subprocess.run(["git", "worktree", "add", "--detach", "-q", wt, args.baseline],
                           check=True, cwd=ROOT)
            trees[args.baseline] = Path(wt)
        try:
            times = plan_times(trees, args.repeat)
        finally:
            if args.baseline:
                subprocess.run(["git", "worktree", "remove", "--force", wt], cwd=ROOT)
    for name, ts in times.items():
        print(f"plan (paper, seed 1, report written), {name}: median {statistics.median(ts):.2f} s "
              f"wall (min {min(ts):.2f}, max {max(ts):.2f}, {len(ts)} runs)")
    if args.baseline:
        ratio = statistics.median(times["this tree"]) / statistics.median(times[args.baseline])
        print(f"ratio this tree / {args.baseline}: {ratio:.2f} ({1 - ratio:+.0%} wall time cut)")
    for label, t in import_times(args.repeat).items():
        print(f"{label}: {t:.2f} s wall (process included)")


if __name__ == "__main__":
    sys.exit(main())
