"""End to end: `plan` on the paper scenario writes result.json (SPEC §3) and the reports."""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import cli
from hybrid_planner.checks.audit import audit_track
from hybrid_planner.objective.cost import CostModel


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    # The README's command as a user runs it: a new process, end to end.
    out = tmp_path_factory.mktemp("plan")
    proc = subprocess.run([sys.executable, "-m", "hybrid_planner", "plan", "--out", str(out),
                           "--seed", "3"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads((out / "result.json").read_text())


@pytest.mark.slow
def test_result_json_contract(planned, paper):
    out, data = planned
    assert data["scenario"] == "paper" and data["seed"] == 3
    assert [s["name"] for s in data["stages"]] == ["coarse", "convex", "refined"]
    model = CostModel.from_scenario(paper)
    for st in data["stages"]:
        nodes = np.array(st["nodes"])
        assert nodes.shape == (paper.planner.segments + 1, 2)
        assert tuple(nodes[0]) == paper.start and tuple(nodes[-1]) == paper.goal
        # The cost written is the paper's J of the nodes written, recomputed here.
        assert st["cost"] == pytest.approx(model.cost(nodes)[0], rel=1e-12)
        audit = audit_track(paper, nodes)
        assert st["audit"]["passed"] == audit.passed
        assert st["audit"]["min_clearance"] == pytest.approx(audit.min_clearance)
        assert st["feasible"] == audit.flight_ok
        assert st["seconds"] >= 0
        for key in ("min_segment_length", "max_turn_angle_deg", "track_length"):
            assert key in st["audit"]
    refined = data["stages"][-1]
    assert refined["audit"]["passed"]
    assert data["lower_bound"] <= refined["cost"]
    assert 0 <= data["gap"] < 0.01


def test_reports_written(planned):
    out, _ = planned
    for name in ("report.md", "report.html", "map.svg", "turns.svg", "segments.svg",
                 "clearance.svg", "convergence.svg"):
        assert (out / name).stat().st_size > 0, name
    html = (out / "report.html").read_text()
    assert html.count("<svg") >= 5
    # Self-contained: nothing is fetched (namespace URIs inside SVG are not fetches); the
    # map's pan/zoom script is inline.
    for ref in ("<script src", 'src="http', "href=\"http", "@import", "url(http", "<link"):
        assert ref not in html, ref
    assert html.count("<script>") == 1
    md = (out / "report.md").read_text()
    assert "Stage comparison" in md and "Constraint audit" in md and "map.svg" in md
    lines = md.splitlines()
    for i, line in enumerate(lines[1:], start=1):  # CommonMark: a heading after a table
        if line.startswith("#"):
            assert lines[i - 1] == "", (i, lines[i - 1], line)
    wps = (out / "waypoints.csv").read_text().splitlines()
    assert wps[0].startswith("wp,lat_deg,lon_deg") and len(wps) == 22  # header + S..T


def test_audit_command_exit_status(planned, tmp_path):
    out, data = planned
    ok = cli("audit", out / "result.json")
    assert ok.returncode == 0, ok.stderr
    assert "audit PASSED" in ok.stdout
    # A track straight through the threats fails: exit 1, and the audit files are written.
    csv = tmp_path / "straight.csv"
    csv.write_text("x,y\n" + "\n".join(f"{x},{x}" for x in np.linspace(5, 1023, 21)) + "\n")
    bad = cli("audit", csv, "--out", tmp_path / "a", "--scenario", "paper")
    assert bad.returncode == 1
    assert "FAILED" in bad.stdout
    assert json.loads((tmp_path / "a" / "audit.json").read_text())["passed"] is False


def test_audit_bad_track_file(tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("x,y\n1,2\nthree,4\n")
    proc = cli("audit", csv, "--scenario", "paper")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "line 3" in proc.stderr


@pytest.mark.slow
def test_plan_without_a_flyable_track_says_so_and_exits_1(tmp_path):
    # Two overlapping discs wall the box off from side to side: no track inside the bounds.
    scen = tmp_path / "wall.toml"
    scen.write_text('name = "wall"\nstart = [0.0, 50.0]\ngoal = [100.0, 50.0]\n'
                    'bounds = [[0.0, 0.0], [100.0, 100.0]]\n'
                    '[[threats]]\ncenter = [50.0, 20.0]\nradius = 30.0\n'
                    '[[threats]]\ncenter = [50.0, 75.0]\nradius = 30.0\n'
                    '[constraints]\nmin_segment_length = 2.0\nmax_track_length = 300.0\n'
                    '[planner]\nsegments = 10\nswarm = 40\niterations = 40\n')
    out = tmp_path / "o"
    proc = cli("plan", scen, "--out", out)
    assert proc.returncode == 1, proc.stderr
    assert "audit FAILED" in proc.stdout
    data = json.loads((out / "result.json").read_text())
    assert data["passed"] is False and data["gap"] is None
    assert any("No stage passes the audit" in n for n in data["notes"])
    assert "Not flyable" in (out / "report.md").read_text()


def test_the_in_process_command_line_shows_warnings_as_a_new_process_would(monkeypatch):
    # conftest.cli stands in for a new interpreter in the one-line stderr checks: a warning
    # must reach its stderr (pytest would keep it), and a DeprecationWarning must not.
    import importlib
    import warnings

    main_module = importlib.import_module("hybrid_planner.cli.main")

    def warns(argv):
        warnings.warn("probe", UserWarning)
        warnings.warn("old", DeprecationWarning)
        return 0

    monkeypatch.setattr(main_module, "main", warns)
    out = cli("plan")
    assert out.returncode == 0 and "UserWarning: probe" in out.stderr and "old" not in out.stderr
