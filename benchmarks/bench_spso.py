"""The SPSO benchmark (SPEC §6) on the repository's own cost, MyCost.

    python benchmarks/bench_spso.py [--runs N] [--budget10]

- `spso`: the spherical-vector PSO of SPSO_MAIN.m (500 particles x 200 iterations) over N
  seeds: mean, std and best MyCost, median seconds.
- `gpso`, `pso`: the planner's own swarms on MyCost (x, y, z genes per node, the same
  500 x 200 budget).
- the hybrid: `hp.plan` of scenarios/spso-christmas.toml, then the NLP on MyCost itself
  (spso/nlp.py: screened from the shortest path's node spacings and the plan's candidates,
  polished by trust-region rounds, each judged by the exact profile under the 100-200 m band
  for every point of every segment); its MyCost per seed, whether the exact audit passes,
  and the comparison with SPSO's best run and with the certificate (no path below 5 L*).
- `--budget10`: the best MyCost any method finds with 10x the budget (SPSO at 2,000
  iterations on 3 seeds; the hybrid on 2 with 10x the search iterations and the starts'
  spacings, 20 polished, 100 hops and up to 40 rounds of structural moves), and how many of
  the hybrid's 1x runs come within 0.05% of it.
"""

from __future__ import annotations

import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    import hybrid_planner as hp
    from hybrid_planner.studies.spso import load_model, spso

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

    from hybrid_planner.studies.spso.search import search

    for name in ("gpso", "pso"):  # the planner's swarms on MyCost, Cartesian genes, same budget
        vals = [search(model, name, seed).cost for seed in range(1, runs + 1)]
        ok = [v for v in vals if np.isfinite(v)]
        print(f"{name} on MyCost, {runs} runs (500 x 200): mean {statistics.mean(ok):.2f}, std "
              f"{statistics.stdev(ok) if len(ok) > 1 else 0.0:.2f}, best {min(ok):.2f}, "
              f"{len(ok)}/{runs} finite")

    from hybrid_planner.studies.spso.compare import one_run
    from hybrid_planner.studies.spso.nlp import MyCostSettings, mycost_lower_bound, refine_mycost, starts

    sc = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
    bound = mycost_lower_bound(model, sc)
    hp.plan(sc, seed=0)  # solvers built once
    records = [one_run(sc, model, "hybrid", seed, 500, 200) for seed in range(1, runs + 1)]
    ours = [r["best_cost"] for r in records]
    passed = sum(r["audit_passed"] for r in records)
    planned = [r["history"][0] for r in records]
    best = min(finite)
    below = sum(c < best for c in ours)
    print(f"hybrid (plan, then the MyCost NLP), {runs} seeds: MyCost mean "
          f"{statistics.mean(ours):.2f}, std {statistics.stdev(ours) if runs > 1 else 0.0:.2f}, "
          f"best {min(ours):.2f}, worst {max(ours):.2f}; {passed}/{runs} pass the exact audit "
          f"(band 100-200 m for every point of every segment); below SPSO's best ({best:.2f}) "
          f"on {below}/{runs}; median {statistics.median(r['seconds'] for r in records):.1f} s "
          f"a run; the planned track's own MyCost (its J's altitudes re-chosen) was "
          f"{statistics.mean(planned):.2f} on average")
    print(f"certificate: no path has MyCost below {bound:.2f} (5 x the shortest way round the "
          f"discs); hybrid worst {max(ours) / bound - 1:.3%} above it, SPSO best "
          f"{best / bound - 1:.3%}")
    if "--budget10" in sys.argv:  # the best any method finds with 10x the budget
        ref = []
        for seed in (1, 2, 3):
            r = spso(model, np.random.default_rng(seed), 500, 2000)
            ref.append(("spso x10", seed, r.cost))
        for seed in (1, 2):
            sc10 = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
            import dataclasses

            sc10 = dataclasses.replace(sc10, planner=dataclasses.replace(
                sc10.planner, iterations=sc10.planner.iterations * 10))
            res = hp.plan(sc10, seed=seed)
            r = refine_mycost(model, sc, starts(sc, res, seed, 200),
                              MyCostSettings(polish=20, hops=100, moves=40, moves_from_others=True),
                              seed=seed)
            ref.append(("hybrid x10", seed, r.cost))
        for name, seed, cost in ref:
            print(f"  10x budget: {name} seed {seed}: {cost:.2f}")
        top = min([c for *_, c in ref] + ours + finite)
        within = sum(c <= top * 1.0005 for c in ours)
        print(f"best MyCost found by any method (10x included): {top:.2f}; the hybrid's 1x runs "
              f"within 0.05% of it on {within}/{runs} seeds (worst {max(ours) / top - 1:+.3%})")


if __name__ == "__main__":
    main()
