"""Batch engine: two workers against one, overhead per run, and a 3,000-run estimate.

    python benchmarks/bench_batch.py [--runs N]
"""

import argparse
import glob
import sys
import tempfile
import time
from pathlib import Path

from _common import machine
from hybrid_planner.studies.batch import Store, execute, make_tasks
from hybrid_planner.interop.loading import load_scenario


def timed(tasks, jobs, scheduler=None):
    with tempfile.TemporaryDirectory() as d:
        store = Store(Path(d) / "runs.sqlite")
        t = time.perf_counter()
        execute(tasks, store, jobs=jobs, scheduler=scheduler, progress=False)
        wall = time.perf_counter() - t
        rows = store.rows()
        store.close()
    return wall, sum(r["seconds"] for r in rows), rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=40)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    paper = load_scenario()
    tasks = make_tasks([paper], ["gpso"], args.runs, 1, {}, 600.0, None)
    w1, s1, _ = timed(tasks, 1)
    w2, s2, _ = timed(tasks, 2)
    print(f"\n## {args.runs} paper runs (whole pipeline)")
    print(f"1 worker (one sidecar process): {w1:.1f} s; 2 workers (two sidecars): {w2:.1f} s; "
          f"speed-up {w1 / w2:.2f}x")
    print(f"overhead per run (store, scheduling), 1 worker: {(w1 - s1) / args.runs * 1e3:.1f} ms = "
          f"{(w1 - s1) / s1:.1%} of run time; 2 workers incl. pool start-up: "
          f"{(2 * w2 - s2) / args.runs * 1e3:.0f} ms = {(2 * w2 - s2) / s2:.1%}")

    suite = [load_scenario(p) for p in sorted(glob.glob("scenarios/generated/*.toml"))]
    study = make_tasks(suite, ["gpso", "pso", "ga"], 1, 1, {}, 600.0, None)
    w, s, rows = timed(study, 2)
    per = w / len(study)
    print(f"\n## Study slice: {len(suite)} scenarios x 3 algorithms x 1 seed = {len(study)} runs, 2 workers")
    print(f"{w:.1f} s wall ({per:.2f} s per run, mean run {s / len(study):.2f} s); "
          f"3,000 runs (x 50 seeds) would take about {per * 3000 / 60:.0f} min; "
          f"failed: {sum(r['status'] != 'ok' for r in rows)}")


if __name__ == "__main__":
    sys.exit(main())
