"""Contract tests over the registries: every refinement stage keeps S and T and never worsens
a passing input; every export format reads back within 1 m; every result speaks one vocabulary."""

from pathlib import Path

import numpy as np
import pytest

from conftest import cli
from hybrid_planner.checks.audit import audit_track
from hybrid_planner.registry import EXPORT_FORMATS, REFINE_STAGES

ROOT = Path(__file__).resolve().parents[1]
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
    from functools import partial
    from importlib import import_module

    return partial(import_module(REFINE_STAGES[name].module).run_stage, name)


def test_each_stage_is_picked_by_what_its_solvers_accept(paper):
    """The 2-D and terrain solvers stand side by side; the first that accepts runs."""
    from dataclasses import replace
    from importlib import import_module

    from hybrid_planner.interop.loading import load_scenario
    from hybrid_planner.refine.common import RefineProblem
    from hybrid_planner.refine.convex import ConvexSettings

    stages = import_module(REFINE_STAGES["convex"].module)
    flat = RefineProblem.from_scenario(paper)
    hill = RefineProblem.from_scenario(load_scenario(ROOT / "scenarios" / "jacksboro.toml"))
    picked = {(kind, terrain): type(stages.solver_for(name, problem, settings)[0]).__name__
              for kind, name, settings in (("convex", "convex", ConvexSettings()),
                                           ("convex+terrain", "convex",
                                            replace(ConvexSettings(), terrain=True)),
                                           ("nlp", "refined", None))
              for terrain, problem in (("flat", flat), ("hill", hill))}
    assert picked == {("convex", "flat"): "PlanarConvex", ("convex", "hill"): "PlanarConvex",
                      ("convex+terrain", "flat"): "PlanarConvex",
                      ("convex+terrain", "hill"): "TerrainConvex",
                      ("nlp", "flat"): "PlanarNlp", ("nlp", "hill"): "TerrainNlp"}
    for spec in REFINE_STAGES.values():  # every solver named in the registry exists
        assert all(callable(getattr(stages, solver)) for solver in spec.solvers)
    with pytest.raises(ValueError, match="holds no via nodes"):
        stages.run_stage("refined", hill, np.zeros((3, 3)), fixed=(1,))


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
    p = cli("export", str(out / "result.json"), "--format", fmt, "--out", str(path))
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


def test_every_format_has_one_signature_and_the_table_dispatches():
    """read(text, source) for each format, write(nodes, context) for each export format, and
    the readers claim files by content before name (a .json that is a plan reads as one)."""
    import inspect

    from hybrid_planner.interop.formats import AIRSPACE_READERS, FORMATS, format_module

    assert set(EXPORT_FORMATS) <= set(FORMATS) and set(AIRSPACE_READERS) <= set(FORMATS)
    for name in FORMATS:
        assert list(inspect.signature(format_module(name).read).parameters) == ["text", "source"]
    for name in EXPORT_FORMATS:
        assert list(inspect.signature(format_module(name).write).parameters) == ["nodes", "context"]
    qgc, geojson = format_module("qgc"), format_module("geojson")
    plan = {"fileType": "Plan"}
    assert qgc.claims("{}", plan, ".json") and not geojson.claims("{}", plan, ".json")
    assert geojson.claims("{}", {"type": "FeatureCollection"}, ".json")
    assert format_module("wpl").claims("QGC WPL 110\n", None, ".txt")
