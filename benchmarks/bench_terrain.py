"""Terrain (issue 18): exact band checks, DEM loading, 3-D plans.

    python benchmarks/bench_terrain.py [--seeds N] [--against REV] [--convex-ablation]

1. The exact band check of 30 segments on a 1,000 x 1,000 DEM (median), beside QGC's 30 m
   sampling of the same segments (its peer, which can miss a ridge) in the same process.
2. Loading the window of a 3601 x 3601 SRTM tile (synthetic, written to a temp folder) and of
   the SPSO repository's Christmas Island GeoTIFF (EPSG:28348).
3. `hp.plan` of scenarios/jacksboro.toml (24 segments, 30-150 m band, 12 deg) over N seeds:
   pass rate, median seconds, J and the certified gap; the whole `plan` command (5 runs each,
   interleaved) beside the 2-D paper `plan` command, and with `--against REV` beside REV's
   2-D paper `plan` command too (a git worktree of REV, run in the same command: the issue's
   "today's 2-D plan command" is the one before terrain, 8f5fb15).
4. `--convex-ablation` instead: J, the audit and the seconds of every plan with the 2-D
   convex stage, with it passing its input through, and with the 3-D convex stage (terrain
   linearised) in its place, on jacksboro and on 6 generated terrain scenarios (does a
   convex stage earn its place over terrain, and which?).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import machine, median_time  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def band_check() -> None:
    from hybrid_planner.space.altitude import QGC_SPACING_M
    from hybrid_planner.earth.terrain import Terrain

    rng = np.random.default_rng(0)
    h = np.cumsum(np.cumsum(rng.normal(0, 1, (1000, 1000)), axis=0), axis=1)
    h = 300 + 500 * (h - h.min()) / (h.max() - h.min())
    terrain = Terrain(0.0, 0.0, 0.03, 0.03, h)  # 30 m cells, 30 km square
    nodes = np.column_stack([np.linspace(1, 29, 31), 15 + 10 * np.sin(np.linspace(0, 6, 31)),
                             np.full(31, 900.0)])
    exact = median_time(lambda: terrain.bands(nodes), repeat=15)

    def qgc():
        for p, q in zip(nodes[:-1], nodes[1:]):
            n = int(np.ceil(np.hypot(*(q[:2] - p[:2])) * 1000 / QGC_SPACING_M))
            t = np.linspace(0, 1, n + 1)
            terrain.height(p[:2] + t[:, None] * (q[:2] - p[:2]))

    sampled = median_time(qgc, repeat=15)
    print(f"exact band, 30 segments on 1000x1000: {exact * 1e3:.2f} ms "
          f"(QGC 30 m sampling {sampled * 1e3:.2f} ms, ratio {exact / sampled:.2f})")


def loading() -> None:
    from hybrid_planner.earth.frame import Origin
    from hybrid_planner.earth.terrain.dem import load_terrain

    with tempfile.TemporaryDirectory() as d:
        tile = Path(d) / "N46E007.hgt"
        rng = np.random.default_rng(1)
        (rng.integers(400, 3000, (3601, 3601)).astype(">i2")).tofile(tile)
        origin = Origin(46.5, 7.5, 0.0)
        t = median_time(lambda: load_terrain(tile, [[-10, -10], [10, 10]], origin), repeat=5)
        print(f"SRTM 1\" tile 3601x3601, 20 km window: {t:.3f} s")
    tif = ROOT.parent / "shared" / "terrain" / "ChrismasTerrain.tif"
    if tif.exists():
        origin = Origin(-10.489080, 105.633489, 0.0)
        t = median_time(lambda: load_terrain(tif, [[-2.4, -2.0], [2.4, 2.0]], origin), repeat=5)
        print(f"Christmas Island GeoTIFF (EPSG:28348), 4.8 x 4.0 km: {t:.3f} s")


def plans(seeds: int, against: str | None) -> None:
    import hybrid_planner as hp

    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    hp.plan(sc, seed=0)  # builds the solvers once, as a Planner would
    rows = []
    for seed in range(1, seeds + 1):
        t = time.perf_counter()
        r = hp.plan(sc, seed=seed)
        rows.append((time.perf_counter() - t, r.final.audit.passed, r.final.cost,
                     r.gap if r.gap is not None else float("nan")))
    secs = [r[0] for r in rows]
    passed = sum(r[1] for r in rows)
    gaps = [r[3] for r in rows if r[1]]
    print(f"jacksboro 3-D plan: {passed}/{seeds} pass, "
          f"median {statistics.median(secs):.2f} s, J median "
          f"{statistics.median(r[2] for r in rows):.2f}, best {min(r[2] for r in rows):.2f}, "
          f"gap median {statistics.median(gaps) if gaps else float('nan'):.2%}")

    def command(*args, cwd=ROOT) -> float:
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hybrid_planner", "plan", *args, "--out",
                        tempfile.mkdtemp()], check=False, capture_output=True, cwd=cwd)
        return time.perf_counter() - t

    with tempfile.TemporaryDirectory() as d:
        old = None
        if against:  # `python -m` from the worktree imports its package, not this one
            old = Path(d) / "old"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(old),
                            against], check=True, capture_output=True)
        try:
            flat, three, before = [], [], []
            for _ in range(5):  # interleaved, so that a slow spell of the machine hits all
                flat.append(command())
                three.append(command(str(ROOT / "scenarios" / "jacksboro.toml")))
                if old:
                    before.append(command(cwd=old))
        finally:
            if old:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(old)], check=False, capture_output=True)
    f, t3 = statistics.median(flat), statistics.median(three)
    print(f"plan command (median of 5): 2-D paper {f:.2f} s, 3-D jacksboro {t3:.2f} s "
          f"(ratio {t3 / f:.2f})")
    if before:
        b = statistics.median(before)
        print(f"  {against}'s 2-D paper plan command {b:.2f} s: 3-D jacksboro / it = {t3 / b:.2f}")


def convex_ablation(seeds: int) -> None:
    """J (and seconds) of each plan with the 2-D convex stage, with it passing its input
    through, and with the 3-D convex stage (terrain linearised, refine/convex3d.py) in its
    place."""
    import hybrid_planner as hp
    from hybrid_planner.studies.generate_terrain import write_terrain_suite
    from hybrid_planner.refine import common, convex3d, stages

    real_run = stages.run_stage

    def real(problem, nodes, settings=None):
        return real_run("convex", problem, nodes, settings)

    def with_convex(arm):  # the pipeline runs each stage through stages.run_stage
        def run(name, problem, nodes, settings=None, fixed=()):
            if name == "convex":
                return arm(problem, nodes, settings)
            return real_run(name, problem, nodes, settings, fixed)
        return run

    def passthrough(problem, nodes, settings=None):
        return common.StageResult(np.asarray(nodes, float), hp.Status.SKIPPED, 0, 0.0,
                                  "convex stage off (bench --convex-ablation)")

    def terrain_linearised(problem, nodes, settings=None):
        return convex3d.refine_convex3d(problem, nodes)

    arms = {"2-D convex": real, "none": passthrough, "3-D convex": terrain_linearised}
    with tempfile.TemporaryDirectory() as d:
        write_terrain_suite(d, count=6, seed=5)
        paths = [ROOT / "scenarios" / "jacksboro.toml", *sorted(Path(d).glob("*.toml"))]
        print(f"{'scenario':<16} {'seed':>4} " + " ".join(f"{a:>18}" for a in arms)
              + "   (J, seconds; inf: the plan fails the audit)")
        worse = {a: 0 for a in arms}
        better = {a: 0 for a in arms}
        secs = {a: [] for a in arms}
        for path in paths:
            sc = hp.load_scenario(path)
            hp.plan(sc, seed=0)  # solver builds out of the timings
            for seed in range(1, (seeds if path.name == "jacksboro.toml" else 3) + 1):
                out = {}
                for name, stage in arms.items():
                    stages.run_stage = with_convex(stage)
                    t = time.perf_counter()
                    r = hp.plan(sc, seed=seed)
                    secs[name].append(time.perf_counter() - t)
                    out[name] = r.final.cost if r.final.audit.passed else float("inf")
                stages.run_stage = real_run
                for name in arms:
                    worse[name] += out[name] > out["2-D convex"] * (1 + 1e-6)
                    better[name] += out[name] < out["2-D convex"] * (1 - 1e-6)
                print(f"{path.stem:<16} {seed:>4} " + " ".join(
                    f"{out[a]:>11.4f} {secs[a][-1]:>5.2f}s" for a in arms))
        for name in arms:
            print(f"{name}: worse than the 2-D convex stage on {worse[name]} plans, better on "
                  f"{better[name]}, median {statistics.median(secs[name]):.2f} s a plan")


def main() -> None:
    seeds = int(sys.argv[sys.argv.index("--seeds") + 1]) if "--seeds" in sys.argv else 10
    print(machine())
    band_check()
    loading()
    if "--convex-ablation" in sys.argv:
        convex_ablation(seeds)
        return
    against = sys.argv[sys.argv.index("--against") + 1] if "--against" in sys.argv else None
    plans(seeds, against)


if __name__ == "__main__":
    main()
