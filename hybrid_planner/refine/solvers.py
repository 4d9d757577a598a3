"""Built solver problems (cvxpy subproblems, Ipopt solvers) by shape.

Building one costs 10-70 ms (CasADi derives and compiles its expression graphs, cvxpy
canonicalises); solving a built one again costs only the solve. A Planner owns a cache for
its scenario; calls without one share `SHARED`, bounded so a long batch does not grow it.
"""

from __future__ import annotations

import signal
import threading
import time
from collections import OrderedDict
from contextlib import contextmanager
from typing import Callable, Hashable


class SolverCache:
    """Built problems by shape key, least recently used dropped beyond `maxsize`."""

    def __init__(self, maxsize: int | None = 32) -> None:
        self.maxsize = maxsize
        self._built: OrderedDict[Hashable, object] = OrderedDict()
        self._lock = threading.Lock()  # batch threads share SHARED
        self.builds = 0
        self.hits = 0
        self.build_seconds = 0.0

    def get(self, key: Hashable, build: Callable[[], object]) -> object:
        with self._lock:
            if key in self._built:
                self._built.move_to_end(key)
                self.hits += 1
                return self._built[key]
        t = time.perf_counter()
        made = build()
        with self._lock:
            self.builds += 1
            self.build_seconds += time.perf_counter() - t
            self._built[key] = made
            while self.maxsize is not None and len(self._built) > self.maxsize:
                self._built.popitem(last=False)
        return made

    def __contains__(self, key: Hashable) -> bool:
        return key in self._built

    def __len__(self) -> int:
        return len(self._built)

    def __repr__(self) -> str:
        return (f"SolverCache({len(self)} built, {self.builds} builds in "
                f"{self.build_seconds:.2f} s, {self.hits} reuses)")


#: For plans made without a Planner (the CLI, `hybrid_planner.plan`, batch workers).
SHARED = SolverCache(maxsize=32)


@contextmanager
def interrupts_kept():
    """Around an Ipopt solve: a Ctrl-C during it is raised when the solve returns.

    CasADi catches the KeyboardInterrupt inside the solve and returns
    'NonIpopt_Exception_Thrown', so the plan would go on from a half-solved stage and end
    with exit 0 and a worse track. Here a SIGINT handler notes the signal first (main thread
    only, where Python runs signal handlers; elsewhere the solve runs as it is).
    """
    previous = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or not callable(previous):
        yield  # off the main thread, or Ctrl-C ignored or left to the OS: nothing to keep
        return
    hit = []

    def noted(signum, frame):
        hit.append(signum)
        previous(signum, frame)

    signal.signal(signal.SIGINT, noted)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if hit:  # in place of whatever the solver raised instead (Opti: RuntimeError)
            raise KeyboardInterrupt
