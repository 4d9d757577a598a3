"""Re-planning choices A/B: the same pop-up events as bench_replan.py, each re-planned by every
variant in turn (interleaved, in one process), so that the VM's drift hits all alike.

    python benchmarks/ab_replan.py --min-segments 8 12       # re-plans keep at least this many
    python benchmarks/ab_replan.py --max-iter 150 40          # Ipopt iteration cap of re-plans
"""

import argparse
import glob
import statistics
import time

import numpy as np

from _common import machine
from bench_replan import events
import hybrid_planner.planning.planner as planner_module
from hybrid_planner.refine.nlp import NlpSettings
from hybrid_planner.interop.loading import load_scenario


def variants(args):
    if args.min_segments:
        return {f"min segments {m}": {"MIN_SEGMENTS": m} for m in args.min_segments}
    return {f"max_iter {k}": {"_replan_nlp": (lambda k=k: NlpSettings(tol=1e-7, max_iter=k))}
            for k in args.max_iter}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--min-segments", type=int, nargs="+")
    group.add_argument("--max-iter", type=int, nargs="+")
    args = ap.parse_args()
    print(machine())
    table = variants(args)
    original = {name: getattr(planner_module, name) for v in table.values() for name in v}

    def use(name):
        for attr, value in {**original, **table[name]}.items():
            setattr(planner_module, attr, value)

    rng = np.random.default_rng(12)  # the same events as bench_replan.py
    scenarios = [load_scenario(None)] + [load_scenario(p) for p in
                                         sorted(glob.glob("scenarios/generated/*.toml"))[:4]]
    rows = {name: [] for name in table}
    for sc in scenarios:
        planners = {}
        for name in table:
            use(name)
            planners[name] = planner_module.Planner(sc).prepare()
        res = planners[next(iter(table))].plan(seed=1)
        warm = events(None, res, rng, 3)
        for name in table:
            use(name)
            for k, add in warm:
                planners[name].replan(res, at=k, add=add)
        count = 60 if sc.name == "paper" else 10
        for k, add in events(None, res, rng, count):
            for name in table:
                use(name)
                t = time.perf_counter()
                new = planners[name].replan(res, at=k, add=add)
                rows[name].append((time.perf_counter() - t, new.final.audit.passed,
                                   new.final.audit.track_length / new.lower_bound.length))
        events(None, res, rng, 10, on_track=False)  # keep the draws in step with bench_replan
    use(next(iter(table)))
    for attr, value in original.items():
        setattr(planner_module, attr, value)
    for name, r in rows.items():
        times = sorted(x[0] for x in r)
        ratios = [x[2] for x in r]
        print(f"{name}: median {statistics.median(times) * 1e3:.1f} ms, p95 "
              f"{times[int(0.95 * (len(times) - 1))] * 1e3:.1f} ms, pass {sum(x[1] for x in r)}"
              f"/{len(r)}, within 1% of L* {sum(x <= 1.01 for x in ratios)}/{len(r)}, worst "
              f"{max(ratios):.4f}")


if __name__ == "__main__":
    main()
