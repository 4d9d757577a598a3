"""Exports: round trips through independent readers (within 1 m), format rules, fillets."""

import json
import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely
from shapely.geometry import shape

from hybrid_planner.checks.audit import audit_track
from hybrid_planner.geometry.corners import arc_distance, fillets, flown_path
from hybrid_planner.earth.frame import Origin, to_local
from hybrid_planner.model.scenario import Constraints, PlannerSettings, Scenario, Threat, Vehicle

from conftest import PAPER, cli


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp")
    run = cli
    p = run("plan", str(PAPER), "--out", str(out), "--seed", "2")
    assert p.returncode == 0, p.stderr
    for fmt in ("geojson", "kml", "qgc", "wpl"):
        e = run("export", str(out / "result.json"), "--format", fmt, "--out", str(out / f"t.{fmt}"),
                "--altitude", "120")
        assert e.returncode == 0, e.stderr
    data = json.loads((out / "result.json").read_text())
    return out, np.array(data["stages"][-1]["nodes"])


def _origin(paper):
    return Origin(*paper.geo.origin)


def _metres(a_km, b_km):
    return float(np.linalg.norm(np.asarray(a_km) - np.asarray(b_km), axis=1).max() * 1000)


@pytest.mark.slow
def test_geojson_rfc7946(exported, paper):
    out, nodes = exported
    fc = json.loads((out / "t.geojson").read_text())
    assert fc["type"] == "FeatureCollection"
    track = fc["features"][0]
    assert track["geometry"]["type"] == "LineString"
    coords = np.array(track["geometry"]["coordinates"])
    lon, lat = coords[:, 0], coords[:, 1]
    # [lon, lat] order: the paper origin is at lat 47.4, lon 8.5.
    assert np.all((lat > 47) & (lat < 58)) and np.all((lon > 8) & (lon < 25))
    text = (out / "t.geojson").read_text()
    for num in json.loads(text)["features"][0]["geometry"]["coordinates"][3]:
        assert len(repr(num).split(".")[1]) <= 9
    assert _metres(to_local(lat, lon, _origin(paper)), nodes) < 1.0
    points = [f for f in fc["features"] if f["geometry"]["type"] == "Point"]
    polys = [f for f in fc["features"] if f["geometry"]["type"] == "Polygon"]
    assert len(points) == len(nodes) and len(polys) == len(paper.threats)
    for f in polys:
        ring = np.array(f["geometry"]["coordinates"][0])
        assert np.array_equal(ring[0], ring[-1])
        assert shapely.LinearRing(ring).is_ccw  # exterior rings counter-clockwise
        assert shape(f["geometry"]).is_valid
        assert {"name", "kind", "radius_km", "margin_km", "stage"} <= set(f["properties"])


def test_kml_round_trip(exported, paper):
    out, nodes = exported
    root = ET.parse(out / "t.kml").getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    line = root.find(".//k:LineString/k:coordinates", ns).text.split()
    lon, lat, alt = np.array([[float(v) for v in c.split(",")] for c in line]).T
    assert np.all(alt == 120)
    assert _metres(to_local(lat, lon, _origin(paper)), nodes) < 1.0
    assert len(root.findall(".//k:Polygon", ns)) == len(paper.threats)
    assert len(root.findall(".//k:Point", ns)) == len(nodes)


def test_qgc_plan_rules(exported, paper):
    out, nodes = exported
    plan = json.loads((out / "t.qgc").read_text())
    assert plan["fileType"] == "Plan" and plan["version"] == 1
    m = plan["mission"]
    home = m["plannedHomePosition"]
    items = m["items"]
    assert len(items) == len(nodes) - 1
    for i, it in enumerate(items, start=1):
        assert it["type"] == "SimpleItem" and it["command"] == 16 and it["doJumpId"] == i
        assert it["frame"] == 3 and it["params"][6] == 120 and it["Altitude"] == 120
    lat = np.array([home[0]] + [it["params"][4] for it in items])
    lon = np.array([home[1]] + [it["params"][5] for it in items])
    assert _metres(to_local(lat, lon, _origin(paper)), nodes) < 1.0
    circles = plan["geoFence"]["circles"]
    assert len(circles) == len(paper.threats) and all(c["inclusion"] is False for c in circles)
    # Each fence circle is a ground circle (geographiclib, not the frame's code) that lies inside
    # the threat's local disc with its margin, and fills it but for the frame's scale there.
    from geographiclib.geodesic import Geodesic

    for c, t in zip(circles, paper.threats):
        (clat, clon), r = c["circle"]["center"], c["circle"]["radius"]
        ring = [Geodesic.WGS84.Direct(clat, clon, az, r) for az in range(0, 360, 10)]
        local = to_local([g["lat2"] for g in ring], [g["lon2"] for g in ring], _origin(paper))
        dist = np.linalg.norm(local - np.array(t.center), axis=1)
        u = (math.hypot(*t.center) + t.radius + 1.0) / 6371.0  # azimuthal scale u / sin u
        assert dist.max() <= t.radius + 1.0 + 1e-6
        assert dist.min() >= (t.radius + 1.0) * math.sin(u) / u * (1 - 1e-3)


def test_wpl_110_rules(exported, paper):
    out, nodes = exported
    lines = (out / "t.wpl").read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [l.split("\t") for l in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert [int(r[0]) for r in rows] == list(range(len(nodes)))
    assert rows[0][1] == "1" and rows[0][2] == "0"  # home: current, absolute frame
    assert all(r[1] == "0" and r[2] == "3" and r[3] == "16" for r in rows[1:])
    lat = np.array([float(r[8]) for r in rows])
    lon = np.array([float(r[9]) for r in rows])
    assert _metres(to_local(lat, lon, _origin(paper)), nodes) < 1.0


@pytest.mark.slow
def test_export_without_origin_is_one_clear_error(tmp_path):
    scen = tmp_path / "nogeo.toml"
    scen.write_text(PAPER.read_text().split("[geo]")[0])
    out = tmp_path / "p"
    res = cli("plan", str(scen), "--out", str(out))
    assert res.returncode == 0, res.stderr
    e = cli("export", str(out / "result.json"), "--format", "kml", "--out",
            str(tmp_path / "x.kml"))
    assert e.returncode == 2 and "geo.origin" in e.stderr and e.stderr.count("\n") == 1
    assert not (tmp_path / "x.kml").exists()


def test_fillet_geometry_analytic():
    # A right-angle corner at the origin, radius 10: cuts of 10 km, arc centre at (-10, 10)...
    nodes = np.array([[-50.0, 0.0], [0.0, 0.0], [0.0, 50.0]])
    (f,) = fillets(nodes, 10.0)
    assert f.turn == pytest.approx(math.pi / 2)
    assert f.cut == pytest.approx(10.0)
    assert np.allclose(f.entry, [-10.0, 0.0]) and np.allclose(f.exit, [0.0, 10.0])
    assert np.allclose(f.center, [-10.0, 10.0])
    pts = f.points()
    assert np.allclose(np.linalg.norm(pts - f.center, axis=1), 10.0)
    # 60 deg turn, radius 5: cut = 5 tan(30 deg).
    n2 = np.array([[0.0, 0.0], [10.0, 0.0], [10 + 10 * math.cos(math.pi / 3), 10 * math.sin(math.pi / 3)]])
    assert fillets(n2, 5.0)[0].cut == pytest.approx(5 * math.tan(math.pi / 6))
    # Distance from the corner node to the arc: |node - centre| - r = 10 (sqrt 2 - 1).
    assert arc_distance(f, np.array([0.0, 0.0])) == pytest.approx(10 * (math.sqrt(2) - 1))
    path = flown_path(nodes, 10.0)
    assert shapely.LineString(path).length == pytest.approx(40 + 40 + math.pi * 10 / 2, rel=1e-3)


def test_audit_corner_checks():
    s = Scenario(name="c", start=(-50.0, 0.0), goal=(0.0, 50.0), bounds=((-100.0, -100.0), (100.0, 100.0)),
                 threats=(Threat("A", "radar", (-6.0, 6.0), 4.0, 1e9),),
                 constraints=Constraints(min_segment_length=1.0, max_turn_angle_deg=95.0,
                                         max_track_length=500.0, clearance_margin=0.5),
                 planner=PlannerSettings(segments=2), vehicle=Vehicle(min_turn_radius=10.0))
    nodes = np.array([[-50.0, 0.0], [0.0, 0.0], [0.0, 50.0]])
    a = audit_track(s, nodes)
    # The segments clear the threat inside the corner by 2 km; the fillet (centre (-10, 10),
    # r = 10) cuts the corner and comes within 10 - 4 sqrt 2 of its centre: gap 0.343 < 0.5.
    assert a.passed
    gap = 10 - math.dist((-6, 6), (-10, 10)) - 4.0
    fc = next(c for c in a.checks if c.constraint == "fillet_clearance")
    assert fc.value == pytest.approx(gap) and not fc.passed and not a.flyable
    fit = [c for c in a.checks if c.constraint == "corner_fit"]
    assert all(c.passed for c in fit) and fit[0].value == pytest.approx(10.0)
    s_big = Scenario(**{**s.__dict__, "vehicle": Vehicle(min_turn_radius=60.0), "threats": ()})
    assert not audit_track(s_big, nodes).flyable  # cuts of 60 km do not fit 50 km segments


def test_audit_turn_radius_option(exported):
    out, _ = exported
    ok = cli("audit", str(out / "result.json"), "--turn-radius", "20")
    assert ok.returncode == 0 and "flyable" in ok.stdout
    # At 400 km the fillets cut far into the corners: some fail, exit status 1.
    bad = cli("audit", str(out / "result.json"), "--turn-radius", "400")
    assert bad.returncode == 1 and "NOT flyable" in bad.stdout


def test_audit_reads_the_exported_geojson(exported):
    out, _ = exported
    proc = cli("audit", str(out / "t.geojson"))
    assert proc.returncode == 0, proc.stderr
    assert "audit PASSED" in proc.stdout
