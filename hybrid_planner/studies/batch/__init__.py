"""Batch studies: scenarios x algorithms x seeds, each run the whole pipeline.

Resumable: every finished run is one row of an SQLite store (WAL) in the output folder, keyed
by (scenario content hash, algorithm, seed, settings hash) and committed as it finishes, so a
crash loses only the runs in flight and the same command again does only what is missing.
Engines: a process pool here (default), or Dask (`--scheduler ADDRESS`, or `local` for a
LocalCluster). Seeds fix every random draw, so every engine gives the same costs.
"""

from __future__ import annotations

import math
import os
import shlex
import sys
from pathlib import Path

from ...errors import InputError
from ...interop.loading import load_scenario
from ...io import check_output_dir
from ...search import parse_algorithms
from .engines import execute, open_engine
from .store import STORE, Store, check_store
from .summary import summarise, write_summaries
from .tasks import Task, derive_seed, make_tasks, run_folder, run_task

__all__ = ["STORE", "Store", "Task", "check_store", "derive_seed", "execute", "make_tasks",
           "open_engine", "run_batch_cli", "run_folder", "run_task", "summarise",
           "write_summaries"]


#: Longest --timeout (s): beyond it the clocks that enforce it overflow (30 days).
MAX_TIMEOUT_S = 30 * 24 * 3600


def run_batch_cli(args) -> int:
    """Exit 0 when every run of this study is done and ok; 1 when one failed or timed out."""
    # Everything that can be refused is refused before anything is created.
    scenarios = [load_scenario(p) for p in args.scenarios]
    algorithms = parse_algorithms(args.algorithms)
    if not (math.isfinite(args.timeout) and 0 <= args.timeout <= MAX_TIMEOUT_S):
        raise InputError("--timeout", "", f"must be seconds from 0 (none) to {MAX_TIMEOUT_S:,} "
                         f"(30 days), got {args.timeout:g}")
    out = Path(args.out)
    check_output_dir(out)
    check_store(out / STORE)
    tasks = make_tasks(scenarios, algorithms, args.runs, args.seed, {}, args.timeout,
                       str(out) if args.reports else None)
    keys = {t.key for t in tasks}
    engine = open_engine(args.jobs or os.cpu_count() or 1, args.scheduler)
    try:
        store = Store(out / STORE)
        try:
            done = store.done_keys(retry_failed=args.retry_failed)
            todo = [t for t in tasks if t.key not in done]
            print(f"batch: {len(tasks)} runs, {len(tasks) - len(todo)} already in {out / STORE}, "
                  f"{len(todo)} to do", file=sys.stderr)
            try:
                counts = execute(todo, store, engine=engine)
            except KeyboardInterrupt:
                # Every finished run is in the store already: say so, and how to go on.
                kept = len(keys & store.done_keys(retry_failed=False))
                resume = "hybrid-planner " + shlex.join(sys.argv[1:])
                print(f"batch: interrupted; {kept} of {len(tasks)} runs of this study are kept in "
                      f"{out / STORE}; run the same command to resume: {resume}", file=sys.stderr)
                raise
            rows = write_summaries(store, out, args.reports,
                                   None if args.whole_store else keys)
        finally:
            store.close()
    finally:
        engine.close()
    failed = [r for r in rows if r["key"] in keys and r["status"] != "ok"]
    print(f"batch: {counts['done']} run now ({counts['failed']} failed); "
          f"wrote {out / 'summary.md'}, summary.csv, index.html")
    if failed:
        print(f"batch: {len(failed)} of {len(tasks)} runs of this study failed or timed out "
              f"(see summary.md); --retry-failed runs them again", file=sys.stderr)
        return 1
    return 0
