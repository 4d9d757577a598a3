"""Runs batch tasks in a child process that the parent can end, so a timeout never leaves a
half-imported module or a stuck solver behind (SIGALRM inside an import did, and Dask runs
tasks in threads where no alarm reaches).

The parent (`Sidecar`) starts `python -m hybrid_planner.studies.batch.worker`, sends pickled tasks on
its stdin and reads pickled rows from a private copy of its stdout; the child's own stdout and
stderr go to /dev/null, so solver chatter never reaches the terminal. On a timeout the parent
kills the child and the next task starts a fresh one. The same mechanism serves the local pool
(one sidecar per pool thread) and Dask (one per worker thread), so timeouts hold on both.
"""

from __future__ import annotations

import atexit
import os
import pickle
import select
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import hybrid_planner

from .tasks import THREAD_VARS, Task, base_row, run_task

_HEADER = struct.Struct("!Q")


def _send(fh, obj: object) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    fh.write(_HEADER.pack(len(data)) + data)
    fh.flush()


def _recv_blocking(fh) -> object | None:
    head = fh.read(_HEADER.size)
    if len(head) < _HEADER.size:
        return None
    (size,) = _HEADER.unpack(head)
    return pickle.loads(fh.read(size))


class _Expired(Exception):
    pass


def _read_exact(fd: int, size: int, deadline: float | None) -> bytes | None:
    """`size` bytes from fd, or None at end of file; _Expired past the deadline."""
    chunks, got = [], 0
    while got < size:
        wait = None if deadline is None else max(0.0, deadline - time.monotonic())
        ready, _, _ = select.select([fd], [], [], wait)
        if not ready:
            raise _Expired()
        chunk = os.read(fd, size - got)
        if not chunk:
            return None
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


class Sidecar:
    """One child process that runs tasks one at a time and is killed when a task overruns."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None

    def _start(self) -> subprocess.Popen:
        env = dict(os.environ)
        for var in THREAD_VARS:  # one thread per run: the pool's parallelism is the processes
            env.setdefault(var, "1")

        # the package folder's parent is what puts it on the child's path
        package_root = str(Path(hybrid_planner.__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
        return subprocess.Popen([sys.executable, "-m", "hybrid_planner.studies.batch.worker"],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.DEVNULL, env=env, close_fds=True)

    def run(self, task: Task) -> dict:
        if self.proc is None or self.proc.poll() is not None:
            self.proc = self._start()
        t0 = time.perf_counter()
        deadline = time.monotonic() + task.timeout if task.timeout > 0 else None
        try:
            _send(self.proc.stdin, task)
            fd = self.proc.stdout.fileno()
            head = _read_exact(fd, _HEADER.size, deadline)
            body = None if head is None else _read_exact(fd, _HEADER.unpack(head)[0], deadline)
        except _Expired:
            self.kill()
            return {**base_row(task), "status": "timeout", "error": f"exceeded {task.timeout:g} s",
                    "seconds": time.perf_counter() - t0}
        except (BrokenPipeError, OSError):
            body = None
        if body is None:  # the child died: a crash in a solver, or killed from outside
            code = self.proc.wait()
            self.proc = None
            return {**base_row(task), "status": "failed",
                    "error": f"worker process died (exit code {code})",
                    "seconds": time.perf_counter() - t0}
        return pickle.loads(body)

    def kill(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None

    def close(self) -> None:
        if self.proc is not None:
            try:
                self.proc.stdin.close()  # the child ends at end of input
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
            self.kill()


_LOCAL = threading.local()
_ALL: list[Sidecar] = []
_LOCK = threading.Lock()


def run_isolated(task: Task) -> dict:
    """Run a task in this thread's sidecar (created on first use); never raises."""
    sidecar = getattr(_LOCAL, "sidecar", None)
    if sidecar is None:
        sidecar = _LOCAL.sidecar = Sidecar()
        with _LOCK:
            if not _ALL:
                atexit.register(close_all)
            _ALL.append(sidecar)
    try:
        return sidecar.run(task)
    except Exception as exc:  # noqa: BLE001 - a row, never an escape
        sidecar.kill()
        return {**base_row(task), "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                "seconds": 0.0}


def close_all() -> None:
    """End every sidecar this process started."""
    with _LOCK:
        sidecars, _ALL[:] = list(_ALL), []
    for s in sidecars:
        s.close()


def main() -> None:  # pragma: no cover - runs in the child
    proto = os.fdopen(os.dup(1), "wb")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the process
    sys.stderr = sys.stdout
    inp = sys.stdin.buffer
    while True:
        try:
            task = _recv_blocking(inp)
        except (EOFError, pickle.UnpicklingError):
            return
        if task is None:
            return
        _send(proto, run_task(task))


if __name__ == "__main__":  # pragma: no cover
    main()
