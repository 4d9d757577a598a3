"""`compare SCENARIO --objective spso`: SPSO, the planner's swarms and the refined hybrid on
the SPSO benchmark's own cost, MyCost, in one table (SPEC §6).

The scenario must be the benchmark's: its DEM is the repository's 1045 x 879 px
ChrismasTerrain.tif (threats, start and end are CreateModel.m's). `spso` is SPSO_MAIN.m;
`gpso`, `pso` and `ga` are the planner's searches on MyCost with x, y, z genes; `hybrid` is
`plan` of the scenario followed by the NLP on MyCost itself (spso/nlp.py), the band held for
every point of every segment. Every `best_cost` is a MyCost.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

import hybrid_planner as hp

from ...earth.frame import Origin
from ...earth.terrain import terrain_of
from ...errors import InputError
from ...report.document import Document, Figure, Heading, Para, Table
from ...search import convergence_generation
from ..stats import p_text as _p, pairwise_tests, summarise
from .algorithm import spso
from .frame import track_cost
from .model import load_model
from .nlp import judged_scenario, mycost_lower_bound, refine_mycost, starts
from .refine import mycost_profile
from .search import search

ALGORITHMS = ("spso", "gpso", "pso", "ga", "hybrid")
SHAPE = (879, 1045)


def model_of(scenario):
    if not scenario.three_d:
        raise InputError(scenario.source or scenario.name, "terrain",
                         "--objective spso needs the SPSO benchmark's scenario (its DEM)")
    if not isinstance(scenario.terrain.dem, str) or Path(scenario.terrain.dem).is_dir():
        raise InputError(scenario.source or scenario.name, "terrain.dem",
                         "--objective spso scores the SPSO benchmark's own DEM, one GeoTIFF, "
                         "not tiles")
    model = load_model(scenario.terrain.dem)
    if model.heights.shape != SHAPE:
        raise InputError(scenario.terrain.dem, "terrain.dem",
                         f"is {model.heights.shape[1]} x {model.heights.shape[0]} px: --objective "
                         "spso scores the SPSO benchmark's own scenario (ChrismasTerrain.tif, "
                         "1045 x 879 px, as in scenarios/spso-christmas.toml)")
    return model


def parse(text: str) -> list[str]:
    names = list(dict.fromkeys(a.strip() for a in text.split(",") if a.strip()))
    bad = [n for n in names if n not in ALGORITHMS]
    if not names or bad:
        raise InputError("--algorithms", ",".join(bad), f"with --objective spso: one or more of "
                         f"{', '.join(ALGORITHMS)}")
    return names


def one_run(scenario, model, algorithm: str, seed: int, particles: int, iterations: int) -> dict:
    t0 = time.perf_counter()
    if algorithm == "spso":
        r = spso(model, np.random.default_rng(seed), particles, iterations)
        cost, history, evaluations, generations = r.cost, r.history, r.evaluations, iterations
    elif algorithm == "hybrid":
        res = hp.plan(scenario, seed=seed)
        planned = track_cost(model, mycost_profile(model, scenario, terrain_of(scenario),
                                                   res.final.nodes,
                                                   Origin(*scenario.geo.origin))[0].nodes,
                             Origin(*scenario.geo.origin))
        planned_at = time.perf_counter() - t0
        best = refine_mycost(model, scenario, starts(scenario, res, seed), seed=seed)
        if best is None:
            return {"algorithm": algorithm, "seed": seed, "best_cost": float("inf"),
                    "feasible": False, "convergence_generation": 1, "generations": 0,
                    "evaluations": res.search.evaluations, "seconds": time.perf_counter() - t0,
                    "history": [planned], "times": [planned_at], "audit_passed": False}
        # Judged again here, apart from the search for it: MyCost from the track alone, and
        # the exact audit against the benchmark's discs.
        cost = track_cost(model, best.nodes, Origin(*scenario.geo.origin))
        passed = hp.audit_track(judged_scenario(scenario), best.nodes).passed
        seconds = time.perf_counter() - t0
        return {"algorithm": algorithm, "seed": seed, "best_cost": cost,
                "feasible": bool(np.isfinite(cost)) and passed, "convergence_generation": 1,
                "generations": res.search.generations, "evaluations": res.search.evaluations,
                "seconds": seconds, "history": [planned, min(cost, planned)],
                "times": [planned_at, seconds],
                "audit_passed": passed, "start": best.start,
                "nodes": best.nodes.tolist()}
    else:
        r = search(model, algorithm, seed, particles, iterations)
        cost, history, evaluations, generations = r.cost, r.history, r.evaluations, r.generations
    seconds = time.perf_counter() - t0
    # Each generation evaluates the same number of tracks: its end is taken as its share of
    # the run's time (the searches do not stamp their generations).
    return {"algorithm": algorithm, "seed": seed, "best_cost": float(cost),
            "feasible": bool(np.isfinite(cost)),
            "convergence_generation": convergence_generation(np.asarray(history)),
            "generations": generations, "evaluations": evaluations,
            "seconds": seconds, "history": [float(h) for h in history],
            "times": [seconds * (k + 1) / len(history) for k in range(len(history))]}


def reached(record: dict, t: float) -> float:
    """The best MyCost a run had reached `t` seconds after it started (inf before its first)."""
    times, history = record.get("times") or [], record.get("history") or []
    k = int(np.searchsorted(np.asarray(times, float), t, side="right"))
    return float(np.min(history[:k])) if k else math.inf


def at_equal_time(records: list[dict], shares=(0.25, 0.5, 1.0, 2.0, 4.0)):
    """(the times: shares of SPSO's median run time, or of the fastest method's, and each
    method's own median run time; per algorithm the median over runs of the best MyCost
    reached by each time)."""
    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(r["algorithm"], []).append(r)
    own = {a: float(np.median([r["seconds"] for r in rs])) for a, rs in by.items()}
    unit = own.get("spso", min(own.values()))
    times = sorted({round(share * unit, 3) for share in shares} | {round(t, 3) for t in own.values()})
    return times, {a: [float(np.median([reached(r, t) for r in rs])) for t in times]
                   for a, rs in by.items()}


def run(scenario, algorithms: list[str], runs: int, first_seed: int, particles: int = 500,
        iterations: int = 200) -> list[dict]:
    model = model_of(scenario)
    return [one_run(scenario, model, a, first_seed + k, particles, iterations)
            for a in algorithms for k in range(runs)]


def document(scenario, records: list[dict]):
    from ...report import figures

    summary = summarise(records)
    tests = pairwise_tests(records)
    runs = max(s["runs"] for s in summary.values())
    doc = Document(f"The SPSO benchmark on MyCost: {scenario.name}, {runs} runs each")
    best = min(summary, key=lambda a: summary[a]["best"])
    doc.add(Para(f"Every number is MyCost, the SPSO repository's own cost (5 J1 + J2 + 10 J3 + "
                 f"J4, pixels and metres). Lowest best: **{best}** "
                 f"({summary[best]['best']:,.2f})."))
    doc.add(Table(["algorithm", "mean MyCost", "std", "best", "worst", "finite", "evaluations",
                   "seconds"],
                  [[a, f"{s['mean']:,.2f}", f"{s['std']:,.2f}", f"{s['best']:,.2f}",
                    f"{s['worst']:,.2f}", f"{s['feasible']:.0%}", f"{s['evaluations']:,.0f}",
                    f"{s['seconds']:.2f}"] for a, s in summary.items()]))
    if "hybrid" in summary:
        doc.add(Para("`hybrid`: the planner's own plan, then the NLP on MyCost itself "
                     "(studies/spso/nlp.py): x, y and z of the free nodes, MyCost's danger band "
                     "through slack variables, turns and changes of its climb angle held at 45° so that "
                     "J4 = 0, each step judged by the exact profile that holds the band for "
                     "every point of every segment (SPSO checks the nodes only); 'finite' "
                     "counts runs whose track also passes the exact audit against MyCost's own "
                     "no-go discs."))

    bound = mycost_lower_bound(model_of(scenario), scenario)
    doc.add(Para(f"**Certificate:** no path has a MyCost below {bound:,.2f} (5 × the shortest "
                 "way from start to end round the discs where MyCost is infinite). Above it: "
                 + ", ".join(f"{a} best {s['best'] / bound - 1:.3%}" for a, s in summary.items()
                             if np.isfinite(s["best"])) + "."))
    doc.add(Heading("Rank-sum tests (Mann-Whitney U, two-sided; significant: p < 0.05)"))
    doc.add(Table(["pair", "p (best MyCost)"],
                  [[f"{t['a']} – {t['b']}", _p(t["best_cost_p"])] for t in tests]))
    times, medians = at_equal_time(records)
    doc.add(Heading("Best MyCost reached at equal wall time"))
    doc.add(Para("The median over runs of the best MyCost each method had reached by each time "
                 "(seconds after its run started; `inf`: nothing yet). The times are shares "
                 "of SPSO's median run time and each method's own median run time. A search's generation is taken to end at its "
                 "share of the run's time; the hybrid has its plan's track once its plan is "
                 "done, and the NLP's track at its end."))
    doc.add(Table(["algorithm", *[f"{t:.2f} s" for t in times]],
                  [[a, *[f"{v:,.2f}" if np.isfinite(v) else "inf" for v in vals]]
                   for a, vals in medians.items()]))
    doc.add(Figure("anytime", figures.anytime(
        {a: [(r["times"], r["history"]) for r in records if r["algorithm"] == a]
         for a in summary}, "best MyCost so far"),
        "Best MyCost so far against wall time, every run (thin) and the median (thick)."))
    doc.add(Figure("best_cost", figures.boxplot(
        {a: [r["best_cost"] for r in records if r["algorithm"] == a] for a in summary},
        "best MyCost"), "Best MyCost per run."))
    return doc, summary, tests
