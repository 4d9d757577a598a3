"""Statistics of repeated runs (the `compare` tables and the SPSO benchmark's): per algorithm
mean, spread and convergence; pairwise Mann-Whitney U tests; p-values written one way."""

from __future__ import annotations

import itertools

import numpy as np


def summarise(records: list[dict]) -> dict[str, dict]:
    out = {}
    for alg in dict.fromkeys(r["algorithm"] for r in records):
        rs = [r for r in records if r["algorithm"] == alg]
        j = np.array([r["best_cost"] for r in rs])
        out[alg] = {"runs": len(rs), "mean": float(j.mean()), "std": float(j.std(ddof=1)) if len(j) > 1 else 0.0,
                    "median": float(np.median(j)), "best": float(j.min()), "worst": float(j.max()),
                    "feasible": float(np.mean([r["feasible"] for r in rs])),
                    "convergence_generation": float(np.mean([r["convergence_generation"] for r in rs])),
                    "generations": float(np.mean([r["generations"] for r in rs])),
                    "evaluations": float(np.mean([r["evaluations"] for r in rs])),
                    "seconds": float(np.mean([r["seconds"] for r in rs]))}
    return out


def pairwise_tests(records: list[dict]) -> list[dict]:
    from scipy.stats import mannwhitneyu

    algs = list(dict.fromkeys(r["algorithm"] for r in records))
    out = []
    for a, b in itertools.combinations(algs, 2):
        row = {"a": a, "b": b}
        for key in ("best_cost", "convergence_generation"):
            xa = [r[key] for r in records if r["algorithm"] == a]
            xb = [r[key] for r in records if r["algorithm"] == b]
            if len(xa) > 1 and len(xb) > 1 and len(set(xa) | set(xb)) > 1:
                res = mannwhitneyu(xa, xb, alternative="two-sided")
                row[f"{key}_p"] = float(res.pvalue)
            else:
                row[f"{key}_p"] = None
        out.append(row)
    return out


def p_text(p: float | None) -> str:
    """Every p-value the same way: significant at 5% or marked 'not significant'."""
    if p is None:
        return "–"
    return f"{p:.3g}" + (" (significant)" if p < 0.05 else " (not significant)")
