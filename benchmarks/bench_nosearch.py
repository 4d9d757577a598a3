"""`search="none"` (the bound's shortest path refined, no swarm) against the full pipeline, on
the generated suites: does the swarm still matter? Run: python benchmarks/bench_nosearch.py"""

import glob
import statistics
import time

from _common import machine
from hybrid_planner.planning.planner import Planner
from hybrid_planner.interop.loading import load_scenario


def main():
    print(machine())
    rows = []
    for path in sorted(glob.glob("scenarios/generated/*.toml")) + sorted(glob.glob("scenarios/generated-zones/*.toml")) + ["scenarios/paper.toml"]:
        sc = load_scenario(path)
        planner = Planner(sc)
        planner.plan(seed=1, search="none")  # warm the solver shapes
        t = time.perf_counter()
        full = planner.plan(seed=1)
        t_full = time.perf_counter() - t
        t = time.perf_counter()
        quick = planner.plan(seed=1, search="none")
        t_quick = time.perf_counter() - t
        ratio = quick.final.cost / full.final.cost if full.final.audit.passed and quick.final.audit.passed else float("nan")
        rows.append((sc.name, full.final.audit.passed, quick.final.audit.passed, ratio, t_full, t_quick))
        print(f"{sc.name}: full passed {full.final.audit.passed} J {full.final.cost:,.1f} ({t_full:.2f} s); "
              f"none passed {quick.final.audit.passed} J {quick.final.cost:,.1f} ({t_quick:.2f} s); "
              f"none / full {ratio:.5f}")
    ok = [r for r in rows if r[3] == r[3]]
    worse = [r for r in ok if r[3] > 1 + 1e-4]
    print(f"\n{len(rows)} scenarios: full passes {sum(r[1] for r in rows)}, none passes {sum(r[2] for r in rows)}; "
          f"none within 0.01% of full on {len(ok) - len(worse)} of {len(ok)}; worse on: "
          + ", ".join(f"{r[0]} (+{r[3] - 1:.2%})" for r in worse)
          + f"; better on {sum(r[3] < 1 - 1e-4 for r in ok)}; time median full {statistics.median(r[4] for r in rows):.2f} s, "
          f"none {statistics.median(r[5] for r in rows):.2f} s")


if __name__ == "__main__":
    main()
