"""Zones (issue 11): the generated polygon suite (20 scenarios, 10-30 zones incl. non-convex,
n 20-40): share of refined tracks that pass the audit, certified gaps, seconds per plan; and
one warm plan with 30 zones x 30 segments. Run: python benchmarks/bench_zones.py"""

import glob
import statistics
import time
from dataclasses import replace
from pathlib import Path


from _common import machine
from hybrid_planner.planning.pipeline import plan
from hybrid_planner.interop.loading import load_scenario

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    print(machine())
    files = sorted(glob.glob(str(ROOT / "scenarios" / "generated-zones" / "*.toml")))
    rows = []
    for f in files:
        sc = load_scenario(f)
        t = time.perf_counter()
        res = plan(sc, 1)
        rows.append((Path(f).stem, len(sc.zones), sc.planner.segments, res.final.audit.passed,
                     res.gap, time.perf_counter() - t))
        print(f"{rows[-1][0]}: {rows[-1][1]} zones, n {rows[-1][2]}, passed {rows[-1][3]}, "
              f"gap {rows[-1][4] if rows[-1][4] is None else f'{rows[-1][4]:.3%}'}, {rows[-1][5]:.2f} s")
    gaps = [r[4] for r in rows if r[4] is not None]
    print(f"suite: {sum(r[3] for r in rows)}/{len(rows)} pass; gap median {statistics.median(gaps):.3%}, "
          f"max {max(gaps):.3%}; seconds median {statistics.median(r[5] for r in rows):.2f}")
    # One plan with 30 zones x 30 segments, solvers built (the second plan of the process).
    big = max((load_scenario(f) for f in files), key=lambda s: len(s.zones))
    big = replace(big, planner=replace(big.planner, segments=30))
    plan(big, 1)
    times = []
    for seed in (2, 3, 4):
        t = time.perf_counter()
        plan(big, seed)
        times.append(time.perf_counter() - t)
    print(f"{big.name} ({len(big.zones)} zones, 30 segments): warm plan median "
          f"{statistics.median(times):.2f} s")


if __name__ == "__main__":
    main()
