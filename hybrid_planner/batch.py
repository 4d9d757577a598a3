"""Batch studies: scenarios x algorithms x seeds, each run the whole pipeline.

Resumable: every finished run is one row of an SQLite store (WAL) in the output folder, keyed
by (scenario content hash, algorithm, seed, settings hash) and committed as it finishes, so a
crash loses only the runs in flight and the same command again does only what is missing.
Engines: a process pool here (default), or Dask (`--scheduler ADDRESS`, or `local` for a
LocalCluster). Seeds fix every random draw, so every engine gives the same costs.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sqlite3
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np

from .scenario import Scenario

STORE = "runs.sqlite"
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


class _Timeout(Exception):
    pass


def _alarm(signum, frame):  # pragma: no cover - runs in workers
    raise _Timeout()


def run_task(task: Task) -> dict:
    """One whole pipeline run; never raises: failures become a row with their error."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")
    t0 = time.perf_counter()
    row = {"key": task.key, "scenario": task.scenario.name,
           "scenario_hash": task.scenario.content_hash(), "algorithm": task.algorithm,
           "seed": task.seed, "settings_hash": task.settings_hash,
           "settings": json.dumps(task.settings, sort_keys=True)}
    # SIGALRM interrupts only the main thread: pool workers run tasks there; Dask workers run
    # them in threads, where the timeout cannot be enforced and is not.
    use_alarm = (task.timeout > 0 and hasattr(signal, "SIGALRM")
                 and threading.current_thread() is threading.main_thread())
    if use_alarm:
        old = signal.signal(signal.SIGALRM, _alarm)
        signal.setitimer(signal.ITIMER_REAL, task.timeout)
    try:
        from .pipeline import PlanSettings, plan, result_json
        from .search import settings_for

        search = settings_for(task.scenario, **task.settings.get("search", {}))
        result = plan(task.scenario, task.seed,
                      PlanSettings(algorithm=task.algorithm, search=search,
                                   candidates=task.settings.get("candidates")))
        if task.report_dir:
            from .report.plan_report import write_plan_report

            write_plan_report(result, Path(task.report_dir) / _run_folder(row))
        s, coarse, fin = result.search, result.stage("coarse"), result.final
        row.update(
            status="ok", error=None, best_cost=coarse.cost, feasible=coarse.feasible,
            convergence_generation=s.convergence_generation, evaluations=s.evaluations,
            search_seconds=s.seconds, refined_cost=fin.cost, refined_passed=fin.audit.passed,
            refined_status=fin.status.value, lower_bound=result.lower_bound.cost,
            gap=result.gap, record=json.dumps({
                "nodes": coarse.nodes.tolist(), "history": s.history.tolist(),
                "refined_nodes": fin.nodes.tolist(), "refined_audit": fin.audit.summary(),
                "result": result_json(result) if task.report_dir else None}))
    except _Timeout:
        row.update(status="timeout", error=f"exceeded {task.timeout:g} s")
    except Exception as exc:  # a failing run is a row with its error; the others go on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}\n"
                   + "".join(traceback.format_exc(limit=3)))
    finally:
        if use_alarm:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, old)
    row["seconds"] = time.perf_counter() - t0
    return row


def _run_folder(row: dict) -> str:
    return f"{row['scenario']}-{row['algorithm']}-{row['seed']}"


# --- store -----------------------------------------------------------------------------------

COLUMNS = ("key", "scenario", "scenario_hash", "algorithm", "seed", "settings_hash", "settings",
           "status", "error", "best_cost", "feasible", "convergence_generation", "evaluations",
           "search_seconds", "refined_cost", "refined_passed", "refined_status", "lower_bound",
           "gap", "seconds", "record", "finished_at")


class Store:
    """The SQLite result store: one row per finished run."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=30)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        cols = ", ".join(f"{c} {'TEXT PRIMARY KEY' if c == 'key' else ''}" for c in COLUMNS)
        self.db.execute(f"CREATE TABLE IF NOT EXISTS runs ({cols})")
        self.db.commit()

    def done_keys(self, retry_failed: bool = False) -> set[str]:
        q = "SELECT key FROM runs" + (" WHERE status = 'ok'" if retry_failed else "")
        return {k for (k,) in self.db.execute(q)}

    def put(self, row: dict) -> None:
        row = {**row, "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S")}
        values = [row.get(c) for c in COLUMNS]
        values = [int(v) if isinstance(v, (bool, np.bool_)) else v for v in values]
        self.db.execute(f"INSERT OR REPLACE INTO runs ({', '.join(COLUMNS)}) VALUES "
                        f"({', '.join('?' for _ in COLUMNS)})", values)
        self.db.commit()

    def rows(self) -> list[dict]:
        cur = self.db.execute(f"SELECT {', '.join(COLUMNS)} FROM runs ORDER BY scenario, algorithm, seed")
        return [dict(zip(COLUMNS, r)) for r in cur]

    def close(self) -> None:
        self.db.close()


# --- engines ---------------------------------------------------------------------------------


def _process_pool(tasks: list[Task], jobs: int) -> Iterator[dict]:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    for var in THREAD_VARS:  # spawned workers inherit these before numpy loads BLAS
        os.environ.setdefault(var, "1")
    if jobs <= 1:
        for t in tasks:
            yield run_task(t)
        return
    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(run_task, t) for t in tasks]
        for f in as_completed(futures):
            yield f.result()


def _dask(tasks: list[Task], scheduler: str, jobs: int | None) -> Iterator[dict]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise RuntimeError("Dask engine needs: pip install 'hybrid_planner[dask]'") from exc
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=jobs or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               env={v: "1" for v in THREAD_VARS})
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        futures = client.map(run_task, tasks, pure=False)
        for f in as_completed(futures):
            yield f.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def execute(tasks: list[Task], store: Store, jobs: int = 1, scheduler: str | None = None,
            progress: bool | None = None) -> dict:
    """Run the tasks not yet in the store, writing each row as it finishes."""
    counts = {"done": 0, "failed": 0, "feasible": 0, "skipped": 0}
    engine = (_dask(tasks, scheduler, jobs) if scheduler else _process_pool(tasks, jobs)) if tasks else iter(())
    with _Progress(len(tasks), progress) as bar:
        for row in engine:
            store.put(row)
            counts["done"] += 1
            if row["status"] != "ok":
                counts["failed"] += 1
            elif row.get("refined_passed"):
                counts["feasible"] += 1
            bar.update(counts)
    return counts


class _Progress:
    """tqdm bar with live counts on a terminal; plain lines otherwise."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.total = total
        self.tty = sys.stderr.isatty() if enabled is None else enabled
        self.bar = None
        self.t0 = time.perf_counter()
        self.last = 0.0

    def __enter__(self):
        if self.tty and self.total:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="run", dynamic_ncols=True)
        return self

    def update(self, c: dict) -> None:
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=c["failed"], feasible=c["feasible"], refresh=False)
            return
        now = time.perf_counter()
        if c["done"] == self.total or now - self.last >= 5.0:
            self.last = now
            rate = c["done"] / max(now - self.t0, 1e-9)
            eta = (self.total - c["done"]) / rate if rate else float("inf")
            print(f"batch: {c['done']}/{self.total} done, {c['failed']} failed, "
                  f"{c['feasible']} feasible, ETA {eta:.0f} s", file=sys.stderr, flush=True)

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()


# --- summaries -------------------------------------------------------------------------------


def summarise(rows: Iterable[dict]) -> list[dict]:
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["algorithm"]), []).append(r)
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


def write_summaries(store: Store, out: Path, reports: bool = False) -> None:
    import csv
    import io

    from .io import write_text
    from .report import figures
    from .report.document import Document, Figure, Heading, Para, Table

    rows = store.rows()
    summary = summarise(rows)
    buf = io.StringIO()
    if summary:
        w = csv.DictWriter(buf, fieldnames=list(summary[0]))
        w.writeheader()
        w.writerows(summary)
    write_text(out / "summary.csv", buf.getvalue())

    def f(x, spec=",.1f"):
        return "–" if x is None else format(x, spec)

    doc = Document(f"Batch summary: {len(rows)} runs")
    wins = _winners(summary)
    if wins:
        ties = sum(v.startswith("refined tie") for v in wins.values())
        coarse: dict[str, int] = {}
        for v in wins.values():
            name = v.split("coarse ")[1]
            coarse[name] = coarse.get(name, 0) + 1
        doc.add(Para(f"**Which algorithm wins where.** After refinement the algorithms tie (refined "
                     f"mean J within 0.01%) on {ties} of {len(wins)} scenarios; the best coarse mean "
                     f"J (the search alone): " + ", ".join(f"{a} on {n}" for a, n in
                                                           sorted(coarse.items(), key=lambda x: -x[1]))
                     + " scenarios."))
        doc.add(Table(["scenario", "best refined mean J", "best coarse mean J"],
                      [[k, v.split(", ")[0].removeprefix("refined "), v.split("coarse ")[1]]
                       for k, v in wins.items()]))
    else:
        doc.add(Para("No finished runs."))
    doc.add(Table(["scenario", "algorithm", "runs", "failed", "coarse feasible", "refined passed",
                   "coarse J mean", "coarse J median", "coarse J std", "coarse J best",
                   "refined J mean", "refined J median", "refined J std", "refined J best",
                   "gap mean", "gap max", "s/run"],
                  [[s["scenario"], s["algorithm"], str(s["runs"]), str(s["failed"]),
                    f(s["coarse_feasible"], ".0%"), f(s["refined_passed"], ".0%"),
                    f(s["coarse_mean"]), f(s["coarse_median"]), f(s["coarse_std"]),
                    f(s["coarse_best"]), f(s["refined_mean"]), f(s["refined_median"]),
                    f(s["refined_std"]), f(s["refined_best"]), f(s["gap_mean"], ".3%"),
                    f(s["gap_max"], ".3%"), f(s["seconds_mean"], ".2f")] for s in summary],
                  {i for i, s in enumerate(summary) if s["failed"]}))
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        doc.add(Heading("Failed runs"))
        doc.add(Table(["scenario", "algorithm", "seed", "status", "error"],
                      [[r["scenario"], r["algorithm"], str(r["seed"]), r["status"],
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
        doc.add(Table(["run", "report"], [[_run_folder(r), f"[report]({_run_folder(r)}/report.html)"]
                                          for r in rows if r["status"] == "ok"]))
    for fig in doc.figures():
        write_text(out / f"{fig.name}.svg", fig.svg)
    write_text(out / "summary.md", doc.markdown())
    write_text(out / "index.html", doc.html())


def _winners(summary: list[dict]) -> dict[str, str]:
    """Per scenario: who has the best refined mean J (a tie when all are within 0.01%), and
    who has the best coarse mean J (the search alone)."""
    by: dict[str, list[dict]] = {}
    for s in summary:
        if s["refined_mean"] is not None:
            by.setdefault(s["scenario"], []).append(s)
    out = {}
    for scen, rows in by.items():
        ref = min(rows, key=lambda r: r["refined_mean"])
        spread = max(r["refined_mean"] for r in rows) / ref["refined_mean"] - 1
        coarse = min(rows, key=lambda r: r["coarse_mean"] if r["coarse_mean"] is not None else np.inf)
        refined = "tie" if spread < 1e-4 and len(rows) > 1 else ref["algorithm"]
        out[scen] = f"refined {refined}, coarse {coarse['algorithm']}"
    return out


# --- CLI -------------------------------------------------------------------------------------


def make_tasks(scenarios: list[Scenario], algorithms: list[str], runs: int, base_seed: int,
               settings: dict, timeout: float, report_dir: str | None) -> list[Task]:
    return [Task(s, a, derive_seed(base_seed, k), settings, timeout, report_dir)
            for s in scenarios for a in algorithms for k in range(runs)]


def run_batch_cli(args) -> int:
    from .errors import InputError
    from .scenario import ALGORITHM_NAMES, load_scenario

    scenarios = [load_scenario(p) for p in args.scenarios]  # all validated before any run
    algorithms = [a.strip() for a in args.algorithms.split(",") if a.strip()]
    for a in algorithms:
        if a not in ALGORITHM_NAMES:
            raise InputError("--algorithms", a, f"unknown algorithm (known: {', '.join(ALGORITHM_NAMES)})")
    out = Path(args.out)
    tasks = make_tasks(scenarios, algorithms, args.runs, args.seed, {}, args.timeout,
                       str(out) if args.reports else None)
    store = Store(out / STORE)
    try:
        done = store.done_keys()
        todo = [t for t in tasks if t.key not in done]
        print(f"batch: {len(tasks)} runs, {len(tasks) - len(todo)} already in {out / STORE}, "
              f"{len(todo)} to do", file=sys.stderr)
        counts = execute(todo, store, args.jobs or os.cpu_count() or 1, args.scheduler)
        write_summaries(store, out, args.reports)
    finally:
        store.close()
    print(f"batch: {counts['done']} run now ({counts['failed']} failed); "
          f"wrote {out / 'summary.md'}, summary.csv, index.html")
    return 0
