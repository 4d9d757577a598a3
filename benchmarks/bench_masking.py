"""Terrain masking suite (issue 28): `generate --terrain --radars` scenarios (line-of-sight
radars whose discs close every way, a hidden track certified), each planned once: how many
pass the audit with 0 m seen, the disc version's lower bound (inf: blocked), plan times.
Also the committed scenarios/jacksboro-masking.toml. In one process, warm after the first.
Usage: python benchmarks/bench_masking.py [COUNT] [SEED]
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import hybrid_planner as hp
from hybrid_planner.studies.generate_terrain import write_terrain_suite
from hybrid_planner.geometry.masking import as_discs
from hybrid_planner.refine.bound import lower_bound

ROOT = Path(__file__).resolve().parents[1]


def seen_km(res) -> float:
    return sum(c.value for c in res.final.audit.checks
               if c.constraint == "line_of_sight" and c.item.startswith("track"))


def main() -> None:
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    seed = int(sys.argv[2]) if len(sys.argv) > 2 else 1
    with tempfile.TemporaryDirectory() as folder:
        t0 = time.perf_counter()
        paths = write_terrain_suite(folder, count, seed, radars=True)
        print(f"generated {len(paths)} certified masking scenarios in "
              f"{time.perf_counter() - t0:.1f} s")
        paths = [ROOT / "scenarios" / "jacksboro-masking.toml", *paths]
        times, passed, blocked = [], 0, 0
        for path in paths:
            sc = hp.load_scenario(path)
            discs = lower_bound(as_discs(sc)).length
            t0 = time.perf_counter()
            res = hp.plan(sc, seed=1)
            dt = time.perf_counter() - t0
            times.append(dt)
            ok = res.final.audit.passed and seen_km(res) == 0.0
            passed += ok
            blocked += not math.isfinite(discs)
            print(f"{sc.name:22s} {len(sc.threats)} LOS radars  discs: "
                  f"{'blocked' if not math.isfinite(discs) else f'{discs:.2f} km'}  "
                  f"plan {dt:5.1f} s  {res.final.audit.track_length:6.2f} km  "
                  f"seen {seen_km(res):.3f} km  {'PASS' if ok else 'FAIL'}", flush=True)
        print(f"passed hidden: {passed}/{len(paths)}; discs blocked: {blocked}/{len(paths)}; "
              f"plan time median {statistics.median(times):.1f} s, max {max(times):.1f} s")


if __name__ == "__main__":
    main()
