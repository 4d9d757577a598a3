"""The first plan of a process against a warm one (issue 29): the paper scenario's refinement
(convex + NLP stages, solver builds included, as the stages time themselves) and the whole
`hp.plan` call, in fresh processes, then a second plan in each. Medians of 5 processes.
Usage: python benchmarks/bench_first_plan.py
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys

from _common import machine

CHILD = r"""
import json, time
import hybrid_planner as hp
sc = hp.load_scenario()
out = []
for _ in range(2):
    t = time.perf_counter()
    res = hp.plan(sc, seed=1)
    out.append({"plan": time.perf_counter() - t,
                "refine": sum(s.seconds for s in res.stages if s.name != "coarse"),
                "J": res.final.cost})
print(json.dumps(out))
"""


def main() -> None:
    print(machine())
    rows = []
    for _ in range(5):
        out = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                             check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    first = {k: statistics.median(r[0][k] for r in rows) for k in ("plan", "refine")}
    warm = {k: statistics.median(r[1][k] for r in rows) for k in ("plan", "refine")}
    assert all(r[0]["J"] == r[1]["J"] for r in rows)  # the same plan, warm or cold
    for k in ("refine", "plan"):
        print(f"{k}: first plan of a process {first[k]:.3f} s, warm {warm[k]:.3f} s, "
              f"ratio {first[k] / warm[k]:.2f}")


if __name__ == "__main__":
    main()
