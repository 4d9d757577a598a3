"""How many coarse candidates to refine (the default k), measured with and without the
graph seed on the paper scenario (20 seeds) and the generated suite (seed 1 each).

    python benchmarks/bench_candidates.py
"""

import glob
import statistics
import sys

import numpy as np

from _common import machine
from hybrid_planner.planning.pipeline import PlanSettings, plan
from hybrid_planner.interop.loading import load_scenario


def main():
    print(f"machine: {machine()}")
    cases = [(load_scenario(), k) for k in range(1, 21)]
    cases += [(load_scenario(p), 1) for p in sorted(glob.glob("scenarios/generated/*.toml"))]
    results = {}
    for graph in (False, True):
        for k in (1, 2, 3, 5):
            results[(graph, k)] = [plan(s, seed, PlanSettings(candidates=k, graph_seed=graph))
                                   for s, seed in cases]
    best = [min(results[key][i].final.cost for key in results if results[key][i].final.audit.passed)
            for i in range(len(cases))]
    print("\n| graph seed | k | passed | within 0.1% of the best of all settings | mean refine s |")
    print("|---|---|---|---|---|")
    for (graph, k), rs in results.items():
        within = np.mean([r.final.audit.passed and r.final.cost <= b * 1.001 for r, b in zip(rs, best)])
        t = statistics.mean(sum(c.convex.seconds + c.refined.seconds for c in r.candidates) for r in rs)
        print(f"| {graph} | {k} | {np.mean([r.final.audit.passed for r in rs]):.0%} | {within:.0%} | {t:.3f} |")


if __name__ == "__main__":
    sys.exit(main())
