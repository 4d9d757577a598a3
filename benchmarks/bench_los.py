"""Radar line of sight (issue 28): the exact masking ceiling against brute-force sampling of
the sight line (the reference the tests use: every 5 m, and geometrically finer towards the
antenna), and the proof of the committed Jacksboro track against its three threats made
line-of-sight radars (antenna 15 m), in one process.
Usage: python benchmarks/bench_los.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

import hybrid_planner as hp
from hybrid_planner.terrain import terrain_of
from hybrid_planner.terrain.los import DEFAULT_K, EARTH_RADIUS_KM, LosRadar, ceiling, sight, slope_bound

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
    slope = slope_bound(surface)
    radars = [LosRadar(t.name, t.center, float(surface.height(np.array([t.center]))[0]) + 15.0,
                       t.radius * 2) for t in sc.threats]  # twice the disc: segments in range
    t0 = time.perf_counter()
    seen, evals, inside = 0.0, 0, 0
    for r in radars:
        for p, q in zip(nodes[:-1], nodes[1:]):
            s = sight(surface, r, p, q, slope=slope)
            seen += s.seen_km
            evals += s.evaluations
            inside += s.evaluations > 0
    dt = time.perf_counter() - t0
    print(f"proof: {len(nodes) - 1} segments x {len(radars)} radars ({inside} pairs within range, "
          f"{evals} ceilings) in {dt:.2f} s; seen {seen * 1000:.0f} m in all")


if __name__ == "__main__":
    main()
