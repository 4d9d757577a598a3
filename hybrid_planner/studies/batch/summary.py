"""Batch summaries: summary.csv, summary.md and index.html per scenario x algorithm."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Iterable

import numpy as np

from ...io import write_text
from ...report.document import Document, Figure, Heading, Para, Table
from .store import Store
from .tasks import run_folder, scenario_label


def summarise(rows: Iterable[dict]) -> list[dict]:
    """Per scenario (by content hash: two versions of one file never mix) x algorithm."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((scenario_label(r["scenario"], r["scenario_hash"]), r["algorithm"]),
                          []).append(r)
    out = []
    for (scen, alg), rs in sorted(groups.items()):
        ok = [r for r in rs if r["status"] == "ok"]
        coarse = np.array([r["best_cost"] for r in ok], float)
        refined = np.array([r["refined_cost"] for r in ok if r["refined_passed"]], float)
        gaps = np.array([r["gap"] for r in ok if r["gap"] is not None], float)

        def stat(a: np.ndarray, f) -> float | None:
            return float(f(a)) if len(a) else None

        out.append({
            "scenario": scen, "algorithm": alg, "runs": len(rs), "failed": len(rs) - len(ok),
            "coarse_feasible": float(np.mean([bool(r["feasible"]) for r in ok])) if ok else None,
            "refined_passed": float(np.mean([bool(r["refined_passed"]) for r in ok])) if ok else None,
            "coarse_mean": stat(coarse, np.mean), "coarse_median": stat(coarse, np.median),
            "coarse_std": stat(coarse, np.std), "coarse_best": stat(coarse, np.min),
            "refined_mean": stat(refined, np.mean), "refined_median": stat(refined, np.median),
            "refined_std": stat(refined, np.std), "refined_best": stat(refined, np.min),
            "gap_mean": stat(gaps, np.mean), "gap_max": stat(gaps, np.max),
            "seconds_mean": float(np.mean([r["seconds"] for r in rs])),
        })
    return out


def _summary_table(summary: list[dict]):
    """One row per scenario and algorithm; the rows with failed runs marked."""
    def f(x, spec=",.1f"):
        return "–" if x is None else format(x, spec)

    return Table(["scenario", "algorithm", "runs", "failed", "coarse feasible", "refined passed",
                  "coarse J mean", "coarse J median", "coarse J std", "coarse J best",
                  "refined J mean", "refined J median", "refined J std", "refined J best",
                  "gap mean", "gap max", "s/run"],
                 [[s["scenario"], s["algorithm"], str(s["runs"]), str(s["failed"]),
                   f(s["coarse_feasible"], ".0%"), f(s["refined_passed"], ".0%"),
                   f(s["coarse_mean"]), f(s["coarse_median"]), f(s["coarse_std"]),
                   f(s["coarse_best"]), f(s["refined_mean"]), f(s["refined_median"]),
                   f(s["refined_std"]), f(s["refined_best"]), f(s["gap_mean"], ".3%"),
                   f(s["gap_max"], ".3%"), f(s["seconds_mean"], ".2f")] for s in summary],
                 {i for i, s in enumerate(summary) if s["failed"]})


def write_summaries(store: Store, out: Path, reports: bool = False,
                    keys: set[str] | None = None) -> list[dict]:
    """Write summary.csv, summary.md and index.html over the rows with these keys (the runs of
    the command that writes them), or over the whole store when keys is None. Returns the rows."""
    from ...report import figures

    rows = [r for r in store.rows() if keys is None or r["key"] in keys]
    summary = summarise(rows)
    buf = io.StringIO()
    if summary:
        w = csv.DictWriter(buf, fieldnames=list(summary[0]))
        w.writeheader()
        w.writerows(summary)
    write_text(out / "summary.csv", buf.getvalue())

    doc = Document(f"Batch summary: {len(rows)} runs")
    scope = ("every run in the store" if keys is None else
             "the runs of the command that wrote it (scenarios by content hash, its algorithms, "
             "seeds and settings); `--whole-store` summarises every run in the store")
    doc.add(Para(f"Covers {scope}. Scenarios are shown as name (content hash)."))
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        doc.add(Para(f"**{len(failed)} of {len(rows)} runs failed or timed out** (listed under "
                     "Failed runs); `--retry-failed` runs them again.", "bad"))
    wins = _winners(rows)
    if wins:
        named = sum(v[0] not in ("no significant difference", "–") for v in wins.values())
        doc.add(Para(f"**Which algorithm wins where.** An algorithm is named only where its mean "
                     "J is the lowest and a two-sided rank-sum test (Mann-Whitney U) against "
                     f"every other gives p < 0.05: after refinement on {named} of {len(wins)} "
                     "scenarios."))
        doc.add(Table(["scenario", "best refined J", "best coarse J", "seeds"],
                      [[k, *v] for k, v in wins.items()]))
    else:
        doc.add(Para("No finished runs."))
    doc.add(_summary_table(summary))
    if failed:
        doc.add(Heading("Failed runs"))
        doc.add(Table(["scenario", "algorithm", "seed", "status", "error"],
                      [[scenario_label(r["scenario"], r["scenario_hash"]), r["algorithm"],
                        str(r["seed"]), r["status"],
                        (r["error"] or "").splitlines()[0]] for r in failed]))
    ok = [r for r in rows if r["status"] == "ok" and r["lower_bound"]]
    if ok:
        by_alg: dict[str, list[float]] = {}
        for r in ok:
            by_alg.setdefault(r["algorithm"], []).append(r["best_cost"] / r["lower_bound"])
        doc.add(Figure("coarse_ratio", figures.boxplot(by_alg, "coarse J / lower bound"),
                       "Coarse J relative to each scenario's lower bound, per algorithm."))
        success = {a: [float(np.mean([bool(r["feasible"]) for r in ok if r["algorithm"] == a]))]
                   for a in by_alg}
        doc.add(Figure("coarse_feasible", figures.bars(success, "share of runs with g(γ)=0"),
                       "Share of coarse tracks meeting the flight constraints, per algorithm."))
    if reports:
        doc.add(Heading("Per-run reports"))
        doc.add(Table(["run", "report"], [[run_folder(r), f"[report]({run_folder(r)}/report.html)"]
                                          for r in rows if r["status"] == "ok"]))
    for fig in doc.figures():
        write_text(out / f"{fig.name}.svg", fig.svg)
    write_text(out / "summary.md", doc.markdown())
    write_text(out / "index.html", doc.html())
    return rows


def _best(samples: dict[str, list[float]]) -> str:
    """The algorithm with the lowest mean, named only when a two-sided rank-sum test (as
    `compare` uses) against every other gives p < 0.05; else no significant difference."""
    from scipy.stats import mannwhitneyu

    samples = {a: v for a, v in samples.items() if v}
    if not samples:
        return "–"
    best = min(samples, key=lambda a: float(np.mean(samples[a])))
    if len(samples) == 1:
        return best
    for other, values in samples.items():
        if other == best:
            continue
        xa, xb = samples[best], values
        if len(xa) < 2 or len(xb) < 2 or len(set(xa) | set(xb)) < 2 or \
                mannwhitneyu(xa, xb, alternative="two-sided").pvalue >= 0.05:
            return "no significant difference"
    return best


def _winners(rows: list[dict]) -> dict[str, tuple[str, str, str]]:
    """Per scenario: (best refined, best coarse, seeds): an algorithm named only when its J is
    significantly the lowest (rank-sum, p < 0.05), and the seeds of its runs."""
    by: dict[str, dict[str, dict[str, list]]] = {}
    for r in rows:
        if r["status"] != "ok":
            continue
        scen = by.setdefault(scenario_label(r["scenario"], r["scenario_hash"]), {})
        entry = scen.setdefault(r["algorithm"], {"refined": [], "coarse": [], "seeds": []})
        entry["coarse"].append(float(r["best_cost"]))
        if r["refined_passed"]:
            entry["refined"].append(float(r["refined_cost"]))
        entry["seeds"].append(int(r["seed"]))
    out = {}
    for scen, algs in sorted(by.items()):
        seeds = sorted({s for e in algs.values() for s in e["seeds"]})
        shown = ", ".join(map(str, seeds[:8])) + (f" … ({len(seeds)})" if len(seeds) > 8 else "")
        out[scen] = (_best({a: e["refined"] for a, e in algs.items()}),
                     _best({a: e["coarse"] for a, e in algs.items()}), shown)
    return out
