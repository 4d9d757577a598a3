"""The whole 3-D `plan` command (issue 25's target: at most 1.2x its time at REV) and the 2-D
paper command, here and at REV, in one command, interleaved (5 runs each, medians).

    python benchmarks/bench_command3d.py REV

REV is checked out in a git worktree with its C kernel built in place (`setup.py build_ext
--inplace`), so both sides run the same kernel; `python -m hybrid_planner` from each tree
imports that tree's package.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def command(cwd: Path, *args: str) -> float:
    with tempfile.TemporaryDirectory() as out:
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hybrid_planner", "plan", *args, "--out", out],
                       check=True, capture_output=True, cwd=cwd)
        return time.perf_counter() - t


def main() -> None:
    rev = sys.argv[1]
    print(machine())
    with tempfile.TemporaryDirectory() as d:
        old = Path(d) / "old"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old), rev],
                       check=True, capture_output=True)
        try:
            subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace"], cwd=old,
                           check=True, capture_output=True)
            jack = "scenarios/jacksboro.toml"
            runs = {"3-D here": [], f"3-D {rev}": [], "2-D here": [], f"2-D {rev}": []}
            for _ in range(5):
                runs["3-D here"].append(command(ROOT, jack))
                runs[f"3-D {rev}"].append(command(old, jack))
                runs["2-D here"].append(command(ROOT))
                runs[f"2-D {rev}"].append(command(old))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)],
                           check=False, capture_output=True)
    med = {k: statistics.median(v) for k, v in runs.items()}
    for k, v in med.items():
        print(f"{k:>14}: median {v:.2f} s  ({', '.join(f'{x:.2f}' for x in runs[k])})")
    print(f"3-D command here / at {rev}: {med['3-D here'] / med[f'3-D {rev}']:.2f}x; "
          f"2-D: {med['2-D here'] / med[f'2-D {rev}']:.2f}x")


if __name__ == "__main__":
    main()
