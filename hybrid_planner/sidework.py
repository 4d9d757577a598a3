"""Work done beside the plan, on the machine's other cores: the `plan` command's figures.

A plan runs on one core. The command also spends about 0.4 s importing matplotlib and 0.6 s
drawing six SVGs one after the other, none of which the plan needs. `SideWork` runs them in
worker processes instead: the workers import matplotlib and read the DEM while the plan runs,
then draw the figures side by side. The SVGs are the same bytes either way (the figures fix
their hash salt and drop dates), so only the wall-clock changes. (The certified bound was
tried here too, beside the search: the workers are not up before the search ends, so the
plan only waited longer.)

The workers are forks of a fork server that imported `PRELOAD` once: they never held this
process's threads or solvers. Starting the first one waits for those imports, so a thread
waits for it and jobs submitted meanwhile are handed on when it is up. Where fork servers do
not exist (Windows) or only one core is free, or a worker dies, the job runs here, in the
caller's process, when its result is asked for.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

#: What the fork server imports before it forks a worker: the figures, and the modules of what
#: the jobs' arguments unpickle into (scenarios, stages, audits).
PRELOAD = ["hybrid_planner.report.figures", "hybrid_planner.pipeline"]


def cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def draw(name: str, *args, **kwargs) -> str:
    """The SVG text of `report.figures.<name>(*args, **kwargs)`."""
    from .report import figures

    return getattr(figures, name)(*args, **kwargs)


def _warm(scenario, started) -> None:
    """Run in each worker before any job: a first figure (fonts, text layout and the SVG
    writer load on first use), the scenario's DEM window, then a wait for the other workers."""
    import numpy as np

    draw("convergence", np.array([1.0, 0.5]), None, "warm-up")
    if scenario is not None and scenario.terrain is not None:
        from .terrain import terrain_of

        terrain_of(scenario)
    # A pool starts another worker only for a job that finds none idle: holding each one
    # here until all have started gives as many as were asked for.
    try:
        started.wait(timeout=30)
    except threading.BrokenBarrierError:  # another never came: this one works alone
        pass


class Pending:
    """A job's result to come; `result()` waits for it (or computes it here)."""

    def __init__(self, fn, args: tuple, kwargs: dict) -> None:
        self._call = (fn, args, kwargs)
        self._future: Future | None = None
        self._handed = threading.Event()

    def _hand(self, future: Future | None) -> None:
        self._future = future
        self._handed.set()

    def result(self):
        self._handed.wait()
        if self._future is not None:
            try:
                return self._future.result()
            except BrokenProcessPool:  # its worker died: computed here instead
                pass
        fn, args, kwargs = self._call
        return fn(*args, **kwargs)


class SideWork:
    """Worker processes for jobs the caller need not wait for (a context manager).

    Parameters
    ----------
    scenario : Scenario, optional
        Its DEM window is read by each worker while it starts.
    workers : int
        At most this many, and no more than the cores this process may use; none with one.
    """

    def __init__(self, scenario=None, workers: int = 2) -> None:
        self._pool: ProcessPoolExecutor | None = None
        self._early: list[Pending] = []
        self._lock = threading.Lock()
        # While they draw the figures the caller only waits: as many workers as cores.
        workers = min(workers, cores())
        self._up = workers < 2 or "forkserver" not in multiprocessing.get_all_start_methods()
        self._starting = None
        if not self._up:
            self._starting = threading.Thread(target=self._start, args=(scenario, workers),
                                              daemon=True)
            self._starting.start()

    def _start(self, scenario, workers: int) -> None:
        pool = None
        try:
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(PRELOAD)
            pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_warm,
                                       initargs=(scenario, ctx.Barrier(workers)))
            for _ in range(workers):  # one job each starts them all (see _warm)
                pool.submit(int)
        except (BrokenProcessPool, RuntimeError, OSError):
            if pool is not None:
                pool.shutdown(wait=False, cancel_futures=True)
            pool = None
        with self._lock:
            self._pool, self._up = pool, True
            early, self._early = self._early, []
        for job in early:
            self._hand_on(job)

    def _hand_on(self, job: Pending) -> None:
        future = None
        if self._pool is not None:
            fn, args, kwargs = job._call
            try:
                future = self._pool.submit(fn, *args, **kwargs)
            except (BrokenProcessPool, RuntimeError):  # a worker died (out of memory, killed)
                future = None
        job._hand(future)

    def submit(self, fn, *args, **kwargs) -> Pending:
        """Run fn (a module-level function; its arguments are pickled) in a worker."""
        job = Pending(fn, args, kwargs)
        with self._lock:
            if not self._up:
                self._early.append(job)
                return job
        self._hand_on(job)
        return job

    def draw(self, name: str, *args, **kwargs) -> Pending:
        """A report figure (`report.figures.<name>`) drawn in a worker."""
        return self.submit(draw, name, *args, **kwargs)

    def close(self) -> None:
        if self._starting is not None:
            self._starting.join()
            self._starting = None
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> SideWork:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
