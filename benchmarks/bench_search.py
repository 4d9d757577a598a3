"""Coarse search speed and quality on the paper scenario.

    python benchmarks/bench_search.py [--quick]

Prints: median seconds of a paper-size run (200 x 250, n = 20, 8 threats) per algorithm and
the share spent outside the cost evaluation; the same PSO budget in pyswarms' GlobalBestPSO
in the same process (ratio); 50-run quality per algorithm against the best known J; the
sensitivity to GPSO's alpha range and to the two readings of eq. 7.
"""

import argparse
import statistics
import sys
import time

import numpy as np

from _common import machine, median_time
from hybrid_planner.interop.loading import load_scenario
from hybrid_planner.search import ALGORITHMS, Problem, SearchSettings, run_search


class TimedProblem(Problem):
    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self.cost_seconds = 0.0

    def fitness(self, x):
        t = time.perf_counter()
        out = super().fitness(x)
        self.cost_seconds += time.perf_counter() - t
        return out


def speed(s, repeat):
    print("\n## Speed: one paper-size run (200 particles x 250 generations)")
    print("| algorithm | median s | share outside cost evaluation |")
    print("|---|---|---|")
    settings = SearchSettings()
    out = {}
    for name in ("gpso", "pso", "ga"):
        shares, times = [], []
        for seed in range(repeat + 1):
            p = TimedProblem(s)
            t = time.perf_counter()
            ALGORITHMS[name](p, settings, np.random.default_rng(seed))
            dt = time.perf_counter() - t
            if seed:  # first run warms caches
                times.append(dt)
                shares.append(1 - p.cost_seconds / dt)
        out[name] = statistics.median(times)
        print(f"| {name} | {out[name]:.3f} | {statistics.median(shares):.1%} |")
    return out


def plain_loop_pso(problem, rng, swarm=200, iterations=250, w=0.7, c=1.5):
    """The textbook PSO as a plain Python loop, one particle evaluated at a time: the
    baseline that the vectorised swarm and the compiled kernel are measured against."""
    lo, hi = problem.lower, problem.upper
    x = [rng.uniform(lo, hi) for _ in range(swarm)]
    v = [np.zeros_like(lo) for _ in range(swarm)]
    f = [float(problem.fitness(xi)[0]) for xi in x]
    pbest, pbest_f = list(x), list(f)
    g = int(np.argmin(pbest_f))
    for _ in range(iterations - 1):
        for i in range(swarm):
            r1, r2 = rng.random(len(lo)), rng.random(len(lo))
            v[i] = w * v[i] + c * r1 * (pbest[i] - x[i]) + c * r2 * (pbest[g] - x[i])
            x[i] = np.clip(x[i] + v[i], lo, hi)
            fi = float(problem.fitness(x[i])[0])
            if fi < pbest_f[i]:
                pbest[i], pbest_f[i] = x[i], fi
        g = int(np.argmin(pbest_f))
    return pbest_f[g]


def kernels(s, repeat):
    """GPSO on the compiled and the numpy kernel, and the peers, in this process."""
    from hybrid_planner.space import kernel

    print("\n## Fitness kernels: one paper-size GPSO run (200 x 250 = 50,000 evaluations)")
    print(f"kernel in use: {kernel.NAME}")
    compiled = kernel.compiled
    rows = {}
    for name, impl in (("compiled", compiled), ("numpy", None)):
        if name == "compiled" and compiled is None:
            continue
        kernel.compiled = impl
        try:
            rows[f"gpso, {name} kernel"] = median_time(lambda: run_search(s, "gpso", 1), repeat)
            rows[f"pso, {name} kernel"] = median_time(lambda: run_search(s, "pso", 1), repeat)
        finally:
            kernel.compiled = compiled
    rows["plain-loop PSO (one particle at a time, compiled kernel)"] = median_time(
        lambda: plain_loop_pso(Problem(s), np.random.default_rng(1)), 1, warmup=0)
    try:
        import logging

        import pyswarms as ps

        logging.getLogger("pyswarms").setLevel(logging.ERROR)

        def run():
            problem = Problem(s)
            opt = ps.single.GlobalBestPSO(n_particles=200, dimensions=problem.dimension,
                                          options={"c1": 1.5, "c2": 1.5, "w": 0.7},
                                          bounds=(problem.lower, problem.upper))
            opt.optimize(problem.fitness, iters=250, verbose=False)

        rows["pyswarms GlobalBestPSO (same fitness, compiled kernel)"] = median_time(run, repeat)
    except ImportError:
        print("(pyswarms not installed: pip install 'hybrid_planner[peers]')")
    base = rows.get("gpso, compiled kernel", rows["gpso, numpy kernel"])
    print("| run | median s | / gpso on the kernel in use |")
    print("|---|---|---|")
    for label, t in rows.items():
        print(f"| {label} | {t:.3f} | {t / base:.2f} |")


def pyswarms_ratio(s, ours):
    try:
        import pyswarms as ps
    except ImportError:
        print("\n(pyswarms not installed: pip install 'hybrid_planner[peers]')")
        return
    import logging

    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    problem = Problem(s)

    def run():
        opt = ps.single.GlobalBestPSO(n_particles=200, dimensions=problem.dimension,
                                      options={"c1": 1.5, "c2": 1.5, "w": 0.7},
                                      bounds=(problem.lower, problem.upper))
        opt.optimize(problem.fitness, iters=250, verbose=False)

    t_ps = median_time(run, repeat=5)
    t_ours = median_time(lambda: run_search(s, "pso", 1), repeat=5)
    print("\n## Against pyswarms GlobalBestPSO (same cost, 200 x 250)")
    print(f"pyswarms {t_ps:.3f} s, ours (pso) {t_ours:.3f} s: ours / pyswarms = {t_ours / t_ps:.2f}")


def quality(s, runs, best_known):
    print(f"\n## Quality: {runs} runs each, paper settings, against the best known J = {best_known:,.1f}")
    print("| algorithm | update | mean J | median J | best J | mean gap to best known | feasible | conv. gen |")
    print("|---|---|---|---|---|---|---|---|")
    for name in ("gpso", "pso", "ga"):
        for update in (("printed", "standard") if name != "ga" else ("-",)):
            st = SearchSettings(update=update if update != "-" else "printed")
            rs = [run_search(s, name, k, st) for k in range(1, runs + 1)]
            j = np.array([r.cost for r in rs])
            print(f"| {name} | {update} | {j.mean():,.1f} | {np.median(j):,.1f} | {j.min():,.1f} | "
                  f"{(j.mean() - best_known) / best_known:.3%} | {np.mean([r.feasible for r in rs]):.0%} | "
                  f"{np.mean([r.convergence_generation for r in rs]):.0f} |")


def alpha_sensitivity(s, runs, best_known):
    print(f"\n## GPSO alpha range (printed eq. 7), {runs} runs each")
    print("| alpha_max -> alpha_min | mean J | gap to best known | line-search evaluations share | conv. gen |")
    print("|---|---|---|---|---|")
    for alpha in ((0.25, 0.025), (0.5, 0.05), (1.0, 0.1), (2.0, 0.2), (4.0, 0.4)):
        st = SearchSettings(alpha=alpha)
        rs = [run_search(s, "gpso", k, st) for k in range(1, runs + 1)]
        j = np.array([r.cost for r in rs])
        ls = np.mean([(r.evaluations - 200 * r.generations) / r.evaluations for r in rs])
        print(f"| {alpha[0]} -> {alpha[1]} | {j.mean():,.1f} | {(j.mean() - best_known) / best_known:.3%} | "
              f"{ls:.2%} | {np.mean([r.convergence_generation for r in rs]):.0f} |")


def best_known(s, seeds):
    """Long multistart runs of every algorithm (10x the paper budget)."""
    best = np.inf
    for name in ("gpso", "pso", "ga"):
        for update in ("printed", "standard"):
            st = SearchSettings(iterations=2500, update=update)
            for k in range(1, seeds + 1):
                best = min(best, run_search(s, name, 1000 + k, st).cost)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer runs")
    ap.add_argument("--speed", action="store_true", help="speed sections only")
    args = ap.parse_args()
    s = load_scenario()
    print(f"machine: {machine()}")
    runs = 10 if args.quick else 50
    kernels(s, 3 if args.quick else 7)
    ours = speed(s, 3 if args.quick else 7)
    pyswarms_ratio(s, ours)
    if args.speed:
        return
    t = time.perf_counter()
    bk = best_known(s, 1 if args.quick else 3)
    print(f"\nbest known J (paper's objective, 3-point rule): {bk:,.2f} "
          f"(multistart at 10x budget, {time.perf_counter() - t:.0f} s)")
    quality(s, runs, bk)
    alpha_sensitivity(s, 10 if args.quick else 20, bk)


if __name__ == "__main__":
    sys.exit(main())
