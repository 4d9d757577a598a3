"""Where runs execute: sidecar processes here (one per job), or Dask (a scheduler address or a
LocalCluster); each finished row goes to the store at once, with live progress.

Every run goes through a sidecar process (worker.py) that is killed when the run overruns its
timeout, on the local pool and on Dask workers alike. Engines connect in `open_engine`, before
the store is created, so a dead or malformed scheduler leaves nothing behind.
"""

from __future__ import annotations

import logging
import os
from concurrent.futures import ThreadPoolExecutor, as_completed
from typing import Iterator, Protocol

from ...errors import InputError
from ...report.progress import Progress
from .store import Store
from .tasks import THREAD_VARS, Task
from .worker import close_all, run_isolated

#: How long to wait for a Dask scheduler before giving up, seconds.
CONNECT_TIMEOUT = 5.0


class Engine(Protocol):
    def run(self, tasks: list[Task]) -> Iterator[dict]: ...
    def close(self) -> None: ...


class LocalEngine:
    """`jobs` threads, each driving its own sidecar process."""

    def __init__(self, jobs: int) -> None:
        self.jobs = max(1, jobs)

    def run(self, tasks: list[Task]) -> Iterator[dict]:
        with ThreadPoolExecutor(self.jobs) as pool:
            futures = [pool.submit(run_isolated, t) for t in tasks]
            try:
                for f in as_completed(futures):
                    yield f.result()
            finally:
                for f in futures:
                    f.cancel()
                close_all()  # also ends a sidecar in the middle of a run (interrupt)

    def close(self) -> None:
        close_all()


class DaskEngine:
    def __init__(self, scheduler: str, jobs: int | None) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise InputError("--scheduler", scheduler, "needs Dask: pip install "
                             "'hybrid_planner[dask]'") from None
        self.cluster = None
        if scheduler == "local":
            self.cluster = LocalCluster(n_workers=jobs or os.cpu_count() or 1, threads_per_worker=1,
                                        processes=True, dashboard_address=None,
                                        env={v: "1" for v in THREAD_VARS})
            self.client = Client(self.cluster)
        else:
            self.client = _connect(Client, scheduler)

    def run(self, tasks: list[Task]) -> Iterator[dict]:
        from dask.distributed import as_completed

        futures = self.client.map(run_isolated, tasks, pure=False)
        try:
            for f in as_completed(futures):
                yield f.result()
        finally:
            self.client.cancel(futures)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _connect(client_type, address: str):
    """A Client for a scheduler address, or one clear error within CONNECT_TIMEOUT seconds."""
    if not address.strip() or any(c.isspace() for c in address):
        raise InputError("--scheduler", address, "is not a scheduler address (e.g. tcp://host:8786)")
    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # its own retry chatter would bury the one line we print
    try:
        return client_type(address, timeout=CONNECT_TIMEOUT)
    except Exception as exc:  # noqa: BLE001 - OSError, ValueError, TimeoutError, ... all alike
        reason = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise InputError("--scheduler", address, f"cannot connect: {reason}") from None
    finally:
        quiet.setLevel(level)


def open_engine(jobs: int, scheduler: str | None) -> Engine:
    return DaskEngine(scheduler, jobs) if scheduler is not None else LocalEngine(jobs)


def execute(tasks: list[Task], store: Store, jobs: int = 1, scheduler: str | None = None,
            progress: bool | None = None, engine: Engine | None = None) -> dict:
    """Run the tasks, writing each row as it finishes."""
    counts = {"done": 0, "failed": 0, "feasible": 0, "skipped": 0}
    if not tasks:
        return counts
    own = engine is None
    engine = engine or open_engine(jobs, scheduler)
    try:
        with Progress(len(tasks), progress, "batch", "run") as bar:
            for row in engine.run(tasks):
                store.put(row)
                counts["done"] += 1
                if row["status"] != "ok":
                    counts["failed"] += 1
                elif row.get("refined_passed"):
                    counts["feasible"] += 1
                bar.update({k: counts[k] for k in ("done", "failed", "feasible")})
    finally:
        if own:
            engine.close()
    return counts
