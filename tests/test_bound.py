"""refine/bound.py, the certified lower bound L*: at reflex corners (radars centred on them
gave a false certificate, gap -98.6%), against an independent grid shortest path, round a
U-shaped fence whose plan is rescued by the bound's path, and its blocked visibility test
against brute force."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_planner as hp

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
POPUP = str(ROOT / "scenarios" / "popup-fragment.toml")


def _grid_path_length(sc, step=0.5, extra=0.3):
    """An independent reference: the shortest path on a 16-connected grid over the points
    `extra` km clear of every obstacle grown by the margin (shapely), which is a path the true
    shortest one is no longer than."""
    import math

    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    (x0, y0), (x1, y1) = sc.bounds
    m = sc.constraints.clearance_margin
    obs = [shapely.Point(t.center).buffer(t.radius + m + extra, quad_segs=64) for t in sc.threats]
    obs += [shapely.Polygon(z.polygon).buffer(m + extra, quad_segs=32) for z in sc.zones]
    union = shapely.union_all(obs)
    xs, ys = np.arange(x0 + step / 2, x1, step), np.arange(y0 + step / 2, y1, step)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    free = ~shapely.contains_xy(union, pts[:, 0], pts[:, 1])
    ny, nx = gx.shape
    idx = np.arange(len(pts)).reshape(ny, nx)
    rows, cols, w = [], [], []
    for di, dj in [(0, 1), (1, 0), (1, 1), (1, -1), (1, 2), (2, 1), (1, -2), (2, -1)]:
        a = idx[max(0, -di):ny - max(0, di), max(0, -dj):nx - max(0, dj)].ravel()
        b = a + di * nx + dj
        k = free[a] & free[b]
        rows.append(a[k]), cols.append(b[k]), w.append(np.full(k.sum(), step * math.hypot(di, dj)))
    r, c = np.concatenate(rows + cols), np.concatenate(cols + rows)
    graph = coo_matrix((np.concatenate(w + w), (r, c)), shape=(len(pts),) * 2).tocsr()
    s = int(np.argmin(np.where(free, np.linalg.norm(pts - sc.start, axis=1), np.inf)))
    t = int(np.argmin(np.where(free, np.linalg.norm(pts - sc.goal, axis=1), np.inf)))
    return float(dijkstra(graph, indices=s)[t] + np.linalg.norm(pts[s] - sc.start)
                 + np.linalg.norm(pts[t] - sc.goal))


NOTCHES = {
    "L": [[30, 20], [70, 20], [70, 80], [60, 80], [60, 30], [30, 30]],
    "U": [[30, 20], [70, 20], [70, 80], [60, 80], [60, 30], [40, 30], [40, 80], [30, 80]],
    "closed notch": [[30, 20], [70, 20], [70, 80], [52, 80], [52, 78], [60, 78], [60, 30],
                     [40, 30], [40, 78], [48, 78], [48, 80], [30, 80]],
}


def _notch_scenario(poly, centre, radius, start, goal, extra_zone=None):
    from hybrid_planner.model.scenario import parse_scenario

    zones = [{"name": "notch", "polygon": poly}] + ([extra_zone] if extra_zone else [])
    return parse_scenario({
        "name": "notch", "start": start, "goal": goal, "bounds": [[0, 0], [100, 100]],
        "threats": [{"name": "Radar", "kind": "radar", "center": centre, "radius": radius,
                     "strength": 10.0}],
        "zones": zones,
        "constraints": {"min_segment_length": 1.0, "max_turn_angle_deg": 75.0,
                        "max_track_length": 1000.0, "clearance_margin": 1.0},
        "planner": {"segments": 30}}, "notch")


@pytest.mark.slow
def test_a_radar_on_a_reflex_corner_of_a_closed_notch_gets_a_valid_bound():
    """The case found: a radar centred exactly on the closed notch's corner (60, 78) made
    that corner's 'inside the polygon' mark apply to the radar's own circle, which the graph
    then left out: L* 142.7 km where a 78.4 km path exists."""
    from hybrid_planner.refine.bound import lower_bound

    sc = _notch_scenario(NOTCHES["closed notch"], [60.0, 78.0], 4.4,
                         [27.904331408076814, 84.85953960217451], [86.60548858281823, 51.027824532189946])
    lb = lower_bound(sc)
    assert lb.length <= _grid_path_length(sc)
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed and res.gap >= 0.0


@pytest.mark.parametrize("shape", list(NOTCHES))
def test_radars_on_reflex_corners_never_make_the_bound_too_long(shape):
    import shapely

    from hybrid_planner.refine.bound import lower_bound

    rng = np.random.default_rng(hash(shape) % 1000)
    poly = NOTCHES[shape]
    ring = np.array(poly, float)
    prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
    a, b = ring - prev, nxt - ring
    area = shapely.Polygon(poly)
    ccw = area.exterior.is_ccw
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    reflex = ring[(cross < 0) if ccw else (cross > 0)]
    assert len(reflex)
    for _ in range(8):
        centre = reflex[rng.integers(len(reflex))]
        radius = float(rng.uniform(1, 12))
        keep_out = shapely.union_all([shapely.Point(centre).buffer(radius + 2.5), area.buffer(2.5)])
        ends = []
        while len(ends) < 2:
            p = rng.uniform(2, 98, 2)
            if not keep_out.contains(shapely.Point(p)):
                ends.append([float(p[0]), float(p[1])])
        sc = _notch_scenario(poly, [float(centre[0]), float(centre[1])], radius, *ends)
        assert lower_bound(sc).length <= _grid_path_length(sc) + 1e-9


def test_a_vertex_shared_by_two_zones_keeps_both_their_boundary_arcs():
    """Two zones meeting at a corner: the circle there is one node of the graph (with the
    first zone's cone, which holds every arc free of both), and the bound stays valid."""
    from hybrid_planner.refine.bound import lower_bound

    square = [[40, 40], [60, 40], [60, 60], [40, 60]]
    other = {"name": "other", "polygon": [[60, 60], [80, 60], [80, 80], [60, 80]]}
    for start, goal in (([50, 90], [90, 50]), ([30, 70], [70, 30]), ([65, 95], [95, 55])):
        sc = _notch_scenario(square, [10.0, 10.0], 2.0, start, goal, extra_zone=other)
        assert lower_bound(sc).length <= _grid_path_length(sc) + 1e-9


@pytest.mark.slow
def test_a_popup_radar_on_the_reflex_corner_replans():
    sc = _notch_scenario(NOTCHES["closed notch"], [10.0, 10.0], 1.0, [27.9, 84.86], [86.6, 51.03])
    planner = hp.Planner(sc)
    res = planner.plan(seed=1)
    new = planner.replan(res, at=6, add=[{"name": "pop", "center": [60.0, 78.0], "radius": 4.4,
                                          "strength": 10.0}])
    assert new.final.audit.passed and new.gap is not None and new.gap >= 0.0


@pytest.mark.slow
@pytest.mark.parametrize("width, depth, segments, turn", [(20, 20, 24, 45), (20, 40, 24, 90),
                                                          (40, 20, 24, 45)])
def test_a_u_shaped_fence_plans(width, depth, segments, turn):
    """Inside a U-shaped inclusion fence every track has one homotopy class, so the bound's
    shortest path was never refined when the swarm's candidates zigzagged across the arms
    (the NLP ended at its iteration limit, 'no stage passes'); it is the rescue now."""
    from hybrid_planner.model.scenario import parse_scenario

    a, b = 50 - width / 2, 50 + width / 2
    sc = parse_scenario({
        "name": "U", "start": [a / 2, 90.0], "goal": [(100 + b) / 2, 90.0],
        "bounds": [[0, 0], [100, 100]],
        "zones": [{"name": "U", "inclusion": True, "polygon": [
            [0, 0], [100, 0], [100, 100], [b, 100], [b, depth], [a, depth], [a, 100], [0, 100]]}],
        "constraints": {"min_segment_length": 1.0, "max_turn_angle_deg": turn,
                        "max_track_length": 400.0, "clearance_margin": 1.0},
        "planner": {"segments": segments}}, "U")
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed
    assert res.final.audit.track_length <= res.lower_bound.length * 1.05


@pytest.mark.slow
def test_the_bounds_visibility_test_is_blocked_and_the_same_verdicts():
    """The disc test in blocks of SEGMENT_BLOCK and by centres within reach gives the verdicts
    a brute-force distance test gives (random discs of mixed sizes, random segments)."""
    from hybrid_planner.geometry.shapes import Pieces
    from hybrid_planner.refine import bound

    rng = np.random.default_rng(4)
    centres = rng.uniform(0, 100, (300, 2))
    radii = np.exp(rng.uniform(np.log(0.2), np.log(20), 300))
    pieces = Pieces.build([(c[None], r, i) for i, (c, r) in enumerate(zip(centres, radii))],
                          tuple(map(str, range(300))))
    free = bound._Free(pieces, 0.0, 100.0)
    p0, p1 = rng.uniform(0, 100, (2, 20_000, 2))
    old, bound.SEGMENT_BLOCK = bound.SEGMENT_BLOCK, 3_000
    try:
        ok = free.segments(p0, p1)
    finally:
        bound.SEGMENT_BLOCK = old
    d = p1 - p0
    t = np.clip(((centres[None] - p0[:, None]) * d[:, None]).sum(-1) / (d * d).sum(-1)[:, None], 0, 1)
    dist = np.linalg.norm(p0[:, None] + t[..., None] * d[:, None] - centres[None], axis=-1)
    brute = ~(dist < radii[None] - free.tol).any(axis=1)
    assert np.array_equal(ok, brute)
