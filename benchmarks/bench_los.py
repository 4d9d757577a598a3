"""Radar line of sight (issue 28): the exact masking ceiling against brute-force sampling of
the sight line (the reference the tests use: every 5 m, and geometrically finer towards the
antenna); the proof of the committed Jacksboro track against its three threats made
line-of-sight radars (antenna 15 m); the ceiling raster of one 10 km radar over a 1,000 x 1,000
grid; and the Jacksboro plan with its two radars line-of-sight against the same plan with
discs (medians of PLAN_RUNS, alternating, warm solvers), all in one process.
Usage: python benchmarks/bench_los.py [--no-plans]
"""

from __future__ import annotations

import dataclasses
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import hybrid_planner as hp
from hybrid_planner.earth.terrain import Terrain, terrain_of
from hybrid_planner.earth.terrain.los import (DEFAULT_K, EARTH_RADIUS_KM, LosRadar, ceiling,
                                        ceiling_raster, sight, slope_bound)

ROOT = Path(__file__).resolve().parents[1]


def brute_ceiling(surface, radar, p, step_m=5.0):
    a = np.asarray(radar.center)
    d = float(np.hypot(*(p - a)))
    t = np.unique(np.concatenate([np.linspace(0, 1, max(int(d * 1000 / step_m), 8) + 1)[1:-1],
                                  np.geomspace(1e-6, 0.2, 20000)]))
    n = surface.height(a + t[:, None] * (p - a)) + 1000 * t * (1 - t) * d * d / (
        2 * DEFAULT_K * EARTH_RADIUS_KM) - radar.antenna_z
    return radar.antenna_z + float((n / t).max())


def main() -> None:
    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    surface = terrain_of(sc)
    rng = np.random.default_rng(0)
    pts = rng.uniform(-12, 12, (200, 2))
    c = (-3.0, 4.0)
    radar = LosRadar("Radar 1", c, float(surface.height(np.array([c]))[0]) + 15.0, 12.0)
    t0 = time.perf_counter()
    exact = ceiling(surface, radar, pts)
    t_exact = (time.perf_counter() - t0) / len(pts)
    t0 = time.perf_counter()
    brute = np.array([brute_ceiling(surface, radar, p) for p in pts[:50]])
    t_brute = (time.perf_counter() - t0) / 50
    diff = exact[:50] - brute
    print(f"ceiling: exact {t_exact * 1e6:.0f} us a point, brute force {t_brute * 1e6:.0f} us "
          f"({t_brute / t_exact:.1f}x); the brute force is lower by up to {diff.max():.3f} m "
          f"(it misses peaks between its samples), higher by at most {max(-diff.min(), 0):.4f} m")
    nodes = np.array(json.loads((ROOT / "reports" / "jacksboro" / "result.json").read_text())
                     ["stages"][-1]["nodes"])
    radars = [LosRadar(t.name, t.center, float(surface.height(np.array([t.center]))[0]) + 15.0,
                       t.radius * 2) for t in sc.threats]  # twice the disc: segments in range
    for label, slope in (("the whole map's slope", slope_bound(surface)),
                         ("the slope over each sight-line triangle (default)", None)):
        t0 = time.perf_counter()
        seen, evals, inside = 0.0, 0, 0
        for r in radars:
            for p, q in zip(nodes[:-1], nodes[1:]):
                s = sight(surface, r, p, q, slope=slope)
                seen += s.seen_km
                evals += s.evaluations
                inside += s.evaluations > 0
        dt = time.perf_counter() - t0
        print(f"proof with {label}: {len(nodes) - 1} segments x {len(radars)} radars ({inside} "
              f"pairs within range, {evals} ceilings) in {dt:.3f} s; seen {seen * 1000:.0f} m")
    raster_timing()
    if "--no-plans" not in sys.argv:
        plans_los_against_discs()
        replans_los_against_discs()


def raster_timing() -> None:
    """One radar of 10 km range over a 1,000 x 1,000 grid of 20 m cells (rough synthetic
    terrain: sums of random ridges), rays at the grid's cell; then over Jacksboro's DEM."""
    rng = np.random.default_rng(0)
    x = np.linspace(0, 20, 1000)
    gx, gy = np.meshgrid(x, x)
    h = sum(rng.uniform(20, 80) * np.sin(rng.uniform(0.2, 2) * gx + rng.uniform(0, 6))
            * np.cos(rng.uniform(0.2, 2) * gy + rng.uniform(0, 6)) for _ in range(12)) + 500
    grid = Terrain(0.0, 0.0, x[1] - x[0], x[1] - x[0], h)
    _time_raster("ceiling raster", grid, (10.0, 10.0))
    # The product's path: the rays over the DEM's own surface (Jacksboro's 3" grid, read in
    # its pixel space through the local -> pixel map), not a local copy.
    from hybrid_planner.earth.terrain import terrain_of

    dem = terrain_of(hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml"))
    _time_raster(f"ceiling raster over Jacksboro's own DEM surface ({type(dem).__name__})", dem,
                 (0.0, 0.0))


def _time_raster(label: str, surface, centre) -> None:
    radar = LosRadar("r", centre, float(surface.height(np.array([centre]))[0]) + 15, 10.0)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        raster = ceiling_raster(surface, [radar])
        times.append(time.perf_counter() - t0)
    print(f"{label}: {raster.values.shape[0]} x {raster.values.shape[1]} nodes, one radar of "
          f"10 km: median {statistics.median(times):.3f} s (of 5)")


#: Plans of each kind timed, alternating: the ratio of medians of 3 moved by 0.2 between two
#: runs on a 2-core machine shared with nothing else; of 9, by 0.05.
PLAN_RUNS = 9


def plans_los_against_discs() -> None:
    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    los = dataclasses.replace(sc, threats=tuple(
        dataclasses.replace(t, antenna_agl=15.0) if t.kind == "radar" else t for t in sc.threats))
    hp.plan(sc, seed=1)  # solver builds out of the timing
    hp.plan(los, seed=1)
    times = {"discs": [], "line of sight": []}
    results = {}
    for _ in range(PLAN_RUNS):
        for name, s in (("discs", sc), ("line of sight", los)):
            t0 = time.perf_counter()
            results[name] = hp.plan(s, seed=1)
            times[name].append(time.perf_counter() - t0)
    for name, res in results.items():
        seen = sum(c.value for c in res.final.audit.checks if c.constraint == "line_of_sight"
                   and c.item.startswith("track"))
        print(f"Jacksboro, radars as {name}: median {statistics.median(times[name]):.2f} s, "
              f"{res.final.audit.track_length:.2f} km, J {res.final.cost:.2f}, audit "
              f"{'passed' if res.final.audit.passed else 'FAILED'}, seen {seen:.3f} km")
    ratio = statistics.median(times["line of sight"]) / statistics.median(times["discs"])
    print(f"line of sight / discs: {ratio:.2f}x (target <= 2x)")


def replans_los_against_discs() -> None:
    """Jacksboro's committed plan re-planned from node 8 round a 3 km pop-up radar beside node
    14, as a disc and as line of sight (10 m antenna), medians of 3, one Planner."""
    from hybrid_planner.planning.planner import Planner

    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    nodes = np.array(json.loads((ROOT / "reports" / "jacksboro" / "result.json").read_text())
                     ["stages"][-1]["nodes"])
    p = nodes[14, :2]
    disc = {"name": "Pop-up", "kind": "radar", "center": [float(p[0]) + 0.5, float(p[1])],
            "radius": 3.0, "strength": 10.0}
    planner = Planner(sc)
    times = {"disc": [], "line of sight": []}
    for _ in range(3):
        for name, popup in (("disc", disc), ("line of sight", {**disc, "antenna_agl": 10.0})):
            t0 = time.perf_counter()
            res = planner.replan_track(sc, nodes, 8, [popup])
            times[name].append(time.perf_counter() - t0)
            ok = res.final.audit.passed
    # The other reading of issue 28's target 7, "within 3x the 2-D re-plan's time": the
    # paper's committed plan re-planned from node 8 round a 30 km pop-up disc on the track
    # ahead (bench_replan.py's kind of event), one Planner, the same rounds.
    paper = hp.load_scenario(ROOT / "hybrid_planner" / "data" / "paper.toml")
    flat = np.array(json.loads((ROOT / "reports" / "paper" / "result.json").read_text())
                    ["stages"][-1]["nodes"])
    centre = (flat[12] + flat[13]) / 2
    flat_popup = {"name": "Pop-up", "center": [float(centre[0]), float(centre[1])],
                  "radius": 30.0, "strength": 1e9}
    flat_planner = Planner(paper)
    times["2-D paper"] = []
    for _ in range(3):
        t0 = time.perf_counter()
        flat_res = flat_planner.replan_track(paper, flat, 8, [flat_popup])
        times["2-D paper"].append(time.perf_counter() - t0)
    for name, ts in times.items():
        print(f"re-plan round a pop-up {name}: median {statistics.median(ts):.2f} s")
    los = statistics.median(times['line of sight'])
    print(f"pop-up line of sight / disc: {los / statistics.median(times['disc']):.2f}x "
          f"(last audit {'passed' if ok else 'FAILED'})")
    print(f"pop-up line of sight over Jacksboro / the 2-D paper re-plan: "
          f"{los / statistics.median(times['2-D paper']):.2f}x (target <= 3x; the 2-D audit "
          f"{'passed' if flat_res.final.audit.passed else 'FAILED'})")


if __name__ == "__main__":
    main()
