"""Every altitude convention judged as flown (issue 25): QGC AltitudeMode 1-4 (the `Altitude`
QGC shows and sends again beside params[6] and the frame), MAVLink's terrain frame 10 in .plan
and WPL (legs held above the terrain, judged over it), KML absolute / relativeToGround /
clampToGround, CSV with altitudes. The terrain-frame leg is checked against the DEM read
another way (tests/dem_reference.py), brute-force sampled."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import hybrid_planner as hp
from dem_reference import SourceSurface
from hybrid_planner.cli.main import main
from hybrid_planner.interop.trackio import audit_file, read_track
from test_terrain import hill_result, hill_scenario  # noqa: F401  (the fixture)


def _export(hill_result, name, fmt="qgc"):
    d, path, data = hill_result
    out = d / name
    assert main(["export", str(d / "out" / "result.json"), "--format", fmt, "--out", str(out),
                 "--force"]) == 0
    return out


def _edited_plan(hill_result, name, edit):
    out = _export(hill_result, name)
    plan = json.loads(out.read_text())
    for item in plan["mission"]["items"]:
        if "AltitudeMode" in item:
            edit(item)
    out.write_text(json.dumps(plan))
    return out, plan


@pytest.mark.slow
def test_as_exported_every_mode_agrees_and_passes(hill_result):
    track = read_track(_export(hill_result, "as.plan"))
    assert track.shown_heights is None and track.following is None
    assert audit_file(track).passed


def test_amsl_mode_judges_the_altitude_qgc_shows(hill_result):
    """AltitudeMode 2 (AMSL): QGC sends `Altitude` as the AMSL altitude. Lowered 300 m with
    params[6] left as it was, the audit fails on what QGC would fly."""
    def edit(item):
        item["AltitudeMode"] = 2
        item["Altitude"] = item["params"][6]
    out, plan = _edited_plan(hill_result, "amsl.plan", edit)
    assert audit_file(read_track(out)).passed  # consistent: what it shows is what it flies
    plan["mission"]["items"][5]["Altitude"] -= 300.0
    out.write_text(json.dumps(plan))
    audit = audit_file(read_track(out))
    assert not audit.passed
    assert [c for c in audit.failures() if "altitudes the file shows" in c.item
            and c.constraint == "min_agl"]


def test_relative_mode_flies_the_altitude_above_home(hill_result):
    """The exported mission switched to AltitudeMode 1: QGC flies its `Altitude` column (the
    heights above the terrain, 30-150 m) above home, which over the hill is inside it."""
    def edit(item):
        item["AltitudeMode"] = 1
    out, _ = _edited_plan(hill_result, "relative.plan", edit)
    audit = audit_file(read_track(out))
    assert not audit.passed
    failed = [c for c in audit.failures() if "altitudes the file shows" in c.item]
    assert {c.constraint for c in failed} & {"min_agl", "max_climb_angle", "max_descent_angle"}


def test_each_altitude_check_is_listed_once_with_shown_and_flown_side_by_side(hill_result):
    """The AMSL edit above: the flown heights (params[6]) pass and one shown height is 300 m
    lower. Each altitude check of a segment appears once, naming both values; its verdict is
    the worse one's, recomputed here from the two audits run apart."""
    import re

    from hybrid_planner.checks.audit import ALTITUDE_CHECKS

    def edit(item):
        item["AltitudeMode"] = 2
        item["Altitude"] = item["params"][6]
    out, plan = _edited_plan(hill_result, "amsl-once.plan", edit)
    plan["mission"]["items"][5]["Altitude"] -= 300.0
    out.write_text(json.dumps(plan))
    track = read_track(out)
    audit = audit_file(track)
    keys = [(c.constraint, int(re.match(r"segment (\d+)", c.item).group(1)))
            for c in audit.checks if c.constraint in ALTITUDE_CHECKS]
    assert len(keys) == len(set(keys))  # once each
    flown = hp.audit_track(track.scenario, track.nodes)
    shown = hp.audit_track(track.scenario, np.column_stack([track.nodes[:, :2],
                                                            track.shown_heights]))
    both = 0
    for c in audit.checks:
        if c.constraint not in ALTITUDE_CHECKS:
            continue
        k = int(re.match(r"segment (\d+)", c.item).group(1))
        pair = [next((x for x in a.checks if x.constraint == c.constraint
                      and re.match(rf"segment {k}\b", x.item)), None) for a in (flown, shown)]
        if None in pair:  # a climb as flown that the file shows as a descent: one side only
            assert "as flown" not in c.item
            continue
        both += 1
        assert "as flown" in c.item and "at the altitudes the file shows" in c.item
        assert c.margin == min(p.margin for p in pair)
        assert c.passed == all(p.passed for p in pair)
    assert both >= len(track.nodes) - 1  # the band of every segment, at least
    assert not audit.passed and flown.passed


def _terrain_frame(item):
    item["AltitudeMode"] = 4
    item["frame"] = 10
    item["params"][6] = item["Altitude"]
    item["AMSLAltAboveTerrain"] = None


def test_terrain_frame_legs_are_judged_over_the_terrain(hill_result):
    """Every item in MAVLink's terrain frame (QGC AltitudeMode 4): the autopilot holds the
    height above the terrain along each leg, so each leg's flight-path angle is the terrain's
    slope under it plus the height's own change. The audit's steepest angles and lengths are
    checked against the DEM read another way, sampled every half metre."""
    d, path, data = hill_result
    out, plan = _edited_plan(hill_result, "terrain.plan", _terrain_frame)
    track = read_track(out)
    assert track.following is not None and track.following.all()
    audit = audit_file(track)
    rows = audit.altitudes
    sc = hp.load_scenario(path)
    ref = SourceSurface(d / "hill.tif", *sc.geo.origin[:2])
    nodes = track.nodes
    for r, p, q in zip(rows, nodes[:-1], nodes[1:]):
        assert r.following
        length_m = float(np.hypot(*(q[:2] - p[:2]))) * 1000
        t = np.linspace(0, 1, max(int(length_m / 0.5), 1) + 1)
        xy = p[:2] + t[:, None] * (q[:2] - p[:2])
        ground = ref.height(xy)
        a0, a1 = p[2] - ground[0], q[2] - ground[-1]
        z = ground + a0 + t * (a1 - a0)
        slope = np.diff(z) / np.diff(t * length_m)
        up, down = math.degrees(math.atan(slope.max())), math.degrees(math.atan(-slope.min()))
        assert r.climb_deg >= up - 1e-6 and r.climb_deg <= up + 0.5
        assert r.descent_deg >= down - 1e-6 and r.descent_deg <= down + 0.5
        assert r.lowest_agl == pytest.approx(min(a0, a1), abs=0.01)
        sampled = float(np.sum(np.hypot(np.diff(t * length_m), np.diff(z)))) / 1000
        assert r.length_km == pytest.approx(sampled, rel=1e-5)
    # The hill's flanks are steeper than 12 degrees: a constant height above them is too.
    steepest = max(max(r.climb_deg, r.descent_deg) for r in rows)
    assert steepest > 12.0
    assert not audit.passed
    assert [c for c in audit.failures() if "terrain frame" in c.item
            and c.constraint in ("max_climb_angle", "max_descent_angle")]


def test_terrain_frame_rows_of_a_waypoint_file_are_judged_over_the_terrain(hill_result, tmp_path):
    d, path, data = hill_result
    out = _export(hill_result, "t.waypoints", fmt="wpl")
    sc = hp.load_scenario(path)
    straight = audit_file(read_track(out, scenario=sc), sc)
    assert straight.passed
    from hybrid_planner.earth.terrain import terrain_of

    terrain = terrain_of(sc)
    lines = out.read_text().splitlines()
    rows, written = [], []
    for k, line in enumerate(lines):
        cols = line.split("\t")
        if k >= 2 and len(cols) == 12:  # waypoints after home: to frame 10, height above terrain
            from hybrid_planner.earth.frame import Origin, to_local

            xy = to_local(np.array([float(cols[8])]), np.array([float(cols[9])]), Origin(*sc.geo.origin))
            cols[2] = "10"
            cols[10] = f"{float(cols[10]) - float(terrain.height(xy)[0]):.3f}"
            written.append(float(cols[10]))
        rows.append("\t".join(cols))
    edited = tmp_path / "terrain.waypoints"
    edited.write_text("\n".join(rows) + "\n")
    track = read_track(edited, scenario=sc)
    assert track.following is not None and track.following[1:].all()
    audit = audit_file(track, sc)
    # Each followed leg's band is its ends' heights above the terrain, which are the numbers
    # written in the rows (whatever the terrain does between them).
    nodes = track.nodes
    agl = nodes[:, 2] - terrain.height(nodes[:, :2])
    followed = [r for r in audit.altitudes if r.following]
    assert len(followed) >= len(written) - 1
    for r in followed:
        a, b = agl[r.segment - 1], agl[r.segment]
        assert r.lowest_agl == pytest.approx(min(a, b), abs=1e-6)
        assert r.highest_agl == pytest.approx(max(a, b), abs=1e-6)
    assert all(min(abs(v - w) for w in written) < 1e-6 for v in agl[-len(written):])
    assert [c for c in audit.checks if "terrain frame" in c.item]


def test_kml_relative_to_ground_reads_heights_above_the_terrain(hill_result, tmp_path):
    d, path, data = hill_result
    out = _export(hill_result, "t.kml", fmt="kml")
    text = out.read_text()
    assert "<altitudeMode>absolute</altitudeMode>" in text
    sc = hp.load_scenario(path)
    from hybrid_planner.earth.terrain import terrain_of

    planned = np.array(data["stages"][-1]["nodes"])
    agl = planned[:, 2] - terrain_of(sc).height(planned[:, :2])
    absolute = read_track(out)
    # The same file with the track's altitudes above the terrain, relativeToGround.
    import re

    def relative(m):
        coords = m.group(1).split()
        assert len(coords) == len(agl)
        return "<coordinates>" + " ".join(
            ",".join(c.split(",")[:2] + [f"{h:.3f}"]) for c, h in zip(coords, agl)) + "</coordinates>"

    start = text.index("<name>track</name>")
    head, tail = text[:start], text[start:]
    tail = re.sub(r"<coordinates>(.*?)</coordinates>", relative, tail, count=1, flags=re.S)
    tail = tail.replace("<altitudeMode>absolute</altitudeMode>",
                        "<altitudeMode>relativeToGround</altitudeMode>", 1)
    rel = tmp_path / "rel.kml"
    rel.write_text(head + tail)
    track = read_track(rel)
    assert np.abs(track.nodes[:, 2] - absolute.nodes[:, 2]).max() < 0.01
    assert audit_file(track).passed
    clamp = tmp_path / "clamp.kml"
    clamp.write_text(head + tail.replace("relativeToGround", "clampToGround", 1))
    assert main(["audit", str(clamp)]) == 2
    # Google Earth's gx:altitudeMode: relativeToSeaFloor is above the ground over land (this
    # hill is all land); clampToSeaFloor, like clampToGround, gives no altitude.
    gx = 'xmlns:gx="http://www.google.com/kml/ext/2.2" '
    sea = tmp_path / "sea.kml"
    sea.write_text((head + tail.replace("<altitudeMode>relativeToGround</altitudeMode>",
                                        "<gx:altitudeMode>relativeToSeaFloor</gx:altitudeMode>", 1)
                    ).replace("<kml ", "<kml " + gx, 1))
    over_land = read_track(sea)
    assert np.abs(over_land.nodes[:, 2] - absolute.nodes[:, 2]).max() < 0.01
    assert audit_file(over_land).passed
    floor = tmp_path / "floor.kml"
    floor.write_text(sea.read_text().replace("relativeToSeaFloor", "clampToSeaFloor", 1))
    assert main(["audit", str(floor)]) == 2


def test_kml_relative_to_sea_floor_over_the_sea_is_refused_by_name(tmp_path, capsys):
    """Over a DEM at sea level (0 m: SRTM's sea) the sea floor is not known: a height above it
    cannot be judged, and is refused in one line naming the vertex and the mode."""
    import rasterio
    from rasterio.transform import from_origin

    from hybrid_planner.earth.frame import Origin, to_geodetic

    step = 1 / 1200
    with rasterio.open(tmp_path / "sea.tif", "w", driver="GTiff", height=200, width=200,
                       count=1, dtype="float32", crs="EPSG:4326",
                       transform=from_origin(7.42, 46.58, step, step)) as dst:
        dst.write(np.zeros((200, 200), "float32"), 1)
    (tmp_path / "s.toml").write_text(
        'name = "sea"\nstart = [-3.0, 0.0]\ngoal = [3.0, 0.0]\nbounds = [[-5.0, -5.0], [5.0, 5.0]]'
        '\n\n[constraints]\nmin_segment_length = 0.1\nmax_track_length = 40.0\n'
        'clearance_margin = 0.1\n\n[geo]\norigin = [46.5, 7.5, 0.0]\n\n[terrain]\n'
        'dem = "sea.tif"\n\n[altitude]\nmin_agl = 30.0\nmax_agl = 150.0\n')
    lat, lon = to_geodetic(np.array([[-3.0, 0.0], [0.0, 0.5], [3.0, 0.0]]), Origin(46.5, 7.5, 0.0))
    coords = " ".join(f"{b:.9f},{a:.9f},50" for a, b in zip(lat, lon))
    (tmp_path / "t.kml").write_text(
        '<kml xmlns="http://www.opengis.net/kml/2.2" xmlns:gx="http://www.google.com/kml/ext/'
        '2.2"><Document><Placemark><name>track</name><LineString><gx:altitudeMode>'
        f'relativeToSeaFloor</gx:altitudeMode><coordinates>{coords}</coordinates></LineString>'
        '</Placemark></Document></kml>')
    assert main(["audit", str(tmp_path / "t.kml"), "--scenario", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "LineString vertex 0" in err[0] and "relativeToSeaFloor" in err[0]
    assert "sea floor is not known" in err[0]


def test_csv_with_altitudes_is_audited_in_3d(hill_result, tmp_path, capsys):
    d, path, data = hill_result
    planned = np.array(data["stages"][-1]["nodes"])
    xyz = tmp_path / "t.csv"
    xyz.write_text("x,y,z\n" + "\n".join(f"{float(x)!r},{float(y)!r},{float(z)!r}" for x, y, z in planned))
    assert main(["audit", str(xyz), "--scenario", str(path), "--quiet"]) == 0
    sc = hp.load_scenario(path)
    from hybrid_planner.earth.frame import Origin, to_geodetic

    lat, lon = to_geodetic(planned[:, :2], Origin(*sc.geo.origin))
    lla = tmp_path / "g.csv"
    lla.write_text("lon,lat,alt\n" + "\n".join(f"{a:.10f},{b:.10f},{z!r}"
                                               for a, b, z in zip(lon, lat, planned[:, 2].tolist())))
    assert main(["audit", str(lla), "--scenario", str(path), "--quiet"]) == 0
    low = tmp_path / "low.csv"
    low.write_text("x,y,z\n" + "\n".join(f"{float(x)!r},{float(y)!r},{float(z) - 200!r}" for x, y, z in planned))
    assert main(["audit", str(low), "--scenario", str(path), "--quiet"]) == 1
    ragged = tmp_path / "r.csv"
    ragged.write_text("x,y,z\n1,2,3\n4,5\n")
    assert main(["audit", str(ragged), "--scenario", str(path)]) == 2
    assert "line 3" in capsys.readouterr().err


def test_an_altitude_mode_without_an_altitude_is_refused_not_judged_by_params(hill_result, capsys):
    """QGC reads a null `Altitude` as NaN and would send no altitude: judging the file by its
    params[6] alone would pass a mission QGroundControl cannot fly as written."""
    def edit(item):
        if item.get("command") == 16:
            item["Altitude"] = None
    out, _ = _edited_plan(hill_result, "null.plan", edit)
    capsys.readouterr()
    assert main(["audit", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Altitude: is not a number" in err[0]
