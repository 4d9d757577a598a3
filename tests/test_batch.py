"""Batch: resumable store (real kill -9), failures isolated, engines agree, summaries."""

import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from hybrid_planner.studies.batch import STORE, Store, Task, derive_seed, execute, make_tasks, run_task
from hybrid_planner.interop.loading import load_scenario

from conftest import small_scenario_text, cli


@pytest.fixture()
def small(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(small_scenario_text())
    return p


def _rows(db):
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT key, status, best_cost, refined_cost FROM runs").fetchall()
    finally:
        con.close()


@pytest.mark.slow
def test_resume_after_kill_9(small, tmp_path):
    out = tmp_path / "b"
    cmd = [sys.executable, "-m", "hybrid_planner", "batch", str(small), "--runs", "5", "--jobs", "1",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = out / STORE
    deadline = time.time() + 120
    while time.time() < deadline:
        if db.exists():
            try:
                if len(_rows(db)) >= 3:
                    break
            except sqlite3.OperationalError:
                pass
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    before = {r[0]: r for r in _rows(db)}
    assert 3 <= len(before) < 15, "the kill should land mid-study"
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert f"{len(before)} already in" in again.stderr
    after = _rows(db)
    keys = [r[0] for r in after]
    assert len(keys) == len(set(keys)) == 15  # 3 algorithms x 5 seeds, no duplicate
    for r in after:  # finished runs survived unchanged
        if r[0] in before:
            assert r == before[r[0]]
    assert all(r[1] == "ok" for r in after)
    assert (out / "summary.csv").read_text().count("\n") == 4  # header + 3 algorithms
    assert "gpso" in (out / "summary.md").read_text()


def test_failing_runs_do_not_stop_the_others(small, tmp_path):
    s = load_scenario(small)
    tasks = [Task(s, "gpso", 1, {}, 60.0), Task(s, "no-such-algorithm", 2, {}, 60.0),
             Task(s, "pso", 3, {}, 60.0), Task(s, "ga", 4, {}, 1e-4)]
    store = Store(tmp_path / STORE)
    counts = execute(tasks, store, jobs=2, progress=False)
    rows = {r["seed"]: r for r in store.rows()}
    assert counts["done"] == 4 and counts["failed"] == 2
    assert rows[1]["status"] == "ok" and rows[3]["status"] == "ok"
    assert rows[2]["status"] == "failed" and "no-such-algorithm" in rows[2]["error"]
    assert rows[4]["status"] == "timeout"
    store.close()


def test_seeds_are_derived_and_distinct():
    seeds = [derive_seed(7, k) for k in range(50)]
    assert len(set(seeds)) == 50 and seeds == [derive_seed(7, k) for k in range(50)]
    assert derive_seed(8, 0) != derive_seed(7, 0)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_costs(small, tmp_path):
    pytest.importorskip("dask.distributed")
    s = load_scenario(small)
    tasks = make_tasks([s], ["gpso", "ga"], 2, 5, {}, 120.0, None)
    pool = Store(tmp_path / "pool.sqlite")
    execute(tasks, pool, jobs=2, progress=False)
    dask = Store(tmp_path / "dask.sqlite")
    execute(tasks, dask, jobs=2, scheduler="local", progress=False)
    key = lambda r: (r["key"], r["best_cost"], r["refined_cost"], r["status"])  # noqa: E731
    assert sorted(map(key, pool.rows())) == sorted(map(key, dask.rows()))
    assert all(r["status"] == "ok" for r in dask.rows())


def test_run_task_row_has_compare_fields(small):
    row = run_task(Task(load_scenario(small), "gpso", 3, {}, 60.0))
    assert row["status"] == "ok"
    for k in ("best_cost", "feasible", "convergence_generation", "evaluations", "refined_cost",
              "refined_passed", "refined_status", "lower_bound", "record"):
        assert row[k] is not None, k
    assert row["lower_bound"] <= row["refined_cost"]


@pytest.mark.slow
def test_generate_and_batch_reports(tmp_path):
    gen = cli("generate", "--count", "2", "--seed", "9", "--out", str(tmp_path / "g"))
    assert gen.returncode == 0, gen.stderr
    files = sorted((tmp_path / "g").glob("*.toml"))
    assert len(files) == 2
    for f in files:
        s = load_scenario(f)  # valid, and the generator certified a flyable track
        assert 6 <= len(s.threats) <= 14
    out = tmp_path / "b"
    b = cli("batch", str(files[0]), "--runs", "1", "--algorithms", "gpso", "--jobs", "1",
            "--reports", "--out", str(out))
    assert b.returncode == 0, b.stderr
    index = (out / "index.html").read_text()
    run_dirs = [d for d in out.iterdir() if d.is_dir()]
    assert len(run_dirs) == 1 and (run_dirs[0] / "report.html").exists()
    assert f'<a href="{run_dirs[0].name}/report.html">' in index


@pytest.mark.slow
def test_batch_cli_on_a_dask_scheduler_address(small, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        out = tmp_path / "d"
        proc = cli("batch", str(small), "--runs", "2", "--algorithms", "gpso,ga", "--scheduler",
                   cluster.scheduler_address, "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    rows = _rows(out / STORE)
    assert len(rows) == 4 and all(r[1] == "ok" for r in rows)
    # Same seeds on the process pool give the same costs.
    out2 = tmp_path / "p"
    subprocess.run([sys.executable, "-m", "hybrid_planner", "batch", str(small), "--runs", "2",
                    "--algorithms", "gpso,ga", "--jobs", "2", "--out", str(out2)], check=True,
                   capture_output=True)
    assert sorted(rows) == sorted(_rows(out2 / STORE))


@pytest.mark.slow
def test_timeouts_end_the_worker_and_never_poison_the_next_run(small):
    # Timeouts that land anywhere: in the first imports, in the search, in a solver. Each must
    # be a timeout row, and the run after it (same sidecar) must succeed.
    from hybrid_planner.studies.batch.worker import Sidecar

    s = load_scenario(small)
    car = Sidecar()
    try:
        for k, limit in enumerate((0.05, 0.3, 0.8, 1.5)):
            row = car.run(Task(s, "gpso", k, {}, limit))
            assert row["status"] in ("timeout", "ok"), row
            assert car.run(Task(s, "pso", 100 + k, {}, 120.0))["status"] == "ok"
        assert car.run(Task(s, "gpso", 7, {}, 1e-3))["status"] == "timeout"
    finally:
        car.close()

