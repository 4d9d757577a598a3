"""Batch studies: scenarios x algorithms x seeds, each run the whole pipeline.

Resumable: every finished run is one row of an SQLite store (WAL) in the output folder, keyed
by (scenario content hash, algorithm, seed, settings hash) and committed as it finishes, so a
crash loses only the runs in flight and the same command again does only what is missing.
Engines: a process pool here (default), or Dask (`--scheduler ADDRESS`, or `local` for a
LocalCluster). Seeds fix every random draw, so every engine gives the same costs.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .engines import execute
from .store import STORE, Store
from .summary import summarise, write_summaries
from .tasks import Task, derive_seed, make_tasks, run_task

__all__ = ["STORE", "Store", "Task", "derive_seed", "execute", "make_tasks", "run_batch_cli",
           "run_task", "summarise", "write_summaries"]


def run_batch_cli(args) -> int:
    from ..errors import InputError
    from ..scenario import ALGORITHM_NAMES, load_scenario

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
