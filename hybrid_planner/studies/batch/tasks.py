"""One batch run: the task, its derived seed, and the worker function that never raises."""

from __future__ import annotations

import hashlib
import json
import os
import re
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...model.scenario import Scenario
from ...planning.pipeline import PlanSettings, plan, result_json
from ...report.plan_report import write_plan_report
from ...search import settings_for

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


@dataclass(frozen=True)
class Task:
    scenario: Scenario
    algorithm: str
    seed: int
    settings: dict
    """Plain settings (search overrides, candidates): part of the key."""
    timeout: float
    report_dir: str | None = None

    @property
    def settings_hash(self) -> str:
        return hashlib.sha256(json.dumps(self.settings, sort_keys=True).encode()).hexdigest()[:12]

    @property
    def key(self) -> str:
        return f"{self.scenario.content_hash()}:{self.algorithm}:{self.seed}:{self.settings_hash}"


def derive_seed(base: int, index: int) -> int:
    """Independent, reproducible seed for run `index` of a study with base seed `base`."""
    return int(np.random.SeedSequence([base, index]).generate_state(1)[0])


def base_row(task: Task) -> dict:
    """The identifying fields of a task's row."""
    return {"key": task.key, "scenario": task.scenario.name,
            "scenario_hash": task.scenario.content_hash(), "algorithm": task.algorithm,
            "seed": task.seed, "settings_hash": task.settings_hash,
            "settings": json.dumps(task.settings, sort_keys=True)}


def run_task(task: Task) -> dict:
    """One whole pipeline run, in this process; never raises: failures become a row with their
    error. (Timeouts are enforced around it by ending the process it runs in: worker.py.)"""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")
    t0 = time.perf_counter()
    row = base_row(task)
    try:
        row.update(_plan_row(task, row))
    except Exception as exc:  # a failing run is a row with its error; the others go on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}\n"
                   + "".join(traceback.format_exc(limit=3)))
    row["seconds"] = time.perf_counter() - t0
    return row


def _plan_row(task: Task, row: dict) -> dict:
    """The pipeline itself and the fields of a finished row."""
    search = settings_for(task.scenario, **task.settings.get("search", {}))
    result = plan(task.scenario, task.seed,
                  PlanSettings(algorithm=task.algorithm, search=search,
                               candidates=task.settings.get("candidates")))
    if task.report_dir:
        root = Path(task.report_dir).resolve()
        folder = (root / run_folder(row)).resolve()
        if folder.parent != root:  # run_folder is safe by construction; this keeps it so
            raise ValueError(f"report folder {folder} escapes {root}")
        write_plan_report(result, folder)
    s, coarse, fin = result.search, result.stage("coarse"), result.final
    return dict(
        status="ok", error=None, best_cost=coarse.cost, feasible=coarse.feasible,
        convergence_generation=s.convergence_generation, evaluations=s.evaluations,
        search_seconds=s.seconds, refined_cost=fin.cost, refined_passed=fin.audit.passed,
        refined_status=fin.status.value, lower_bound=result.lower_bound.cost,
        gap=result.gap, record=json.dumps({
            "nodes": coarse.nodes.tolist(), "history": s.history.tolist(),
            "refined_nodes": fin.nodes.tolist(), "refined_audit": fin.audit.summary(),
            "result": result_json(result) if task.report_dir else None}))


def run_folder(row: dict) -> str:
    """A run's report folder inside the batch folder: the scenario name made safe (a name is
    never a path: no separators, no dots in front, nothing but letters, digits, - and _), the
    content hash that tells apart two scenarios of the same name, algorithm and seed."""
    return f"{safe_name(row['scenario'])}-{row['scenario_hash'][:8]}-{safe_name(row['algorithm'])}-{row['seed']}"


def safe_name(text: str, limit: int = 40) -> str:
    slug = re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_")[:limit]
    return slug or "scenario"


def scenario_label(name: str, content_hash: str) -> str:
    """How summaries show a scenario: its name and a short content hash."""
    return f"{name} ({content_hash[:8]})"


def make_tasks(scenarios: list[Scenario], algorithms: list[str], runs: int, base_seed: int,
               settings: dict, timeout: float, report_dir: str | None) -> list[Task]:
    return [Task(s, a, derive_seed(base_seed, k), settings, timeout, report_dir)
            for s in scenarios for a in algorithms for k in range(runs)]
