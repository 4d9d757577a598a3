"""Real polygon sizes (issue 17 §4): plan time and peak memory with large zones.

Each case runs `hp.plan` in a fresh process (so peak RSS is its own): a 256-gon ellipse, a
2,000-vertex circle, a 1,000-vertex coastline-like non-convex zone and a 10,000-vertex
circle, all of radius ~20 km between S and T 100 km apart, margin 1 km. `--baseline` also
runs the cases up to 2,000 vertices with simplification off (MAX_VERTICES raised), in the same
command, and prints the ratios; `--budget` plans the 256-gon at 1x and 10x the search's
iterations. Usage: python benchmarks/bench_polygons.py [--baseline | --budget]
"""

from __future__ import annotations

import json
import subprocess
import sys

CHILD = r"""
import json, resource, sys, time
import numpy as np
import hybrid_planner as hp
from hybrid_planner.geometry import simplify
from hybrid_planner.model.scenario import parse_scenario
n, kind, off = int(sys.argv[1]), sys.argv[2], sys.argv[3] == "off"
budget = int(sys.argv[4]) if len(sys.argv) > 4 else 1
if off:
    simplify.MAX_VERTICES = 10**9
a = np.linspace(0, 2 * np.pi, n, endpoint=False)
if kind == "ellipse":
    x, y = 25 * np.cos(a), 12 * np.sin(a)
elif kind == "coast":
    r = 20 * (1 + 0.25 * np.sin(7 * a) * np.cos(3 * a) + 0.03 * np.sin(61 * a))
    x, y = r * np.cos(a), r * np.sin(a)
else:
    x, y = 20 * np.cos(a), 20 * np.sin(a)
poly = [[50 + float(u), 2 + float(v)] for u, v in zip(x, y)]
sc = parse_scenario({"name": f"{kind}{n}", "start": [0.0, 0.0], "goal": [100.0, 0.0],
                     "bounds": [[-20, -60], [120, 60]], "threats": [],
                     "zones": [{"name": "big", "polygon": poly}],
                     "constraints": {"min_segment_length": 1.0, "max_turn_angle_deg": 60.0,
                                     "max_track_length": 400.0, "clearance_margin": 1.0},
                     "planner": {"segments": 20, "iterations": 250 * budget}}, "bench")
t = time.perf_counter()
res = hp.plan(sc, seed=1)
dt = time.perf_counter() - t
print(json.dumps({"seconds": dt, "J": res.final.cost, "passed": res.final.audit.passed,
                  "gap": res.gap, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""

CASES = [(256, "ellipse"), (2000, "circle"), (1000, "coast"), (10000, "circle")]


def run(n: int, kind: str, mode: str, budget: int = 1) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, str(n), kind, mode, str(budget)],
                         capture_output=True, text=True, timeout=1800)
    if out.returncode:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr else "failed"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    if "--budget" in sys.argv:  # the 256-gon as planned, against the best at 10x the budget
        runs = {"simplified, 1x": run(256, "ellipse", "on"),
                "simplified, 10x": run(256, "ellipse", "on", 10),
                "unsimplified, 10x": run(256, "ellipse", "off", 10)}
        best = min(r["J"] for r in runs.values())
        for name, r in runs.items():
            print(f"ellipse256 {name:<18} J {r['J']:.4f} ({r['J'] / best - 1:+.4%} to the best), "
                  f"{r['seconds']:.2f} s, audit {'passed' if r['passed'] else 'FAILED'}")
        return
    baseline = "--baseline" in sys.argv
    print(f"{'case':<14} {'mode':<5} {'plan s':>8} {'peak MB':>8} {'J':>10} {'gap':>8}  audit")
    for n, kind in CASES:
        modes = ["on"] + (["off"] if baseline and n <= 2000 else [])
        rows = {m: run(n, kind, m) for m in modes}
        for m, r in rows.items():
            if "error" in r:
                print(f"{kind}{n:<8} {m:<5} error: {r['error']}")
                continue
            print(f"{kind + str(n):<14} {m:<5} {r['seconds']:>8.2f} {r['rss_mb']:>8.0f} "
                  f"{r['J']:>10.2f} {r['gap']:>8.3%}  {'passed' if r['passed'] else 'FAILED'}")
        if len(rows) == 2 and all("error" not in r for r in rows.values()):
            on, off = rows["on"], rows["off"]
            print(f"{'':<14} ratio on/off: time {on['seconds'] / off['seconds']:.3f}, memory "
                  f"{on['rss_mb'] / off['rss_mb']:.3f}, J {on['J'] / off['J'] - 1:+.4%}")


if __name__ == "__main__":
    main()
