"""geometry/simplify.py, zones of every shape: the hull rule keeps the plan safe and the
bound valid, and is not taken where a bay holds something else or a fence runs through it."""

from __future__ import annotations

import numpy as np
import pytest

import hybrid_planner as hp
from test_bound import _grid_path_length  # the bound's independent grid reference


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
