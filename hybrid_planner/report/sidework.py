"""Work done beside the plan, on the machine's other cores: the `plan` command's figures.

A plan runs on one core. The command also spends about 0.4 s importing matplotlib and 0.6 s
drawing six SVGs one after the other, none of which the plan needs. `SideWork` runs them in
worker processes instead: the workers import matplotlib while the plan runs, then draw the
figures side by side. The SVGs are the same bytes either way (the figures fix
their hash salt and drop dates), so only the wall-clock changes. (The certified bound was
tried here too, beside the search: the workers are not up before the search ends, so the
plan only waited longer.)

The workers are forks of this process, made before the plan loads its solvers (one thread,
numpy's, runs then), so they start at once with the scenario and its DEM window already read;
they import matplotlib themselves. (A fork server was tried first: starting its first worker
waits for its imports, and its interpreter's teardown at exit held the command's output pipe
open 0.1 s longer.) Off Linux, with only one core, or when a worker dies, the job runs here,
in the caller's process, when its result is asked for.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

#: The warm-up thread's nice value (its jobs run at the caller's).
WARM_UP_NICE = 10


def cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def draw(name: str, *args, **kwargs) -> str:
    """The SVG text of `report.figures.<name>(*args, **kwargs)`."""
    from . import figures

    return getattr(figures, name)(*args, **kwargs)


def _warm() -> None:
    """Run in each worker before any job: matplotlib's import and a first figure (fonts, text
    layout and the SVG writer load on first use), in a thread of lower priority."""
    # While they warm up, the plan runs: at equal priority the two workers take a third of
    # its core (the plan took 0.3 s longer on Jacksboro). On Linux a thread has its own nice
    # value, so the warm-up gives way and the jobs after it run at normal priority.
    # Ctrl-C is the planning process's to report (one line, exit 130): a worker just ends,
    # without a traceback, and the pool it leaves broken closes at once.
    signal.signal(signal.SIGINT, _end)
    thread = threading.Thread(target=_warm_up)
    thread.start()
    threading.Thread(target=_leave_with, args=(os.getppid(),), daemon=True).start()
    thread.join()


def _end(signum, frame) -> None:
    os._exit(128 + signum)


def _leave_with(parent: int) -> None:
    """End this worker once its parent is gone (killed, say): a pool's worker would otherwise
    wait for jobs for ever, since its own copy of the job pipe keeps the pipe open."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _warm_up() -> None:
    if sys.platform.startswith("linux"):
        os.nice(WARM_UP_NICE)
    draw("convergence", np.array([1.0, 0.5]), None, "warm-up")


class Pending:
    """A job's result to come; `result()` waits for it (or computes it here)."""

    def __init__(self, future: Future | None, fn, args: tuple, kwargs: dict) -> None:
        self._future, self._call = future, (fn, args, kwargs)

    def result(self):
        if self._future is not None:
            try:
                return self._future.result()
            except BrokenProcessPool:  # its worker died: computed here instead
                pass
        fn, args, kwargs = self._call
        return fn(*args, **kwargs)


class SideWork:
    """Worker processes for jobs the caller need not wait for (a context manager).

    Make it before the heavy work: the workers are forks of the process as it is then.

    Parameters
    ----------
    workers : int
        At most this many, and no more than the cores this process may use; none with one.
    """

    def __init__(self, workers: int = 2) -> None:
        self._pool: ProcessPoolExecutor | None = None
        # While they draw the figures the caller only waits: as many workers as cores.
        workers = min(workers, cores())
        # Linux only: there a fork of this process is safe (macOS's system libraries are not
        # fork-safe, and Python starts its processes there by spawning for that reason).
        if workers < 2 or not sys.platform.startswith("linux"):
            return
        try:
            pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"),
                                       initializer=_warm)
            pool.submit(int)  # a forking pool starts all its workers with its first job
        except (OSError, RuntimeError):  # no processes to be had: the work is done here
            return
        self._pool = pool

    def submit(self, fn, *args, **kwargs) -> Pending:
        """Run fn (a module-level function; its arguments are pickled) in a worker."""
        future = None
        if self._pool is not None:
            try:
                future = self._pool.submit(fn, *args, **kwargs)
            except (BrokenProcessPool, RuntimeError):  # a worker died (out of memory, killed)
                future = None
        return Pending(future, fn, args, kwargs)

    def draw(self, name: str, *args, **kwargs) -> Pending:
        """A report figure (`report.figures.<name>`) drawn in a worker."""
        return self.submit(draw, name, *args, **kwargs)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> SideWork:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
