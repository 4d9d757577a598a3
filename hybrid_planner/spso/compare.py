"""`compare SCENARIO --objective spso`: SPSO, the planner's swarms and the refined hybrid on
the SPSO benchmark's own cost, MyCost, in one table (SPEC §6).

The scenario must be the benchmark's: its DEM is the repository's 1045 x 879 px
ChrismasTerrain.tif (threats, start and end are CreateModel.m's). `spso` is SPSO_MAIN.m;
`gpso`, `pso` and `ga` are the planner's searches on MyCost with x, y, z genes; `hybrid` is
`plan` of the scenario followed by the NLP on MyCost itself (spso/nlp.py), the band held for
every point of every segment. Every `best_cost` is a MyCost.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..errors import InputError

ALGORITHMS = ("spso", "gpso", "pso", "ga", "hybrid")
SHAPE = (879, 1045)


def model_of(scenario):
    from .model import load_model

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
    from ..search import convergence_generation
    from .algorithm import spso
    from .search import search

    t0 = time.perf_counter()
    if algorithm == "spso":
        r = spso(model, np.random.default_rng(seed), particles, iterations)
        cost, history, evaluations, generations = r.cost, r.history, r.evaluations, iterations
    elif algorithm == "hybrid":
        import hybrid_planner as hp

        from ..frame import Origin
        from ..terrain import terrain_of
        from .refine import mycost_profile

        from .frame import track_cost
        from .nlp import judged_scenario, refine_mycost, starts

        res = hp.plan(scenario, seed=seed)
        planned = track_cost(model, mycost_profile(model, scenario, terrain_of(scenario),
                                                   res.final.nodes,
                                                   Origin(*scenario.geo.origin))[0].nodes,
                             Origin(*scenario.geo.origin))
        best = refine_mycost(model, scenario, starts(scenario, res, seed), seed=seed)
        if best is None:
            return {"algorithm": algorithm, "seed": seed, "best_cost": float("inf"),
                    "feasible": False, "convergence_generation": 1, "generations": 0,
                    "evaluations": res.search.evaluations, "seconds": time.perf_counter() - t0,
                    "history": [planned], "audit_passed": False}
        # Judged again here, apart from the search for it: MyCost from the track alone, and
        # the exact audit against the benchmark's discs.
        cost = track_cost(model, best.nodes, Origin(*scenario.geo.origin))
        passed = hp.audit_track(judged_scenario(scenario), best.nodes).passed
        return {"algorithm": algorithm, "seed": seed, "best_cost": cost,
                "feasible": bool(np.isfinite(cost)) and passed, "convergence_generation": 1,
                "generations": res.search.generations, "evaluations": res.search.evaluations,
                "seconds": time.perf_counter() - t0, "history": [planned, cost],
                "audit_passed": passed, "start": best.start,
                "nodes": best.nodes.tolist()}
    else:
        r = search(model, algorithm, seed, particles, iterations)
        cost, history, evaluations, generations = r.cost, r.history, r.evaluations, r.generations
    return {"algorithm": algorithm, "seed": seed, "best_cost": float(cost),
            "feasible": bool(np.isfinite(cost)),
            "convergence_generation": convergence_generation(np.asarray(history)),
            "generations": generations, "evaluations": evaluations,
            "seconds": time.perf_counter() - t0, "history": [float(h) for h in history]}


def run(scenario, algorithms: list[str], runs: int, first_seed: int, particles: int = 500,
        iterations: int = 200) -> list[dict]:
    model = model_of(scenario)
    return [one_run(scenario, model, a, first_seed + k, particles, iterations)
            for a in algorithms for k in range(runs)]


def document(scenario, records: list[dict]):
    from ..stats import p_text as _p, pairwise_tests, summarise
    from ..report import figures
    from ..report.document import Document, Figure, Heading, Para, Table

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
                     "(spso/nlp.py): x, y and z of the free nodes, MyCost's danger band through "
                     "slack variables, turns and changes of its climb angle held at 45° so that "
                     "J4 = 0, each step judged by the exact profile that holds the band for "
                     "every point of every segment (SPSO checks the nodes only); 'finite' "
                     "counts runs whose track also passes the exact audit against MyCost's own "
                     "no-go discs."))
    from .nlp import mycost_lower_bound

    bound = mycost_lower_bound(model_of(scenario), scenario)
    doc.add(Para(f"**Certificate:** no path has a MyCost below {bound:,.2f} (5 × the shortest "
                 "way from start to end round the discs where MyCost is infinite). Above it: "
                 + ", ".join(f"{a} best {s['best'] / bound - 1:.3%}" for a, s in summary.items()
                             if np.isfinite(s["best"])) + "."))
    doc.add(Heading("Rank-sum tests (Mann-Whitney U, two-sided; significant: p < 0.05)"))
    doc.add(Table(["pair", "p (best MyCost)"],
                  [[f"{t['a']} – {t['b']}", _p(t["best_cost_p"])] for t in tests]))
    doc.add(Figure("best_cost", figures.boxplot(
        {a: [r["best_cost"] for r in records if r["algorithm"] == a] for a in summary},
        "best MyCost"), "Best MyCost per run."))
    return doc, summary, tests
