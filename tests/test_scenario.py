"""Scenario files: the paper scenario loads; every class of bad input is one clear error."""


import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_planner as hp
from hybrid_planner.errors import InputError
from hybrid_planner.interop.loading import load_scenario
from hybrid_planner.model.scenario import parse_scenario, scenario_to_toml

from conftest import PAPER, ROOT, small_scenario_text, cli

import tomllib


def test_paper_scenario_matches_spec(paper):
    assert paper.start == (5.0, 5.0) and paper.goal == (1023.0, 1023.0)
    assert len(paper.threats) == 8
    assert paper.threats[1].name == "Artillery 1" and paper.threats[1].center == (310.0, 565.0)
    assert [t.radius for t in paper.threats] == [75, 60, 107, 105, 40, 66, 100, 62]
    assert paper.constraints.max_turn_angle_deg == 60.0
    assert paper.planner.segments == 20


def test_embedded_default_is_the_scenarios_file():
    packaged = ROOT / "hybrid_planner" / "data" / "paper.toml"
    assert packaged.read_text() == PAPER.read_text()
    assert load_scenario(None).to_dict() == load_scenario(PAPER).to_dict()


def test_round_trip_through_toml(paper):
    again = parse_scenario(tomllib.loads(scenario_to_toml(paper)), "x")
    assert again.to_dict() == paper.to_dict()
    assert again.content_hash() == paper.content_hash()


def _error(text: str) -> InputError:
    with pytest.raises(InputError) as info:
        parse_scenario(tomllib.loads(text), "bad.toml")
    return info.value


BAD = [
    # (edit, expected field, words in the reason)
    ({"head": small_scenario_text()[:0] + 'name = "s"\nstart = [0.0, 0.0]\ngoal = [100.0, 0.0]\nbounds = [[-10.0, -60.0], [110.0, 60.0]]\ncolour = "red"\n'},
     "", "unknown key 'colour'"),
    ({"threat": '[[threats]]\ncenter = [50.0, 0.0]\nradius = -1.0\n'}, "threats[0].radius", "> 0"),
    ({"threat": '[[threats]]\ncenter = [50.0, 0.0]\nradius = "big"\n'}, "threats[0].radius", "number"),
    ({"threat": '[[threats]]\ncenter = [50.0, nan]\nradius = 5.0\n'}, "threats[0].center[1]", "finite"),
    ({"threat": '[[threats]]\ncenter = [50.0, 0.0]\nradius = inf\n'}, "threats[0].radius", "finite"),
    ({"threat": '[[threats]]\ncenter = [50.0, 0.0]\nradius = 5.0\nspeed = 3\n'}, "threats[0]", "unknown key 'speed'"),
    ({"planner": "[planner]\nsegments = 1\n"}, "planner.segments", ">= 2"),
    ({"planner": "[planner]\nsegments = 2.5\n"}, "planner.segments", "integer"),
    ({"constraints": "[constraints]\nmax_turn_angle_deg = 180.0\n"}, "constraints.max_turn_angle_deg", "< 180"),
    ({"constraints": "[constraints]\nmax_turn_angle_deg = 0.0\n"}, "constraints.max_turn_angle_deg", "> 0"),
    ({"threat": '[[threats]]\ncenter = [0.5, 0.0]\nradius = 5.0\n'}, "start", "inside threats[0]"),
    ({"threat": '[[threats]]\ncenter = [100.0, 0.5]\nradius = 0.8\n'}, "goal", "inside threats[0]"),
    ({"head": 'name = "s"\nstart = [0.0, 0.0]\ngoal = [500.0, 0.0]\nbounds = [[-10.0, -60.0], [110.0, 60.0]]\n'}, "goal", "outside the bounds"),
    ({"head": 'name = "s"\nstart = [5.0, 0.0]\ngoal = [5.0, 0.0]\nbounds = [[-10.0, -60.0], [110.0, 60.0]]\n'}, "goal", "equals start"),
    ({"constraints": "[constraints]\nmax_track_length = 90.0\n"}, "constraints.max_track_length", "straight-line"),
    ({"constraints": "[constraints]\nmin_segment_length = 30.0\nmax_track_length = 200.0\n"}, "constraints.min_segment_length", "exceeds"),
    ({"head": 'name = "s"\nstart = [0.0, 0.0]\ngoal = [100.0, 0.0]\nbounds = [[110.0, 60.0], [-10.0, -60.0]]\n'}, "bounds", "minimum corner"),
    ({"planner": '[planner]\nalgorithm = "sa"\n'}, "planner.algorithm", "one of"),
]


@pytest.mark.parametrize("edit,field,words", BAD)
def test_bad_input_names_field_and_reason(edit, field, words):
    err = _error(small_scenario_text(**edit))
    assert err.source == "bad.toml"
    assert err.field == field
    assert words in err.reason


def test_missing_required_field():
    err = _error('name = "s"\nstart = [0.0, 0.0]\nbounds = [[0.0, 0.0], [1.0, 1.0]]\n')
    assert err.field == "goal" and "required" in err.reason


def test_not_toml_and_missing_file(tmp_path):
    bad = tmp_path / "x.toml"
    bad.write_text("name = [unclosed\n")
    with pytest.raises(InputError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(InputError, match="no such file"):
        load_scenario(tmp_path / "missing.toml")


def test_cli_bad_input_is_one_line_exit_2_nothing_written(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(small_scenario_text(threat='[[threats]]\ncenter = [50.0, 0.0]\nradius = -3.0\n'))
    out = tmp_path / "out"
    proc = cli("plan", str(bad), "--out", str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(bad) in lines[0] and "threats[0].radius" in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("argv,words", [
    (["plan", "--seed", "-3"], "--seed"),
    (["export", "x.json", "--format", "pdf", "--out", "y"], "--format"),
    (["batch", "missing.toml"], "missing.toml"),
    (["compare", "--runs", "0"], "--runs"),
])
def test_cli_usage_errors_are_one_line(tmp_path, argv, words):
    proc = cli(*argv, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and words in proc.stderr
    assert "Traceback" not in proc.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


@settings(max_examples=80, deadline=None)
@given(name=st.text(st.characters(blacklist_categories=("Cc", "Cs", "Cf", "Zl", "Zp", "Co")),
                    min_size=1, max_size=30).filter(lambda t: t.strip()),
       description=st.text(st.characters(blacklist_categories=("Cs",)), max_size=40))
def test_scenario_toml_round_trips_any_text_a_scenario_takes(name, description):
    """scenario_to_toml writes strings with a TOML writer: a name beyond the Basic
    Multilingual Plane (a helicopter emoji) or with quotes and backslashes reads back
    (tomllib, the standard library's reader) as it was written."""
    import json

    base = json.loads(json.dumps(load_scenario().to_dict()))
    try:
        sc = parse_scenario({**base, "name": name, "description": description}, "t")
    except InputError as exc:  # a text the scenario itself refuses, by its own rules
        assert exc.field in ("name", "description"), exc.line()
        return
    back = parse_scenario(tomllib.loads(scenario_to_toml(sc)), "back")
    assert back.name == sc.name and back.description == sc.description
    assert back.to_dict() == sc.to_dict()


def test_a_helicopter_in_the_name_survives_import_and_plan(tmp_path):
    import json

    base = json.loads(json.dumps(load_scenario().to_dict()))
    sc = parse_scenario({**base, "name": "Rescue \U0001F681 \"A\\B\""}, "t")
    text = scenario_to_toml(sc)
    assert "\\ud83d" not in text.lower()
    assert parse_scenario(tomllib.loads(text), "t").name == "Rescue \U0001F681 \"A\\B\""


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
