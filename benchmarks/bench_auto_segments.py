"""segments = "auto" against the fixed counts (issue 27 §2): the 20-scenario `generate
--terrain` suite (seed 1) and Jacksboro at narrower bands, each planned with its own
segment count and with "auto" starting from it, in the same process. Prints pass counts,
the segments auto chose, and per scenario the time ratio auto / fixed.
Usage: python benchmarks/bench_auto_segments.py [--count N]
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import hybrid_planner as hp
from hybrid_planner.studies.generate_terrain import write_terrain_suite
from hybrid_planner.interop.loading import load_scenario
from hybrid_planner.model.scenario import parse_scenario

ROOT = Path(__file__).resolve().parents[1]


def jacksboro(lo: float, hi: float):
    data = tomllib.loads((ROOT / "scenarios" / "jacksboro.toml").read_text())
    data["terrain"]["dem"] = str(ROOT / "scenarios" / "terrain" / "jacksboro.tif")
    mid = (lo + hi) / 2
    data["altitude"].update(min_agl=lo, max_agl=hi, start_agl=mid, goal_agl=mid)
    return parse_scenario(data, f"jacksboro {lo:g}-{hi:g}")


def timed(sc):
    t = time.perf_counter()
    res = hp.plan(sc, seed=1)
    return res, time.perf_counter() - t


def main() -> None:
    count = int(sys.argv[sys.argv.index("--count") + 1]) if "--count" in sys.argv else 20
    with tempfile.TemporaryDirectory() as tmp:
        files = write_terrain_suite(tmp, count, 1)
        cases = [(f.stem, load_scenario(f)) for f in files]
        cases += [(f"jacksboro {lo:g}-{hi:g}", jacksboro(lo, hi)) for lo, hi in
                  ((30, 150), (50, 120), (80, 120))]
        timed(cases[0][1])  # solver builds and imports out of the measured runs
        print(f"{'case':22s} {'fixed':>5s} {'pass':>4s} {'s':>6s} | {'auto n':>6s} {'pass':>4s} "
              f"{'s':>6s} {'ratio':>6s}")
        passes, ratios = [0, 0], []
        for name, sc in cases:
            fixed, t_fixed = timed(sc)
            auto_sc = replace(sc, planner=replace(sc.planner, auto_segments=True))
            auto, t_auto = timed(auto_sc)
            passes[0] += fixed.final.audit.passed
            passes[1] += auto.final.audit.passed
            ratios.append(t_auto / t_fixed)
            print(f"{name:22s} {sc.planner.segments:5d} {'yes' if fixed.final.audit.passed else 'no':>4s} "
                  f"{t_fixed:6.2f} | {len(auto.final.nodes) - 1:6d} "
                  f"{'yes' if auto.final.audit.passed else 'no':>4s} {t_auto:6.2f} {t_auto / t_fixed:6.2f}",
                  flush=True)
        print(f"passed: fixed {passes[0]}/{len(cases)}, auto {passes[1]}/{len(cases)}; time ratio "
              f"auto/fixed median {statistics.median(ratios):.2f}, max {max(ratios):.2f}")


if __name__ == "__main__":
    main()
