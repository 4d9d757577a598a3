"""Built solver problems (Ipopt solvers; the terrain-linearised convex stage's cvxpy
subproblems) by shape.

Building one costs 10-70 ms (CasADi derives and compiles its expression graphs, cvxpy
canonicalises); solving a built one again costs only the solve. (The 2-D convex stage builds
nothing: refine/socp.py lays each subproblem out for Clarabel as it is.) A Planner owns a cache for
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

    def peek(self, key: Hashable) -> object | None:
        """The problem built for `key`, or None: nothing is built."""
        with self._lock:
            if key in self._built:
                self._built.move_to_end(key)
                self.hits += 1
                return self._built[key]
        return None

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


def iteration_budget(nx: int, ng: int):
    """A CasADi iteration callback that stops Ipopt once it has been called more than `limit`
    times in a solve (`limit(None)`: never). It lets one built solver also serve a smaller
    budget (the pipeline's repair budget): `ipopt.max_iter` is fixed when CasADi builds the
    solver, and a solver built again for the smaller budget cost 0.1-0.25 s a shape. Ipopt
    calls it at every iteration, the 0th too, and at a few more in its restoration phase, so
    a budget of k stops after at most k iterations (measured: 38 of 40 where the restoration
    phase ran, k otherwise, at the same iterate as max_iter = k)."""
    import casadi as ca

    class IterationBudget(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self._state = threading.local()  # batch threads may share a built solver
            self.construct("iteration_budget", {})

        def limit(self, iterations: int | None) -> None:
            self._state.limit, self._state.calls = iterations, 0

        def stopped(self) -> bool:
            """Whether it stopped the last solve (not convergence, not a failure)."""
            limit = getattr(self._state, "limit", None)
            return limit is not None and getattr(self._state, "calls", 0) > limit

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name == "f":
                return ca.Sparsity.scalar()
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(nx)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(ng)
            return ca.Sparsity(0, 0)

        def eval(self, arg):
            self._state.calls = getattr(self._state, "calls", 0) + 1
            return [1 if self.stopped() else 0]

    return IterationBudget()


def budget_status(stats: dict, budget) -> str:
    """Ipopt's return status, a stop by the iteration budget named as the cap's own."""
    status = stats.get("return_status", "")
    if status == "User_Requested_Stop" and budget.stopped():
        return "Maximum_Iterations_Exceeded"
    return status
