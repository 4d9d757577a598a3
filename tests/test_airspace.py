"""Zones (SPEC §4): one shape abstraction cross-checked against shapely, every stage on
polygons and fences, the lower bound on analytic cases, pockets, imports from mission
software, the fence round trip, and the margin on WGS84 by an independent geodesic check."""

import json
import math

import numpy as np
import pytest
import shapely
import tomllib
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_planner.geometry.shapes import (Pieces, convex_parts, length_inside,
                                            segment_pieces)
from hybrid_planner.interop.loading import load_scenario
from hybrid_planner.model.scenario import parse_scenario

from conftest import ROOT, cli
from geodesic_check import clearances

DATA = ROOT / "tests" / "data"
U_SHAPE = [[30.0, 20.0], [90.0, 20.0], [90.0, 80.0], [30.0, 80.0], [30.0, 65.0], [80.0, 65.0],
           [80.0, 35.0], [30.0, 35.0]]


def run(*args):
    return cli(*args)  # the command line in this process (conftest.cli)


def scenario(zones, start=(0.0, 0.0), goal=(100.0, 0.0), bounds=((-20.0, -60.0), (120.0, 60.0)),
             segments=20, margin=1.0, l_max=400.0, threats=()):
    data = {"name": "z", "start": list(start), "goal": list(goal), "bounds": [list(b) for b in bounds],
            "threats": list(threats), "zones": zones,
            "constraints": {"min_segment_length": 1.0, "max_turn_angle_deg": 60.0,
                            "max_track_length": l_max, "clearance_margin": margin},
            "planner": {"segments": segments, "swarm": 60, "iterations": 60}}
    return parse_scenario(json.loads(json.dumps(data)), "test")


# --- the shape abstraction against shapely --------------------------------------------------------

def _pieces_for(polygons, discs=()):
    items = []
    for k, poly in enumerate(polygons):
        for part in convex_parts(shapely.Polygon(poly)):
            items.append((part, 0.0, k))
    for k, (c, r) in enumerate(discs):
        items.append((np.array([c]), r, len(polygons) + k))
    return Pieces.build(items, tuple(str(i) for i in range(len(polygons) + len(discs))))


def test_convex_parts_cover_the_polygon_exactly():
    for poly in (U_SHAPE, [[0, 0], [4, 0], [4, 1], [1, 1], [1, 4], [0, 4]],
                 [[0, 0], [2, 3], [4, 0], [4, 5], [0, 5]]):
        shape = shapely.Polygon(poly)
        parts = [shapely.Polygon(p) for p in convex_parts(shape)]
        assert all(p.convex_hull.area == pytest.approx(p.area) for p in parts)
        assert sum(p.area for p in parts) == pytest.approx(shape.area)
        assert shapely.union_all(parts).symmetric_difference(shape).area < 1e-9


@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2 ** 31 - 1))
def test_segment_distances_and_separating_lines_match_shapely(seed):
    rng = np.random.default_rng(seed)
    pieces = _pieces_for([U_SHAPE, [[100, 0], [130, 10], [120, 40]]], [((60, -30), 12.0)])
    p0 = rng.uniform(0, 140, (200, 2))
    p1 = p0 + rng.normal(0, 30, (200, 2))
    signed, normals = segment_pieces(p0, p1, pieces)
    shapes = pieces.shapes(0.0, quad_segs=256)
    for i in range(len(p0)):
        line = shapely.LineString([p0[i], p1[i]])
        for k, g in enumerate(shapes):
            d = line.distance(g)
            if d > 1e-9:
                # exact distance (the 1024-gon of the disc lies inside by its sagitta)
                assert signed[i, k] == pytest.approx(d, abs=12.0 * (1 - math.cos(math.pi / 1024)) + 1e-9)
                # the normal's line separates: both ends beyond the support by the distance
                h = pieces.support(normals[i, k], np.array(k))
                ends = min(normals[i, k] @ p0[i], normals[i, k] @ p1[i])
                assert ends - h >= signed[i, k] - 1e-9
            elif line.intersects(g.buffer(-1e-6)):
                assert signed[i, k] < 0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 31 - 1), st.floats(0.0, 60.0))
def test_segment_distances_within_a_reach_are_the_dense_ones_and_the_rest_bound_them(seed, within):
    """`within`: the pairs that may be that close get the dense kernel's values to the bit;
    every other pair gets a value above `within` and below shapely's distance."""
    rng = np.random.default_rng(seed)
    pieces = _pieces_for([U_SHAPE, [[100, 0], [130, 10], [120, 40]]], [((60, -30), 12.0)])
    p0 = rng.uniform(-20, 160, (60, 2))
    p1 = p0 + rng.normal(0, 30, (60, 2)) * (rng.random((60, 1)) > 0.1)  # some points
    dense, dense_n = segment_pieces(p0, p1, pieces)
    got, got_n = segment_pieces(p0, p1, pieces, within=within)
    exact = dense <= within
    assert np.array_equal(got[exact], dense[exact]) and np.array_equal(got_n[exact], dense_n[exact])
    assert (got[~exact] > within).all()
    shapes = pieces.shapes(0.0, quad_segs=256)
    for i, k in zip(*np.nonzero(~exact)):
        assert got[i, k] <= shapely.LineString([p0[i], p1[i]]).distance(shapes[k]) + 1e-9
    assert np.allclose(np.linalg.norm(got_n[~exact], axis=-1), 1.0)  # from the disc centre


def test_length_inside_matches_shapely_at_zero_margin():
    rng = np.random.default_rng(3)
    pieces = _pieces_for([U_SHAPE])
    p0 = rng.uniform(0, 120, (300, 2))
    d = rng.normal(0, 40, (300, 2))
    got = length_inside(p0[None, :, 0], p0[None, :, 1], d[None, :, 0], d[None, :, 1], pieces, 0.0)[0]
    shape = shapely.Polygon(U_SHAPE)
    want = [shapely.LineString([a, a + b]).intersection(shape).length for a, b in zip(p0, d)]
    assert np.allclose(got, want, atol=1e-9)


# --- the lower bound on analytic cases -------------------------------------------------------------

def test_bound_around_a_square_by_hand():
    from hybrid_planner.refine.bound import lower_bound

    square = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
    sc = scenario([{"polygon": square}], start=(-10, 0), goal=(10, 0), margin=0.0,
                  bounds=((-20, -20), (20, 20)))
    assert lower_bound(sc).length == pytest.approx(2 * math.sqrt(82) + 2, rel=1e-9)
    # With a margin m the path rounds the corners: tangent, arc, the offset edge, arc, tangent.
    m = 0.5
    sc = scenario([{"polygon": square}], start=(-10, 0), goal=(10, 0), margin=m,
                  bounds=((-20, -20), (20, 20)))
    c = np.array([-1.0, 1.0])
    dist = np.linalg.norm(c - np.array([-10.0, 0.0]))
    tangent = math.sqrt(dist ** 2 - m ** 2)
    # direction of the tangent line from S, and the arc from its touching point up to the top
    phi = math.atan2(1.0, 9.0) + math.asin(m / dist)
    arc = m * phi  # the touching normal turns from (-sin phi, cos phi) to (0, 1)
    want = 2 * (tangent + arc) + 2
    assert lower_bound(sc).length == pytest.approx(want, rel=1e-6)


def test_bound_is_below_every_refined_zone_track():
    from hybrid_planner.planning.pipeline import plan

    sc = scenario([{"polygon": U_SHAPE}, {"center": [60.0, -20.0], "radius": 8.0}],
                  start=(10.0, 50.0), goal=(110.0, 50.0), bounds=((0, -40), (130, 120)))
    res = plan(sc, 1)
    assert res.final.audit.passed
    assert res.lower_bound.cost <= res.final.cost
    assert res.gap < 0.02


# --- stages on pockets and fences ------------------------------------------------------------------

def test_a_start_inside_a_pocket_is_planned(tmp_path):
    from hybrid_planner.planning.pipeline import plan

    # The U opens away from the goal: the lateral encoding cannot leave it; the graph seed can.
    sc = scenario([{"name": "U", "polygon": U_SHAPE}], start=(50.0, 50.0), goal=(300.0, 50.0),
                  bounds=((0, -50), (320, 150)), segments=30, l_max=600.0)
    res = plan(sc, 1)
    assert res.final.audit.passed, res.notes
    assert res.final.audit.min_clearance >= 1.0 - 1e-6
    assert min(x for x, _ in res.final.nodes) < 30.0  # it left through the opening, westwards
    assert res.gap < 0.03


def test_a_non_convex_fence_keeps_the_track_inside():
    from hybrid_planner.planning.pipeline import plan

    fence = [[0.0, 0.0], [100.0, 0.0], [100.0, 30.0], [30.0, 30.0], [30.0, 100.0], [0.0, 100.0]]
    sc = scenario([{"name": "L", "polygon": fence, "inclusion": True}], start=(90.0, 15.0),
                  goal=(15.0, 90.0), bounds=((-10, -10), (110, 110)), l_max=400.0)
    res = plan(sc, 2)
    assert res.final.audit.passed, res.notes
    fence_shape = shapely.Polygon(fence).buffer(-1.0 + 1e-6)
    assert fence_shape.covers(shapely.LineString(res.final.nodes))
    assert res.lower_bound.cost <= res.final.cost


def test_the_audit_sees_a_track_through_a_polygon(paper):
    from hybrid_planner.checks.audit import audit_track

    sc = scenario([{"name": "box", "polygon": [[40, -5], [60, -5], [60, 5], [40, 5]]}])
    straight = np.column_stack([np.linspace(0, 100, 21), np.zeros(21)])
    a = audit_track(sc, straight)
    assert not a.passed and a.min_clearance == pytest.approx(-5.0, abs=0.2)
    bad = [c for c in a.failures() if c.constraint == "clearance"]
    assert bad and "box" in bad[0].item


# --- scenario files and imports -------------------------------------------------------------------

@pytest.mark.parametrize("zone, words", [
    ({"polygon": [[40, -5], [60, 5], [60, -5], [40, 5]]}, "intersects itself"),
    ({"polygon": [[40, -5], [60, 5]]}, "at least 3"),
    ({"polygon": [[-3, -3], [3, -3], [3, 3]]}, "start: lies inside zones[0]"),
    ({"center": [100.5, 0.0], "radius": 0.2}, "goal: lies inside zones[0]"),
    ({"polygon": [[10, -10], [90, -10], [90, 10], [10, 10]], "inclusion": True}, "outside the inclusion"),
    ({"polygon": [[0, 0], [1, 0], [1, 1]], "center": [5.0, 5.0], "radius": 1.0}, "either polygon"),
])
def test_bad_zones_are_bad_input(zone, words):
    from hybrid_planner.errors import InputError

    with pytest.raises(InputError) as info:
        scenario([zone])
    assert words in info.value.line()


def test_s_inside_a_polygon_zone_is_refused_without_a_margin_too():
    """With clearance_margin = 0 a polygon's distance from a point inside it is 0, not below
    the margin: S inside the zone was let through, to a plan no stage could pass. On the
    boundary it stays allowed (clearance 0 keeps a margin of 0)."""
    from hybrid_planner.errors import InputError

    square = {"name": "Z", "polygon": [[-3, -3], [3, -3], [3, 3], [-3, 3]]}
    with pytest.raises(InputError, match=r"start: lies inside zones\[0\] \(Z\)$"):
        scenario([square], margin=0.0)
    edge = {"name": "Z", "polygon": [[0, -3], [6, -3], [6, 3], [0, 3]]}
    assert scenario([edge], margin=0.0).zones[0].name == "Z"
    far = {"name": "Z", "polygon": [[40, -5], [1e9, 5], [60, -5]]}
    with pytest.raises(InputError, match=r"zones\[0\]\.polygon\[1\]\[0\]: must be within"):
        scenario([far])


@pytest.mark.slow
def test_import_plan_round_trip_and_geodesic_margin(tmp_path):
    out = tmp_path / "s.toml"
    p = run("import", DATA / "zurich.plan", "--out", out, "--margin", "0.1")
    assert p.returncode == 0, p.stderr
    sc = load_scenario(out)
    assert len(sc.fences) == 1 and len(sc.exclusions) == 3 and sc.geo is not None
    plan_dir = tmp_path / "plan"
    assert run("plan", DATA / "zurich.plan", "--out", plan_dir).returncode == 0
    back = tmp_path / "back.plan"
    assert run("export", plan_dir / "result.json", "--format", "qgc", "--out", back).returncode == 0
    src = json.loads((DATA / "zurich.plan").read_text())["geoFence"]
    got = json.loads(back.read_text())["geoFence"]
    assert [p["inclusion"] for p in got["polygons"]] == [p["inclusion"] for p in src["polygons"]]
    for a, b in zip(src["polygons"], got["polygons"]):
        assert np.abs(np.array(a["polygon"]) - np.array(b["polygon"])).max() < 1e-8
    for a, b in zip(src["circles"], got["circles"]):
        assert a["inclusion"] == b["inclusion"]
        assert np.allclose(a["circle"]["center"], b["circle"]["center"], atol=1e-8)
        assert a["circle"]["radius"] == pytest.approx(b["circle"]["radius"], abs=1e-3)
    # The legs flown as geodesics keep the margin on WGS84 within 10 m (geographiclib only).
    assert min(clearances(json.loads(back.read_text()))) >= 100.0 - 10.0


def _scaled_plan(factor: float) -> dict:
    """The Zurich mission with every offset from home multiplied (factor 10: ~600 km wide)."""
    plan = json.loads((DATA / "zurich.plan").read_text())
    home = np.array(plan["mission"]["plannedHomePosition"][:2])

    def grow(p):
        return list(map(float, home + (np.array(p) - home) * factor))

    for poly in plan["geoFence"]["polygons"]:
        poly["polygon"] = [grow(v) for v in poly["polygon"]]
    for c in plan["geoFence"]["circles"]:
        c["circle"]["center"] = grow(c["circle"]["center"])
        c["circle"]["radius"] *= factor
    for it in plan["mission"]["items"]:
        if it["command"] == 16:
            it["params"][4:6] = grow(it["params"][4:6])
    return plan


@pytest.mark.slow
def test_a_large_mission_keeps_the_margin_on_the_ellipsoid(tmp_path):
    src = tmp_path / "big.plan"
    src.write_text(json.dumps(_scaled_plan(10.0)))
    plan_dir = tmp_path / "p"
    assert run("plan", src, "--out", plan_dir).returncode == 0
    back = tmp_path / "back.plan"
    assert run("export", plan_dir / "result.json", "--format", "qgc", "--out", back).returncode == 0
    assert min(clearances(json.loads(back.read_text()), step_m=1000.0)) >= 100.0 - 10.0


@pytest.mark.slow
def test_import_geojson_and_kml(tmp_path):
    plan = json.loads((DATA / "zurich.plan").read_text())
    home = plan["mission"]["plannedHomePosition"]
    goal = plan["mission"]["items"][-1]["params"][4:6]
    feats = [{"type": "Feature", "properties": {"name": f"P{i}", "inclusion": p["inclusion"]},
              "geometry": {"type": "Polygon",
                           "coordinates": [[[lon, lat] for lat, lon in p["polygon"] + p["polygon"][:1]]]}}
             for i, p in enumerate(plan["geoFence"]["polygons"])]
    c = plan["geoFence"]["circles"][0]["circle"]
    feats.append({"type": "Feature", "properties": {"name": "C", "radius": c["radius"]},
                  "geometry": {"type": "Point", "coordinates": [c["center"][1], c["center"][0]]}})
    gj = tmp_path / "air.geojson"
    gj.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    start, end = f"{home[0]},{home[1]}", f"{goal[0]},{goal[1]}"
    assert run("import", gj, "--out", tmp_path / "g.toml", "--start", start, "--goal", end).returncode == 0
    g = load_scenario(tmp_path / "g.toml")
    assert len(g.zones) == 4 and len(g.fences) == 1
    kml = ['<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document>']
    for i, p in enumerate(plan["geoFence"]["polygons"]):
        coords = " ".join(f"{lon},{lat},0" for lat, lon in p["polygon"] + p["polygon"][:1])
        kml.append(f"<Placemark><name>K{i}</name><ExtendedData><Data name=\"inclusion\"><value>"
                   f"{'true' if p['inclusion'] else 'false'}</value></Data></ExtendedData><Polygon>"
                   f"<outerBoundaryIs><LinearRing><coordinates>{coords}</coordinates></LinearRing>"
                   "</outerBoundaryIs></Polygon></Placemark>")
    kml.append("</Document></kml>")
    (tmp_path / "air.kml").write_text("".join(kml))
    out = tmp_path / "k"
    p = run("plan", tmp_path / "air.kml", "--out", out)
    assert p.returncode == 2 and "start" in p.stderr  # a KML airspace has no S: say so
    k = run("import", tmp_path / "air.kml", "--out", tmp_path / "k.toml", "--start", start, "--goal", end)
    assert k.returncode == 0, k.stderr
    assert run("plan", tmp_path / "k.toml", "--out", out).returncode == 0
    assert json.loads((out / "result.json").read_text())["passed"]


@pytest.mark.parametrize("edit, words", [
    (lambda p: p["geoFence"]["polygons"][1].update(polygon=[[47.35, 8.7], [47.45, 8.8], [47.45, 8.7],
                                                              [47.35, 8.8]]), "intersects itself"),
    (lambda p: p["geoFence"]["polygons"][1].update(polygon=[[47.35, 8.7], [47.45, 8.8]]), "at least 3"),
    (lambda p: p["mission"].pop("plannedHomePosition"), "--start"),
    (lambda p: p["geoFence"]["circles"][0].update(circle={"center": [47.397742, 8.545594],
                                                           "radius": 500.0}), "start: lies inside"),
    (lambda p: p["geoFence"]["polygons"][0].update(polygon=[[47.5, 9.0], [47.6, 9.0], [47.6, 9.1]]),
     "outside the inclusion"),
    (lambda p: p["geoFence"]["circles"][0]["circle"].update(radius=-5), "positive number of metres"),
])
def test_bad_plan_files_are_one_line_exit_2(tmp_path, edit, words):
    plan = json.loads((DATA / "zurich.plan").read_text())
    edit(plan)
    f = tmp_path / "bad.plan"
    f.write_text(json.dumps(plan))
    p = run("import", f, "--out", tmp_path / "s.toml")
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and words in p.stderr, p.stderr
    assert not (tmp_path / "s.toml").exists()


def test_unknown_geojson_geometry_is_bad_input(tmp_path):
    f = tmp_path / "x.geojson"
    f.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "LineString",
                                                           "coordinates": [[8.5, 47.3], [8.6, 47.4]]}}]}))
    p = run("import", f, "--out", tmp_path / "s.toml", "--start", "47.3,8.5", "--goal", "47.4,8.6")
    assert p.returncode == 2 and "LineString" in p.stderr


def test_scenario_with_zones_round_trips_through_toml():
    from hybrid_planner.model.scenario import scenario_to_toml

    sc = scenario([{"name": "U", "polygon": U_SHAPE}, {"name": "c", "center": [60.0, -30.0],
                                                       "radius": 5.0, "inclusion": False}],
                  start=(10.0, 50.0), goal=(110.0, 50.0), bounds=((0, -40), (130, 120)))
    again = parse_scenario(tomllib.loads(scenario_to_toml(sc)), "x")
    assert again.to_dict() == sc.to_dict() and again.content_hash() == sc.content_hash()


@pytest.mark.slow
def test_batch_runs_zone_scenarios(tmp_path):
    src = ROOT / "scenarios" / "generated-zones" / "zones-7-04.toml"
    out = tmp_path / "b"
    p = run("batch", src, "--runs", "1", "--algorithms", "gpso", "--jobs", "1", "--out", out)
    assert p.returncode == 0, p.stderr
    import csv

    rows = list(csv.DictReader((out / "summary.csv").read_text().splitlines()))
    assert len(rows) == 1 and rows[0]["scenario"].startswith("zones-7-04 (")
    assert rows[0]["runs"] == "1" and rows[0]["failed"] == "0"
    assert float(rows[0]["refined_passed"]) == 1.0
