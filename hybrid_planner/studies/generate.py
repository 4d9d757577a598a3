"""Seeded random scenarios (6-14 threats, or a few threats and 10-30 polygon and circle
zones, convex and not; varied constraints), kept only when feasible.

A scenario is kept only with a certificate: a track that passes the audit, found by refining
the shortest path around the inflated discs. So every generated scenario has a flyable track.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import shapely

from ..checks.audit import audit_track
from ..errors import InputError
from ..io import write_text
from ..model.scenario import (Constraints, CostWeights, PlannerSettings, Scenario, Threat, Zone,
                              check_geometry, scenario_to_toml)
from ..refine.bound import lower_bound
from ..refine.common import RefineProblem
from ..space.track import resample

#: Limits a user can ask of `generate` (each scenario is certified by planning round its
#: obstacles, whose bound graph grows with the square of the vertex count).
MAX_COUNT = 10_000
MAX_ZONES = 60


def random_polygon(rng: np.random.Generator, center: np.ndarray, size: float) -> list:
    """A simple polygon about `center`: a convex hull of random points, a star (usually not
    convex), or a U / L block (never convex)."""
    kind = rng.choice(["convex", "star", "block"])
    if kind == "convex":
        pts = center + rng.uniform(-size, size, (8, 2))
        ring = list(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1]
    elif kind == "star":
        k = int(rng.integers(5, 9))
        ang = np.sort(rng.uniform(0, 2 * math.pi, k))
        rad = size * rng.uniform(0.35, 1.0, k)
        ring = list(center + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
    else:
        w = size
        base = np.array([[0, 0], [2, 0], [2, 2], [1.4, 2], [1.4, 0.6], [0.6, 0.6], [0.6, 2], [0, 2]]
                        if rng.random() < 0.5 else
                        [[0, 0], [2, 0], [2, 0.7], [0.7, 0.7], [0.7, 2], [0, 2]], float)
        a = rng.uniform(0, 2 * math.pi)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        ring = list(center + (base - 1.0) * (w / 2) @ rot.T)
    return [(round(float(x), 3), round(float(y), 3)) for x, y in ring]


def random_scenario(rng: np.random.Generator, name: str, zones: tuple[int, int] = (0, 0)
                    ) -> Scenario:
    size = 1000.0
    start = rng.uniform(20, 150, 2)
    goal = size - rng.uniform(20, 150, 2)
    if rng.random() < 0.5:  # not always the same diagonal
        start[0], goal[0] = goal[0], start[0]
    with_zones = zones[1] > 0
    m = int(rng.integers(2, 6)) if with_zones else int(rng.integers(6, 15))
    direct = float(np.linalg.norm(goal - start))
    threats = []
    margin = float(rng.choice([0.5, 1.0, 2.0]))
    while len(threats) < m:
        # Threats mostly near the S-T corridor, where they matter.
        t = rng.uniform(0.15, 0.85)
        off = rng.normal(0, 0.18 * direct)
        axis = (goal - start) / direct
        c = start + t * (goal - start) + off * np.array([-axis[1], axis[0]])
        r = float(rng.uniform(30, 110))
        if not (0 <= c[0] <= size and 0 <= c[1] <= size):
            continue
        if min(np.linalg.norm(c - start), np.linalg.norm(c - goal)) < r + margin + 5:
            continue
        kind = "radar" if rng.random() < 0.5 else "artillery"
        threats.append(Threat(f"{kind.title()} {len(threats) + 1}", kind,
                              (round(float(c[0]), 3), round(float(c[1]), 3)), round(r, 3),
                              float(rng.choice([1e8, 1e9, 1e10]))))
    zone_list = []
    if with_zones:
        want = int(rng.integers(zones[0], zones[1] + 1))
        axis = (goal - start) / direct
        taken = [shapely.Point(t.center).buffer(t.radius + margin) for t in threats]
        while len(zone_list) < want:
            c = start + rng.uniform(0.1, 0.9) * (goal - start) + \
                rng.normal(0, 0.2 * direct) * np.array([-axis[1], axis[0]])
            if not (0 <= c[0] <= size and 0 <= c[1] <= size):
                continue
            if rng.random() < 0.2:
                r = round(float(rng.uniform(10, 35)), 3)
                z = Zone(f"Circle {len(zone_list) + 1}", center=(round(float(c[0]), 3),
                                                                 round(float(c[1]), 3)), radius=r)
                shape = shapely.Point(z.center).buffer(r)
            else:
                z = Zone(f"Zone {len(zone_list) + 1}", polygon=tuple(random_polygon(rng, c, rng.uniform(15, 45))))
                shape = shapely.Polygon(z.polygon)
                if not shape.is_valid:
                    continue
            # Zones may touch each other, not S, T or the threats' centres' surroundings.
            if shape.distance(shapely.Point(start)) < margin + 5 or \
                    shape.distance(shapely.Point(goal)) < margin + 5:
                continue
            if any(shape.intersects(t) for t in taken[:m]):
                continue
            zone_list.append(z)
    n = int(rng.integers(20, 41)) if with_zones else int(rng.integers(12, 25))
    constraints = Constraints(
        min_segment_length=round(float(rng.uniform(5, 0.6 * direct / n)), 3),
        max_turn_angle_deg=float(rng.choice([45.0, 60.0, 75.0, 90.0])),
        max_track_length=round(direct * float(rng.uniform(1.25, 1.6) * (1.2 if with_zones else 1.0)), 3),
        clearance_margin=margin,
    )
    return Scenario(name=name, description="generated by hybrid-planner generate",
                    start=(round(float(start[0]), 3), round(float(start[1]), 3)),
                    goal=(round(float(goal[0]), 3), round(float(goal[1]), 3)),
                    bounds=((0.0, 0.0), (size, size)), threats=tuple(threats),
                    zones=tuple(zone_list),
                    constraints=constraints, cost=CostWeights(),
                    planner=PlannerSettings(segments=n))


def certify(s: Scenario) -> np.ndarray | None:
    """A track that passes the audit, or None: refine the shortest path around the obstacles."""
    from ..refine.stages import run_stage

    lb = lower_bound(s)
    if not math.isfinite(lb.length):
        return None
    problem = RefineProblem.from_scenario(s)
    nodes = resample(lb.path, s.planner.segments)
    try:
        cv = run_stage("convex", problem, nodes)
        tracks = (run_stage("refined", problem, cv.nodes).nodes, cv.nodes)
    except Exception:  # noqa: BLE001 - a solver error only means: no certificate here
        return None
    for track in tracks:
        if audit_track(s, track).passed:
            return track
    return None


def generate(count: int, seed: int, certified: bool = True, zones: tuple[int, int] = (0, 0)
             ) -> list[Scenario]:
    rng = np.random.default_rng(seed)
    out: list[Scenario] = []
    attempts = 0
    while len(out) < count:
        attempts += 1
        if attempts > 50 * count:
            raise InputError("generate", "", f"only {len(out)} feasible scenarios in "
                             f"{attempts - 1} attempts: ask for fewer zones or another seed")
        prefix = "zones" if zones[1] else "gen"
        s = random_scenario(rng, f"{prefix}-{seed}-{len(out) + 1:02d}", zones)
        try:
            check_geometry(s)
        except InputError:
            continue
        if certified and certify(s) is None:
            continue
        out.append(s)
    return out


def write_suite(folder: str | Path, count: int, seed: int, zones: tuple[int, int] = (0, 0)
                ) -> list[Path]:
    paths = []
    for s in generate(count, seed, zones=zones):
        path = Path(folder) / f"{s.name}.toml"
        write_text(path, scenario_to_toml(s))
        paths.append(path)
    return paths
