"""Hostile input, one test per defect class of the reliability issue (#10).

Each test fixes a *class*: generators (hypothesis) where they fit, so that the next hostile
case, not only the one that was reported, is covered.
"""

import dataclasses
import json
import math
import os
import sqlite3
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely
import tomllib
from hypothesis import example, given, settings
from hypothesis import strategies as st

from hybrid_planner.checks.audit import audit_track
from hybrid_planner.objective.cost import CostModel
from hybrid_planner.errors import InputError
from hybrid_planner.interop.loading import load_scenario
from hybrid_planner.model.scenario import Scenario, parse_scenario

from conftest import PAPER, cli, small_scenario_text

CLI = [sys.executable, "-m", "hybrid_planner"]
run = cli  # the commands in this process; run_process where the process is what is checked


def run_process(*args, timeout=300):
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def one_line_error(proc):
    assert proc.returncode == 2, proc.stderr + proc.stdout
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
    return proc.stderr


def listing(folder):
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A paper plan and its four exports."""
    out = tmp_path_factory.mktemp("planned")
    assert run("plan", PAPER, "--out", out, "--seed", "3").returncode == 0
    for fmt, name in (("geojson", "t.geojson"), ("kml", "t.kml"), ("qgc", "t.plan"),
                      ("wpl", "t.waypoints")):
        p = run("export", out / "result.json", "--format", fmt, "--out", out / name)
        assert p.returncode == 0, p.stderr
    return out


# --- 1. path escape ---------------------------------------------------------------------------

@given(st.text(min_size=0, max_size=60).filter(lambda s: "\x00" not in s))
def test_a_run_folder_is_one_safe_path_component(name):
    from hybrid_planner.studies.batch.tasks import run_folder

    a = run_folder({"scenario": name, "scenario_hash": "0123456789abcdef", "algorithm": "gpso",
                    "seed": 3})
    b = run_folder({"scenario": name, "scenario_hash": "fedcba9876543210", "algorithm": "gpso",
                    "seed": 3})
    assert a != b  # same name, other content: other folder
    for folder in (a, b):
        assert "/" not in folder and "\\" not in folder and not folder.startswith(".")
        assert set(folder) <= set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")


@pytest.mark.slow
def test_batch_reports_stay_inside_out_for_hostile_names(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    scenarios = []
    for i, name in enumerate(("../../escaped", "/abs/escaped", "../../escaped")):
        p = work / f"s{i}.toml"
        radius = 10.0 + i  # two scenarios share a name but not their content
        p.write_text(small_scenario_text().replace('name = "small"', f"name = {json.dumps(name)}")
                     .replace("radius = 10.0", f"radius = {radius}"))
        scenarios.append(p)
    out = work / "out"
    proc = run("batch", *scenarios, "--runs", "1", "--algorithms", "gpso", "--jobs", "2",
               "--reports", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "escaped").exists() and not os.path.exists("/abs/escaped")
    assert sorted(p.name for p in work.iterdir()) == ["out", "s0.toml", "s1.toml", "s2.toml"]
    reports = [p for p in out.iterdir() if (p / "report.html").exists()]
    assert len(reports) == 3  # the two same-name scenarios do not share a folder
    summary = (out / "summary.csv").read_text().splitlines()
    assert len(summary) == 4  # header + one row per scenario content, same names apart


# --- 2. repeated nodes ------------------------------------------------------------------------

def _free_scenario(limit_deg=120.0, l_min=0.0):
    base = load_scenario(PAPER)
    return dataclasses.replace(base, threats=(), constraints=dataclasses.replace(
        base.constraints, min_segment_length=l_min, max_turn_angle_deg=limit_deg))


def test_repeated_nodes_do_not_hide_turns():
    # 135 deg and 155 deg turns, each behind a repeated node: a 120 deg limit must fail.
    sc = _free_scenario(120.0)
    p = np.array([[5, 5], [200, 5], [200, 5], [100, 105], [100, 105],
                  [100 + 300 * math.cos(math.radians(-20)), 105 + 300 * math.sin(math.radians(-20))],
                  [1023, 1023]], float)
    audit = audit_track(sc, p)
    assert not audit.flight_ok and not audit.passed
    assert audit.max_turn_angle_deg == pytest.approx(155.0, abs=1e-9)
    ev = CostModel.from_scenario(sc).evaluate(p)
    assert not ev.feasible[0] and np.degrees(ev.turns.max()) == pytest.approx(155.0, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(50, 950), st.floats(50, 950)), min_size=2, max_size=8),
       st.lists(st.integers(0, 9), min_size=1, max_size=4))
def test_turns_across_repeated_nodes_are_the_turns_without_them(points, repeats):
    sc = _free_scenario(179.0)
    base = np.array([[5.0, 5.0], *points, [1023.0, 1023.0]])
    if (np.linalg.norm(np.diff(base, axis=0), axis=1) < 1e-3).any():
        return
    nodes = list(base)
    for r in repeats:  # repeat some nodes (S and T included)
        k = r % len(nodes)
        nodes.insert(k, nodes[k].copy())
    nodes = np.array(nodes)
    want = audit_track(sc, base).max_turn_angle_deg
    assert audit_track(sc, nodes).max_turn_angle_deg == pytest.approx(want, abs=1e-9)
    model = CostModel.from_scenario(sc)
    assert np.degrees(model.evaluate(nodes).turns.max(initial=0)) == pytest.approx(want, abs=1e-9)
    from hybrid_planner.interop.export import merge_repeated

    merged = merge_repeated(nodes)
    assert len(merged) == len(base) and np.array_equal(merged, base)


# --- 3. / 4. the audit judges the file's own geometry, against the file's own scenario ------

def _move_inside_threat(lat, lon, paper):
    """A position at the centre of Artillery 3 (the waypoint dragged into a threat in QGIS)."""
    from hybrid_planner.earth.frame import Origin, to_geodetic

    la, lo = to_geodetic(np.array([paper.threats[4].center]), Origin(*paper.geo.origin))
    return float(la[0]), float(lo[0])


@pytest.mark.slow
def test_audit_judges_exported_geometry_not_a_cached_copy(planned, tmp_path, paper):
    la, lo = _move_inside_threat(0, 0, paper)
    for name in ("t.geojson", "t.kml", "t.plan", "t.waypoints"):
        extra = ("--scenario", PAPER) if name.endswith(".waypoints") else ()
        ok = run("audit", planned / name, *extra)
        assert ok.returncode == 0 and "audit PASSED" in ok.stdout, (name, ok.stderr, ok.stdout)
    gj = json.loads((planned / "t.geojson").read_text())
    gj["features"][0]["geometry"]["coordinates"][5] = [lo, la]
    (tmp_path / "m.geojson").write_text(json.dumps(gj))
    kml = (planned / "t.kml").read_text()
    root = ET.fromstring(kml)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    line = root.find(".//k:LineString/k:coordinates", ns)
    parts = line.text.split()
    parts[5] = f"{lo},{la},100"
    line.text = " ".join(parts)
    (tmp_path / "m.kml").write_text(ET.tostring(root, encoding="unicode"))
    plan = json.loads((planned / "t.plan").read_text())
    plan["mission"]["items"][4]["params"][4:6] = [la, lo]
    (tmp_path / "m.plan").write_text(json.dumps(plan))
    rows = (planned / "t.waypoints").read_text().splitlines()
    cols = rows[6].split("\t")
    cols[8], cols[9] = f"{la:.9f}", f"{lo:.9f}"
    rows[6] = "\t".join(cols)
    (tmp_path / "m.waypoints").write_text("\n".join(rows) + "\n")
    for name in ("m.geojson", "m.kml", "m.plan", "m.waypoints"):
        extra = ("--scenario", PAPER) if name.endswith(".waypoints") else ()
        bad = run("audit", tmp_path / name, *extra)
        assert bad.returncode == 1 and "audit FAILED" in bad.stdout, (name, bad.stdout, bad.stderr)


def test_a_scenario_edited_inside_the_file_shows_and_loses_to_the_given_one(planned, tmp_path,
                                                                            paper):
    # Someone drags a waypoint into a threat and deletes the threats from the scenario the
    # file carries. The file alone then "passes", but the verdict line names what it was
    # judged against (0 threats, another hash), and the real scenario fails it, with a note.
    la, lo = _move_inside_threat(0, 0, paper)
    gj = json.loads((planned / "t.geojson").read_text())
    gj["features"][0]["geometry"]["coordinates"][5] = [lo, la]
    gj["hybrid_planner"]["scenario"]["threats"] = []
    (tmp_path / "e.geojson").write_text(json.dumps(gj))
    alone = run("audit", tmp_path / "e.geojson", "--out", tmp_path / "a")
    verdict = alone.stdout.strip().splitlines()[-1]
    assert "0 threats" in verdict and "carried by the file" in verdict
    assert paper.content_hash()[:8] not in verdict
    assert json.loads((tmp_path / "a" / "audit.json").read_text())["scenario_hash"] \
        != paper.content_hash()
    real = run("audit", tmp_path / "e.geojson", "--scenario", PAPER)
    assert real.returncode == 1 and "audit FAILED" in real.stdout
    assert f"hash {paper.content_hash()[:8]}" in real.stdout.strip().splitlines()[-1]
    assert "carries another scenario" in real.stderr


@pytest.mark.parametrize("value", ["12.3", True, None])
def test_coordinates_that_are_not_json_numbers_are_refused(planned, tmp_path, value):
    # numpy would read "12.3" as 12.3 and true as 1.0: a hand-edited file judged on guesses.
    gj = json.loads((planned / "t.geojson").read_text())
    gj["features"][0]["geometry"]["coordinates"][3][0] = value
    (tmp_path / "s.geojson").write_text(json.dumps(gj))
    assert "all numbers" in one_line_error(run("audit", tmp_path / "s.geojson"))
    res = json.loads((planned / "result.json").read_text())
    res["stages"][-1]["nodes"][3][0] = value
    (tmp_path / "s.json").write_text(json.dumps(res))
    assert "all numbers" in one_line_error(run("audit", tmp_path / "s.json"))
    plan = json.loads((planned / "t.plan").read_text())
    plan["mission"]["items"][4]["params"][4] = value
    (tmp_path / "s.plan").write_text(json.dumps(plan))
    assert "all numbers" in one_line_error(run("audit", tmp_path / "s.plan"))


@pytest.mark.slow
def test_audit_without_a_scenario_never_assumes_one(planned, tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("x,y\n5,5\n1023,1023\n")
    assert "--scenario" in one_line_error(run("audit", csv))
    assert "--scenario" in one_line_error(run("audit", planned / "t.waypoints"))
    data = json.loads((planned / "result.json").read_text())
    data.pop("scenario_definition")
    (tmp_path / "r.json").write_text(json.dumps(data))  # "scenario": "paper" is a name, not a definition
    assert "--scenario" in one_line_error(run("audit", tmp_path / "r.json"))
    gj = json.loads((planned / "t.geojson").read_text())
    gj.pop("hybrid_planner")
    (tmp_path / "bare.geojson").write_text(json.dumps(gj))
    assert "--scenario" in one_line_error(run("audit", tmp_path / "bare.geojson"))
    assert run("audit", tmp_path / "bare.geojson", "--scenario", PAPER).returncode == 0


# --- 5. the bound over duplicate, nested and overlapping discs ---------------------------------

discs = st.lists(st.tuples(st.floats(20, 80), st.floats(-30, 30), st.floats(1, 15)), min_size=1,
                 max_size=5)


@settings(max_examples=80, deadline=None)
@given(discs, st.lists(st.integers(0, 4), max_size=4), st.floats(0.2, 1.0))
# Two discs that overlap by 0.1 km: the arc of one between two tangent points ran through the
# other (its midpoint outside it), so the path slipped between them.
@example(base=[(44.0, 0.0, 9.0), (51.0, 9.0, 9.5), (65.0, -6.5, 11.5)], copies=[], shrink=1.0)
# A small disc touching a large one from inside, where the path runs along both.
@example(base=[(20.0, 0.0, 1.91015625), (20.0, 11.4765625, 13.38671875)], copies=[], shrink=1.0)
def test_bound_is_finite_and_valid_with_duplicate_and_nested_discs(base, copies, shrink):
    from hybrid_planner.refine.bound import shortest_path

    items = list(base)
    for k in copies:  # exact duplicates and concentric nested copies
        x, y, r = items[k % len(items)]
        items += [(x, y, r), (x, y, r * shrink)]
    centers = np.array([[x, y] for x, y, _ in items])
    radii = np.array([r for *_, r in items])
    s, t = np.array([0.0, 0.0]), np.array([100.0, 0.0])
    if (np.linalg.norm(centers - s, axis=1) <= radii + 1e-6).any() or \
            (np.linalg.norm(centers - t, axis=1) <= radii + 1e-6).any():
        return
    length, path = shortest_path(s, t, centers, radii)
    plain, _ = shortest_path(s, t, np.array([[x, y] for x, y, _ in base]),
                             np.array([r for *_, r in base]))
    assert math.isfinite(length) and length == pytest.approx(plain, rel=1e-9)
    # Independent check: the path is a real path (shapely) that clears every disc, but for the
    # sagitta of the chords that sample its arcs (0.05 rad steps), which is the largest
    # circle's where a small disc touches a large one from inside.
    line = shapely.LineString(path)
    assert line.length == pytest.approx(length, rel=1e-3)
    sagitta = radii.max() * (1 - math.cos(0.025))
    for (x, y), r in zip(centers, radii):
        assert shapely.distance(line, shapely.Point(x, y)) >= r - sagitta - 1e-9


def test_bound_keeps_to_the_bounds_box():
    # A disc of R 12 at (50, 3) between S (5, 0) and T (95, 0); the box y >= -8 shuts the short
    # way below (the disc reaches y = -9), so the path goes over the top. By hand, with
    # C = (50, 3) and d = |S - C|: two tangents of sqrt(d^2 - R^2) and the arc between the upper
    # tangent points, at angles phi_S - acos(R/d) and its mirror pi - (phi_S - acos(R/d)).
    from hybrid_planner.geometry.shapes import Pieces
    from hybrid_planner.refine.bound import pieces_shortest_path

    s, t, c, r = np.array([5.0, 0.0]), np.array([95.0, 0.0]), np.array([50.0, 3.0]), 12.0
    pieces = Pieces.build([(c[None], r, 0)], ("d",))
    d = math.dist(s, c)
    upper = math.atan2(s[1] - c[1], s[0] - c[0]) % (2 * math.pi) - math.acos(r / d)
    over = 2 * math.sqrt(d * d - r * r) + r * (upper - (math.pi - upper))
    free, _ = pieces_shortest_path(s, t, pieces, 0.0)
    boxed, path = pieces_shortest_path(s, t, pieces, 0.0, box=(0.0, -8.0, 100.0, 30.0))
    assert free < over - 1.0  # unconstrained, below is shorter
    assert boxed == pytest.approx(over, rel=1e-9) and path[:, 1].min() >= -8.0
    # A box the disc spans from side to side leaves no way at all.
    walled, _ = pieces_shortest_path(s, t, pieces, 0.0, box=(0.0, -8.0, 100.0, 14.0))
    assert walled == math.inf


def test_bound_uses_the_segment_floor():
    from hybrid_planner.refine.bound import lower_bound

    text = small_scenario_text(constraints="[constraints]\nmin_segment_length = 20.0\n"
                               "max_turn_angle_deg = 60.0\nmax_track_length = 400.0\n")
    sc = parse_scenario(tomllib.loads(text), "x")  # 10 segments of >= 20 km: >= 200 km
    lb = lower_bound(sc)
    assert lb.length < 200 and lb.cost == pytest.approx(200.0 ** 2 / 10)


# --- 6. exports refuse failing tracks; huge frames are refused ---------------------------------

@pytest.mark.slow
def test_export_refuses_a_failing_track_unless_forced(planned, tmp_path, paper):
    data = json.loads((planned / "result.json").read_text())
    nodes = data["stages"][-1]["nodes"]
    nodes[5] = list(paper.threats[4].center)
    (tmp_path / "r.json").write_text(json.dumps(data))
    for fmt in ("geojson", "kml", "qgc", "wpl"):
        out = tmp_path / f"x.{fmt}"
        p = run("export", tmp_path / "r.json", "--format", fmt, "--out", out)
        assert p.returncode == 1 and p.stderr.count("\n") == 1 and "clearance" in p.stderr
        assert not out.exists()
    forced = run("export", tmp_path / "r.json", "--format", "geojson", "--out", tmp_path / "f.geojson",
                 "--force")
    assert forced.returncode == 0
    gj = json.loads((tmp_path / "f.geojson").read_text())
    assert gj["features"][0]["properties"]["audit_passed"] is False
    assert gj["hybrid_planner"]["audit"]["first_failure"].startswith("clearance")
    assert run("export", tmp_path / "r.json", "--format", "qgc", "--out", tmp_path / "f.plan",
               "--force").returncode == 0
    assert json.loads((tmp_path / "f.plan").read_text())["hybrid_planner"]["audit"]["passed"] is False
    assert run("audit", tmp_path / "f.plan").returncode == 1


@pytest.mark.slow
def test_export_refuses_a_scenario_too_large_for_the_frame(tmp_path):
    big = small_scenario_text(head='name = "huge"\nstart = [0.0, 0.0]\ngoal = [100.0, 0.0]\n'
                              'bounds = [[-1.0e6, -1.0e6], [1.0e6, 1.0e6]]\n') + \
        "\n[geo]\norigin = [47.0, 8.0, 400.0]\n"
    scen = tmp_path / "huge.toml"
    scen.write_text(big)
    assert run("plan", scen, "--out", tmp_path / "p").returncode == 0
    out = tmp_path / "huge.plan"
    err = one_line_error(run("export", tmp_path / "p" / "result.json", "--format", "qgc",
                             "--out", out))
    assert "too large" in err and not out.exists()


# --- 7. output paths are checked before any work ----------------------------------------------

@pytest.mark.slow
def test_unusable_output_paths_fail_at_once(tmp_path, planned):
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep me")
    cases = [("plan", "--out", a_file), ("plan", "--out", a_file / "sub"),
             ("plan", "--out", "/proc/hybrid-planner-test"),
             ("compare", "--runs", "1", "--out", a_file),
             ("batch", PAPER, "--out", a_file / "x"),
             ("export", planned / "result.json", "--format", "wpl", "--out", tmp_path),
             ("export", planned / "result.json", "--format", "wpl", "--out", a_file / "m.wpl"),
             ("audit", planned / "result.json", "--out", a_file)]
    for case in cases:
        err = one_line_error(run(*case))
        assert "--out" in err, err
    assert a_file.read_text() == "keep me" and listing(tmp_path) == ["file.txt"]


def test_output_paths_are_refused_before_any_work(tmp_path, monkeypatch, capsys):
    # The work itself is replaced by a tripwire: the refusal must come before it.
    import hybrid_planner.studies.batch as batch
    from hybrid_planner import cli, compare, pipeline

    def tripwire(*args, **kwargs):
        raise AssertionError("work started before the output path was checked")

    from hybrid_planner.cli.commands import plan as plan_command

    monkeypatch.setattr(pipeline, "plan", tripwire)
    monkeypatch.setattr(plan_command, "plan", tripwire)  # the name the command calls
    monkeypatch.setattr(compare, "run_runs", tripwire)
    monkeypatch.setattr(batch, "open_engine", tripwire)
    a_file = tmp_path / "file.txt"
    a_file.write_text("keep me")
    for argv in (["plan", "--out", str(a_file)], ["compare", "--runs", "1", "--out", str(a_file)],
                 ["batch", str(PAPER), "--out", str(a_file / "x")]):
        assert cli.main(argv) == 2, argv
        assert "--out" in capsys.readouterr().err


# --- 8. store, scheduler, algorithm lists ------------------------------------------------------

@pytest.mark.parametrize("content", [b"garbage, not a database" * 10, "sqlite-foreign"])
def test_a_foreign_store_is_refused_untouched(tmp_path, content):
    out = tmp_path / "b"
    out.mkdir()
    store = out / "runs.sqlite"
    if content == "sqlite-foreign":
        con = sqlite3.connect(store)
        con.execute("CREATE TABLE runs (id INTEGER, payload TEXT)")
        con.commit()
        con.close()
    else:
        store.write_bytes(content)
    before = store.read_bytes()
    err = one_line_error(run("batch", PAPER, "--runs", "1", "--out", out))
    assert "runs.sqlite" in err
    assert store.read_bytes() == before and listing(out) == ["runs.sqlite"]


@pytest.mark.slow
def test_dead_or_malformed_scheduler_fails_fast_and_leaves_nothing(tmp_path):
    for address in ("tcp://127.0.0.1:1", "not an address", "foo://x:1", ""):
        out = tmp_path / "b"
        t0 = time.perf_counter()
        err = one_line_error(run("batch", PAPER, "--runs", "1", "--scheduler", address,
                                 "--out", out))
        assert time.perf_counter() - t0 < 10 and "--scheduler" in err
        assert not out.exists()


@pytest.mark.slow
def test_empty_algorithm_lists_are_bad_input(tmp_path):
    for cmd in ("batch", "compare"):
        for text in ("", ",", " , "):
            extra = (PAPER,) if cmd == "batch" else ()
            err = one_line_error(run(cmd, *extra, "--algorithms", text, "--out", tmp_path / "o"))
            assert "--algorithms" in err
    assert not (tmp_path / "o").exists()


# --- 9. timeouts end the worker, on Dask too ---------------------------------------------------

@pytest.mark.slow
def test_timeouts_hold_on_dask(tmp_path):
    pytest.importorskip("dask.distributed")
    from hybrid_planner.studies.batch import STORE, Store, Task, execute

    s = load_scenario(str(_small(tmp_path)))
    store = Store(tmp_path / STORE)
    try:
        counts = execute([Task(s, "gpso", 1, {}, 0.05), Task(s, "gpso", 2, {}, 120.0)], store,
                         jobs=1, scheduler="local", progress=False)
        rows = {r["seed"]: r for r in store.rows()}
    finally:
        store.close()
    assert counts["done"] == 2
    assert rows[1]["status"] == "timeout" and rows[2]["status"] == "ok"


def _small(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(small_scenario_text())
    return p


# --- 10. / 11. failures are visible and retried; summaries cover their command ------------------

@pytest.mark.slow
def test_failed_runs_exit_1_and_are_retried_on_request(tmp_path):
    scen, out = _small(tmp_path), tmp_path / "b"
    first = run("batch", scen, "--runs", "2", "--algorithms", "gpso", "--timeout", "0.01",
                "--out", out)
    assert first.returncode == 1 and "--retry-failed" in first.stderr
    assert "2 of 2 runs failed" in (out / "summary.md").read_text()
    again = run("batch", scen, "--runs", "2", "--algorithms", "gpso", "--out", out)
    assert again.returncode == 1  # not retried: the study still has failed runs
    retried = run("batch", scen, "--runs", "2", "--algorithms", "gpso", "--retry-failed",
                  "--out", out)
    assert retried.returncode == 0, retried.stderr
    con = sqlite3.connect(out / "runs.sqlite")
    assert {s for (s,) in con.execute("SELECT status FROM runs")} == {"ok"}
    con.close()


@pytest.mark.slow
def test_summaries_cover_the_command_that_wrote_them(tmp_path):
    scen, out = _small(tmp_path), tmp_path / "b"
    other = tmp_path / "other.toml"
    other.write_text(small_scenario_text().replace('name = "small"', 'name = "other"'))
    assert run("batch", scen, other, "--runs", "1", "--algorithms", "gpso", "--out", out).returncode == 0
    scen.write_text(small_scenario_text().replace("radius = 10.0", "radius = 12.0"))  # edited
    assert run("batch", scen, "--runs", "1", "--algorithms", "gpso", "--out", out).returncode == 0
    rows = (out / "summary.csv").read_text().splitlines()[1:]
    new_hash = load_scenario(scen).content_hash()[:8]
    assert len(rows) == 1 and f"small ({new_hash})" in rows[0]
    whole = run("batch", scen, "--runs", "1", "--algorithms", "gpso", "--whole-store", "--out", out)
    assert whole.returncode == 0
    assert len((out / "summary.csv").read_text().splitlines()) == 4  # two versions of small + other


# --- 12. S on a margin ring ---------------------------------------------------------------------

def _edge(tmp_path, offset):
    text = PAPER.read_text().replace('name = "paper"', 'name = "edge"').replace(
        "[constraints]", f'[[threats]]\nname = "Edge"\ncenter = [{81.0 + offset!r}, 5.0]\n'
        'radius = 75.0\n\n[constraints]')
    p = tmp_path / f"edge{offset}.toml"
    p.write_text(text)
    return p


@pytest.mark.slow
def test_start_on_a_margin_ring_refines_like_any_start(tmp_path):
    on, near = _edge(tmp_path, 0.0), _edge(tmp_path, 1e-3)  # exactly on the ring; 1 m off it
    assert math.dist(load_scenario(on).start, (81.0, 5.0)) == 76.0
    results = {}
    for name, scen in (("on", on), ("near", near)):
        out = tmp_path / name
        proc = run("plan", scen, "--out", out)
        assert proc.returncode == 0, proc.stderr
        results[name] = json.loads((out / "result.json").read_text())
    on_r = results["on"]
    assert on_r["passed"] and on_r["status"] in ("optimal", "acceptable")
    assert not any("No stage passes" in n for n in on_r["notes"])
    assert on_r["stages"][-1]["cost"] <= results["near"]["stages"][-1]["cost"] * 1.001
    assert "Not flyable" not in (tmp_path / "on" / "report.md").read_text()


# --- 13. one tolerance ---------------------------------------------------------------------------

@settings(max_examples=100, deadline=None)
@given(st.floats(-3e-6, 3e-6), st.floats(-3e-6, 3e-6), st.floats(-3e-6, 3e-6))
def test_feasible_and_audit_agree_at_the_limits(d_turn, d_len, d_total):
    # A track whose turn, shortest segment and total length sit within a few 1e-6 of their
    # limits: the cost model's g(gamma) and the audit (two implementations) must agree, but
    # for a 1e-9 band round the tolerance itself, where rounding decides either way.
    from hypothesis import assume

    assume(all(abs(abs(d) - 1e-6) > 1e-9 for d in (d_turn, d_len, d_total)))
    theta = math.radians(30.0) + d_turn
    a = np.array([0.0, 0.0])
    b = a + 50.0 * np.array([1.0, 0.0])
    c = b + (20.0 + d_len) * np.array([math.cos(theta), math.sin(theta)])
    t = c + 50.0 * np.array([1.0, 0.0]) @ np.array([[math.cos(theta), math.sin(theta)],
                                                      [-math.sin(theta), math.cos(theta)]])
    nodes = np.array([a, b, c, t])
    total = float(np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum())
    sc = Scenario(name="limits", start=tuple(a), goal=tuple(t), bounds=((-10.0, -10.0), (200.0, 200.0)),
                  threats=(), constraints=dataclasses.replace(
                      load_scenario(PAPER).constraints, min_segment_length=20.0,
                      max_turn_angle_deg=30.0, max_track_length=total - d_total))
    audit = audit_track(sc, nodes)
    ev = CostModel.from_scenario(sc).evaluate(nodes)
    assert bool(ev.feasible[0]) == audit.flight_ok


def test_refined_stages_are_feasible_exactly_when_they_pass(planned):
    data = json.loads((planned / "result.json").read_text())
    for stage in data["stages"]:
        if stage["audit"]["passed"]:
            assert stage["feasible"], stage["name"]


# --- 14. control characters and markup in names -------------------------------------------------

@pytest.mark.parametrize("name", ["bad\x00name", "esc\x1b[31m", "bidi\u202eeman", "line\u2028sep"])
def test_control_characters_in_names_are_refused(tmp_path, name):
    p = tmp_path / "c.toml"
    p.write_text(small_scenario_text().replace('name = "A"', f"name = {json.dumps(name)}"))
    err = one_line_error(run("plan", p, "--out", tmp_path / "o"))
    assert "threats[0].name" in err and "control character" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_markup_in_names_is_escaped_in_every_output(tmp_path):
    hostile = '<b>&"x|y</b>'
    p = tmp_path / "m.toml"
    p.write_text(small_scenario_text().replace('name = "A"', f"name = {json.dumps(hostile)}")
                 .replace('name = "small"', f"name = {json.dumps(hostile)}")
                 + '\n[geo]\norigin = [47.0, 8.0, 400.0]\n')
    out = tmp_path / "o"
    assert run("plan", p, "--out", out).returncode == 0
    for svg in out.glob("*.svg"):
        ET.parse(svg)  # well-formed XML
    html = (out / "report.html").read_text()
    assert "<b>&" not in html and "&lt;b&gt;&amp;" in html
    md = (out / "report.md").read_text()
    table_rows = [ln for ln in md.splitlines() if ln.startswith("|") and "x" in ln and "y" in ln
                  and "&" in ln]
    assert table_rows and all("x\\|y" in ln for ln in table_rows)
    exp = tmp_path / "m.kml"
    assert run("export", out / "result.json", "--format", "kml", "--out", exp).returncode == 0
    ET.parse(exp)


# --- 15. solver chatter stays out of the terminal -----------------------------------------------

@pytest.mark.slow
def test_plan_prints_nothing_on_stderr_for_a_narrow_gap(tmp_path):
    p = tmp_path / "gap.toml"
    p.write_text('name = "gap"\nstart = [0.0, 50.0]\ngoal = [100.0, 50.0]\n'
                 'bounds = [[0.0, 0.0], [100.0, 100.0]]\n'
                 '[[threats]]\ncenter = [50.0, 20.0]\nradius = 28.0\n'
                 '[[threats]]\ncenter = [50.0, 80.0]\nradius = 28.0\n'
                 '[constraints]\nmin_segment_length = 2.0\nmax_track_length = 300.0\n'
                 '[planner]\nsegments = 10\nswarm = 40\niterations = 40\n')
    # A new process: what the solvers' C code prints goes past Python's streams.
    proc = run_process("plan", p, "--out", tmp_path / "o")
    assert proc.returncode in (0, 1) and proc.stderr == ""


# --- 16. typos ------------------------------------------------------------------------------------

@pytest.mark.parametrize("body, typo, suggestion", [
    ('center = [50.0, 0.0]\nraduis = 10.0', "raduis", "radius"),   # the required key misspelt
    ('center = [50.0, 0.0]\nradius = 10.0\nstrenght = 1.0', "strenght", "strength"),
    ('centre = [50.0, 0.0]\nradius = 10.0', "centre", "center")])
def test_a_typo_is_reported_as_an_unknown_key_with_a_suggestion(body, typo, suggestion):
    text = small_scenario_text(threat=f'[[threats]]\nname = "A"\n{body}\n')
    with pytest.raises(InputError) as info:
        parse_scenario(tomllib.loads(text), "t.toml")
    assert info.value.line() == (f"t.toml: threats[0]: unknown key {typo!r} "
                                 f"(did you mean {suggestion!r}?)")


def test_a_typo_in_a_section_is_reported_first():
    text = small_scenario_text(constraints="[constraints]\nmax_turn_angle = 60.0\n")
    with pytest.raises(InputError) as info:
        parse_scenario(tomllib.loads(text), "t.toml")
    assert "unknown key 'max_turn_angle' (did you mean 'max_turn_angle_deg'?)" in info.value.line()


# --- 17. CSV tracks ------------------------------------------------------------------------------

@pytest.mark.slow
def test_csv_headers_are_read_and_the_uninterpretable_refused(tmp_path, planned, paper):
    from hybrid_planner.earth.frame import Origin, to_geodetic

    nodes = np.array(json.loads((planned / "result.json").read_text())["stages"][-1]["nodes"])
    lat, lon = to_geodetic(nodes, Origin(*paper.geo.origin))
    files = {"xy.csv": "x,y\n" + "\n".join(f"{float(x)!r},{float(y)!r}" for x, y in nodes),
             "lonlat.csv": "lon,lat\n" + "\n".join(f"{b:.10f},{a:.10f}" for a, b in zip(lat, lon)),
             "latlon.csv": "lat,lon\n" + "\n".join(f"{a:.10f},{b:.10f}" for a, b in zip(lat, lon))}
    for name, text in files.items():
        (tmp_path / name).write_text(text + "\n")
        ok = run("audit", tmp_path / name, "--scenario", PAPER)
        assert ok.returncode == 0 and "audit PASSED" in ok.stdout, (name, ok.stdout, ok.stderr)
    (tmp_path / "three.csv").write_text("x,y,z\n5,5,0\n1023,1023,0\n")
    assert "no terrain" in one_line_error(run("audit", tmp_path / "three.csv", "--scenario", PAPER))
    (tmp_path / "three2.csv").write_text("5,5,0\n1023,1023,0\n")
    assert "3 columns" in one_line_error(run("audit", tmp_path / "three2.csv", "--scenario", PAPER))
    (tmp_path / "four.csv").write_text("5,5,0,1\n1023,1023,0,1\n")
    assert "4 columns" in one_line_error(run("audit", tmp_path / "four.csv", "--scenario", PAPER))
    (tmp_path / "north.csv").write_text("northing,easting\n5,5\n1023,1023\n")
    assert "header" in one_line_error(run("audit", tmp_path / "north.csv", "--scenario", PAPER))


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(0.2, 4)), min_size=2,
                max_size=6),
       st.lists(st.tuples(st.integers(0, 5), st.floats(0, 2 * math.pi), st.floats(0, 2 * math.pi)),
                min_size=1, max_size=12))
def test_arc_blocking_agrees_with_dense_sampling(circles, arcs):
    # The bound drops an arc only if it passes inside another circle (dropping a free arc could
    # make L* too long, and the certificate false); it keeps one only if it stays outside. Both
    # checked against points every 1e-4 rad along the arc.
    from hybrid_planner.refine.bound import _arcs_in_other_circles

    centers = np.array([[x, y] for x, y, _ in circles])
    radii = np.array([r for *_, r in circles])
    ci = np.array([i % len(circles) for i, _, _ in arcs])
    a0 = np.array([a for _, a, _ in arcs])
    a1 = a0 + np.array([w for *_, w in arcs])
    blocked = _arcs_in_other_circles(ci, a0, a1, centers, radii)
    for k in range(len(ci)):
        t = np.linspace(a0[k], a1[k], max(2, int((a1[k] - a0[k]) / 1e-4)))
        pts = centers[ci[k]] + radii[ci[k]] * np.column_stack([np.cos(t), np.sin(t)])
        depth = radii[None, :] - np.linalg.norm(pts[:, None, :] - centers[None, :, :], axis=2)
        depth[:, ci[k]] = -np.inf
        deepest = depth.max()
        if blocked[k]:
            assert deepest > -1e-6, "a free arc was dropped"
        else:
            assert deepest < 1e-6, "an arc through another circle was kept"
