"""Refinement: quality on the paper scenario over seeds, stage timings, SLSQP on the same NLP,
the lower bound, generated scenarios and scale.

    python benchmarks/bench_refine.py [--quick]
"""

import argparse
import statistics
import sys
import time

import numpy as np

from _common import machine, median_time
from hybrid_planner.interop.loading import load_scenario
from hybrid_planner.planning.pipeline import PlanSettings, plan
from hybrid_planner.refine.bound import lower_bound
from hybrid_planner.refine.common import RefineProblem
from hybrid_planner.refine.nlp import NlpSettings, instance
from hybrid_planner.model.scenario import Constraints, PlannerSettings, Scenario, Threat


def paper_quality(s, seeds, graph_seed=True):
    rs = [plan(s, k, PlanSettings(graph_seed=graph_seed)) for k in range(1, seeds + 1)]
    j = np.array([r.final.cost for r in rs])
    passed = np.array([r.final.audit.passed for r in rs])
    return rs, j, passed


def slsqp_vs_ipopt(s, rs):
    """The same NLP (same CasADi functions and derivatives) under Ipopt and scipy's SLSQP."""
    from scipy.optimize import minimize

    problem = RefineProblem.from_scenario(s)
    t_ip, t_sq, agree = [], [], []
    for r in rs:
        start = r.candidates[r.winner].convex.nodes
        slots = problem.near_pairs(start, NlpSettings().reach * problem.scale)
        sol, data = instance(problem, start, slots, NlpSettings())
        F = sol.functions
        p = data["p"]
        t = time.perf_counter()
        out = sol.solver(**data, lbg=sol.lbg, ubg=sol.ubg)
        ti = time.perf_counter() - t
        lb, ub = sol.lbg, sol.ubg
        lo_rows, hi_rows = np.isfinite(lb), np.isfinite(ub)

        def cons(x):
            g = np.array(F["g"](x, p)).ravel()
            return np.concatenate([g[lo_rows] - lb[lo_rows], ub[hi_rows] - g[hi_rows]])

        def cons_jac(x):
            J = np.array(F["jac_g"](x, p))
            return np.vstack([J[lo_rows], -J[hi_rows]])

        t = time.perf_counter()
        res = minimize(lambda x: float(F["f"](x, p)), data["x0"],
                       jac=lambda x: np.array(F["grad_f"](x, p)).ravel(), method="SLSQP",
                       bounds=list(zip(data["lbx"], data["ubx"])),
                       constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
                       options={"maxiter": 500, "ftol": 1e-12})
        ts = time.perf_counter() - t
        t_ip.append(ti)
        t_sq.append(ts)
        agree.append(abs(float(out["f"]) - res.fun) / abs(res.fun))
    return statistics.median(t_ip), statistics.median(t_sq), max(agree)


def scale_scenario(m, n, seed=0):
    rng = np.random.default_rng(seed)
    size = 4000.0
    threats = []
    while len(threats) < m:
        c = rng.uniform(200, size - 200, 2)
        r = float(rng.uniform(20, 80))
        if min(np.linalg.norm(c - [50, 50]), np.linalg.norm(c - [size - 50, size - 50])) < r + 10:
            continue
        threats.append(Threat(f"T{len(threats)}", "radar", tuple(c), r, 1e9))
    direct = np.hypot(size - 100, size - 100)
    return Scenario(name=f"scale-{m}x{n}", start=(50.0, 50.0), goal=(size - 50, size - 50),
                    bounds=((0.0, 0.0), (size, size)), threats=tuple(threats),
                    constraints=Constraints(min_segment_length=10.0, max_turn_angle_deg=60.0,
                                            max_track_length=1.6 * direct, clearance_margin=1.0),
                    planner=PlannerSettings(segments=n))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    s = load_scenario()
    seeds = 10 if args.quick else 50

    t = time.perf_counter()
    rs, j, passed = paper_quality(s, seeds)
    best = j[passed].min()
    lb = rs[0].lower_bound.cost
    print(f"\n## Paper scenario, {seeds} seeds (plan: GPSO printed, {s.planner.candidates} swarm candidates + graph seed)")
    print(f"audit passed: {passed.mean():.0%}; best known refined J = {best:,.2f} (min over all runs "
          f"and candidates); lower bound {lb:,.2f}; certified gap of the best {(best - lb) / lb:.4%}")
    print(f"within 0.1% of best known: {np.mean(j <= best * 1.001):.0%}; median J {np.median(j):,.2f}; "
          f"worst {j.max():,.2f}; {time.perf_counter() - t:.1f} s for all")
    _, j2, p2 = paper_quality(s, seeds, graph_seed=False)
    print(f"without the graph seed (swarm candidates only): passed {p2.mean():.0%}, within 0.1%: "
          f"{np.mean(j2 <= best * 1.001):.0%}, median J {np.median(j2):,.2f}")

    cand_cv = [c.convex.seconds for r in rs for c in r.candidates]
    cand_nl = [c.refined.seconds for r in rs for c in r.candidates]
    cand_both = [c.convex.seconds + c.refined.seconds for r in rs for c in r.candidates]
    per_run = [sum(c.convex.seconds + c.refined.seconds for c in r.candidates) for r in rs]
    print("\n## Refinement timings (warm solver caches; first plan of a process builds them)")
    print(f"per candidate: convex median {statistics.median(cand_cv) * 1e3:.1f} ms, NLP median "
          f"{statistics.median(cand_nl) * 1e3:.1f} ms, both {statistics.median(cand_both) * 1e3:.1f} ms; "
          f"whole refinement per plan median {statistics.median(per_run) * 1e3:.0f} ms "
          f"({np.mean([len(r.candidates) for r in rs]):.1f} candidates)")
    ti, tsq, agree = slsqp_vs_ipopt(s, rs[: min(10, seeds)])
    print(f"NLP from the convex warm start: Ipopt median {ti * 1e3:.1f} ms, SLSQP (same functions) "
          f"{tsq * 1e3:.1f} ms: SLSQP / Ipopt = {tsq / ti:.1f}; objectives agree to {agree:.1e}")
    tb = median_time(lambda: lower_bound(s), repeat=9)
    print(f"lower bound on the paper scenario: median {tb * 1e3:.1f} ms")

    print("\n## 20 generated scenarios (scenarios/generated), one plan each (seed 1)")
    print("| scenario | threats | n | passed | refined J | lower bound | gap | s |")
    print("|---|---|---|---|---|---|---|---|")
    import glob

    for path in sorted(glob.glob("scenarios/generated/*.toml")):
        g = load_scenario(path)
        t = time.perf_counter()
        r = plan(g, 1)
        gap = f"{r.gap:.3%}" if r.gap is not None else "–"
        print(f"| {g.name} | {len(g.threats)} | {g.planner.segments} | {r.final.audit.passed} | "
              f"{r.final.cost:,.1f} | {r.lower_bound.cost:,.1f} | {gap} | {time.perf_counter() - t:.2f} |")

    print("\n## Scale (plan with default search, one seed)")
    print("| threats x segments | plan s | search s | refine s | passed | gap |")
    print("|---|---|---|---|---|---|")
    for m, n in ((25, 20), (50, 40), (100, 60)) if not args.quick else ((100, 60),):
        sc = scale_scenario(m, n)
        t = time.perf_counter()
        r = plan(sc, 1)
        total = time.perf_counter() - t
        refine = sum(c.convex.seconds + c.refined.seconds for c in r.candidates)
        gap = f"{r.gap:.3%}" if r.gap is not None else "–"
        print(f"| {m} x {n} | {total:.2f} | {r.search.seconds:.2f} | {refine:.2f} | {r.final.audit.passed} | {gap} |")


if __name__ == "__main__":
    sys.exit(main())
