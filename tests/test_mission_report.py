"""What a mission planner reads: the waypoint table by hand, true bearings against
geographiclib, the cruise speed, and the geo report as Chromium draws it at 1,400 px."""

import json
import shutil
import subprocess

import numpy as np
import pytest
import tomllib

from hybrid_planner.report.waypoints import clock, table_rows, waypoints
from hybrid_planner.model.scenario import parse_scenario

from conftest import ROOT, small_scenario_text, cli

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars"]


def _scenario(extra=""):
    return parse_scenario(tomllib.loads(small_scenario_text() + extra), "t.toml")


def test_waypoint_table_by_hand():
    sc = _scenario("\n[vehicle]\ncruise_speed = 10.0\n")
    nodes = np.array([[0.0, 0.0], [0.0, 10.0], [10.0, 10.0], [10.0, 20.0]])
    wps = waypoints(sc, nodes)
    assert [w.name for w in wps] == ["S", "WP1", "WP2", "T"]
    assert [w.leg for w in wps] == [0.0, 10.0, 10.0, 10.0]
    assert [w.bearing for w in wps] == [0.0, 90.0, 0.0, None]  # grid bearings: north, east, north
    assert [w.turn for w in wps] == [0.0, -90.0, 90.0, 0.0]  # right, then left
    assert [w.to_go for w in wps] == [30.0, 20.0, 10.0, 0.0]
    assert [w.eta for w in wps] == [0.0, 1000.0, 2000.0, 3000.0]  # 10 km at 10 m/s: 1000 s
    rows = table_rows(wps)
    assert rows[1][7] == "R 90.0" and rows[2][7] == "L 90.0" and rows[3][9] == clock(3000) == "0:50:00"


def test_true_bearings_match_geographiclib(paper):
    from geographiclib.geodesic import Geodesic

    nodes = np.array([[5.0, 5.0], [300.0, 100.0], [500.0, 800.0], [1023.0, 1023.0]])
    wps = waypoints(paper, nodes)
    for a, b in zip(wps, wps[1:]):
        g = Geodesic.WGS84.Inverse(a.lat, a.lon, b.lat, b.lon)
        assert a.bearing == pytest.approx(g["azi1"] % 360.0, abs=1e-6)


@pytest.mark.parametrize("speed", ["0.0", "-3.0", "nan", "inf", '"fast"'])
def test_bad_cruise_speed_is_bad_input(tmp_path, speed):
    p = tmp_path / "s.toml"
    p.write_text(small_scenario_text() + f"\n[vehicle]\ncruise_speed = {speed}\n")
    proc = cli("plan", str(p), "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and "vehicle.cruise_speed" in proc.stderr
    assert proc.stderr.count("\n") == 1 and not (tmp_path / "o").exists()


@pytest.mark.slow
def test_cruise_speed_reaches_report_csv_and_qgc(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(small_scenario_text() + "\n[geo]\norigin = [47.0, 8.0, 400.0]\n"
                 "\n[vehicle]\ncruise_speed = 20.0\n")
    out = tmp_path / "o"
    run = cli
    planned = run("plan", p, "--out", out)
    assert planned.returncode == 0
    data = json.loads((out / "result.json").read_text())
    length = data["stages"][-1]["audit"]["track_length"]
    time_text = f"{clock(length * 1000 / 20.0)} at 20 m/s"
    assert time_text in (out / "report.md").read_text()
    assert time_text in planned.stdout  # the command's line says what the report says
    csv = (out / "waypoints.csv").read_text().splitlines()
    assert float(csv[-1].split(",")[-1]) == pytest.approx(length * 1000 / 20.0, abs=0.1)
    assert run("export", out / "result.json", "--format", "qgc", "--out", tmp_path / "m.plan").returncode == 0
    assert json.loads((tmp_path / "m.plan").read_text())["mission"]["cruiseSpeed"] == 20.0


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not installed")
def test_geo_report_is_drawn_at_1400px(tmp_path):
    from PIL import Image

    scen = tmp_path / "z.toml"
    scen.write_text((ROOT / "scenarios" / "paper.toml").read_text()
                    + '\n[[zones]]\nname = "R-12"\npolygon = [[400.0, 300.0], [560.0, 300.0], '
                      '[560.0, 420.0], [480.0, 340.0], [400.0, 420.0]]\n'
                      "\n[vehicle]\ncruise_speed = 25.0\n")
    out = tmp_path / "plan"
    p = cli("plan", str(scen), "--out", str(out))
    assert p.returncode == 0, p.stderr
    shot = tmp_path / "shot.png"
    subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                    "--window-size=1400,5200", f"--screenshot={shot}", (out / "report.html").as_uri()],
                   capture_output=True, timeout=120)
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    assert img.shape[1] == 1400

    def count(rgb, tol=12, rows=slice(None)):
        return int((np.abs(img[rows] - rgb).sum(axis=2) < tol).sum())

    # The map: threat discs (#fdd), the zone (#dde3f0), the refined track (#d62728) and the
    # graticule of meridians and parallels (#7a8) drawn in the first screenful.
    top = slice(0, 1400)
    assert count([255, 221, 221], rows=top) > 5000
    assert count([221, 227, 240], rows=top) > 500
    assert count([214, 39, 40], 60, rows=top) > 500
    assert count([119, 170, 136], 80, rows=top) > 200
    # The waypoint table below the map: its header row (#f3f3f3) is drawn across many cells.
    header = np.nonzero((np.abs(img - [243, 243, 243]).sum(axis=2) < 4).sum(axis=1) > 300)[0]
    assert len(header) > 10, "no table header drawn"
    # The figures: the convex stage's blue (#1f77b4) appears in the charts far below the map.
    low = slice(2600, None)
    assert count([31, 119, 180], 40, rows=low) > 300
    assert shot.stat().st_size > 10_000
