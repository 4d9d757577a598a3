"""Contract tests over the registries: every refinement stage keeps S and T and never worsens
a passing input; every export format reads back within 1 m; every result speaks one vocabulary."""

import subprocess
import sys

import numpy as np
import pytest

from hybrid_planner.checks.audit import audit_track
from hybrid_planner.registry import EXPORT_FORMATS, REFINE_STAGES

SUFFIX = {"geojson": ".geojson", "kml": ".kml", "qgc": ".plan", "wpl": ".waypoints"}
VOCABULARY = ("nodes", "cost", "status", "message", "success", "iterations", "evaluations", "seconds")


@pytest.fixture(scope="module")
def planned(tmp_path_factory, paper):
    from hybrid_planner.planning.pipeline import plan

    out = tmp_path_factory.mktemp("contract")
    res = plan(paper, 4)
    from hybrid_planner.report.plan_report import write_plan_report

    write_plan_report(res, out)
    return res, out


def _stage_fn(name):
    from importlib import import_module

    spec = REFINE_STAGES[name]
    return getattr(import_module(spec.module), spec.function)


@pytest.mark.parametrize("name", REFINE_STAGES)
def test_every_stage_keeps_s_and_t_and_never_worsens_a_passing_input(planned, paper, name):
    from hybrid_planner.objective.cost import CostModel
    from hybrid_planner.refine.common import RefineProblem

    res, _ = planned
    problem = RefineProblem.from_scenario(paper)
    model = CostModel.from_scenario(paper)
    for start in (res.final.nodes, res.stage("convex").nodes):
        assert audit_track(paper, start).passed
        out = _stage_fn(name)(problem, start)
        assert np.array_equal(out.nodes[0], paper.start) and np.array_equal(out.nodes[-1], paper.goal)
        if out.success and audit_track(paper, out.nodes).passed:
            assert model.cost(out.nodes)[0] <= model.cost(start)[0] * (1 + 1e-9)


@pytest.mark.parametrize("fmt", sorted(EXPORT_FORMATS))
def test_every_export_format_reads_back_within_1m(planned, paper, fmt, tmp_path):
    from hybrid_planner.interop.trackio import read_track

    res, out = planned
    path = tmp_path / f"t{SUFFIX[fmt]}"
    p = subprocess.run([sys.executable, "-m", "hybrid_planner", "export", str(out / "result.json"),
                        "--format", fmt, "--out", str(path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    back = read_track(path, scenario=paper if fmt == "wpl" else None)
    assert back.nodes.shape == res.final.nodes.shape
    assert np.linalg.norm(back.nodes - res.final.nodes, axis=1).max() * 1000 < 1.0


def test_search_and_stage_results_share_one_vocabulary(planned, paper):
    from hybrid_planner.search import run_search

    res, _ = planned
    search = run_search(paper, "gpso", 1)
    for result in (search, res.final):
        for key in VOCABULARY:
            assert hasattr(result, key), (type(result).__name__, key)
        assert set(VOCABULARY) <= set(result.to_dict())
