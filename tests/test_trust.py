"""Issue 17: what a file shows is what is judged, nothing is lost on the way in.

Each case the issue reports is reproduced first (they all said PASSED or "0 zones"), then
generalised where a generator fits. Files are edited the way other tools edit them: a circle
added in QGroundControl, a Point moved in QGIS, items appended to a mission.
"""

import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import hybrid_planner as hp
from hybrid_planner.checks.audit import audit_track
from hybrid_planner.cli.main import main
from hybrid_planner.geometry.corners import fillets
from hybrid_planner.earth.frame import Origin, to_geodetic
from hybrid_planner.model.scenario import parse_scenario

from conftest import PAPER


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The paper plan and its exports, made in-process."""
    out = tmp_path_factory.mktemp("trust")
    sc = hp.load_scenario(PAPER)
    res = hp.plan(sc, seed=3)
    assert res.final.audit.passed
    nodes = res.final.nodes
    files = {}
    for fmt, name in (("qgc", "t.plan"), ("geojson", "t.geojson"), ("kml", "t.kml")):
        files[fmt] = out / name
        files[fmt].write_text(hp.export_track(fmt, sc, nodes))
    return sc, nodes, files


def audit(capsys, *args):
    code = main(["audit", *map(str, args)])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def edited(tmp_path, source, change, name=None):
    data = json.loads(source.read_text())
    change(data)
    p = tmp_path / (name or source.name)
    p.write_text(json.dumps(data))
    return p


def latlon_of(sc, point):
    lat, lon = to_geodetic(np.array([point]), Origin(*sc.geo.origin))
    return float(lat[0]), float(lon[0])


def test_exports_pass_as_written(exported, capsys):
    _, _, files = exported
    for f in files.values():
        code, out, err = audit(capsys, f)
        assert code == 0 and "audit PASSED" in out, (f, out, err)
        assert "difference" not in out


# --- what a file shows ---------------------------------------------------------------------------


def test_a_circle_added_in_qgc_is_judged(exported, tmp_path, capsys):
    sc, nodes, files = exported
    lat, lon = latlon_of(sc, (nodes[6] + nodes[7]) / 2)  # across a leg of the track

    def add(d):
        d["geoFence"]["circles"].append({"circle": {"center": [lat, lon], "radius": 3000.0},
                                         "inclusion": False, "version": 1})
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], add))
    assert code == 1 and "audit FAILED" in out
    assert "difference: Circle 9 at geoFence.circles[8]" in out and "shown: Circle 9" in out


def test_a_circle_near_the_track_keeps_the_margin(exported, tmp_path, capsys):
    # Outside the track by less than the margin (1 km): judged as importing it would plan it.
    sc, nodes, files = exported
    p, q = nodes[6], nodes[7]
    normal = np.array([-(q - p)[1], (q - p)[0]]) / np.linalg.norm(q - p)
    lat, lon = latlon_of(sc, (p + q) / 2 + normal * 1.5)

    def add(d):
        d["geoFence"]["circles"].append({"circle": {"center": [lat, lon], "radius": 1000.0},
                                         "inclusion": False, "version": 1})
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], add))
    assert code == 1 and "shown: Circle 9" in out


def test_a_fence_deleted_in_qgc_is_named_and_still_judged(exported, tmp_path, capsys):
    _, _, files = exported

    def drop(d):
        del d["geoFence"]["circles"][0]
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], drop))
    assert code == 0 and "no longer shows" in out


def test_a_narrower_inclusion_fence_is_judged_alone(exported, tmp_path, capsys):
    # A fence drawn round the first half of the route: the track leaves it.
    sc, nodes, files = exported
    ring = [latlon_of(sc, p) for p in ([0, 0], [600, 0], [600, 600], [0, 600])]

    def add(d):
        d["geoFence"]["polygons"].append({"polygon": [list(v) for v in ring], "inclusion": True,
                                          "version": 1})
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], add))
    assert code == 1 and "shown geofences" in out


def test_a_waypoint_point_moved_in_qgis_fails_naming_it(exported, tmp_path, capsys):
    sc, nodes, files = exported
    lat, lon = latlon_of(sc, nodes[5] + [0.0, 3.0])

    def move(d):
        for f in d["features"]:
            if f["properties"].get("kind") == "waypoint" and f["properties"]["index"] == 5:
                f["geometry"]["coordinates"] = [lon, lat]
    code, out, _ = audit(capsys, edited(tmp_path, files["geojson"], move))
    assert code == 1 and "shown_waypoints" in out and "WP5" in out


def test_a_kml_waypoint_moved_fails(exported, tmp_path, capsys):
    sc, nodes, files = exported
    text = files["kml"].read_text()
    lat, lon = to_geodetic(np.array([nodes[4]]), Origin(*sc.geo.origin))
    old = f"{round(float(lon[0]), 9)},{round(float(lat[0]), 9)},100"
    assert text.count(old) == 2  # the track's vertex and WP4
    cut = text.index("<name>WP4</name>")
    text = text[:cut] + text[cut:].replace(old, f"{lon[0] + 0.05},{lat[0]},100", 1)
    p = tmp_path / "moved.kml"
    p.write_text(text)
    code, out, _ = audit(capsys, p)
    assert code == 1 and "WP4" in out


# --- the path the vehicle flies -----------------------------------------------------------------


def _item(cmd, params):
    return {"type": "SimpleItem", "autoContinue": True, "command": cmd, "frame": 3,
            "params": params, "doJumpId": 99}


def test_a_mission_cut_short_fails(exported, tmp_path, capsys):
    _, _, files = exported

    def cut(d):
        d["mission"]["items"] = d["mission"]["items"][:2]
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], cut))
    assert code == 1 and "goal" in out


def test_rtl_after_the_goal_flies_back_through_the_threats(exported, tmp_path, capsys):
    _, _, files = exported

    def rtl(d):
        d["mission"]["items"].append(_item(20, [0, 0, 0, 0, 0, 0, 0]))
    code, out, err = audit(capsys, edited(tmp_path, files["qgc"], rtl))
    assert code == 1 and "clearance" in out and "RETURN_TO_LAUNCH" in err


def test_do_jump_after_the_goal_flies_the_loop_again(exported, tmp_path, capsys):
    # Jumping from T back to item 1 flies T -> WP1, straight across the threats.
    _, _, files = exported

    def jump(d):
        d["mission"]["items"].append(_item(177, [1, 2, 0, 0, 0, 0, 0]))
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], jump))
    assert code == 1


def test_passive_items_are_kept_out_of_the_path(exported, tmp_path, capsys):
    _, _, files = exported

    def camera(d):
        items = d["mission"]["items"]
        items.insert(1, _item(178, [1, 20, -1, 0, 0, 0, 0]))      # DO_CHANGE_SPEED
        items.insert(3, _item(206, [25, 0, 1, 0, 0, 0, 0]))       # DO_SET_CAM_TRIGG_DIST
    code, out, err = audit(capsys, edited(tmp_path, files["qgc"], camera))
    assert code == 0 and "DO_CHANGE_SPEED" in err


@pytest.mark.parametrize("item, words", [
    (_item(192, [0, 0, 0, 0, 47.0, 8.0, 100]), "MAV_CMD 192"),  # DO_REPOSITION moves it
    (_item(82, [0, 0, 0, 0, 47.0, 8.0, 100]), "SPLINE_WAYPOINT"),
    ({"type": "ComplexItem", "complexItemType": "survey"}, "survey"),
])
def test_items_that_cannot_be_interpreted_are_refused(exported, tmp_path, capsys, item, words):
    _, _, files = exported

    def add(d):
        d["mission"]["items"].insert(3, item)
    code, out, err = audit(capsys, edited(tmp_path, files["qgc"], add))
    assert code == 2 and "mission.items[3]" in err and words in err
    assert err.count("\n") == 1


def test_a_loiter_circle_is_judged_as_a_disc(exported, tmp_path, capsys):
    # A loiter round the waypoint nearest a threat: a radius within its clearance less the
    # margin passes, one beyond it fails.
    sc, nodes, files = exported
    m = sc.constraints.clearance_margin
    gaps = [min(math.dist(n, t.center) - t.radius for t in sc.threats) for n in nodes[1:-1]]
    k = 1 + int(np.argmax(gaps))  # the interior waypoint with the most room
    gap = gaps[k - 1]
    assert gap > m + 0.2

    def loiter(radius_km):
        def change(d):
            it = d["mission"]["items"][k - 1]
            it["command"] = 19  # LOITER_TIME
            it["params"][2] = radius_km * 1000.0
        return change
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], loiter(gap - m - 0.1)))
    assert code == 0 and "loiter_clearance" in out
    code, out, _ = audit(capsys, edited(tmp_path, files["qgc"], loiter(gap - m + 0.1)))
    assert code == 1 and "loiter_clearance" in out


@pytest.mark.parametrize("change, words", [
    (lambda it: it.update(frame=1), "MAV_FRAME 1"),                      # local NED: metres
    (lambda it: it.update(command=19, params=[0, 0, "500", 0] + it["params"][4:]), "loiter radius"),
])
def test_positions_that_are_not_lat_lon_are_refused(exported, tmp_path, capsys, change, words):
    _, _, files = exported
    code, out, err = audit(capsys, edited(tmp_path, files["qgc"],
                                          lambda d: change(d["mission"]["items"][2])))
    assert code == 2 and words in err and "mission.items[2]" in err


# --- fillets and the API ------------------------------------------------------------------------


def test_fillets_are_checked_against_zones():
    # A 90 deg corner at (50, 0) with a zone the fillet (radius 5 km about (45, 5)) sweeps
    # through: the straight legs clear it by 0.6 and 1.5 km.
    zone = [[47.0, 0.6], [48.5, 0.6], [48.5, 1.6], [47.0, 1.6]]
    sc = parse_scenario({"name": "f", "start": [0.0, 0.0], "goal": [50.0, 50.0],
                         "bounds": [[-10, -10], [60, 60]], "threats": [],
                         "zones": [{"name": "Z", "polygon": zone}],
                         "constraints": {"min_segment_length": 1.0, "max_turn_angle_deg": 95.0,
                                         "max_track_length": 200.0, "clearance_margin": 0.1},
                         "vehicle": {"min_turn_radius": 5.0}}, "f")
    nodes = np.array([[0.0, 0.0], [50.0, 0.0], [50.0, 50.0]])
    a = audit_track(sc, nodes)
    assert a.passed and not a.flyable
    bad = [c for c in a.failures() if c.constraint == "fillet_clearance"]
    assert bad and "Z" in bad[0].item
    # Independent: sampled arc points inside the zone, by shapely.
    arc = fillets(nodes, 5.0)[0].points(np.radians(0.1))
    assert shapely.Polygon(zone).contains(shapely.points(arc)).any()


def test_audit_tolerance_is_validated():
    sc = hp.load_scenario()
    straight = np.linspace(sc.start, sc.goal, 21)
    for bad in (math.inf, math.nan, -1.0, 1.0):
        with pytest.raises(ValueError):
            audit_track(sc, straight, tolerance=bad)
    with pytest.raises(TypeError):
        audit_track(sc, straight, tolerance="1e-6")
    with pytest.raises(TypeError):
        audit_track("paper", straight)
    # numpy scalars and lists are numbers and sequences
    assert not audit_track(sc, straight.tolist(), tolerance=np.float64(1e-6)).passed


def test_a_track_that_does_not_reach_the_goal_fails():
    sc = hp.load_scenario()
    res_nodes = np.array([sc.start, [5.0, 500.0]])
    a = audit_track(sc, res_nodes)
    assert any(c.constraint == "goal" and not c.passed for c in a.checks)


# --- nothing lost on the way in -----------------------------------------------------------------


def _plan_with_fence(fence, items=None):
    return {"fileType": "Plan", "version": 1,
            "mission": {"version": 2, "plannedHomePosition": [47.30, 8.50, 400],
                        "items": items or [_item(16, [0, 0, 0, None, 47.40, 8.70, 100])]},
            "geoFence": fence, "rallyPoints": {"version": 2, "points": []}}


def test_qgc_version_1_fence_is_read_as_an_inclusion_fence(tmp_path, capsys):
    poly = [[47.25, 8.45], [47.25, 8.75], [47.45, 8.75], [47.45, 8.45]]
    p = tmp_path / "v1.plan"
    p.write_text(json.dumps(_plan_with_fence({"version": 1, "polygon": poly})))
    code = main(["import", str(p), "--out", str(tmp_path / "s.toml")])
    out = capsys.readouterr()
    assert code == 0 and "1 geofences" in out.out and "version-1" in out.out
    sc = hp.load_scenario(tmp_path / "s.toml")
    assert len(sc.fences) == 1


def test_qgc_older_items_with_coordinate_are_read(tmp_path, capsys):
    items = [{"type": "missionItem", "command": 16, "coordinate": [47.35, 8.6, 100],
              "param1": 0, "param2": 0, "param3": 0, "param4": 0, "frame": 3},
             {"type": "missionItem", "command": 16, "coordinate": [47.40, 8.70, 100],
              "param1": 0, "param2": 0, "param3": 0, "param4": 0, "frame": 3}]
    data = _plan_with_fence({"version": 2, "polygons": [], "circles": []}, items)
    data["mission"]["plannedHomePosition"] = {"coordinate": [47.30, 8.50, 400]}
    p = tmp_path / "old.plan"
    p.write_text(json.dumps(data))
    sc = hp.load_scenario(p)
    lat, lon = to_geodetic(np.array([sc.goal]), Origin(*sc.geo.origin))
    assert lat[0] == pytest.approx(47.40, abs=1e-9) and lon[0] == pytest.approx(8.70, abs=1e-9)


KML_ZONE = """<?xml version="1.0"?>
<kml{ns}><Document><Placemark><name>
   Restricted
   area R-1 </name><Polygon><outerBoundaryIs><LinearRing><coordinates>
 8.55,47.32,0 8.65,47.32,0 8.65,47.38,0 8.55,47.38,0 8.55,47.32,0
</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>{extra}</Document></kml>
"""


@pytest.mark.parametrize("ns", ['', ' xmlns="http://www.opengis.net/kml/2.2"',
                                ' xmlns="http://earth.google.com/kml/2.0"',
                                ' xmlns="http://earth.google.com/kml/2.1"',
                                ' xmlns="http://earth.google.com/kml/2.2"'])
def test_kml_in_every_namespace_is_read(tmp_path, ns):
    p = tmp_path / "z.kml"
    p.write_text(KML_ZONE.format(ns=ns, extra=""))
    from hybrid_planner.interop.geofiles import read_airspace

    sc = read_airspace(p, start=(47.30, 8.50), goal=(47.40, 8.70))
    assert len(sc.zones) == 1 and sc.zones[0].name == "Restricted area R-1"


def test_kml_network_link_is_refused(tmp_path, capsys):
    p = tmp_path / "z.kml"
    p.write_text(KML_ZONE.format(ns="", extra="<NetworkLink><Link><href>http://x/zones.kml"
                                 "</href></Link></NetworkLink>"))
    code = main(["import", str(p), "--out", str(tmp_path / "s.toml"), "--start", "47.30,8.50",
                 "--goal", "47.40,8.70"])
    err = capsys.readouterr().err
    assert code == 2 and "not fetched" in err and not (tmp_path / "s.toml").exists()


def test_own_geojson_export_reimports_with_its_scenario(exported, tmp_path):
    sc, _, files = exported
    again = hp.load_scenario(files["geojson"])
    assert again.constraints.clearance_margin == sc.constraints.clearance_margin == 1.0
    assert again.content_hash() == sc.content_hash()


def test_a_zone_added_to_an_export_survives_reimport(exported, tmp_path):
    sc, nodes, files = exported
    lat, lon = latlon_of(sc, (nodes[6] + nodes[7]) / 2)

    def add(d):
        d["features"].append({"type": "Feature", "properties": {"name": "New", "radius": 2000.0},
                              "geometry": {"type": "Point", "coordinates": [lon, lat]}})
    again = hp.load_scenario(edited(tmp_path, files["geojson"], add))
    assert [z.name for z in again.zones] == ["shown: New"]


@settings(max_examples=25, deadline=None)
@given(st.floats(-179.99, 179.99), st.floats(-85.0, 85.0), st.floats(0.05, 0.5))
def test_the_frame_sits_on_the_airspace_anywhere(lon0, lat0, span):
    # Across the antimeridian or near a pole: S->T in the local frame is the geodesic length.
    from pyproj import Geod

    from hybrid_planner.interop.formats.common import GeoFile
    from hybrid_planner.interop.geofiles import _scenario

    lon1 = (lon0 + span + 180.0) % 360.0 - 180.0
    air = GeoFile("g", "qgc", start=(lat0, lon0), goal=(lat0 + span / 4, lon1))
    sc = _scenario(air, None, None, "g")
    geodesic = Geod(ellps="WGS84").inv(lon0, lat0, lon1, lat0 + span / 4)[2] / 1000.0
    assert math.dist(sc.start, sc.goal) == pytest.approx(geodesic, rel=1e-6)


def test_excel_csv_with_bom_and_crlf(tmp_path, capsys):
    sc = hp.load_scenario()
    p = tmp_path / "t.csv"
    rows = "\r\n".join(f"{x},{y}" for x, y in np.linspace(sc.start, sc.goal, 5))
    p.write_bytes(("\ufeffx,y\r\n" + rows + "\r\n").encode("utf-8"))
    code, out, err = audit(capsys, p, "--scenario", PAPER)
    assert code == 1 and "audit FAILED" in out  # read (the straight line crosses threats)


def test_output_equal_to_input_is_refused(exported, capsys, tmp_path):
    _, _, files = exported
    before = files["qgc"].read_text()
    code = main(["export", str(files["qgc"]), "--format", "qgc", "--out", str(files["qgc"])])
    assert code == 2 and "is the input" in capsys.readouterr().err
    assert files["qgc"].read_text() == before


@pytest.mark.parametrize("text, words", [("[" * 100000 + "]" * 100000, "nested"),
                                          ('{"fileType": "Plan", "x": NaN}', "NaN"),
                                          ('{"fileType": "Plan", "x": Infinity}', "Infinity")])
def test_hostile_json_is_one_line_exit_2(tmp_path, capsys, text, words):
    p = tmp_path / "h.plan"
    p.write_text(text)
    code = main(["audit", str(p)])
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1


# --- real polygon sizes --------------------------------------------------------------------------


def _star(n, seed, wobble):
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = 20 * (1 + wobble * np.sin(rng.integers(2, 9) * a) * np.cos(rng.integers(1, 5) * a))
    return [(50 + float(x), float(y)) for x, y in zip(r * np.cos(a), r * np.sin(a))]


@settings(max_examples=30, deadline=None)
@given(st.integers(65, 3000), st.integers(0, 10**6), st.floats(0.0, 0.4), st.booleans(),
       st.floats(0.0, 2.0))
def test_simplified_polygons_hold_or_sit_inside_the_original(n, seed, wobble, inclusion, margin):
    from hybrid_planner.geometry.simplify import simplified
    from hybrid_planner.model.scenario import Constraints, Scenario, Zone

    poly = _star(n, seed, wobble)
    original = shapely.Polygon(poly)
    assert original.is_valid  # a star polygon (sorted angles, positive radii) is simple
    sc = Scenario(name="s", start=(-30.0, 0.0), goal=(130.0, 0.0),
                  bounds=((-40.0, -80.0), (140.0, 80.0)), threats=(),
                  zones=(Zone("Z", polygon=tuple(poly), inclusion=inclusion),),
                  constraints=Constraints(clearance_margin=margin))
    for side in ("plan", "bound"):
        q = simplified(sc, side).zones[0]
        shape = shapely.Polygon(q.polygon)
        assert shape.is_valid and len(q.polygon) <= n
        grows = (side == "plan") != inclusion
        # Containment, to rounding of the coordinates (1e-9 km).
        if grows:
            assert shape.buffer(1e-9).covers(original)
        elif not inclusion and not original.buffer(1e-9).covers(shape):
            # The hull rule (geometry/simplify.py): the bound goes round a shape inside the
            # zone's convex hull, only where S and T keep the margin from the hull (its bays
            # are then dead ends, and the hull changes no shortest path).
            hull = original.convex_hull
            assert hull.buffer(1e-9).covers(shape)
            assert all(hull.distance(shapely.Point(p)) >= margin for p in (sc.start, sc.goal))
        else:
            assert original.buffer(1e-9).covers(shape)
            # and within the offset plus the simplification (0.6 of it) of it, the offset
            # being at most 0.1 of the margin (2e-3 of the size with no margin)
            eps = 0.1 * margin if margin > 0 else 2e-3 * math.sqrt(original.area)
            assert original.buffer(1.6 * eps + 1e-9).covers(shape)


def test_a_2000_vertex_zone_plans_and_certifies():
    a = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    poly = [[50 + 20 * float(np.cos(t)), 2 + 20 * float(np.sin(t))] for t in a]
    sc = parse_scenario({"name": "c2000", "start": [0.0, 0.0], "goal": [100.0, 0.0],
                         "bounds": [[-20, -60], [120, 60]], "threats": [],
                         "zones": [{"name": "big", "polygon": poly}],
                         "constraints": {"min_segment_length": 1.0, "max_turn_angle_deg": 60.0,
                                         "max_track_length": 400.0, "clearance_margin": 1.0},
                         "planner": {"segments": 20}}, "c2000")
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed  # judged on the 2,000-gon itself
    assert res.lower_bound.cost <= res.final.cost and 0 <= res.gap < 0.01

    def round_disc(r: float) -> float:
        """Shortest S -> T round the disc of radius r about (50, 2), by hand: two tangents
        and the arc between their points, below the disc (its centre lies above S-T)."""
        c = np.array([50.0, 2.0])
        total, turn = 0.0, math.pi - 2 * math.atan2(2.0, 50.0)  # S-c to T-c, through the bottom
        for p in (np.array([0.0, 0.0]), np.array([100.0, 0.0])):
            d = float(np.linalg.norm(p - c))
            total += math.sqrt(d * d - r * r)
            turn -= math.acos(r / d)
        return total + r * turn

    # The 2,000-gon lies between the discs of radius 20 cos(pi/2000) and 20; grown by the
    # 1 km margin, every passing track is at least as long as the way round the inner disc,
    # and the way round the outer one is passing: the refined track lies between, within the
    # chords' cost of 20 segments.
    inner, outer = round_disc(20 * math.cos(math.pi / 2000) + 1), round_disc(21.0)
    assert inner - 1e-6 <= res.final.audit.track_length <= 1.002 * outer
    assert res.lower_bound.length <= outer


@pytest.mark.parametrize("ch", ["\ufffe", "\uffff", "\ufdd0", "\U0001fffe", "\u061c", "\u202e",
                                "\u2066", "\u200f"])
def test_non_characters_and_every_bidi_control_are_refused_alike(ch):
    with pytest.raises(hp.InputError, match="control character"):
        parse_scenario({"name": f"a{ch}b", "start": [0, 0], "goal": [10, 0],
                        "bounds": [[-1, -1], [11, 1]], "threats": []}, "t")


def test_import_takes_the_plans_cruise_speed(tmp_path, capsys):
    data = _plan_with_fence({"version": 2, "polygons": [], "circles": []})
    data["mission"]["cruiseSpeed"] = 22
    p = tmp_path / "c.plan"
    p.write_text(json.dumps(data))
    assert main(["import", str(p), "--out", str(tmp_path / "s.toml")]) == 0
    assert "cruiseSpeed 22 m/s" in capsys.readouterr().out
    assert hp.load_scenario(tmp_path / "s.toml").vehicle.cruise_speed == 22.0


def test_a_closed_pipe_keeps_the_commands_exit_status(exported):
    # `audit FILE | head`: the reader is gone before the audit prints (its end of the pipe is
    # closed at once, while the command is still starting); the audit's own status (0 for a
    # passing export) must come back, not an error.
    import subprocess
    import sys

    _, _, files = exported
    p = subprocess.Popen([sys.executable, "-m", "hybrid_planner", "audit", str(files["qgc"])],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 0, err
    assert "error" not in err


# --- the lower bound against an independent visibility graph ------------------------------------


def _visibility_length(S, T, region) -> float:
    """Shortest S -> T path avoiding the interior of a polygonal region: Dijkstra over the
    visibility graph of its vertices (shapely for the visibility, nothing of the bound's)."""
    import heapq

    shapely.prepare(region)
    rings = [region] if region.geom_type == "Polygon" else list(region.geoms)
    verts = [np.asarray(S, float), np.asarray(T, float)]
    for poly in rings:
        verts += list(np.asarray(poly.exterior.coords)[:-1])
    pts = np.array(verts)
    i, j = np.triu_indices(len(pts), 1)
    lines = shapely.linestrings(np.stack([pts[i], pts[j]], axis=1))
    free = ~shapely.relate_pattern(lines, region, "T********")
    graph: dict[int, list] = {}
    for a, b in zip(i[free], j[free]):
        w = float(np.linalg.norm(pts[a] - pts[b]))
        graph.setdefault(a, []).append((b, w))
        graph.setdefault(b, []).append((a, w))
    dist, heap = {0: 0.0}, [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == 1:
            return d
        if d > dist.get(u, math.inf):
            continue
        for v, w in graph.get(u, ()):
            if d + w < dist.get(v, math.inf):
                dist[v] = d + w
                heapq.heappush(heap, (d + w, v))
    return math.inf


@pytest.mark.slow
@settings(max_examples=40, deadline=None)
@given(st.integers(3, 12), st.integers(0, 10**6), st.floats(0.0, 0.6), st.floats(0.05, 1.0),
       st.booleans(), st.floats(-3.0, 3.0), st.sampled_from(["none", "touching", "overlapping"]))
def test_the_bound_holds_against_a_visibility_graph(n, seed, wobble, margin, threat_on_vertex, dy,
                                                    second):
    """L* never exceeds the shortest path round a region that holds the grown obstacles
    (circumscribed polygons), and is never far below the one round a region inside them. The
    degenerate cases are drawn on purpose: a threat centred exactly on a zone vertex, tangents
    along edges (regular polygons), S and T level with a vertex."""
    from hybrid_planner.refine.bound import lower_bound
    from hybrid_planner.model.scenario import Constraints, Scenario, Threat, Zone

    poly = _star(n, seed, wobble) if n > 3 else [(40.0, -8.0), (60.0, -8.0), (50.0, 10.0)]
    poly = [(x, y + dy) for x, y in poly]
    P = shapely.Polygon(poly)
    assume(P.is_valid)  # a star whose wobble crosses its own edges is no zone (plan refuses it)
    zones = [Zone("Z", polygon=tuple(poly))]
    if second != "none":
        # A square against the polygon's rightmost vertex: touching it, or across it.
        vx, vy = max(poly)
        lo = vx if second == "touching" else vx - 2.0
        square = ((lo, vy - 3.0), (lo + 6.0, vy - 3.0), (lo + 6.0, vy + 3.0), (lo, vy + 3.0))
        zones.append(Zone("square", polygon=square))
        P = shapely.union_all([P, shapely.Polygon(square)])
    threats = ()
    if threat_on_vertex:
        threats = (Threat("on vertex", "radar", poly[0], 3.0, 1.0),)
    sc = Scenario(name="b", start=(0.0, 0.0), goal=(100.0, 1.0), bounds=((-50, -80), (150, 80)),
                  threats=threats, zones=tuple(zones),
                  constraints=Constraints(clearance_margin=margin, min_segment_length=0.0,
                                          max_track_length=1000.0))
    # Arcs of 16 chords a quarter: the regions still hold (outer) and sit inside (inner) the
    # grown obstacles, 0.12% of the margin apart at most, with a quarter of the vertex pairs
    # of 32 chords.
    q = 16
    grow_out = margin / math.cos(math.pi / (4 * q))

    def region(grow: float, threat_grow: float):
        parts = [P.buffer(grow, quad_segs=q)]
        parts += [shapely.Point(t.center).buffer(t.radius + threat_grow, quad_segs=q) for t in threats]
        return shapely.union_all(parts)

    outer = _visibility_length(sc.start, sc.goal, region(grow_out, (3.0 + margin) /
                                                                  math.cos(math.pi / (4 * q)) - 3.0))
    inner = _visibility_length(sc.start, sc.goal, region(margin, margin))
    bound = lower_bound(sc).length
    assert bound <= outer + 1e-6
    assert bound >= inner - 1e-6 * inner


def test_utf16_kml_from_windows_tools_is_read(tmp_path):
    from hybrid_planner.interop.geofiles import read_airspace

    p = tmp_path / "z.kml"
    text = KML_ZONE.format(ns=' xmlns="http://www.opengis.net/kml/2.2"', extra="")
    p.write_bytes(text.replace('<?xml version="1.0"?>',
                               '<?xml version="1.0" encoding="UTF-16"?>').encode("utf-16"))
    sc = read_airspace(p, start=(47.30, 8.50), goal=(47.40, 8.70))
    assert len(sc.zones) == 1


@pytest.mark.parametrize("name, content, words", [
    ("deep.toml", "a = " + "[" * 100000 + "]" * 100000, "nested too deeply"),
    ("latin1.kml", "<kml><name>caf\xe9</name></kml>".encode("latin-1"), "not UTF-8"),
    ("list.geojson", json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": ["x"], "radius": 10.0},
         "geometry": {"type": "Point", "coordinates": [8.6, 47.35]}}]}), "properties.name"),
])
def test_bad_files_are_one_line_exit_2(tmp_path, capsys, name, content, words):
    p = tmp_path / name
    p.write_bytes(content if isinstance(content, bytes) else content.encode())
    code = main(["plan", str(p), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and words in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists()


# --- missions, not just tracks (SPEC §7) --------------------------------------------------------


def test_via_points_are_passed_in_order_and_certified():
    import dataclasses

    sc = dataclasses.replace(hp.load_scenario(), via=((300.0, 700.0), (700.0, 850.0)))
    res = hp.plan(sc, seed=1)
    a = res.final.audit
    assert a.passed
    vias = [c for c in a.checks if c.constraint == "via"]
    assert len(vias) == 2 and all(c.passed for c in vias)
    # The bound is the sum of the legs' shortest paths: below J, and above the bound without
    # via points (they can only lengthen the way).
    free = hp.plan(hp.load_scenario(), seed=1)
    assert free.lower_bound.length <= res.lower_bound.length <= a.track_length
    assert 0 <= res.gap
    # Turns at the via points are within the limit: the audit's turn check covers every node.
    assert a.max_turn_angle_deg <= sc.constraints.max_turn_angle_deg + 1e-6
    # The same track judged without its second via point's node fails on it.
    skip = np.delete(res.final.nodes, int(vias[1].item.split("node ")[1].rstrip(")")), axis=0)
    assert any(c.constraint == "via" and not c.passed for c in audit_track(sc, skip).checks)



def test_a_planners_via_plan_builds_into_its_own_solver_cache():
    # A Planner's solvers are its own: the legs' and the joint NLP's builds land in its cache,
    # none in the process-wide one (whose entries another scenario's plans would evict).
    import dataclasses

    from hybrid_planner.refine.solvers import SHARED

    sc = dataclasses.replace(hp.load_scenario(), via=((300.0, 700.0), (700.0, 850.0)))
    planner = hp.Planner(sc)
    shared_before = SHARED.builds
    res = planner.plan(seed=1)
    assert res.final.audit.passed
    assert any("whole track with the via nodes fixed" in note for note in res.notes)
    assert planner.solvers.builds > 0 and SHARED.builds == shared_before


_CORNER = """name = "corner"
start = [0.0, 0.0]
goal = [10.0, 10.0]
via = [[10.0, 0.0]]
via_nodes = [4]
bounds = [[-5.0, -5.0], [15.0, 15.0]]
threats = []
[constraints]
min_segment_length = 0.1
max_turn_angle_deg = 40.0
max_track_length = 100.0
clearance_margin = 0.0
[planner]
segments = 8
"""


def _slsqp_corner_optimum(sc) -> float:
    """An independent optimum of the obstacle-free corner: scipy's SLSQP on sum l_i^2 with the
    via node fixed and every turn (the via node's too) within the limit, best of many starts."""
    from scipy.optimize import minimize

    S, V, T = (np.array(p) for p in (sc.start, sc.via[0], sc.goal))
    k, n = sc.via_nodes[0], sc.planner.segments
    cos_t = math.cos(sc.constraints.max_turn_angle)

    def nodes(x):
        inner = x.reshape(-1, 2)
        return np.vstack([S, inner[:k - 1], V, inner[k - 1:], T])

    def turns(x):
        u = np.diff(nodes(x), axis=0)
        lu = np.linalg.norm(u, axis=1)
        return (u[:-1] * u[1:]).sum(1) - cos_t * lu[:-1] * lu[1:]

    rng = np.random.default_rng(0)
    best = math.inf
    for _ in range(20):
        line = np.vstack([np.linspace(S, V, k + 1)[1:-1], np.linspace(V, T, n - k + 1)[1:-1]])
        x0 = (line + rng.normal(0, 0.5, line.shape)).ravel()
        r = minimize(lambda x: (np.diff(nodes(x), axis=0) ** 2).sum(), x0, method="SLSQP",
                     constraints=[{"type": "ineq", "fun": turns}],
                     options={"ftol": 1e-14, "maxiter": 1000})
        if r.success and turns(r.x).min() > -1e-9:
            best = min(best, r.fun)
    return best * sc.cost.w_length


def test_via_legs_are_refined_together_to_the_joint_optimum(tmp_path):
    # A 90-degree corner at the via point with a 40-degree turn limit: leg by leg, the first
    # leg flies straight at it and the second must turn away within the limit; together, the
    # first leg bends early so that the turns are shared. SLSQP on the same problem is the
    # independent reference.
    (tmp_path / "c.toml").write_text(_CORNER)
    sc = hp.load_scenario(tmp_path / "c.toml")
    res = hp.plan(sc, seed=3)
    a = res.final.audit
    assert a.passed and np.array_equal(res.final.nodes[4], [10.0, 0.0])
    assert any("lowered J" in note for note in res.notes)
    reference = _slsqp_corner_optimum(sc)
    assert math.isfinite(reference)
    assert res.final.cost == pytest.approx(reference, rel=1e-6)
    assert res.lower_bound.cost <= res.final.cost


def test_a_leg_that_must_turn_round_gets_the_segments_to_turn_in():
    import dataclasses

    from hybrid_planner.planning.via import share, turning_needs

    # Out to A and back past S: the leg A -> B turns 179.4 deg off the way it is entered, three
    # 60-degree limits' worth, so it needs 4 segments; the others 2 (hand-computed).
    sc = dataclasses.replace(hp.load_scenario(), start=(100.0, 100.0), via=((110.0, 100.0),
                             (100.0, 100.1)), goal=(90.0, 100.1), heading=None)
    assert turning_needs(sc) == [2, 4, 2]
    # Shared by length above those floors: 4 spare, 4/3 each, the last one to the first of
    # the equal remainders.
    assert share(12, [10.0, 10.0, 10.0], least=[2, 4, 2]) == [4, 5, 3]
    out = share(12, [10.0, 1.0, 10.0], least=[2, 4, 2])
    assert sum(out) == 12 and out[1] >= 4 and min(out) >= 2
    assert share(5, [1.0, 1.0], least=[4, 4]) == [4, 4]  # too few: each gets its floor


def test_resample_by_shares_is_hand_checked():
    from hybrid_planner.space.track import resample

    path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 6.0]])  # 10 km round a corner
    assert np.allclose(resample(path, 2), [[0, 0], [4, 1], [4, 6]])
    assert np.allclose(resample(path, 2, [1.0, 4.0]), [[0, 0], [2, 0], [4, 6]])
    # A 3-D path is measured along the ground (its altitudes in m do not lengthen it).
    high = np.column_stack([path, [0.0, 5000.0, 0.0]])
    assert np.allclose(resample(high, 2), resample(path, 2))


def test_via_nodes_are_where_the_scenario_puts_them_and_bad_ones_are_refused(tmp_path):
    import tomllib

    from hybrid_planner.model.scenario import parse_scenario
    from hybrid_planner.planning.via import fixed_nodes

    base = tomllib.loads(_CORNER)
    for via_nodes in ([2], [6]):
        sc = parse_scenario(dict(base, via_nodes=via_nodes))
        res = hp.plan(sc, seed=1)
        assert res.final.audit.passed and fixed_nodes(sc, res.final.nodes)[0] == via_nodes[0]
    for bad, reason in (([1], "at least two segments"), ([7], "at least two segments"),
                        ([4, 5], "2 indices for 1 via points"), (["4"], "integers"),
                        ([True], "integers")):
        with pytest.raises(hp.InputError, match=reason):
            parse_scenario(dict(base, via_nodes=bad))
    with pytest.raises(hp.InputError, match="needs via points"):
        parse_scenario({k: v for k, v in dict(base, via_nodes=[4]).items() if k != "via"})


def _mission_plan(extra_items=()):
    def item(cmd, params, jump, frame=3, alt=None):
        out = {"type": "SimpleItem", "command": cmd, "doJumpId": jump, "frame": frame,
               "params": params, "autoContinue": True}
        if alt is not None:
            out.update(Altitude=alt, AltitudeMode=1)
        return out
    items = [item(22, [0, 0, 0, None, 0, 0, 50], 1, alt=50),
             item(178, [1, 18, -1, 0, 0, 0, 0], 2, frame=2),
             item(16, [0, 0, 0, None, 47.33, 8.58, 120], 3, alt=120),
             item(206, [25, 0, 1, 0, 0, 0, 0], 4, frame=2),
             item(16, [0, 0, 0, None, 47.40, 8.70, 120], 5, alt=120),
             item(206, [0, 0, 1, 0, 0, 0, 0], 6, frame=2),
             *extra_items]
    return {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 22,
                        "hoverSpeed": 7, "globalPlanAltitudeMode": 1,
                        "plannedHomePosition": [47.30, 8.50, 420.5], "items": items},
            "geoFence": {"version": 2, "polygons": [], "circles": [
                {"circle": {"center": [47.36, 8.62], "radius": 1500}, "inclusion": False,
                 "version": 1}]},
            "rallyPoints": {"version": 2, "points": [[47.31, 8.52, 30]]}}


def test_an_imported_mission_comes_back_whole(tmp_path, capsys):
    src = tmp_path / "m.plan"
    src.write_text(json.dumps(_mission_plan()))
    assert main(["import", str(src), "--out", str(tmp_path / "m.toml")]) == 0
    assert "1 intermediate waypoints as via points" in capsys.readouterr().out
    sc = hp.load_scenario(tmp_path / "m.toml")
    assert len(sc.via) == 1 and sc.mission
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "p")]) == 0
    head = (tmp_path / "p" / "report.md").read_text()
    assert "at 22 m/s (the mission's cruiseSpeed)" in head
    assert main(["export", str(tmp_path / "p" / "result.json"), "--format", "qgc",
                 "--out", str(tmp_path / "out.plan")]) == 0
    out = json.loads((tmp_path / "out.plan").read_text())
    m, source = out["mission"], _mission_plan()["mission"]
    for key in ("firmwareType", "vehicleType", "hoverSpeed", "cruiseSpeed", "plannedHomePosition"):
        assert m[key] == source[key], key
    assert out["rallyPoints"] == _mission_plan()["rallyPoints"]
    cmds = [it["command"] for it in m["items"]]
    # Takeoff and speed first; the camera on at the via point, off at T: all where they were.
    assert cmds[:2] == [22, 178] and cmds[-1] == 206
    via_at = next(i for i, it in enumerate(m["items"]) if it["params"][4:6] == [47.33, 8.58])
    assert m["items"][via_at + 1]["command"] == 206
    assert all(it["params"][6] == 120 for it in m["items"][2:-1] if it["command"] == 16)
    assert [it["doJumpId"] for it in m["items"]] == list(range(1, len(m["items"]) + 1))
    capsys.readouterr()
    code, text, _ = audit(capsys, tmp_path / "out.plan")
    assert code == 0 and "audit PASSED" in text


def test_a_mission_whose_rtl_crosses_a_fence_is_refused_at_export(tmp_path, capsys):
    # RTL from T straight back to home runs through the fence circle at (47.36, 8.62).
    rtl = {"type": "SimpleItem", "command": 20, "doJumpId": 7, "frame": 2,
           "params": [0, 0, 0, 0, 0, 0, 0], "autoContinue": True}
    src = tmp_path / "m.plan"
    src.write_text(json.dumps(_mission_plan([rtl])))
    assert main(["import", str(src), "--out", str(tmp_path / "m.toml")]) == 0
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "p")]) == 0
    capsys.readouterr()
    code = main(["export", str(tmp_path / "p" / "result.json"), "--format", "qgc",
                 "--out", str(tmp_path / "out.plan")])
    assert code == 1 and "mission as it would be written" in capsys.readouterr().err
    assert not (tmp_path / "out.plan").exists()


def test_an_rtl_is_judged_to_every_destination_an_autopilot_may_choose(tmp_path, capsys):
    # RTL at T with a rally point just beyond T: the nearest destination, and its leg is clear.
    # Home is the destination when PX4's RTL_TYPE or ArduPilot's RALLY_INCL_HOME say so (not
    # in the file), and the leg T -> home runs through the fence circle's centre: FAIL.
    src = tmp_path / "m.plan"
    src.write_text(json.dumps(_mission_plan()))
    assert main(["import", str(src), "--out", str(tmp_path / "m.toml")]) == 0
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "p")]) == 0
    assert main(["export", str(tmp_path / "p" / "result.json"), "--format", "qgc",
                 "--out", str(tmp_path / "out.plan")]) == 0
    capsys.readouterr()
    plan = json.loads((tmp_path / "out.plan").read_text())
    plan["rallyPoints"]["points"] = [[47.401, 8.701, 30]]
    plan["mission"]["items"].append({"type": "SimpleItem", "command": 20, "doJumpId": 50,
                                     "frame": 2, "params": [0] * 7, "autoContinue": True})
    (tmp_path / "rtl.plan").write_text(json.dumps(plan))
    code, out, err = audit(capsys, tmp_path / "rtl.plan")
    assert code == 1 and "to home" in out and "back to the nearest rally point" in err
    failed = [line for line in out.splitlines() if "FAIL" in line or "to home" in line]
    assert any("RTL mission.items" in line for line in failed)
    # Without the RTL the same mission passes: the failure is the other destination's leg.
    plan["mission"]["items"].pop()
    (tmp_path / "ok.plan").write_text(json.dumps(plan))
    assert audit(capsys, tmp_path / "ok.plan")[0] == 0


def _loop_plan():
    """_mission_plan with a loop: WP A, camera, WP B, DO_JUMP back to A once, then T."""
    plan = _mission_plan()
    items = plan["mission"]["items"]
    wp_b = {"type": "SimpleItem", "command": 16, "doJumpId": 10, "frame": 3, "autoContinue": True,
            "params": [0, 0, 0, None, 47.36, 8.56, 120], "Altitude": 120, "AltitudeMode": 1}
    jump = {"type": "SimpleItem", "command": 177, "doJumpId": 11, "frame": 2,
            "autoContinue": True, "params": [3, 1, 0, 0, 0, 0, 0]}
    items[4:4] = [wp_b, jump]
    return plan


@pytest.mark.slow
def test_a_do_jump_loop_mission_is_exported_pass_by_pass(tmp_path, capsys):
    src = tmp_path / "loop.plan"
    src.write_text(json.dumps(_loop_plan()))
    assert main(["import", str(src), "--out", str(tmp_path / "m.toml"), "--segments", "40"]) == 0
    sc = hp.load_scenario(tmp_path / "m.toml")
    assert len(sc.via) == 4  # A, B, A, B: the loop as flown
    # A reversal at B within the turn limit needs room the default 60 degrees does not give
    # in 40 segments shared by length: this test is about the export, so the limit is eased.
    text = (tmp_path / "m.toml").read_text().replace("max_turn_angle_deg = 60.0",
                                                     "max_turn_angle_deg = 170.0")
    (tmp_path / "m.toml").write_text(text)
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "p")]) == 0
    assert main(["export", str(tmp_path / "p" / "result.json"), "--format", "qgc",
                 "--out", str(tmp_path / "out.plan")]) == 0
    out = json.loads((tmp_path / "out.plan").read_text())
    items = out["mission"]["items"]
    cmds = [it["command"] for it in items]
    assert 177 not in cmds and "written out pass by pass" in out["hybrid_planner"]["mission_note"]
    fixed = [tuple(it["params"][4:6]) for it in items
             if it["command"] == 16 and tuple(it["params"][4:6]) in ((47.33, 8.58), (47.36, 8.56))]
    assert fixed == [(47.33, 8.58), (47.36, 8.56)] * 2
    # The camera item after A is in its place on both passes; the takeoff and speed once.
    after_a = [cmds[i + 1] for i, it in enumerate(items) if tuple(it["params"][4:6]) == (47.33, 8.58)]
    assert after_a == [206, 206] and cmds[:2] == [22, 178] and cmds.count(22) == 1
    capsys.readouterr()
    code, text, _ = audit(capsys, tmp_path / "out.plan")
    assert code == 0 and "audit PASSED" in text


def test_a_do_jump_with_a_boolean_target_is_refused_by_name(tmp_path, capsys):
    plan = _loop_plan()
    plan["mission"]["items"][5]["params"][0] = True  # JSON true is not item 1
    (tmp_path / "bad.plan").write_text(json.dumps(plan))
    assert main(["import", str(tmp_path / "bad.plan"), "--out", str(tmp_path / "m.toml")]) == 2
    assert "mission.items[5].params" in capsys.readouterr().err
    assert not (tmp_path / "m.toml").exists()


@pytest.mark.parametrize("name", ["bad\x01name", "x\u202eyz", "tab\there"])
def test_an_output_path_with_a_control_character_is_refused(tmp_path, capsys, name):
    out = tmp_path / name
    assert main(["plan", "--out", str(out)]) == 2
    assert "control character" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_no_via_takes_only_the_last_waypoint(tmp_path, capsys):
    src = tmp_path / "m.plan"
    src.write_text(json.dumps(_mission_plan()))
    assert main(["import", str(src), "--out", str(tmp_path / "m.toml"), "--no-via"]) == 0
    assert hp.load_scenario(tmp_path / "m.toml").via == ()


def test_a_replan_keeps_only_the_via_points_ahead():
    import dataclasses

    sc = dataclasses.replace(hp.load_scenario(), via=((300.0, 700.0), (700.0, 850.0)))
    planner = hp.Planner(sc)
    res = planner.plan(seed=1)
    from hybrid_planner.planning.via import fixed_nodes

    first_via = fixed_nodes(sc, res.final.nodes)[0]
    new = planner.replan(res, at=first_via + 1)
    assert new.scenario.via == ((700.0, 850.0),)
    assert new.final.audit.passed


def test_popups_in_lat_lon_are_placed_as_in_km(exported, tmp_path, capsys):
    from hybrid_planner.interop.geofiles import read_popups

    sc, nodes, _ = exported
    p = (nodes[8] + nodes[9]) / 2
    lat, lon = latlon_of(sc, p)
    (tmp_path / "km.toml").write_text(f'[[zones]]\nname = "z"\ncenter = [{float(p[0])!r}, {float(p[1])!r}]\n'
                                      'radius = 30.0\n')
    (tmp_path / "ll.toml").write_text(f'[[zones]]\nname = "z"\ncenter_latlon = [{lat!r}, {lon!r}]\n'
                                      'radius_m = 30000.0\n')
    (tmp_path / "ll.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "z", "radius": 30000.0},
         "geometry": {"type": "Point", "coordinates": [lon, lat]}}]}))
    km, ll, gj = (read_popups(str(tmp_path / f), sc)[0] for f in ("km.toml", "ll.toml", "ll.geojson"))
    for other in (ll, gj):
        assert np.allclose(other["center"], km["center"], atol=1e-6)
        # a ground radius of 30 km: grown by the frame's scale there (at most its bound at
        # that distance from the origin, with the ellipsoid's 0.34%), never smaller
        from hybrid_planner.earth.frame import scale_bound

        grow = scale_bound(float(np.linalg.norm(km["center"])) + 30.0) - 1.0
        assert 30.0 <= other["radius"] <= 30.0 * (1 + grow * 1.0034) * (1 + 1e-9)
        assert other["inclusion"] is False


@pytest.fixture(scope="module")
def paper_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["plan", "--out", str(out), "--seed", "3"]) == 0
    return out / "result.json"


def test_the_replan_report_judges_the_previous_track_and_numbers_on(paper_result, tmp_path,
                                                                    capsys):
    data = json.loads(paper_result.read_text())
    nodes = np.array(data["stages"][-1]["nodes"])
    p = (nodes[8] + nodes[9]) / 2  # a pop-up across the previous track, ahead of node 5
    (tmp_path / "pop.toml").write_text(f'[[threats]]\nname = "pop"\nkind = "radar"\n'
                                       f'center = [{float(p[0])!r}, {float(p[1])!r}]\n'
                                       'radius = 20.0\nstrength = 1e9\n')
    code = main(["replan", str(paper_result), "--at", "5", "--add", str(tmp_path / "pop.toml"),
                 "--out", str(tmp_path / "r")])
    assert code == 0
    md = (tmp_path / "r" / "report.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| previous track"))
    assert "**no** (clearance" in row and "pop" in row
    csv_rows = (tmp_path / "r" / "waypoints.csv").read_text().splitlines()
    assert csv_rows[1].startswith("WP5 (UAV)") and csv_rows[2].startswith("WP6")


def test_replan_and_generate_refuse_beyond_their_limits(paper_result, tmp_path, capsys):
    from hybrid_planner.interop.geofiles import MAX_POPUPS

    frag = "".join(f'[[zones]]\nname = "z{i}"\ncenter = [{10 + i}.0, 900.0]\nradius = 0.1\n'
                   for i in range(MAX_POPUPS + 1))
    (tmp_path / "many.toml").write_text(frag)
    capsys.readouterr()
    code = main(["replan", str(paper_result), "--at", "5", "--add",
                 str(tmp_path / "many.toml"), "--out", str(tmp_path / "o")])
    assert code == 2 and f"at most {MAX_POPUPS}" in capsys.readouterr().err
    for args, words in ((["--zones", "1000-1000"], "at most 60 zones"),
                        (["--count", "100000"], "at most 10,000")):
        code = main(["generate", "--seed", "1", "--out", str(tmp_path / "g"), *args])
        assert code == 2 and words in capsys.readouterr().err


def test_batch_summaries_name_a_best_only_when_significant():
    from hybrid_planner.studies.batch.summary import _winners

    def rows(alg, costs):
        return [{"status": "ok", "scenario": "s", "scenario_hash": "0" * 16, "algorithm": alg,
                 "best_cost": c, "refined_cost": c, "refined_passed": True, "seed": k}
                for k, c in enumerate(costs)]
    close = rows("gpso", [10.0, 10.2, 9.9, 10.1]) + rows("pso", [10.05, 10.15, 9.95, 10.0])
    apart = rows("gpso", [10.0, 10.1, 10.2, 10.3, 10.4]) + rows("pso", [20, 21, 22, 23, 24])
    assert _winners(close)["s (00000000)"][0] == "no significant difference"
    best, coarse, seeds = _winners(apart)["s (00000000)"]
    assert best == coarse == "gpso" and seeds == "0, 1, 2, 3, 4"


def test_ctrl_c_in_a_batch_says_what_was_kept_and_how_to_resume(tmp_path, capsys, monkeypatch):
    import hybrid_planner.studies.batch as batch

    def interrupted(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(batch, "execute", interrupted)
    argv = ["batch", str(PAPER), "--runs", "2", "--jobs", "1", "--out", str(tmp_path / "b")]
    monkeypatch.setattr("sys.argv", ["hybrid-planner", *argv])
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 130 and "0 of 6 runs of this study are kept" in err
    assert f"hybrid-planner batch {PAPER} --runs 2" in err


def test_export_simplify_merges_straight_through_waypoints(tmp_path, capsys):
    # A zone beside the way: the track runs straight past it, then bends round nothing.
    (tmp_path / "s.toml").write_text("""name = "straight"
start = [0.0, 0.0]
goal = [100.0, 0.0]
via = [[50.0, 10.0]]
bounds = [[-10.0, -50.0], [110.0, 50.0]]
threats = []
[constraints]
min_segment_length = 0.5
max_turn_angle_deg = 60.0
max_track_length = 300.0
clearance_margin = 0.5
[planner]
segments = 20
[geo]
origin = [47.0, 8.0, 400.0]
""")
    assert main(["plan", str(tmp_path / "s.toml"), "--out", str(tmp_path / "p")]) == 0
    assert main(["export", str(tmp_path / "p" / "result.json"), "--format", "qgc", "--simplify",
                 "--out", str(tmp_path / "t.plan")]) == 0
    err = capsys.readouterr().err
    assert "collinear waypoints merged" in err
    items = json.loads((tmp_path / "t.plan").read_text())["mission"]["items"]
    assert 2 <= len(items) < 20  # the via point and T at least; straight runs merged
    code, out, _ = audit(capsys, tmp_path / "t.plan")
    assert code == 0 and "via 1" in out


def test_the_api_names_a_wrong_argument_and_takes_numpy_numbers():
    sc = hp.load_scenario()
    for args, error in (((sc.to_dict(),), TypeError), ((sc, "1"), TypeError),
                        ((sc, 1.0), TypeError), ((sc, True), TypeError), ((sc, -1), ValueError)):
        with pytest.raises(error):
            hp.plan(*args)
    res = hp.plan(sc, seed=np.int64(2))
    assert res.seed == 2 and type(res.seed) is int
    planner = hp.Planner(sc)
    with pytest.raises(TypeError):
        planner.replan(res, at="5")
    with pytest.raises(TypeError):
        planner.replan(res, at=5, remove="Radar 1")  # one name, not a list of names
    assert planner.replan(res, at=np.int32(5)).final.audit.passed


@settings(max_examples=40, deadline=None)
@given(st.integers(4, 400), st.integers(0, 10**6), st.floats(0.0, 0.6))
def test_convex_parts_of_random_polygons_tile_them(n, seed, wobble):
    """Hertel-Mehlhorn on random star polygons, against shapely: every piece convex, their
    areas summing to the polygon's (no overlap), their union the polygon, and no more pieces
    than the triangulation has triangles."""
    from hybrid_planner.geometry.shapes import convex_parts

    poly = shapely.Polygon(_star(n, seed, wobble))
    parts = [shapely.Polygon(p) for p in convex_parts(poly)]
    assert all(p.convex_hull.area <= p.area * (1 + 1e-9) + 1e-12 for p in parts)
    assert sum(p.area for p in parts) == pytest.approx(poly.area, rel=1e-9)
    assert shapely.union_all(parts).symmetric_difference(poly).area <= 1e-9 * poly.area
    assert len(parts) <= max(1, n - 2)  # never more than the triangles


@pytest.mark.slow
def test_a_replanned_mission_keeps_the_real_home(tmp_path, capsys):
    src = tmp_path / "m.plan"
    src.write_text(json.dumps(_mission_plan()))
    assert main(["import", str(src), "--out", str(tmp_path / "m.toml")]) == 0
    assert main(["plan", str(tmp_path / "m.toml"), "--out", str(tmp_path / "p")]) == 0
    nodes = np.array(json.loads((tmp_path / "p" / "result.json").read_text())
                     ["stages"][-1]["nodes"])
    p = (nodes[-4] + nodes[-3]) / 2  # a pop-up on the last leg, beyond the via point
    (tmp_path / "pop.toml").write_text(f'[[zones]]\nname = "pop"\ncenter = [{float(p[0])!r}, '
                                       f'{float(p[1])!r}]\nradius = 0.3\n')
    # Twice: a re-plan of a re-plan still knows the whole flight from home.
    assert main(["replan", str(tmp_path / "p" / "result.json"), "--at", "3", "--add",
                 str(tmp_path / "pop.toml"), "--out", str(tmp_path / "r1")]) == 0
    assert main(["replan", str(tmp_path / "r1" / "result.json"), "--at", "2",
                 "--out", str(tmp_path / "r2")]) == 0
    history = json.loads((tmp_path / "r2" / "result.json").read_text())["history"]
    assert np.allclose(history[0], hp.load_scenario(tmp_path / "m.toml").start)
    assert main(["export", str(tmp_path / "r2" / "result.json"), "--format", "qgc",
                 "--out", str(tmp_path / "out.plan")]) == 0
    out = json.loads((tmp_path / "out.plan").read_text())["mission"]
    assert out["plannedHomePosition"] == [47.30, 8.50, 420.5]  # not the UAV's position
    assert [it["command"] for it in out["items"][:2]] == [22, 178]  # takeoff and speed kept
    capsys.readouterr()
    code, text, _ = audit(capsys, tmp_path / "out.plan")
    assert code == 0 and "audit PASSED" in text and "pop" in text  # judged with the pop-up


def test_a_fixed_wing_loiter_of_radius_0_is_refused(exported, tmp_path, capsys):
    # Our exports say vehicleType 1 (fixed wing): its loiter radius is the autopilot's, unknown.
    _, _, files = exported

    def loiter(d):
        d["mission"]["items"][3].update(command=17)
        d["mission"]["items"][3]["params"][2] = 0
    code, _, err = audit(capsys, edited(tmp_path, files["qgc"], loiter))
    assert code == 2 and "radius 0" in err and "mission.items[3].params[2]" in err
