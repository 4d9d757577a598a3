"""Missions over terrain (issue 27 §2-3): via points over the DEM, and segments = "auto".

Each plan that passes is checked against the independent reference (tests/dem_reference.py:
jacksboro.tif read whole by rasterio, sampled every metre along each segment)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import hybrid_planner as hp
from hybrid_planner.errors import InputError
from hybrid_planner.model.scenario import parse_scenario, scenario_to_toml

from dem_reference import SourceSurface

ROOT = Path(__file__).resolve().parents[1]
JACKSBORO = ROOT / "scenarios" / "terrain" / "jacksboro.tif"


def jacksboro(**planner):
    import tomllib

    data = tomllib.loads((ROOT / "scenarios" / "jacksboro.toml").read_text())
    data["terrain"]["dem"] = str(JACKSBORO)
    data["planner"].update(planner)
    return data


@pytest.mark.slow
def test_a_via_point_over_jacksboro_passes_the_exact_audit_and_the_dem():
    data = jacksboro(segments="auto")
    data["via"] = [[-2.0, -2.0]]
    sc = parse_scenario(data, "via.toml")
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed and res.final.audit.flyable
    nodes = res.final.nodes
    # The via point is a node, at the band's middle above the terrain there.
    k = int(np.argmin(np.linalg.norm(nodes[:, :2] - [-2.0, -2.0], axis=1)))
    assert np.linalg.norm(nodes[k, :2] - [-2.0, -2.0]) < 1e-6 and 0 < k < len(nodes) - 1
    ref = SourceSurface(JACKSBORO, *sc.geo.origin[:2])
    assert nodes[k, 2] - ref.height(nodes[k:k + 1, :2])[0] == pytest.approx(90.0, abs=0.01)
    lo, hi = ref.agl_range(nodes, step_m=1.0)
    assert lo >= sc.altitude.min_agl and hi <= sc.altitude.max_agl
    # The turn at the via point holds the limit (the second leg starts from the first's heading).
    u, v = nodes[k, :2] - nodes[k - 1, :2], nodes[k + 1, :2] - nodes[k, :2]
    turn = np.degrees(np.arccos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1, 1)))
    assert turn <= sc.constraints.max_turn_angle_deg + 1e-6
    # Each leg's count was the planner's: the notes say which it tried.
    assert any('segments = "auto"' in n for n in res.notes)


@pytest.mark.slow
def test_auto_segments_adds_segments_until_the_band_holds():
    # 10 fixed segments cannot hold Jacksboro's band; "auto" from 10 grows until one passes.
    from dataclasses import replace

    fixed = parse_scenario(jacksboro(segments=10), "j10.toml")
    assert not hp.plan(fixed, seed=1).final.audit.passed
    auto = replace(fixed, planner=replace(fixed.planner, auto_segments=True))
    res = hp.plan(auto, seed=1)
    assert res.final.audit.passed
    assert len(res.final.nodes) - 1 > 10
    assert res.notes[0].startswith('Segments chosen by the planner (segments = "auto"): tried 10, ')
    lo, _ = SourceSurface(JACKSBORO, *auto.geo.origin[:2]).agl_range(res.final.nodes, step_m=1.0)
    assert lo >= 30.0


@pytest.mark.slow
def test_jacksboro_with_an_80_to_120_m_band_passes_with_auto_segments():
    # Issue 27's case: a 40 m band over Jacksboro's ridges. It failed at every count up to 96:
    # the 3-D NLP's answers broke the turn and segment limits by up to 1e-5 km (Ipopt's default
    # constraint tolerance, where the 2-D NLP asks for 1e-10), and the audit refused them.
    data = jacksboro(segments="auto")
    data["altitude"].update(min_agl=80.0, max_agl=120.0, start_agl=100.0, goal_agl=100.0)
    sc = parse_scenario(data, "jb80.toml")
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed and res.final.audit.flyable, res.notes
    assert res.notes[0].endswith("passes.")
    lo, hi = SourceSurface(JACKSBORO, *sc.geo.origin[:2]).agl_range(res.final.nodes, step_m=1.0)
    assert lo >= 80.0 - 0.01 and hi <= 120.0 + 0.01  # the DEM's own surface, every metre


@pytest.mark.slow
def test_a_climb_steeper_than_the_limit_is_flown_as_a_switchback_within_the_budget(tmp_path):
    # A 600 m ramp over 2 km (16.7 degrees) between S and T 5 km apart, a 5 degree limit: the
    # climb needs 6.9 km of track on the ramp, so the straight 5 km cannot fly it; the track
    # winds up the ramp inside L_max. (A 1,200 m ramp over 4 km failed at every count up to
    # 96, on turns over the limit by 0.0015 degrees: the 3-D NLP's constraint tolerance.
    # It now passes at 96 in 29 s, too long for this suite.)
    import rasterio
    from rasterio.transform import from_origin

    step, west, north = 1 / 1200, 7.39, 46.58
    glon, glat = np.meshgrid(west + step / 2 + step * np.arange(264),
                             north - step / 2 - step * np.arange(200))
    ramp = 300.0 + 600.0 * np.clip(((glon - 7.5) * 76.6 + 1.0) / 2.0, 0.0, 1.0)
    dem = tmp_path / "ramp.tif"
    with rasterio.open(dem, "w", driver="GTiff", height=200, width=264, count=1,
                       dtype="float32", crs="EPSG:4326",
                       transform=from_origin(west, north, step, step)) as out:
        out.write(ramp.astype("float32"), 1)
    sc = parse_scenario({
        "name": "ramp", "start": [-2.5, 0.0], "goal": [2.5, 0.0],
        "bounds": [[-7.0, -6.0], [7.0, 6.0]], "threats": [],
        "constraints": {"min_segment_length": 0.2, "max_track_length": 20.0,
                        "clearance_margin": 0.1, "max_turn_angle_deg": 60.0},
        "planner": {"segments": 48}, "geo": {"origin": [46.5, 7.5, 0.0]},
        "terrain": {"dem": str(dem)},
        "altitude": {"min_agl": 30.0, "max_agl": 150.0, "max_climb_deg": 5.0,
                     "max_descent_deg": 5.0}}, str(tmp_path / "ramp.toml"))
    res = hp.plan(sc, seed=1)
    audit = res.final.audit
    assert audit.passed and audit.flyable, res.notes
    # The NLP's own answer: S and T at min_agl (the default) sit on the band's very edge, and
    # the exact profile no longer takes that rounding for a failure (it was the NLP's last
    # iterate, the stage "failed").
    assert res.final.status.name == "OPTIMAL" and not any("last iterate" in n for n in res.notes)
    nodes = res.final.nodes
    ground_km = float(np.hypot(*np.diff(nodes[:, :2], axis=0).T).sum())
    assert 600.0 / 1000.0 / math.tan(math.radians(5.0)) < ground_km <= 20.0
    climbs = np.degrees(np.arctan2(np.diff(nodes[:, 2]) / 1000.0,
                                   np.hypot(*np.diff(nodes[:, :2], axis=0).T)))
    assert np.abs(climbs).max() <= 5.0 + 1e-6  # by hand, beside the audit's own check
    lo, hi = SourceSurface(dem, *sc.geo.origin[:2]).agl_range(nodes, step_m=1.0)
    assert lo >= 30.0 - 0.01 and hi <= 150.0 + 0.01


def _cliff_scenario(tmp_path: Path, rise_m: float):
    """S and T 5 km apart either side of a cliff across the whole map (east-west, between
    two DEM rows: `rise_m` up within 93 m), a 30-150 m band and an 8 degree climb limit."""
    import rasterio
    from rasterio.transform import from_origin

    step, west, north = 1 / 1200, 7.39, 46.58
    glon, glat = np.meshgrid(west + step / 2 + step * np.arange(264),
                             north - step / 2 - step * np.arange(200))
    cliff = np.where(glat > 46.5, 300.0 + rise_m, 300.0)
    dem = tmp_path / "cliff.tif"
    with rasterio.open(dem, "w", driver="GTiff", height=200, width=264, count=1,
                       dtype="float32", crs="EPSG:4326",
                       transform=from_origin(west, north, step, step)) as out:
        out.write(cliff.astype("float32"), 1)
    return parse_scenario({
        "name": "cliff", "start": [0.0, -2.5], "goal": [0.0, 2.5],
        "bounds": [[-7.0, -6.0], [7.0, 6.0]], "threats": [],
        "constraints": {"min_segment_length": 0.2, "max_track_length": 20.0,
                        "clearance_margin": 0.1, "max_turn_angle_deg": 60.0},
        "planner": {"segments": 24, "swarm": 30, "iterations": 30},
        "geo": {"origin": [46.5, 7.5, 0.0]}, "terrain": {"dem": str(dem)},
        "altitude": {"min_agl": 30.0, "max_agl": 150.0, "max_climb_deg": 8.0,
                     "max_descent_deg": 8.0}}, str(tmp_path / "cliff.toml"))


def test_where_no_track_exists_the_finer_graph_finds_none_either_and_says_so(tmp_path):
    # A 600 m cliff across the whole map: past it the terrain is 600 m higher within one
    # DEM row (93 m), so a track in the 120 m band must climb at least 480 m there: 79
    # degrees against an 8 degree limit. No track exists; the plan fails and names why.
    res = hp.plan(_cliff_scenario(tmp_path, 600.0), seed=1)
    assert not res.final.audit.flyable
    note = [n for n in res.notes if "finer (cell, altitude) graph" in n]
    assert note and "finds no way from S to T either" in note[0]
    assert not any(c.source == "terrain, finer graph" for c in res.candidates)


def test_a_low_step_is_flown_and_asks_no_finer_graph(tmp_path):
    # The same cliff 60 m high: the band's 120 m holds a level track over it (the ground
    # as read between the rows rises 60 m within a row; the band is 120 m thick).
    sc = _cliff_scenario(tmp_path, 60.0)
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed, res.notes
    assert not any("finer (cell, altitude) graph" in n for n in res.notes)
    lo, hi = SourceSurface(Path(sc.terrain.dem), *sc.geo.origin[:2]).agl_range(
        res.final.nodes, step_m=1.0)
    assert lo >= 30.0 - 0.01 and hi <= 150.0 + 0.01


def _least_climb_straight(ref, s, t, lo_agl, hi_agl, step_m=10.0):
    """The smallest climb limit (degrees) at which the straight line S-T holds the band, any
    start height: the reachable heights carried forward step by step (bisection)."""
    n = int(np.hypot(*np.subtract(t, s)) * 1000 / step_m) + 1
    ground = ref.height(np.asarray(s) + np.linspace(0, 1, n)[:, None] * np.subtract(t, s))
    ds = np.hypot(*np.subtract(t, s)) * 1000 / (n - 1)

    def holds(deg):
        rise = ds * math.tan(math.radians(deg))
        lo, hi = ground[0] + lo_agl, ground[0] + hi_agl
        for g in ground[1:]:
            lo, hi = max(lo - rise, g + lo_agl), min(hi + rise, g + hi_agl)
            if lo > hi:
                return False
        return True

    a, b = 0.0, 45.0
    for _ in range(30):
        a, b = (a, (a + b) / 2) if holds((a + b) / 2) else ((a + b) / 2, b)
    return b


@pytest.mark.slow
@pytest.mark.parametrize("start, goal", [([1.42, -1.92], [10.58, 13.92]),
                                         ([4.37, -6.84], [-0.37, 10.84])])
def test_ridge_crossings_that_ride_the_climb_limit_plan(start, goal):
    # Issue 27: across Jacksboro's ridges with a 40-120 m band and an 8 degree limit, 18.3 km
    # apart. The straight line itself needs 7.99 and 8.56 degrees (computed here from the DEM
    # read by rasterio): the straight way rides the limit, and the second cannot be flown
    # straight at all. The plan finds a nearly straight track that holds both.
    data = jacksboro(segments="auto")
    data.pop("threats")
    data.update(start=start, goal=goal)
    data["altitude"] = {"min_agl": 40.0, "max_agl": 120.0, "max_climb_deg": 8.0,
                        "max_descent_deg": 8.0}
    sc = parse_scenario(data, "ridge.toml")
    ref = SourceSurface(JACKSBORO, *sc.geo.origin[:2])
    need = _least_climb_straight(ref, start, goal, 40.0, 120.0)
    assert 7.8 < need < 8.7
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed and res.final.audit.flyable, res.notes
    nodes = res.final.nodes
    ground = np.hypot(*np.diff(nodes[:, :2], axis=0).T) * 1000
    climbs = np.degrees(np.arctan2(np.diff(nodes[:, 2]), ground))
    assert np.abs(climbs).max() <= 8.0 + 1e-6
    assert ground.sum() / 1000 <= 1.05 * np.hypot(*np.subtract(goal, start))
    lo, hi = ref.agl_range(nodes, step_m=1.0)
    assert lo >= 40.0 - 0.01 and hi <= 120.0 + 0.01


def test_auto_is_read_written_and_refused_where_it_cannot_apply(tmp_path):
    sc = parse_scenario(jacksboro(segments="auto"), str(tmp_path / "s.toml"))
    assert sc.planner.auto_segments
    assert sc.to_dict()["planner"]["segments"] == "auto"
    assert 'segments = "auto"' in scenario_to_toml(sc)
    flat = {k: v for k, v in jacksboro(segments="auto").items() if k not in ("terrain", "altitude")}
    assert parse_scenario(flat, "flat.toml").planner.auto_segments  # 2-D too (test_links.py)
    data = jacksboro(segments="auto")
    data["via"], data["via_nodes"] = [[-2.0, -2.0]], [10]
    with pytest.raises(InputError, match="via_nodes"):
        parse_scenario(data, "v.toml")
    with pytest.raises(InputError, match="planner.segments"):
        parse_scenario(jacksboro(segments="many"), "m.toml")


@pytest.mark.slow
def test_replan_over_jacksboro_from_node_k_round_a_pop_up(tmp_path):
    from hybrid_planner.cli.main import main
    from hybrid_planner.interop.loading import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    planner = hp.Planner(sc)
    res = planner.plan(seed=1)
    old = res.final.nodes
    popup = {"name": "pop-up", "center": [float(old[16, 0]), float(old[16, 1]) + 0.3],
             "radius": 1.0, "strength": 10.0}
    new = planner.replan(res, at=10, add=[popup])
    assert new.final.audit.passed
    nodes = new.final.nodes
    assert np.allclose(nodes[0], old[10])  # from the UAV's position and height
    assert np.allclose(new.flown, old[:11])
    # The pop-up is cleared by the margin along every segment (shapely, independently).
    import shapely

    line = shapely.LineString(nodes[:, :2])
    assert line.distance(shapely.Point(popup["center"])) >= 1.0 + sc.constraints.clearance_margin - 1e-6
    ref = SourceSurface(JACKSBORO, *sc.geo.origin[:2])
    lo, hi = ref.agl_range(nodes, step_m=1.0)
    assert lo >= 30.0 and hi <= 150.0
    # The command line: re-plan, then export the whole flight; each audits as passing.
    frag = tmp_path / "pop.toml"
    frag.write_text('[[threats]]\nname = "pop-up"\ncenter = [3.0, 0.5]\nradius = 1.0\nstrength = 10.0\n')
    out = tmp_path / "rep"
    assert main(["replan", str(ROOT / "reports" / "jacksboro" / "result.json"), "--at", "10",
                 "--add", str(frag), "--out", str(out)]) == 0
    assert main(["export", str(out / "result.json"), "--format", "qgc", "--out",
                 str(tmp_path / "whole.plan")]) == 0
    assert main(["audit", str(tmp_path / "whole.plan"), "--quiet"]) == 0


@pytest.mark.slow
def test_fillets_over_jacksboro_hold_the_band_over_the_dem(tmp_path):
    import json
    import tomllib

    from hybrid_planner.cli.main import main
    from hybrid_planner.geometry.corners import fillets, flown_path3d
    from hybrid_planner.interop.formats import qgc
    from hybrid_planner.io import write_json
    from hybrid_planner.planning.pipeline import result_json

    data = jacksboro()
    data["vehicle"] = {"min_turn_radius": 0.15}
    sc = parse_scenario(json.loads(json.dumps(data)), "r.toml")
    res = hp.plan(sc, seed=1)
    assert res.final.audit.flyable
    nodes = res.final.nodes
    flown = flown_path3d(nodes, 0.15)
    # Where the path leaves a segment for an arc, it is at the segment's own height.
    for f in fillets(nodes[:, :2], 0.15):
        k = int(np.argmin(np.linalg.norm(flown[:, :2] - f.entry, axis=1)))
        i = f.node - 1
        t = np.linalg.norm(f.entry - nodes[i, :2]) / np.linalg.norm(nodes[i + 1, :2] - nodes[i, :2])
        assert flown[k, 2] == pytest.approx(nodes[i, 2] + t * (nodes[i + 1, 2] - nodes[i, 2]), abs=1e-9)
    result = tmp_path / "result.json"
    write_json(result, result_json(res))
    out = tmp_path / "f.plan"
    assert main(["export", str(result), "--format", "qgc", "--fillet", "--out", str(out)]) == 0
    air = qgc.read(out.read_text(), str(out))
    written = np.array([[w.lat, w.lon, w.alt] for w in air.path[1:]])  # after home
    assert len(written) > len(nodes)
    # Every metre of the written path (arcs included) holds the band over the DEM itself.
    from hybrid_planner.earth.frame import Origin, to_local

    xy = to_local(written[:, 0], written[:, 1], Origin(*sc.geo.origin))
    ref = SourceSurface(JACKSBORO, *sc.geo.origin[:2])
    lo, hi = ref.agl_range(np.column_stack([xy, written[:, 2]]), step_m=1.0)
    assert lo >= 30.0 - 1e-3 and hi <= 150.0 + 1e-3


@pytest.mark.slow
def test_climb_and_descent_rates_limit_the_plan_and_are_audited():
    import math

    data = jacksboro(segments="auto")
    data["vehicle"] = {"cruise_speed": 20.0, "max_climb_rate_ms": 2.0, "max_descent_rate_ms": 3.0}
    sc = parse_scenario(data, "rates.toml")
    assert sc.altitude.climb_limit_deg == pytest.approx(math.degrees(math.asin(0.1)))
    assert sc.altitude.descent_limit_deg == pytest.approx(math.degrees(math.asin(0.15)))
    res = hp.plan(sc, seed=1)
    audit = res.final.audit
    rates = [c for c in audit.checks if c.constraint == "max_climb_rate"]
    assert len(rates) == len(res.final.nodes) - 1
    # Each check's value is the segment's vertical speed at 20 m/s, computed here from the nodes.
    nodes = res.final.nodes
    horizontal = np.linalg.norm(np.diff(nodes[:, :2], axis=0), axis=1) * 1000
    climb = np.degrees(np.arctan2(np.diff(nodes[:, 2]), horizontal))
    want = 20.0 * np.sin(np.radians(np.maximum(climb, 0.0)))
    got = {int(c.item.split()[1]): c.value for c in rates}
    assert np.allclose([got[i + 1] for i in range(len(want))], want, atol=1e-6)
    assert audit.passed and want.max() <= 2.0 + 1e-3
    # The rates travel with the scenario; without a cruise speed they are refused.
    assert sc.to_dict()["vehicle"]["max_climb_rate_ms"] == 2.0
    assert "max_climb_rate_ms = 2.0" in scenario_to_toml(sc)
    data["vehicle"] = {"max_climb_rate_ms": 2.0}
    with pytest.raises(InputError, match="needs cruise_speed"):
        parse_scenario(data, "rates.toml")


def test_over_terrain_the_planner_chooses_the_segments_unless_the_file_gives_them(tmp_path):
    """Issue 27: `segments = "auto"` is the default for a scenario over terrain; a number in
    the file fixes the count, and a 2-D scenario keeps the fixed default of 20."""
    import tomllib

    from hybrid_planner.model.scenario import parse_scenario, scenario_to_toml

    data = tomllib.loads((ROOT / "scenarios" / "jacksboro.toml").read_text())
    data["terrain"]["dem"] = str(ROOT / "scenarios" / "terrain" / "jacksboro.tif")
    given = parse_scenario(data, "given")
    assert not given.planner.auto_segments and given.planner.segments == 24
    del data["planner"]["segments"]
    chosen = parse_scenario(data, "chosen")
    assert chosen.planner.auto_segments and chosen.planner.segments == 20
    assert 'segments = "auto"' in scenario_to_toml(chosen)  # written as it is planned
    flat = {k: v for k, v in data.items() if k not in ("terrain", "altitude")}
    assert not parse_scenario(flat, "flat").planner.auto_segments
    assert parse_scenario(flat, "flat").planner.segments == 20
