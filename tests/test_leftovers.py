"""What earlier hostile trials left open (issue 25), each a test: a re-plan of a result.json
with a negative seed, a timeout no clock can hold, numpy arrays in a library call, a radius
larger than the Earth, re-planning at a repeated node."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hybrid_planner as hp
from hybrid_planner.cli.main import main

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
POPUP = str(ROOT / "scenarios" / "popup-fragment.toml")


@pytest.fixture(scope="module")
def paper_plan():
    sc = hp.load_scenario()
    planner = hp.Planner(sc)
    return planner, planner.plan(seed=1)


@pytest.fixture(scope="module")
def paper_result(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper")
    assert main(["plan", "--out", str(d / "p")]) == 0
    return d / "p" / "result.json"


@pytest.mark.parametrize("seed", [-5, 1.5, True, "1", 2 ** 70])
def test_a_result_with_a_seed_no_generator_takes_is_refused(paper_result, tmp_path, capsys, seed):
    data = json.loads(paper_result.read_text())
    data["seed"] = seed
    bad = tmp_path / "r.json"
    bad.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["replan", str(bad), "--at", "5", "--add", POPUP, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed" in err[0] and "whole number" in err[0]


@pytest.mark.parametrize("timeout", ["1e300", "-1", "nan", "2.6e7"])
def test_a_timeout_no_clock_can_hold_is_refused(tmp_path, capsys, timeout):
    assert main(["batch", str(ROOT / "scenarios" / "paper.toml"), "--runs", "1",
                 "--timeout", timeout, "--out", str(tmp_path / "b")]) == 2
    assert "--timeout" in capsys.readouterr().err and not (tmp_path / "b").exists()


def test_numpy_values_in_a_library_replan(paper_plan):
    planner, res = paper_plan
    a = planner.replan(res, at=5, add=[{"name": "p", "center": np.array([600.0, 600.0]),
                                        "radius": np.float32(40.0), "strength": np.int64(10)}])
    b = planner.replan(res, at=5, add=[{"name": "p", "center": [600.0, 600.0],
                                        "radius": 40.0, "strength": 10}])
    assert np.array_equal(a.final.nodes, b.final.nodes)


def test_a_radius_beyond_the_earth_is_blamed_on_the_radius(paper_result, tmp_path, capsys):
    popup = tmp_path / "big.toml"
    popup.write_text('[[threats]]\nname = "huge"\ncenter_latlon = [0.0, 0.0]\n'
                     'radius_m = 1e12\nstrength = 1.0\n')
    capsys.readouterr()
    assert main(["replan", str(paper_result), "--at", "5", "--add", str(popup), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "radius_m" in err and "larger than any circle on the ground" in err


def test_replanning_at_a_repeated_node_takes_the_heading_flown_into_it(paper_plan):
    planner, res = paper_plan
    n = res.final.nodes
    repeated = np.vstack([n[:6], n[5:]])  # node 5 twice (a loiter there, say)
    sc = res.scenario
    new = planner.replan_track(sc, repeated, 6, [{"name": "p", "center": [600.0, 600.0],
                                                  "radius": 40.0, "strength": 1e9}])
    assert new.final.audit.passed
    heading = n[5] - n[4]
    first = new.final.nodes[1] - new.final.nodes[0]
    turn = np.degrees(np.arccos(np.dot(heading, first) / np.linalg.norm(heading) / np.linalg.norm(first)))
    assert turn <= sc.constraints.max_turn_angle_deg + 1e-4


# --- the bound at reflex corners (a false certificate: gap -98.6%) ---------------------------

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


# --- zones of every shape: the hull rule keeps the plan safe and the bound valid -------------

def _star(n, r0=10.0, r1=30.0):
    import math

    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    r = np.where(np.arange(n) % 2 == 0, r1, r0)
    return np.column_stack([50 + r * np.cos(a), 50 + r * np.sin(a)])


def _zone_scenario(poly, start, goal, threats=()):
    from hybrid_planner.model.scenario import parse_scenario

    return parse_scenario({
        "name": "shape", "start": start, "goal": goal, "bounds": [[0, 0], [100, 100]],
        "threats": list(threats), "zones": [{"name": "z", "polygon": np.asarray(poly).tolist()}],
        "constraints": {"min_segment_length": 0.5, "max_turn_angle_deg": 60.0,
                        "max_track_length": 400.0, "clearance_margin": 1.0},
        "planner": {"segments": 30}}, "shape")


@pytest.mark.slow
@pytest.mark.parametrize("ends", [([2.0, 50.0], [98.0, 52.0]), ([50.0, 2.0], [52.0, 98.0])])
def test_a_star_zone_plans_round_its_hull_with_a_valid_bound(ends):
    """A 400-spike star: S and T outside its hull, so the plan and the bound go round the hull
    (its bays are dead ends). The planning shape holds the star, the bound's lies inside the
    hull, L* is below a grid shortest path round the star itself, and the plan passes the
    audit, which judges the star as given."""
    import shapely

    from hybrid_planner.geometry.simplify import simplified
    from hybrid_planner.refine.bound import lower_bound

    sc = _zone_scenario(_star(400), *ends)
    star = shapely.Polygon(sc.zones[0].polygon)
    planned = shapely.Polygon(simplified(sc, "plan").zones[0].polygon)
    bounded = shapely.Polygon(simplified(sc, "bound").zones[0].polygon)
    assert planned.covers(star) and len(planned.exterior.coords) < 100
    assert star.convex_hull.buffer(1e-9).covers(bounded) and not star.covers(bounded)
    assert lower_bound(sc).length <= _grid_path_length(sc) + 1e-9
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed and 0.0 <= res.gap < 0.02


def test_the_hull_is_not_taken_when_a_bay_holds_something_else():
    """A threat sitting in a bay of the star: filling the bays would close the way between
    the two, so the zone is planned round as it is (its wiggles simplified only)."""
    import shapely

    from hybrid_planner.geometry.simplify import simplified

    star = _star(80)  # 40 spikes, bays a few km wide
    bay = shapely.Polygon(star).convex_hull.difference(shapely.Polygon(star).buffer(2.0))
    inside = max(getattr(bay, "geoms", [bay]), key=lambda g: g.area).representative_point()
    sc = _zone_scenario(star, [2.0, 50.0], [98.0, 52.0], threats=[
        {"name": "in the bay", "kind": "radar", "center": [inside.x, inside.y], "radius": 0.3,
         "strength": 1.0}])
    planned = shapely.Polygon(simplified(sc, "plan").zones[0].polygon)
    assert planned.covers(shapely.Polygon(star))
    assert not planned.intersects(shapely.Point(inside.x, inside.y).buffer(0.3))


def test_a_thousand_popups_are_refused_by_name_not_by_the_memory(paper_plan):
    planner, res = paper_plan
    add = [{"name": f"p{k}", "center": [100.0 + k % 40 * 20, 900.0 - k // 40 * 5], "radius": 1.0,
            "strength": 1.0} for k in range(1000)]
    from hybrid_planner.errors import InputError

    with pytest.raises(InputError, match="at most 200"):
        planner.replan(res, at=5, add=add)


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


def test_a_fence_edge_through_a_bay_keeps_the_zone_as_it_is():
    """A geofence whose edge runs through a bay of the star: the hull would put the track
    outside the fence there, so neither the hull nor the filling is taken."""
    import shapely

    from hybrid_planner.geometry.simplify import simplified
    from hybrid_planner.model.scenario import parse_scenario

    star = _star(80)
    fence = [[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0], [0.0, 70.0], [50.0, 70.0],
             [50.0, 69.0], [0.0, 69.0]]  # a slot cut into the fence reaching the star's bay
    sc = parse_scenario({
        "name": "f", "start": [2.0, 50.0], "goal": [98.0, 52.0], "bounds": [[0, 0], [100, 100]],
        "zones": [{"name": "z", "polygon": star.tolist()},
                  {"name": "fence", "polygon": fence, "inclusion": True}],
        "constraints": {"min_segment_length": 0.5, "max_turn_angle_deg": 60.0,
                        "max_track_length": 400.0, "clearance_margin": 1.0},
        "planner": {"segments": 30}}, "f")
    planned = shapely.Polygon(simplified(sc, "plan").zones[0].polygon)
    hull = shapely.Polygon(star).convex_hull
    assert planned.covers(shapely.Polygon(star)) and not planned.covers(hull)


def test_a_scenario_built_in_code_with_a_crossed_polygon_is_refused_by_name():
    """A Scenario made with the dataclasses meets no reader's checks; a zone whose edges
    cross itself reached shapely's triangulation inside the stages, which raised
    GEOSException ('Unable to find a convex corner'). plan() names it instead."""
    from hybrid_planner.model.scenario import Scenario, Zone

    bow_tie = ((40.0, -10.0), (60.0, 10.0), (60.0, -10.0), (40.0, 10.0))
    sc = Scenario(name="b", start=(0.0, 0.0), goal=(100.0, 1.0), bounds=((-50, -80), (150, 80)),
                  threats=(), zones=(Zone("Z", polygon=bow_tie),))
    with pytest.raises(hp.InputError, match=r"zones\[0\]\.polygon.*\(Z\) intersects itself"):
        hp.plan(sc)
