"""Zones of every shape up to 2,000 vertices (issue 25): plan time, J and certified gap.

Shapes: a fractal coast (midpoint displacement, 1,000 and 2,000 vertices), a 2,000-spike star,
a 500-tooth comb and a 1,000-vertex spiral, each about 60 km across between S and T 96 km
apart, margin 1 km; then each with S inside its largest bay (for the spiral: inside it). Each case runs
`hp.plan` in a fresh process (cold: solver builds included), with the hull rule
(geometry/simplify.py) and, in the same command, without it (`_by_hull` and `_filled` off),
and prints the ratio. Usage: python benchmarks/bench_shapes.py [--no-peer] [KIND WHERE ...]
"""

from __future__ import annotations

import json
import subprocess
import sys

CHILD = r"""
import json, math, sys, time
import numpy as np
import shapely
import hybrid_planner as hp
from hybrid_planner.geometry import simplify
from hybrid_planner.model.scenario import parse_scenario

kind, where, off = sys.argv[1], sys.argv[2], sys.argv[3] == "off"
if off:
    simplify._by_hull = lambda *a, **k: None
    simplify._filled = lambda poly, *a, **k: poly


def fractal(n, rough=0.35, seed=0):
    rng = np.random.default_rng(seed)
    pts = np.array([[30 * math.cos(a), 30 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 9)[:-1]])
    while len(pts) < n:
        nxt = np.roll(pts, -1, axis=0)
        d = nxt - pts
        length = np.hypot(*d.T)[:, None]
        normal = np.column_stack([-d[:, 1], d[:, 0]]) / length
        mid = (pts + nxt) / 2 + normal * rng.normal(0, rough, (len(pts), 1)) * length * 0.5
        out = np.empty((2 * len(pts), 2))
        out[0::2], out[1::2] = pts, mid
        pts = out
    pts = pts[:n]
    poly = shapely.Polygon(pts)
    if not poly.is_valid:
        poly = max(getattr(shapely.make_valid(poly), "geoms", [poly]), key=lambda g: g.area)
        pts = np.asarray(poly.exterior.coords)[:-1]
    return pts + 50


def star(n):
    rng = np.random.default_rng(0)
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    r = np.where(np.arange(n) % 2 == 0, 30, 10) * rng.uniform(0.9, 1.0, n)
    return np.column_stack([50 + r * np.cos(a), 50 + r * np.sin(a)])


def comb(teeth):
    dx = 60.0 / teeth
    pts = [[20, 20], [80, 20]]
    for k in range(teeth):
        x = 80 - k * dx
        pts += [[x, 50], [x - dx / 2, 50], [x - dx / 2, 25], [x - dx, 25]]
    return np.array(pts[:-1])


def spiral(n):
    t = np.linspace(0, 6 * math.pi, n // 2)
    r = 5 + 8 * t / (2 * math.pi)
    outer = np.column_stack([r * np.cos(t), r * np.sin(t)])
    inner = np.column_stack([(r - 2.5) * np.cos(t), (r - 2.5) * np.sin(t)])[::-1]
    return np.vstack([outer, inner]) + 50


poly = {"fractal1000": lambda: fractal(1000), "fractal2000": lambda: fractal(2000, 0.5, 9),
        "star2000": lambda: star(2000), "comb2000": lambda: comb(500),
        "spiral1000": lambda: spiral(1000)}[kind]()
start = [2.0, 50.0]
if where == "bay":  # S in the largest bay (a star's notch, a comb's gap, the spiral's inside)
    p = shapely.Polygon(poly)
    bays = p.convex_hull.difference(p.buffer(1.5))
    if bays.is_empty:
        sys.exit("no bay wider than twice the margin: S cannot be in one")
    bay = max(getattr(bays, "geoms", [bays]), key=lambda g: g.area).representative_point()
    start = [bay.x, bay.y]
sc = parse_scenario({"name": kind, "start": start, "goal": [98.0, 52.0],
                     "bounds": [[0, 0], [100, 100]],
                     "zones": [{"name": "z", "polygon": poly.tolist()}],
                     "constraints": {"min_segment_length": 0.5, "max_turn_angle_deg": 60.0,
                                     "max_track_length": 400.0, "clearance_margin": 1.0},
                     "planner": {"segments": 30}}, "bench")
t = time.perf_counter()
res = hp.plan(sc, seed=1)
print(json.dumps({"seconds": time.perf_counter() - t, "J": res.final.cost,
                  "passed": res.final.audit.passed, "gap": res.gap, "vertices": len(poly)}))
"""

CASES = [("fractal1000", "outside"), ("fractal2000", "outside"), ("star2000", "outside"),
         ("comb2000", "outside"), ("spiral1000", "outside"), ("fractal2000", "bay"),
         ("fractal1000", "bay"), ("star2000", "bay"), ("comb2000", "bay"), ("spiral1000", "bay")]


#: A run longer than this (s) is stopped and reported as such (a peer can take many minutes).
TIMEOUT_S = 300


def run(kind: str, where: str, mode: str) -> dict:
    try:
        out = subprocess.run([sys.executable, "-c", CHILD, kind, where, mode],
                             capture_output=True, text=True, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return {"error": f"over {TIMEOUT_S} s (stopped)"}
    if out.returncode:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr else "failed"}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    peer = "--no-peer" not in sys.argv
    only = [a for a in sys.argv[1:] if not a.startswith("--")]  # e.g. "star2000 bay"
    cases = [tuple(only[i:i + 2]) for i in range(0, len(only), 2)] or CASES
    print(f"{'case':24s} {'s':>7s} {'J':>9s} {'gap':>8s} pass" + ("   peer s  ratio" if peer else ""))
    for kind, where in cases:
        a = run(kind, where, "on")
        line = f"{kind + ' ' + where:24s} "
        if "error" in a:
            print(line + a["error"])
            continue
        gap = f"{a['gap']:.2%}" if a["gap"] is not None else "n/a"
        line += f"{a['seconds']:7.2f} {a['J']:9.2f} {gap:>8s} {'yes' if a['passed'] else 'NO':>4s}"
        if peer:
            b = run(kind, where, "off")
            line += (f"   {b['seconds']:6.2f}  {a['seconds'] / b['seconds']:5.2f}x"
                     + ("" if b.get("passed") else " (peer fails)")) if "error" not in b \
                else f"   peer: {b['error']}"
        print(line, flush=True)


if __name__ == "__main__":
    main()
