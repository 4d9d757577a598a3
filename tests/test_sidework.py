"""Figures drawn in SideWork's worker processes are the bytes drawn here; a worker that dies,
or a machine with one core, leaves the work to this process, with the same results."""

import multiprocessing
import os
import sys
from pathlib import Path

import pytest

import hybrid_planner as hp
from hybrid_planner.report import sidework
from hybrid_planner.report import plan_report
from hybrid_planner.report.sidework import SideWork


ROOT = Path(__file__).resolve().parents[1]
#: SideWork forks workers on Linux only (elsewhere every job runs in the caller).
linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="workers: Linux only")


@pytest.fixture(scope="module")
def paper_plan():
    return hp.plan(hp.load_scenario(), seed=1)


@pytest.mark.slow
def test_terrain_figures_drawn_in_workers_are_the_bytes_drawn_here(monkeypatch):
    # The hillshaded map and the elevation profile: a 3-D scenario and stages pickled.
    monkeypatch.setattr(sidework, "cores", lambda: 2)
    result = hp.plan(hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml"), seed=1)
    here = _svgs(plan_report.build(result))
    with SideWork() as side:
        there = _svgs(plan_report.build(result, side.draw))
    assert there == here and {"map", "profile"} <= set(here)


def _svgs(doc) -> dict[str, str]:
    return {f.name: f.svg for f in doc.settle().figures()}


@linux
def test_figures_drawn_in_workers_are_the_bytes_drawn_here(paper_plan, monkeypatch):
    monkeypatch.setattr(sidework, "cores", lambda: 2)  # workers even on a one-core runner
    here = _svgs(plan_report.build(paper_plan))
    with SideWork() as side:
        there = _svgs(plan_report.build(paper_plan, side.draw))
        pids = {side.submit(os.getpid).result() for _ in range(6)}
        # Only the warm-up gives way to the plan (a thread's nice value, on Linux).
        niceness = side.submit(os.nice, 0).result()
    assert there == here and len(here) == 5
    assert os.getpid() not in pids  # drawn elsewhere, not here by a fallback
    assert niceness == os.nice(0)


def _dies_in_a_worker() -> str:
    if multiprocessing.parent_process() is not None:
        os._exit(1)
    return "computed here"


def test_a_dead_worker_leaves_its_job_and_the_later_ones_to_this_process(monkeypatch):
    monkeypatch.setattr(sidework, "cores", lambda: 2)
    with SideWork() as side:
        assert side.submit(_dies_in_a_worker).result() == "computed here"
        assert side.submit(pow, 2, 10).result() == 1024  # the pool is broken: here
        assert side.draw("bars", {"a": [1.0]}, "x").result().startswith("<svg")


def test_one_core_starts_no_process(monkeypatch):
    monkeypatch.setattr(sidework, "cores", lambda: 1)
    with SideWork() as side:
        assert side._pool is None
        assert side.submit(os.getpid).result() == os.getpid()


def test_a_figure_that_fails_in_a_worker_raises_its_own_error(monkeypatch):
    monkeypatch.setattr(sidework, "cores", lambda: 2)
    with SideWork() as side, pytest.raises(AttributeError):
        side.draw("no_such_figure").result()


@linux
def test_workers_end_when_their_parent_is_killed():
    if sidework.cores() < 2:
        pytest.skip("one core: SideWork starts no workers")
    import signal
    import subprocess
    import time

    code = ("import os, signal\n"
            "from hybrid_planner.report.sidework import SideWork\n"
            "side = SideWork()\n"
            "print(*sorted({side.submit(os.getpid).result() for _ in range(8)}), flush=True)\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == -signal.SIGKILL
    workers = [int(p) for p in proc.stdout.split()]
    assert workers
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"  # a zombie has ended
    except FileNotFoundError:
        return False
