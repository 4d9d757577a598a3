"""The SPSO benchmark (SPEC §6) on the repository's own cost, MyCost.

    python benchmarks/bench_spso.py [--runs N]

- `spso`: the spherical-vector PSO of SPSO_MAIN.m (500 particles x 200 iterations) over N
  seeds: mean, std and best MyCost, median seconds.
- `gpso`, `pso`: the planner's own swarms on MyCost (x, y, z genes per node, the same
  500 x 200 budget).
- the hybrid: `hp.plan` of scenarios/spso-christmas.toml (our J, the exact band 100-200 m
  above the terrain for every point of every segment), then the MyCost-optimal altitudes for
  its horizontal track under the same band (spso/refine.py); its MyCost per seed, whether
  the audit passes, and the comparison with SPSO's best run.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    import hybrid_planner as hp
    from hybrid_planner.frame import Origin
    from hybrid_planner.spso import load_model, spso
    from hybrid_planner.spso.refine import mycost_profile
    from hybrid_planner.terrain import terrain_of

    runs = int(sys.argv[sys.argv.index("--runs") + 1]) if "--runs" in sys.argv else 30
    print(machine())
    model = load_model(ROOT / "scenarios" / "terrain" / "ChrismasTerrain.tif")
    costs, secs = [], []
    for seed in range(1, runs + 1):
        r = spso(model, np.random.default_rng(seed))
        costs.append(r.cost)
        secs.append(r.seconds)
    finite = [c for c in costs if np.isfinite(c)]
    print(f"spso, {runs} runs: mean {statistics.mean(finite):.2f}, std "
          f"{statistics.stdev(finite) if len(finite) > 1 else 0.0:.2f}, best {min(finite):.2f}, "
          f"worst {max(finite):.2f}, {len(finite)}/{runs} finite, median {statistics.median(secs):.2f} s")

    from hybrid_planner.spso.search import search

    for name in ("gpso", "pso"):  # the planner's swarms on MyCost, Cartesian genes, same budget
        vals = [search(model, name, seed).cost for seed in range(1, runs + 1)]
        ok = [v for v in vals if np.isfinite(v)]
        print(f"{name} on MyCost, {runs} runs (500 x 200): mean {statistics.mean(ok):.2f}, std "
              f"{statistics.stdev(ok) if len(ok) > 1 else 0.0:.2f}, best {min(ok):.2f}, "
              f"{len(ok)}/{runs} finite")

    sc = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
    origin, terrain = Origin(*sc.geo.origin), terrain_of(sc)
    hp.plan(sc, seed=0)  # solvers built once
    ours, plan_secs, passed = [], [], 0
    for seed in range(1, runs + 1):
        t = time.perf_counter()
        res = hp.plan(sc, seed=seed)
        prof, cost = mycost_profile(model, sc, terrain, res.final.nodes, origin)
        plan_secs.append(time.perf_counter() - t)
        passed += hp.audit_track(sc, prof.nodes).passed
        ours.append(cost)
    best = min(finite)
    below = sum(c < best for c in ours)
    print(f"hybrid, {runs} seeds: MyCost mean {statistics.mean(ours):.2f}, best {min(ours):.2f}, "
          f"worst {max(ours):.2f}; {passed}/{runs} pass the exact audit; below SPSO's best "
          f"({best:.2f}) on {below}/{runs}; median {statistics.median(plan_secs):.2f} s a plan "
          f"(+ MyCost profile)")
    print(f"hybrid best vs spso best: {min(ours) / best - 1:+.3%}")


if __name__ == "__main__":
    main()
