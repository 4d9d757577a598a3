"""`compare`: the paper's Table 2 and Fig. 4 measured anew on our model.

N seeded runs per algorithm at the same settings and evaluation budget; the table the paper
prints (mean best J, convergence generation) with spread, feasibility, evaluations and seconds;
the paper's relative improvements computed the paper's way; rank-sum tests for each pair.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

from ..interop.loading import load_scenario
from ..io import check_output_dir, write_json, write_text
from ..model.scenario import Scenario
from ..registry import ALGORITHMS
from ..report.document import Document, Figure, Heading, Para, Table
from ..report.progress import Progress
from ..search import SearchSettings, parse_algorithms, run_search, settings_for
from .spso import compare as spso_compare
from .stats import p_text as _p, pairwise_tests, summarise

#: The paper's Table 2: convergence accuracy (mean best J) and convergence rate (generation).
PAPER_TABLE2 = {"gpso": (3.2322e6, 78.314979), "pso": (3.9647e6, 138.401417),
                "ga": (3.6383e6, 176.791815)}
LABELS = {name: a.label for name, a in ALGORITHMS.items()}


def one_run(scenario: Scenario, algorithm: str, seed: int, settings: SearchSettings) -> dict:
    r = run_search(scenario, algorithm, seed, settings)
    return {"algorithm": algorithm, "seed": seed, "best_cost": r.cost, "feasible": r.feasible,
            "best_fitness": r.fitness, "convergence_generation": r.convergence_generation,
            "generations": r.generations, "evaluations": r.evaluations, "seconds": r.seconds,
            "nodes": r.nodes.tolist(), "history": r.history.tolist()}


def _run_star(args: tuple) -> dict:
    return one_run(*args)


def run_runs(scenario: Scenario, algorithms: list[str], runs: int, first_seed: int,
             settings: SearchSettings, jobs: int = 1, progress: bool | None = False) -> list[dict]:
    """Every (algorithm, seed) run, in that order; progress on stderr when asked (None: on a
    terminal as a bar, plain lines otherwise)."""
    tasks = [(scenario, a, first_seed + k, settings) for a in algorithms for k in range(runs)]
    out: list[dict | None] = [None] * len(tasks)
    with Progress(len(tasks), progress, "compare", "run") if progress is not False else _Quiet() as bar:
        if jobs <= 1:
            for i, t in enumerate(tasks):
                out[i] = _run_star(t)
                bar.update({"done": i + 1})
        else:
            with ProcessPoolExecutor(jobs) as pool:
                futures = {pool.submit(_run_star, t): i for i, t in enumerate(tasks)}
                for done, f in enumerate(as_completed(futures), start=1):
                    out[futures[f]] = f.result()
                    bar.update({"done": done})
    return out  # type: ignore[return-value]


class _Quiet:
    def __enter__(self):
        return self

    def update(self, counts: dict) -> None:
        pass

    def __exit__(self, *exc) -> None:
        pass


def relative_improvements(summary: dict[str, dict]) -> list[dict]:
    """The paper's way: (other - gpso) / other, for accuracy (mean J) and rate (generation)."""
    out = []
    if "gpso" not in summary:
        return out
    g = summary["gpso"]
    for other in ("ga", "pso"):
        if other in summary:
            o = summary[other]
            ours = ((o["mean"] - g["mean"]) / o["mean"],
                    (o["convergence_generation"] - g["convergence_generation"]) / o["convergence_generation"])
            pa, pr = PAPER_TABLE2["gpso"]
            qa, qr = PAPER_TABLE2[other]
            out.append({"versus": other, "accuracy": ours[0], "rate": ours[1],
                        "paper_accuracy": (qa - pa) / qa, "paper_rate": (qr - pr) / qr})
    return out


def build_document(scenario: Scenario, records: list[dict], settings: SearchSettings):
    from ..report import figures

    summary = summarise(records)
    tests = pairwise_tests(records)
    runs = max(s["runs"] for s in summary.values())
    doc = Document(f"Gradient PSO vs PSO vs GA on {scenario.name}: {runs} runs each")
    doc.add(Para(_verdict(summary, tests)))
    doc.add(Heading("Table 2, measured anew"))
    rows = []
    for alg, s in summary.items():
        paper = PAPER_TABLE2.get(alg)
        rows.append([LABELS.get(alg, alg), f"{s['mean']:,.1f}", f"{s['std']:,.1f}", f"{s['best']:,.1f}",
                     f"{s['worst']:,.1f}", f"{s['feasible']:.0%}", f"{s['convergence_generation']:.1f}",
                     f"{s['generations']:.0f}", f"{s['evaluations']:,.0f}", f"{s['seconds']:.3f}",
                     f"{paper[0]:.4e}" if paper else "–", f"{paper[1]:.2f}" if paper else "–"])
    doc.add(Table(["algorithm", "mean best J", "std", "best", "worst", "feasible",
                   "convergence generation", "generations", "evaluations", "seconds",
                   "paper: accuracy", "paper: rate"], rows))
    doc.add(Para("Convergence generation: the first generation whose best is within 0.1% of "
                 "the run's final best (our reading of the paper's 'convergence rate'). Every "
                 "algorithm has the same evaluation budget; Gradient PSO's line-search "
                 "evaluations count, so it runs fewer generations. The paper's numbers come "
                 "from its own (unpublished) K, weights and constraints, so its J is on another "
                 "scale (3.2e6 there, 1.05e5 here): compare the ratios between algorithms "
                 "(the relative improvements below), not the values."))
    rel = relative_improvements(summary)
    if rel:
        doc.add(Heading("Relative improvement of Gradient PSO, the paper's way"))
        doc.add(Table(["versus", "accuracy (ours)", "accuracy (paper)", "rate (ours)", "rate (paper)"],
                      [[LABELS[r["versus"]], f"{r['accuracy']:+.2%}", f"{r['paper_accuracy']:+.2%}",
                        f"{r['rate']:+.2%}", f"{r['paper_rate']:+.2%}"] for r in rel]))
    doc.add(Heading("Rank-sum tests (Mann-Whitney U, two-sided; significant: p < 0.05)"))
    doc.add(Table(["pair", "p (best J)", "p (convergence generation)"],
                  [[f"{LABELS.get(t['a'], t['a'])} – {LABELS.get(t['b'], t['b'])}",
                    _p(t["best_cost_p"]), _p(t["convergence_generation_p"])] for t in tests]))
    histories = {}
    for r in records:
        histories.setdefault(r["algorithm"], []).append(np.array(r["history"]))
    doc.add(Figure("fig4", figures.convergence_bands(histories),
                   "Fig. 4 anew: median best fitness so far per generation with its inter-quartile "
                   "band, as the excess over the best final value of all runs (floored at 1e-6)."))
    doc.add(Figure("best_cost", figures.boxplot(
        {a: [r["best_cost"] for r in records if r["algorithm"] == a] for a in summary}, "best J"),
        "Best J per run."))
    doc.add(Heading("Settings"))
    doc.add(Table(["setting", "value"], [[k, str(v)] for k, v in settings.__dict__.items()]))
    return doc, summary, tests, rel


def _run_spso_compare(scenario: Scenario, args) -> int:
    algorithms = spso_compare.parse(args.algorithms)
    spso_compare.model_of(scenario)  # a scenario that is not the benchmark's: refused first
    check_output_dir(args.out)
    records = spso_compare.run(scenario, algorithms, args.runs, args.seed)
    doc, summary, tests = spso_compare.document(scenario, records)
    out = Path(args.out)
    for fig in doc.figures():
        write_text(out / f"{fig.name}.svg", fig.svg)
    write_text(out / "compare.md", doc.markdown())
    write_text(out / "compare.html", doc.html())
    write_json(out / "compare.json", {"scenario": scenario.name, "objective": "spso",
                                      "runs": args.runs, "summary": summary, "tests": tests,
                                      "records": records})
    for alg, s in summary.items():
        print(f"{alg:>6}: mean MyCost {s['mean']:,.2f} ± {s['std']:,.2f}  best {s['best']:,.2f}  "
              f"{s['seconds']:.2f} s/run")
    print(f"wrote {out / 'compare.html'}, compare.md, compare.json")
    return 0


def _verdict(summary: dict, tests: list[dict]) -> str:
    if "gpso" not in summary:
        return "Gradient PSO was not among the algorithms run."
    g = summary["gpso"]
    parts = []
    for other in ("pso", "ga"):
        if other not in summary:
            continue
        o = summary[other]
        t = next((t for t in tests if {t["a"], t["b"]} == {"gpso", other}), None)
        p = t["best_cost_p"] if t else None
        pr = t["convergence_generation_p"] if t else None
        acc = ("better" if g["mean"] < o["mean"] else "worse") + (
            f" (p = {_p(p).replace(' (', ', ').rstrip(')')})" if p is not None else "")
        rate = ("earlier" if g["convergence_generation"] < o["convergence_generation"] else "later") + (
            f" (p = {_p(pr).replace(' (', ', ').rstrip(')')})" if pr is not None else "")
        parts.append(f"against {LABELS[other]}: mean best J {acc}, converges {rate}")
    return "**The paper's claim here** — Gradient PSO " + "; ".join(parts) + "."


def run_compare(args) -> int:
    scenario = load_scenario(args.scenario)
    if getattr(args, "objective", "j") == "spso":
        return _run_spso_compare(scenario, args)
    algorithms = parse_algorithms(args.algorithms)
    check_output_dir(args.out)
    overrides = {"update": args.update} if args.update else {}
    settings = settings_for(scenario, **overrides)
    records = run_runs(scenario, algorithms, args.runs, args.seed, settings, args.jobs,
                       progress=None)
    doc, summary, tests, rel = build_document(scenario, records, settings)
    out = Path(args.out)
    for fig in doc.figures():
        write_text(out / f"{fig.name}.svg", fig.svg)
    write_text(out / "compare.md", doc.markdown())
    write_text(out / "compare.html", doc.html())
    write_json(out / "compare.json", {"scenario": scenario.name, "runs": args.runs,
                                      "settings": settings.__dict__, "summary": summary,
                                      "tests": tests, "relative": rel, "records": records})
    for alg, s in summary.items():
        print(f"{alg:>6}: mean J {s['mean']:,.1f} ± {s['std']:,.1f}  best {s['best']:,.1f}  "
              f"feasible {s['feasible']:.0%}  conv. gen {s['convergence_generation']:.1f}  "
              f"{s['seconds']:.3f} s/run")
    print(f"wrote {out / 'compare.html'}, compare.md, compare.json")
    return 0
