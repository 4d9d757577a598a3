"""Re-planning (SPEC §5): the front door, the semantics of replan, clear answers for hopeless
pop-ups, the CLI, and the simulated flight of examples/."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

import hybrid_planner as hp
from hybrid_planner.checks.audit import audit_track
from hybrid_planner.cli.main import main

from conftest import ROOT, cli

CLI = [sys.executable, "-m", "hybrid_planner"]


@pytest.fixture(scope="module")
def flight():
    planner = hp.Planner(hp.load_scenario())
    return planner, planner.plan(seed=1)


def test_front_door_is_light_and_complete():
    # "Light" by what it loads, not by a timer (import times are in benchmarks/bench_plan.py).
    code = ("import sys, json; import hybrid_planner as hp; print(json.dumps(sorted(dir(hp)))); "
            "print(json.dumps([m for m in ('numpy', 'cvxpy', 'casadi', 'matplotlib') "
            "if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.splitlines()
    names = json.loads(out[0])
    for name in ("load_scenario", "plan", "Planner", "PlanSettings", "PlanResult", "audit_track",
                 "run_search", "export_track", "Status", "InputError"):
        assert name in names
    assert json.loads(out[1]) == []  # nothing heavy at import


def test_reprs_are_short(flight):
    _, res = flight
    assert len(repr(res)) < 300 and len(repr(res.final)) < 200 and "passed=True" in repr(res)


def test_replan_semantics(flight):
    planner, res = flight
    k = 5
    old = res.final.nodes
    ahead = old[9] + 0.5 * (old[10] - old[9])
    new = planner.replan(res, at=k, add=[{"name": "pop-up", "center": ahead.tolist(),
                                          "radius": 40.0, "strength": 1e9}])
    nodes = new.final.nodes
    assert np.array_equal(nodes[0], old[k]) and np.array_equal(nodes[-1], old[-1])
    assert new.final.audit.passed and new.final.status.has_solution
    # the first turn, measured here by hand from the incoming heading, within the limit
    h, u = old[k] - old[k - 1], nodes[1] - nodes[0]
    turn = math.degrees(math.acos(np.clip(h @ u / np.linalg.norm(h) / np.linalg.norm(u), -1, 1)))
    assert turn <= res.scenario.constraints.max_turn_angle_deg + 1e-6
    # L_max over the flown part plus the new track
    flown = np.linalg.norm(np.diff(old[:k + 1], axis=0), axis=1).sum()
    new_len = np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum()
    assert flown + new_len <= res.scenario.constraints.max_track_length + 1e-6
    # clears the old threats and the new one: an independent audit on the full threat set
    assert audit_track(new.scenario, nodes).passed
    assert {t.name for t in new.scenario.threats} == {t.name for t in res.scenario.threats} | {"pop-up"}
    assert np.array_equal(new.flown, old[:k + 1])
    assert new.lower_bound.cost <= new.final.cost


def test_a_polygon_popup_and_a_removal(flight):
    planner, res = flight
    old = res.final.nodes
    c = old[12]
    square = [[c[0] - 25, c[1] - 25], [c[0] + 25, c[1] - 25], [c[0] + 25, c[1] + 25], [c[0] - 25, c[1] + 25]]
    new = planner.replan(res, at=6, add=[{"name": "TFR", "polygon": square}], remove=["Radar 2"])
    assert new.final.audit.passed
    assert "Radar 2" not in {t.name for t in new.scenario.threats}
    assert [z.name for z in new.scenario.zones] == ["TFR"]


def test_a_popup_off_the_track_keeps_the_remainder_at_once(flight):
    planner, res = flight
    new = planner.replan(res, at=4, add=[{"name": "far", "center": [100.0, 950.0], "radius": 30.0}])
    # kept as it is, with no solver run (the benchmark measures how fast that is)
    assert np.array_equal(new.final.nodes, res.final.nodes[4:]) and new.final.audit.passed
    assert new.final.iterations == 0 and "flown as it is" in new.notes[0]


@pytest.mark.parametrize("where", ["uav", "goal"])
def test_hopeless_popups_are_results_not_exceptions(flight, where):
    planner, res = flight
    at = 5
    centre = res.final.nodes[at] if where == "uav" else res.final.nodes[-1]
    new = planner.replan(res, at=at, add=[{"name": "swallow", "center": centre.tolist(),
                                           "radius": 30.0, "strength": 1e9}])
    assert new.final.status == hp.Status.INFEASIBLE and not new.final.audit.passed
    assert ("UAV's position" if where == "uav" else "goal") in new.notes[0]


def test_a_wall_with_no_way_round_is_a_result(flight):
    planner, res = flight
    ring = [{"name": f"ring {i}", "center": [1023 + 60 * math.cos(a), 1023 + 60 * math.sin(a)],
             "radius": 25.0, "strength": 1e9} for i, a in enumerate(np.linspace(0, 2 * math.pi, 16, endpoint=False))]
    new = planner.replan(res, at=5, add=ring)
    assert new.final.status == hp.Status.INFEASIBLE and not new.final.audit.passed


def test_bad_replan_input_raises_input_error(flight):
    planner, res = flight
    with pytest.raises(hp.InputError):
        planner.replan(res, at=0)
    with pytest.raises(hp.InputError):
        planner.replan(res, at=5, remove=["no such threat"])
    with pytest.raises(hp.InputError):
        planner.replan(res, at=5, add=[{"name": "x", "center": [1.0, 2.0], "raduis": 3.0}])


@pytest.mark.slow
def test_replan_cli(tmp_path):
    run = cli
    assert run("plan", "--out", tmp_path / "p").returncode == 0
    frag = tmp_path / "popup.toml"
    frag.write_text('[[threats]]\nname = "pop-up"\ncenter = [520.0, 470.0]\nradius = 35.0\n'
                    'strength = 1e9\n\n[[zones]]\nname = "TFR"\ncenter = [740.0, 670.0]\nradius = 30.0\n')
    p = run("replan", tmp_path / "p" / "result.json", "--at", "5", "--add", frag, "--out", tmp_path / "r")
    assert p.returncode == 0, p.stderr
    data = json.loads((tmp_path / "r" / "result.json").read_text())
    assert data["passed"] and len(data["flown"]) == 6 and data["previous_nodes"]
    assert data["scenario_definition"]["zones"][0]["name"] == "TFR"  # a [[zones]] circle stays a zone
    assert "Re-plan: previous and new track" in (tmp_path / "r" / "report.md").read_text()
    assert (tmp_path / "r" / "replan.svg").exists()
    bad = run("replan", tmp_path / "p" / "result.json", "--at", "5", "--remove", "nope", "--out", tmp_path / "b")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--remove" in bad.stderr
    typo = tmp_path / "typo.toml"
    typo.write_text('[[zones]]\nname = "z"\ncenter = [1.0, 2.0]\nraduis = 3.0\n')
    bad = run("replan", tmp_path / "p" / "result.json", "--at", "5", "--add", typo, "--out", tmp_path / "b")
    assert bad.returncode == 2 and f"{typo}: zones[0]: unknown key 'raduis'" in bad.stderr
    assert not (tmp_path / "b").exists()


@pytest.mark.slow
def test_the_simulated_flight_example_runs(tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / "simulated_flight.py"), "--seed", "2",
                        "--out", str(tmp_path / "f")], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert p.stdout.count("passed") == 3  # three pop-ups, each re-planned and audited
    html = (tmp_path / "f" / "report.html").read_text()
    assert html.count("<svg") == 1 and "pop-up 3" in html


@pytest.mark.slow
def test_the_docstring_examples_run():
    import doctest

    import hybrid_planner
    from hybrid_planner import audit, export, pipeline, planner, scenario, search

    for module in (hybrid_planner, scenario, pipeline, planner, audit, search, export):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0, module.__name__
    assert doctest.testmod(planner).attempted > 0


def test_a_planner_owns_its_solvers():
    from hybrid_planner.refine.solvers import SHARED

    shared_before = (SHARED.builds, SHARED.hits)
    planner = hp.Planner(hp.load_scenario())
    res = planner.plan(seed=2, search="none")
    assert res.final.audit.passed
    assert planner.solvers.builds >= 1  # an Ipopt solver (the convex stage builds nothing)
    assert (SHARED.builds, SHARED.hits) == shared_before  # nothing went through the shared one
    other = hp.Planner(hp.load_scenario())
    assert other.solvers is not planner.solvers and len(other.solvers) == 0
    builds = planner.solvers.builds
    planner.plan(seed=3, search="none")
    assert planner.solvers.builds == builds and planner.solvers.hits > 0  # reused, not rebuilt


@pytest.mark.slow
def test_after_prepare_no_replan_builds_a_solver(flight):
    _, res = flight
    planner = hp.Planner(hp.load_scenario()).prepare()
    n = len(res.final.nodes) - 1
    built = planner.solvers.builds
    assert built == 4 + 4 * len(range(2, n))  # 4 slot counts: the plan's NLP, re-plans 2..n-1
    rng = np.random.default_rng(5)
    for k in (1, 4, 9, 13, 17):
        seg = int(rng.integers(k + 1, n - 1))
        centre = res.final.nodes[seg] + 0.5 * (res.final.nodes[seg + 1] - res.final.nodes[seg])
        new = planner.replan(res, at=k, add=[{"name": "p", "center": centre.tolist(),
                                              "radius": 25.0, "strength": 1e9}])
        assert new.final.audit.passed
    assert planner.solvers.builds == built


def test_solver_cache_keeps_the_most_recent_shapes():
    from hybrid_planner.refine.solvers import SolverCache

    cache = SolverCache(maxsize=2)
    made = []
    for key in ("a", "b", "a", "c", "a", "b"):
        cache.get(key, lambda key=key: made.append(key) or key.upper())
    # a, b built; a reused; c built (b dropped: a was used since); a reused; b rebuilt (c
    # dropped).
    assert made == ["a", "b", "c", "b"] and cache.hits == 2 and len(cache) == 2
    assert "a" in cache and "b" in cache and "c" not in cache


@pytest.mark.slow
def test_a_start_whose_goal_lies_behind_its_heading_turns_first(monkeypatch):
    from hybrid_planner.model.scenario import parse_scenario

    from hybrid_planner.refine.turn_seed import turn_seed

    # Hand-checked construction: every turn of the seed within the limit (the first from the
    # heading), segments no shorter than asked, S and T exact.
    limit = math.radians(60.0)
    seed = turn_seed((0.0, 0.0), (-4.0, 0.0), (1.0, 0.0), limit, 6, 0.2)
    d = np.diff(seed, axis=0)
    headings = np.vstack([[1.0, 0.0], d])
    turns = [math.atan2(abs(u[0] * v[1] - u[1] * v[0]), u @ v) for u, v in zip(headings, headings[1:])]
    assert max(turns) <= limit and np.linalg.norm(d, axis=1).min() >= 0.2
    assert np.array_equal(seed[0], [0, 0]) and np.array_equal(seed[-1], [-4, 0])
    assert turn_seed((0.0, 0.0), (-4.0, 0.0), (1.0, 0.0), limit, 2, 0.2) is None  # no room
    # A leg that must reverse (the loop of a mission flown out and back, B to A): every other
    # start turns too sharply off the heading, and the plan failed (0 of 3 seeds) before.
    leg = parse_scenario({
        "name": "reverse", "start": [-1.9405, 1.2693], "goal": [-0.4299, -2.0663],
        "heading": [-1.5106, 3.3356], "bounds": [[-7.99, -6.91], [10.14, 7.23]], "threats": [],
        "zones": [{"name": "fence", "center": [2.592, 1.2696], "radius": 1.5}],
        "constraints": {"min_segment_length": 0.0, "max_turn_angle_deg": 60.0,
                        "max_track_length": 40.0, "clearance_margin": 0.1},
        "planner": {"segments": 6}})
    res = hp.plan(leg, seed=0)
    assert res.final.audit.passed and any(c.source == "turn" for c in res.candidates)
    monkeypatch.setattr("hybrid_planner.planning.pipeline.turn_seed", lambda *a, **k: None)
    assert not hp.plan(leg, seed=0).final.audit.passed


# --- inputs of a re-plan that earlier hostile trials found (issue 25) ---------------------------

POPUP = str(ROOT / "scenarios" / "popup-fragment.toml")


@pytest.fixture(scope="module")
def paper_plan():
    sc = hp.load_scenario()
    planner = hp.Planner(sc)
    return planner, planner.plan(seed=1)


@pytest.fixture(scope="module")
def paper_result(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper")
    assert main(["plan", "--out", str(d / "p")]) == 0
    return d / "p" / "result.json"


@pytest.mark.parametrize("seed", [-5, 1.5, True, "1", 2 ** 70])
def test_a_result_with_a_seed_no_generator_takes_is_refused(paper_result, tmp_path, capsys, seed):
    data = json.loads(paper_result.read_text())
    data["seed"] = seed
    bad = tmp_path / "r.json"
    bad.write_text(json.dumps(data))
    capsys.readouterr()
    assert main(["replan", str(bad), "--at", "5", "--add", POPUP, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "seed" in err[0] and "whole number" in err[0]


@pytest.mark.parametrize("timeout", ["1e300", "-1", "nan", "2.6e7"])
def test_a_timeout_no_clock_can_hold_is_refused(tmp_path, capsys, timeout):
    assert main(["batch", str(ROOT / "scenarios" / "paper.toml"), "--runs", "1",
                 "--timeout", timeout, "--out", str(tmp_path / "b")]) == 2
    assert "--timeout" in capsys.readouterr().err and not (tmp_path / "b").exists()


def test_numpy_values_in_a_library_replan(paper_plan):
    planner, res = paper_plan
    a = planner.replan(res, at=5, add=[{"name": "p", "center": np.array([600.0, 600.0]),
                                        "radius": np.float32(40.0), "strength": np.int64(10)}])
    b = planner.replan(res, at=5, add=[{"name": "p", "center": [600.0, 600.0],
                                        "radius": 40.0, "strength": 10}])
    assert np.array_equal(a.final.nodes, b.final.nodes)


def test_a_radius_beyond_the_earth_is_blamed_on_the_radius(paper_result, tmp_path, capsys):
    popup = tmp_path / "big.toml"
    popup.write_text('[[threats]]\nname = "huge"\ncenter_latlon = [0.0, 0.0]\n'
                     'radius_m = 1e12\nstrength = 1.0\n')
    capsys.readouterr()
    assert main(["replan", str(paper_result), "--at", "5", "--add", str(popup), "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "radius_m" in err and "larger than any circle on the ground" in err


def test_replanning_at_a_repeated_node_takes_the_heading_flown_into_it(paper_plan):
    planner, res = paper_plan
    n = res.final.nodes
    repeated = np.vstack([n[:6], n[5:]])  # node 5 twice (a loiter there, say)
    sc = res.scenario
    new = planner.replan_track(sc, repeated, 6, [{"name": "p", "center": [600.0, 600.0],
                                                  "radius": 40.0, "strength": 1e9}])
    assert new.final.audit.passed
    heading = n[5] - n[4]
    first = new.final.nodes[1] - new.final.nodes[0]
    turn = np.degrees(np.arccos(np.dot(heading, first) / np.linalg.norm(heading) / np.linalg.norm(first)))
    assert turn <= sc.constraints.max_turn_angle_deg + 1e-4


def test_a_thousand_popups_are_refused_by_name_not_by_the_memory(paper_plan):
    planner, res = paper_plan
    add = [{"name": f"p{k}", "center": [100.0 + k % 40 * 20, 900.0 - k // 40 * 5], "radius": 1.0,
            "strength": 1.0} for k in range(1000)]
    from hybrid_planner.errors import InputError

    with pytest.raises(InputError, match="at most 200"):
        planner.replan(res, at=5, add=add)
