"""`compare` writes the SPEC's compare.json and the Table 2 / Fig. 4 documents."""

import json

import numpy as np
import pytest

from hybrid_planner.studies.compare import PAPER_TABLE2, relative_improvements
from hybrid_planner.objective.cost import CostModel
from hybrid_planner.interop.loading import load_scenario

from conftest import small_scenario_text, cli


def test_paper_relative_improvements_reproduce_the_papers_percentages():
    summary = {a: {"mean": acc, "convergence_generation": rate} for a, (acc, rate) in PAPER_TABLE2.items()}
    rel = {r["versus"]: r for r in relative_improvements(summary)}
    # The paper prints 11.16% / 18.47% (accuracy) and 55.70% / 43.51% (rate; 43.41% by its own table).
    assert rel["ga"]["accuracy"] == pytest.approx(0.1116, abs=5e-5)
    assert rel["pso"]["accuracy"] == pytest.approx(0.1847, abs=1e-4)
    assert rel["ga"]["rate"] == pytest.approx(0.5570, abs=5e-5)
    assert rel["pso"]["rate"] == pytest.approx(0.4341, abs=1e-4)


@pytest.mark.slow
def test_compare_cli_contract(tmp_path):
    scen = tmp_path / "small.toml"
    scen.write_text(small_scenario_text())
    out = tmp_path / "cmp"
    proc = cli("compare", str(scen), "--runs", "3", "--seed", "4", "--out", str(out),
               "--algorithms", "gpso,pso,ga,de")
    assert proc.returncode == 0, proc.stderr
    data = json.loads((out / "compare.json").read_text())
    assert data["scenario"] == "small" and data["runs"] == 3
    recs = data["records"]
    assert len(recs) == 12
    s = load_scenario(scen)
    model = CostModel.from_scenario(s)
    for r in recs:
        assert {"algorithm", "seed", "best_cost", "feasible", "convergence_generation", "evaluations",
                "seconds", "nodes", "history"} <= set(r)
        nodes = np.array(r["nodes"])
        ev = model.evaluate(nodes)
        assert r["best_cost"] == pytest.approx(ev.cost[0])
        assert r["feasible"] == bool(ev.feasible[0])
        assert r["history"][-1] == pytest.approx(ev.fitness[0])
        assert 1 <= r["convergence_generation"] <= len(r["history"])
        assert r["evaluations"] <= s.planner.swarm * s.planner.iterations
    assert sorted({r["seed"] for r in recs}) == [4, 5, 6]
    for name in ("compare.md", "compare.html", "fig4.svg"):
        assert (out / name).stat().st_size > 0
    assert "Rank-sum" in (out / "compare.md").read_text()


def test_compare_unknown_algorithm_is_input_error(tmp_path):
    proc = cli("compare", "--runs", "1", "--algorithms", "gpso,annealing", "--out",
               str(tmp_path / "x"))
    assert proc.returncode == 2 and "annealing" in proc.stderr
    assert not (tmp_path / "x").exists()
