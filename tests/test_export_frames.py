"""export --frame (issue 27 §4): a 3-D track's heights AMSL, above home or above the terrain
(MAVLink frame 10, QGC AltitudeMode 4), each judged as the autopilot flies it: a terrain-
frame file is refused exactly when its terrain-following legs break a limit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hybrid_planner.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
JACKSBORO = ROOT / "reports" / "jacksboro" / "result.json"


def planned(result: Path) -> np.ndarray:
    data = json.loads(result.read_text())
    return np.array(data["stages"][-1]["nodes"], float)


def test_terrain_frame_over_jacksboro_is_refused_where_following_climbs_too_steeply(tmp_path, capsys):
    out = tmp_path / "t.plan"
    capsys.readouterr()
    assert main(["export", str(JACKSBORO), "--format", "qgc", "--frame", "terrain", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "max_climb_angle" in err and "terrain frame" in err and not out.exists()
    # Forced, it is written in the terrain frame and the audit of the file fails it the same way.
    assert main(["export", str(JACKSBORO), "--format", "qgc", "--frame", "terrain", "--out", str(out),
                 "--force"]) == 0
    items = json.loads(out.read_text())["mission"]["items"]
    assert {it["frame"] for it in items} == {10} and {it["AltitudeMode"] for it in items} == {4}
    assert main(["audit", str(out), "--quiet"]) == 1


@pytest.mark.parametrize("fmt", ["qgc", "wpl"])
def test_relative_heights_read_back_as_the_planned_amsl(tmp_path, fmt):
    from hybrid_planner.interop.formats import qgc, wpl
    from hybrid_planner.interop.loading import load_scenario
    from hybrid_planner.earth.terrain import terrain_of
    from hybrid_planner.interop.trackio import track_of

    out = tmp_path / f"r.{'plan' if fmt == 'qgc' else 'waypoints'}"
    assert main(["export", str(JACKSBORO), "--format", fmt, "--frame", "relative", "--out", str(out)]) == 0
    nodes = planned(JACKSBORO)
    sc = load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    home = float(terrain_of(sc).height(nodes[:1, :2])[0])
    if fmt == "qgc":
        items = json.loads(out.read_text())["mission"]["items"]
        assert {it["frame"] for it in items} == {3}
        assert np.allclose([it["params"][6] for it in items], nodes[:, 2] - home, atol=1e-3)
        air = qgc.read(out.read_text(), str(out))
    else:
        rows = [r.split("\t") for r in out.read_text().splitlines()[2:]]
        assert {int(r[2]) for r in rows} == {3}
        assert np.allclose([float(r[10]) for r in rows], nodes[:, 2] - home, atol=1e-3)
        air = wpl.read(out.read_text(), str(out))
    track = track_of(air, sc)
    assert np.abs(track.nodes[-len(nodes):, 2] - nodes[:, 2]).max() < 2e-3
    assert main(["audit", str(out), "--scenario", str(ROOT / "scenarios" / "jacksboro.toml"),
                 "--quiet"]) == 0


def test_terrain_frame_passes_where_following_holds_every_limit(tmp_path):
    # Over a plane the terrain-following legs are the planned straight lines: it passes.
    import hybrid_planner as hp
    from hybrid_planner.io import write_json
    from hybrid_planner.planning.pipeline import result_json

    from test_dem_tiles import scenario, write_tiles

    write_tiles(tmp_path / "tiles")
    sc = scenario("tiles", tmp_path)
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed
    result = tmp_path / "result.json"
    write_json(result, result_json(res))
    out = tmp_path / "t.waypoints"
    assert main(["export", str(result), "--format", "wpl", "--frame", "terrain", "--out", str(out)]) == 0
    rows = [r.split("\t") for r in out.read_text().splitlines()[2:]]
    assert {int(r[2]) for r in rows} == {10}
    from hybrid_planner.earth.terrain import terrain_of

    nodes = res.final.nodes
    agl = nodes[:, 2] - terrain_of(sc).height(nodes[:, :2])
    assert np.allclose([float(r[10]) for r in rows], agl, atol=1e-3)


def test_frame_where_it_does_not_apply_is_refused(tmp_path, capsys):
    paper = ROOT / "reports" / "paper" / "result.json"
    capsys.readouterr()
    assert main(["export", str(paper), "--format", "qgc", "--frame", "terrain", "--origin", "47,8,400",
                 "--out", str(tmp_path / "p.plan")]) == 2
    assert "--frame" in capsys.readouterr().err
    assert main(["export", str(JACKSBORO), "--format", "geojson", "--frame", "relative",
                 "--out", str(tmp_path / "j.geojson")]) == 2
    assert not list(tmp_path.iterdir())


def test_the_kml_opens_as_a_3d_scene_with_styles_and_volumes(tmp_path):
    import xml.etree.ElementTree as ET

    from hybrid_planner.interop.loading import load_scenario
    from hybrid_planner.earth.terrain import terrain_of

    out = tmp_path / "j.kml"
    assert main(["export", str(JACKSBORO), "--format", "kml", "--out", str(out)]) == 0
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(out).getroot()
    styles = {s.get("id") for s in root.iter("{http://www.opengis.net/kml/2.2}Style")}
    assert {"track", "threat", "nofly", "fence", "waypoint"} <= styles
    marks = root.findall(".//k:Placemark", ns)
    for pm in marks:  # every placemark drawn in a style the file defines
        assert pm.find("k:styleUrl", ns).text.lstrip("#") in styles
    track = next(pm for pm in marks if pm.find("k:name", ns).text == "track")
    line = track.find("k:LineString", ns)
    assert line.find("k:extrude", ns).text == "1" and line.find("k:altitudeMode", ns).text == "absolute"
    sc = load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    threats = [pm for pm in marks if pm.find("k:styleUrl", ns).text == "#threat"]
    assert len(threats) == len(sc.threats)
    for pm in threats:  # volumes from the ground to the band's top
        poly = pm.find("k:Polygon", ns)
        assert poly.find("k:extrude", ns).text == "1"
        assert poly.find("k:altitudeMode", ns).text == "relativeToGround"
        heights = {float(c.split(",")[2]) for c in
                   poly.find(".//k:coordinates", ns).text.split()}
        assert heights == {sc.altitude.max_agl}
    nodes = planned(JACKSBORO)
    agl = nodes[:, 2] - terrain_of(sc).height(nodes[:, :2])
    wp = next(pm for pm in marks if pm.find("k:name", ns).text == "WP3")
    assert wp.find("k:description", ns).text == \
        f"{nodes[3, 2]:.1f} m AMSL, {agl[3]:.1f} m above the terrain"
    # The file still audits as the track it carries.
    assert main(["audit", str(out), "--quiet"]) == 0


def test_geojson_features_carry_simplestyle(tmp_path):
    out = tmp_path / "j.geojson"
    assert main(["export", str(JACKSBORO), "--format", "geojson", "--out", str(out)]) == 0
    feats = json.loads(out.read_text())["features"]
    track = next(f for f in feats if f["properties"]["kind"] == "track")
    assert track["properties"]["stroke"] == "#ffff00" and track["properties"]["stroke-width"] == 3
    assert all("marker-color" in f["properties"] for f in feats if f["properties"]["kind"] == "waypoint")
    threats = [f for f in feats if f["geometry"]["type"] == "Polygon" and not f["properties"].get("zone")]
    assert threats and all(f["properties"]["fill"] == "#ff0000" for f in threats)
    assert main(["audit", str(out), "--quiet"]) == 0
