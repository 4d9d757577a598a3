"""Where runs execute: a spawned process pool here, or Dask (a scheduler address or a
LocalCluster); each finished row goes to the store at once, with live progress."""

from __future__ import annotations

import os
import sys
import time
from typing import Iterator

from .store import Store
from .tasks import THREAD_VARS, Task, run_task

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
