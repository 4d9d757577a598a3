"""Terrain input as a hostile user gives it (issue 25): climb limits up to 90 degrees, options
that do not apply said so, exports that keep what is there, failures that name the place."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hybrid_planner as hp
from hybrid_planner.cli.main import main
from test_terrain import hill_result, hill_scenario  # noqa: F401  (the fixture)


@pytest.mark.slow
@pytest.mark.parametrize("limit", [90.0, 75.0])
def test_a_multicopters_climb_limit_plans_without_a_crash(tmp_path, limit):
    path = hill_scenario(tmp_path, altitude=f"min_agl = 30.0\nmax_agl = 150.0\n"
                                            f"max_climb_deg = {limit}\nmax_descent_deg = {limit}")
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) in (0, 1)
    data = json.loads((tmp_path / "out" / "result.json").read_text())
    assert data["passed"]


def test_convex_terrain_on_a_flat_scenario_is_refused(tmp_path, capsys):
    assert main(["plan", "--convex-terrain", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--convex-terrain" in err[0] and "no [terrain]" in err[0]


@pytest.mark.slow
def test_export_options_over_terrain_say_their_own_reason(hill_result, tmp_path, capsys):
    d, path, data = hill_result
    result = str(d / "out" / "result.json")
    capsys.readouterr()
    assert main(["export", result, "--format", "qgc", "--out", str(tmp_path / "f.plan"),
                 "--fillet"]) == 2
    err = capsys.readouterr().err
    # Fillets fly over terrain now (tests/test_terrain_missions.py); without a vehicle turn
    # radius there are none to fly, and the refusal says so, not --altitude's reason.
    assert "--fillet" in err and "turn radius" in err and "altitudes" not in err
    assert not (tmp_path / "f.plan").exists()


def test_an_export_onto_an_existing_file_is_refused_without_force(hill_result, tmp_path, capsys):
    d, path, data = hill_result
    result = str(d / "out" / "result.json")
    out = tmp_path / "m.plan"
    out.write_text("the user's own mission")
    capsys.readouterr()
    assert main(["export", result, "--format", "qgc", "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err and out.read_text() == "the user's own mission"
    assert main(["export", result, "--format", "qgc", "--out", str(out), "--force"]) == 0
    plan = json.loads(out.read_text())
    # The scenario names no cruise speed: none is invented (QGC then uses its own setting).
    assert "cruiseSpeed" not in plan["mission"]


def test_a_home_altitude_far_from_the_dem_is_named_on_import(hill_result, tmp_path, capsys):
    d, path, data = hill_result
    plan = tmp_path / "p.plan"
    assert main(["export", str(d / "out" / "result.json"), "--format", "qgc", "--out", str(plan)]) == 0
    flat = json.loads(plan.read_text())
    flat.pop("hybrid_planner")
    flat["mission"]["plannedHomePosition"][2] += 286.0
    src = tmp_path / "home.plan"
    src.write_text(json.dumps(flat))
    capsys.readouterr()
    assert main(["import", str(src), "--out", str(tmp_path / "s.toml"), "--dem",
                 str(d / "hill.tif"), "--no-via"]) == 0
    err = capsys.readouterr().err
    assert "home altitude" in err and "286.0 m from the DEM" in err


@pytest.mark.slow
def test_a_band_that_cannot_be_flown_names_the_place_and_what_would_help():
    from dataclasses import replace
    from pathlib import Path

    sc = hp.load_scenario(Path(__file__).resolve().parents[1] / "scenarios/jacksboro.toml")
    narrow = replace(sc, altitude=replace(sc.altitude, min_agl=80.0, max_agl=120.0,
                                          start_agl=100.0, goal_agl=100.0))
    res = hp.plan(narrow, seed=1)
    assert not res.final.audit.passed
    text = " ".join(res.notes)
    assert "worst" in text and "km (36." in text and "wider band" in text


@pytest.mark.slow
def test_a_terrain_export_keeps_the_missions_take_off_and_rtl(hill_result, tmp_path):
    """An Alpine-style mission (take-off with its own pitch, waypoints, RTL) imported over
    a DEM: the export writes the planned waypoints with their altitudes and keeps the
    take-off (at S, to S's planned altitude) and the closing RTL; the file passes the audit."""
    from hybrid_planner.interop.trackio import audit_file, read_track

    d, path, data = hill_result
    plan = tmp_path / "p.plan"
    assert main(["export", str(d / "out" / "result.json"), "--format", "qgc", "--out", str(plan)]) == 0
    flat = json.loads(plan.read_text())
    flat.pop("hybrid_planner")
    items = flat["mission"]["items"]
    items[0]["params"][0] = 15.0  # the user's take-off pitch
    items.append({"type": "SimpleItem", "command": 20, "frame": 2, "params": [0] * 7,
                  "autoContinue": True, "doJumpId": len(items) + 1})
    src = tmp_path / "alpine.plan"
    src.write_text(json.dumps(flat))
    scen = tmp_path / "alpine.toml"
    assert main(["import", str(src), "--out", str(scen), "--dem", str(d / "hill.tif"),
                 "--no-via"]) == 0
    out = tmp_path / "planned"
    assert main(["plan", str(scen), "--out", str(out)]) == 0
    exported = tmp_path / "back.plan"
    assert main(["export", str(out / "result.json"), "--format", "qgc", "--out", str(exported)]) == 0
    written = json.loads(exported.read_text())
    cmds = [it["command"] for it in written["mission"]["items"]]
    assert cmds[0] == 22 and written["mission"]["items"][0]["params"][0] == 15.0
    assert cmds[-1] == 20 and cmds.count(16) >= 1
    assert "take-off and closing items are kept" in written["hybrid_planner"]["mission_note"]
    assert audit_file(read_track(exported)).passed
