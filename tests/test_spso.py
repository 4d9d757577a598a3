"""The SPSO benchmark's cost against a plain transcription of the repository's MyCost.m loops,
and the spherical-vector PSO's contract."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hybrid_planner.studies.spso import SpsoModel, load_model, my_cost, spso
from hybrid_planner.studies.spso.algorithm import bounds, to_cartesian

DEM = Path(__file__).resolve().parents[2] / "shared" / "terrain" / "ChrismasTerrain.tif"


def matlab_round(v: float) -> int:
    return int(math.floor(v + 0.5)) if v >= 0 else -int(math.floor(-v + 0.5))


def dist_p2s(x, a, b) -> float:
    """DistP2S.m, line by line."""
    x, a, b = (np.asarray(v, float) for v in (x, a, b))
    d_ab, d_ax, d_bx = np.linalg.norm(a - b), np.linalg.norm(a - x), np.linalg.norm(b - x)
    if d_ab != 0:
        if np.dot(a - b, x - b) * np.dot(b - a, x - a) >= 0:
            return abs(np.linalg.det(np.array([b - a, x - a]))) / d_ab
        return min(d_ax, d_bx)
    return d_ax


def my_cost_loops(model: SpsoModel, x, y, z) -> float:
    """MyCost.m transcribed loop for loop (1-based indices kept in the comments' sense)."""
    H = model.heights
    xs, ys, zs = model.start
    xf, yf, zf = model.end
    x_all, y_all, z_all = [xs, *x, xf], [ys, *y, yf], [zs, *z, zf]
    N = len(x_all)
    z_abs = [z_all[i] + H[matlab_round(y_all[i]) - 1, matlab_round(x_all[i]) - 1] for i in range(N)]
    J1 = 0.0
    for i in range(N - 1):
        J1 += math.sqrt((x_all[i + 1] - x_all[i]) ** 2 + (y_all[i + 1] - y_all[i]) ** 2
                        + (z_abs[i + 1] - z_abs[i]) ** 2)
    J2 = 0.0
    drone, danger = 1.0, 10.0
    for tx, ty, _, R in model.threats:
        for j in range(N - 1):
            d = dist_p2s([tx, ty], [x_all[j], y_all[j]], [x_all[j + 1], y_all[j + 1]])
            if d > R + drone + danger:
                c = 0.0
            elif d < R + drone:
                c = math.inf
            else:
                c = R + drone + danger - d
            J2 += c
    J3 = 0.0
    for i in range(model.n):
        J3 += math.inf if z[i] < 0 else abs(z[i] - (model.zmax + model.zmin) / 2)
    J4 = 0.0
    for i in range(1, N - 1):  # MATLAB i = 1 .. N-2
        for j in range(i, 0, -1):
            s1 = np.array([x_all[j] - x_all[j - 1], y_all[j] - y_all[j - 1], 0.0])
            if np.count_nonzero(s1):
                break
        for j in range(i, N - 1):
            s2 = np.array([x_all[j + 1] - x_all[j], y_all[j + 1] - y_all[j], 0.0])
            if np.count_nonzero(s2):
                break
        climb1 = math.degrees(math.atan2(z_abs[i] - z_abs[i - 1], np.linalg.norm(s1)))
        climb2 = math.degrees(math.atan2(z_abs[i + 1] - z_abs[i], np.linalg.norm(s2)))
        turn = math.degrees(math.atan2(np.linalg.norm(np.cross(s1, s2)), np.dot(s1, s2)))
        if abs(turn) > 45:
            J4 += abs(turn)
        if abs(climb2 - climb1) > 45:
            J4 += abs(climb2 - climb1)
    return 5 * J1 + 1 * J2 + 10 * J3 + 1 * J4


@pytest.fixture(scope="module")
def model() -> SpsoModel:
    if DEM.exists():
        return load_model(DEM)
    rng = np.random.default_rng(0)  # a stand-in of the same size where the DEM is absent
    return SpsoModel(heights=rng.uniform(50, 300, (879, 1045)))


def random_paths(model, rng, count):
    lo, hi = bounds(model)
    pos = rng.uniform(lo[:, None], hi[:, None], size=(count, 3, model.n))
    x, y, z = to_cartesian(model, pos[:, 0], pos[:, 1], pos[:, 2])
    # Edge cases the loops treat specially: repeated nodes (zero-length projections, also at
    # the ends), z below the ground, nodes straight on a threat, halves for round().
    x[0, 3:5], y[0, 3:5] = x[0, 2], y[0, 2]
    x[1, :2], y[1, :2] = model.start[0], model.start[1]
    z[2, 4] = -1.0
    x[3, 5], y[3, 5] = 400.0, 500.0
    x[4, :], y[4, :] = np.floor(x[4]) + 0.5, np.floor(y[4]) + 0.5
    return x, y, z


def test_vectorised_mycost_equals_the_transcribed_loops(model):
    rng = np.random.default_rng(7)
    x, y, z = random_paths(model, rng, 300)
    fast = my_cost(model, x, y, z)
    for k in range(len(x)):
        slow = my_cost_loops(model, x[k], y[k], z[k])
        if math.isinf(slow):
            assert math.isinf(fast[k]), k
        else:
            assert fast[k] == pytest.approx(slow, rel=1e-12, abs=1e-9), k
    assert np.isinf(fast).any() and np.isfinite(fast).any()  # both kinds were exercised


def test_hand_computed_cost_of_a_straight_low_path():
    """Flat ground at 0, no threats near, nodes on the diagonal at 150 m: J1 is the length,
    J2 = J3 = J4 = 0, so MyCost = 5 |end - start|."""
    flat = SpsoModel(heights=np.zeros((900, 1100)), threats=np.array([[50.0, 850.0, 0.0, 10.0]]))
    t = np.arange(1, 11) / 11
    x = 200 + 600 * t
    y = 100 + 700 * t
    cost = my_cost(flat, x[None], y[None], np.full((1, 10), 150.0))
    assert cost[0] == pytest.approx(5 * math.hypot(600, 700))


def test_spso_is_reproducible_and_improves(model):
    a = spso(model, np.random.default_rng(3), particles=40, iterations=15)
    b = spso(model, np.random.default_rng(3), particles=40, iterations=15)
    assert a.cost == b.cost and np.array_equal(a.x, b.x)
    assert a.history[-1] <= a.history[0] and math.isfinite(a.cost)
    # Whole swarms drawn until one path is finite, then 15 iterations of the 40 particles,
    # each counted once (a particle redone after an improvement of the global best is not).
    assert a.evaluations >= 40 * 16 and (a.evaluations - 15 * 40) % 40 == 0
    # The best path's cost is what MyCost says of it.
    assert my_cost(model, a.x[None], a.y[None], a.z[None])[0] == pytest.approx(a.cost)


def test_the_planners_swarms_run_on_mycost(model):
    from hybrid_planner.studies.spso.search import MyCostProblem, search

    r = search(model, "gpso", seed=2, swarm=30, iterations=10)
    assert math.isfinite(r.cost) and r.nodes.shape == (model.n + 2, 3)
    genes = r.nodes[1:-1].ravel()
    assert MyCostProblem(model).fitness(genes)[0] == pytest.approx(r.cost)
    assert r.evaluations <= 30 * 10


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_compare_on_mycost_puts_spso_the_swarms_and_the_hybrid_in_one_table():
    import hybrid_planner as hp
    from hybrid_planner.studies.spso import compare as spso_compare

    sc = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
    records = spso_compare.run(sc, ["spso", "gpso", "hybrid"], 1, 1, particles=30, iterations=8)
    by = {r["algorithm"]: r for r in records}
    assert set(by) == {"spso", "gpso", "hybrid"}
    model = spso_compare.model_of(sc)
    for r in records:
        assert math.isfinite(r["best_cost"])
    assert by["hybrid"]["audit_passed"] and by["hybrid"]["feasible"]
    doc, summary, _ = spso_compare.document(sc, records)
    assert "MyCost" in doc.markdown() and summary["spso"]["runs"] == 1
    assert "Best MyCost reached at equal wall time" in doc.markdown()
    for r in records:  # every run's times rise to its own wall time
        assert len(r["times"]) == len(r["history"])
        assert np.all(np.diff(r["times"]) >= 0) and r["times"][-1] == pytest.approx(r["seconds"])
    assert model.heights.shape == (879, 1045)


def test_compare_objective_spso_refuses_another_scenario_and_unknown_algorithms(capsys):
    from hybrid_planner.cli.main import main

    assert main(["compare", str(ROOT / "scenarios" / "jacksboro.toml"), "--objective", "spso",
                 "--runs", "1", "--out", "/tmp/never-written-spso"]) == 2
    assert "1045 x 879" in capsys.readouterr().err
    assert main(["compare", str(ROOT / "scenarios" / "spso-christmas.toml"), "--objective",
                 "spso", "--algorithms", "spso,de", "--out", "/tmp/never-written-spso"]) == 2
    assert "de" in capsys.readouterr().err
    assert not Path("/tmp/never-written-spso").exists()


@pytest.mark.slow
def test_the_mycost_nlp_beats_the_planned_track_within_its_certificate():
    import hybrid_planner as hp
    from hybrid_planner.earth.frame import Origin
    from hybrid_planner.studies.spso.cost import terms
    from hybrid_planner.studies.spso.frame import local_to_pixels, track_cost
    from hybrid_planner.studies.spso.nlp import (MyCostSettings, judged_scenario, mycost_lower_bound,
                                         refine_mycost, starts)
    from hybrid_planner.studies.spso.refine import mycost_profile
    from hybrid_planner.earth.terrain import terrain_of

    sc = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
    model = load_model(sc.terrain.dem)  # the scenario's own DEM (the fixture may stand in)
    origin = Origin(*sc.geo.origin)
    res = hp.plan(sc, seed=1)
    planned = track_cost(model, mycost_profile(model, sc, terrain_of(sc), res.final.nodes,
                                               origin)[0].nodes, origin)
    best = refine_mycost(model, sc, starts(sc, res, 1, spacings=3), MyCostSettings(polish=1))
    # Judged apart from the search: MyCost from the nodes, the exact audit of the band for
    # every point of every segment against MyCost's own no-go discs.
    assert track_cost(model, best.nodes, origin) == pytest.approx(best.cost, rel=1e-12)
    audit = hp.audit_track(judged_scenario(sc), best.nodes)
    assert audit.passed and min(a.lowest_agl for a in audit.altitudes) >= 100.0 - 1e-6
    x, y = local_to_pixels(best.nodes, origin)
    z = best.nodes[:, 2] - model.ground(x, y)
    j1, j2, j3, j4 = (float(v[0]) for v in terms(model, x[None, 1:-1], y[None, 1:-1], z[None, 1:-1]))
    assert j4 == 0.0 and j2 < 30.0
    # Lower than the planned track's own MyCost, and above the certificate: no path can beat
    # 5 x the shortest way round the discs, which is itself above 5 x the straight line.
    bound = mycost_lower_bound(model, sc)
    straight = 5 * math.hypot(*(model.end[:2] - model.start[:2]))
    assert straight < bound <= best.cost < planned
    assert best.cost <= bound * 1.015


@pytest.mark.slow
def test_plan_objective_spso_scores_every_stage_on_mycost(tmp_path, capsys):
    import json

    import hybrid_planner as hp
    from hybrid_planner.cli.main import main
    from hybrid_planner.earth.frame import Origin
    from hybrid_planner.studies.spso.frame import track_cost

    assert main(["plan", str(ROOT / "scenarios" / "jacksboro.toml"), "--objective", "spso",
                 "--out", str(tmp_path / "no")]) == 2
    assert "1045 x 879" in capsys.readouterr().err and not (tmp_path / "no").exists()
    assert main(["plan", str(ROOT / "scenarios" / "spso-christmas.toml"), "--objective", "spso",
                 "--out", str(tmp_path / "p")]) == 0
    said = capsys.readouterr()
    assert "MyCost = " in said.out
    assert "now the NLP on MyCost itself" in said.err  # the long part is announced
    data = json.loads((tmp_path / "p" / "result.json").read_text())
    assert data["objective"] == "spso"
    assert [s["name"] for s in data["stages"]] == ["coarse", "convex", "refined-j", "refined"]
    sc = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
    model = load_model(sc.terrain.dem)
    origin = Origin(*sc.geo.origin)
    for s in data["stages"]:
        mine = track_cost(model, np.array(s["nodes"]), origin)
        # Strict JSON: an infinite MyCost (a track through a threat) is written as null.
        assert (s["cost"] is None and math.isinf(mine)) or s["cost"] == pytest.approx(mine)
    final = data["stages"][-1]
    assert final["audit"]["passed"] and final["cost"] < data["stages"][2]["cost"]
    assert 0 <= data["gap"] and data["lower_bound"] <= final["cost"]
    # What result.json carries is what `audit` judges: MyCost's no-go discs, no margin.
    assert main(["audit", str(tmp_path / "p" / "result.json"), "--quiet"]) == 0
    assert "MyCost" in (tmp_path / "p" / "report.md").read_text()


@pytest.mark.slow
def test_the_mycost_profile_straight_to_clarabel_is_its_cvxpy_statement(monkeypatch):
    # MyCost's altitude terms handed to Clarabel as triplets (LegsAndTarget) against the same
    # objective stated through cvxpy: the same altitudes and MyCost on planned tracks and on
    # the shortest path's starts (several of which cross MyCost's no-go discs: cost inf).
    import hybrid_planner as hp
    import hybrid_planner.refine.profile as profile
    from hybrid_planner.earth.frame import Origin
    from hybrid_planner.studies.spso.nlp import starts
    from hybrid_planner.studies.spso.refine import mycost_profile
    from hybrid_planner.earth.terrain import terrain_of

    sc = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
    model = load_model(sc.terrain.dem)
    origin, terrain = Origin(*sc.geo.origin), terrain_of(sc)
    res = hp.plan(sc, seed=3)
    tracks = ([t[:, :2] for _, t in starts(sc, res, 3, spacings=4)]
              + [st.nodes for c in res.candidates for st in c.stages.values()])
    direct = [mycost_profile(model, sc, terrain, t, origin) for t in tracks]
    monkeypatch.setattr(profile, "_direct", lambda *a, **k: None)
    stated = [mycost_profile(model, sc, terrain, t, origin) for t in tracks]
    assert any(math.isfinite(c) for _, c in direct)
    for (a, ca), (b, cb) in zip(direct, stated):
        assert a.status == b.status
        assert np.abs(a.nodes[:, 2] - b.nodes[:, 2]).max() < 1e-4  # m
        assert ca == pytest.approx(cb, rel=1e-9) or (math.isinf(ca) and math.isinf(cb))


def test_structural_moves_straighten_a_run_in_a_band_and_free_straight_nodes():
    # Hand-built: a threat at the origin (R 10 px: MyCost's band reaches 21 px) skirted by four
    # segments, then a straight run. Every moved track keeps the node count and the ends; one
    # straightens the run (its three inner nodes dropped, parked beside the nodes left); one
    # frees the node at (60, 12), which does not turn.
    from hybrid_planner.studies.spso.nlp import PARK_PX, structural_moves

    model = SpsoModel(heights=np.zeros((200, 200)), threats=np.array([[0.0, 0.0, 0.0, 10.0]]))
    P = np.array([[-60, 12], [-12, 12], [0, 13], [12, 12], [60, 12], [90, 12], [120, 12.0]])
    moved = structural_moves(model, P)
    assert moved and all(len(Q) == len(P) and np.array_equal(Q[0], P[0])
                         and np.array_equal(Q[-1], P[-1]) for Q in moved)

    def has(Q, p):
        return any(np.allclose(q, p) for q in Q)

    straight = [Q for Q in moved if not any(has(Q, p) for p in P[1:4])]
    assert straight and all(has(Q, P[4]) and has(Q, P[5]) for Q in straight)
    # Its three freed nodes are parked PARK_PX apart along the segments leaving the nodes left.
    Q = straight[0]
    steps = np.linalg.norm(np.diff(Q, axis=0), axis=1)
    assert np.isclose(steps, PARK_PX).sum() == 3
    assert any(not has(Q, [60, 12]) and has(Q, P[2]) for Q in moved)


@pytest.mark.slow
def test_structural_moves_leave_the_basin_the_hops_stay_in():
    # A track a 1x run ended on (seed 11 of bench_spso: it skirts the threat at (350, 200)
    # px with three segments). Polished alone it stays within 0.1 of its MyCost; with the
    # structural moves it drops by more than 3 (to the best tracks' 4,660-4,661).
    import hybrid_planner as hp
    from hybrid_planner.studies.spso.nlp import MyCostSettings, judged_scenario, refine_mycost

    sc = hp.load_scenario(ROOT / "scenarios" / "spso-christmas.toml")
    model = load_model(sc.terrain.dem)
    skirting = np.array([[-1.619, 1.6973], [-1.2087, 0.9788], [-1.1845, 0.9454],
                         [-1.0012, 0.7373], [-0.9947, 0.7297], [-0.7726, 0.4834],
                         [0.4248, -0.6714], [0.432, -0.6782], [0.5598, -0.7996],
                         [0.7461, -0.975], [1.2088, -1.5292], [1.3891, -1.7978]])
    skirting[0], skirting[-1] = sc.start, sc.goal
    alone = refine_mycost(model, sc, [("skirting", skirting)],
                          MyCostSettings(polish=1, hops=0, moves=0))
    moved = refine_mycost(model, sc, [("skirting", skirting)],
                          MyCostSettings(polish=1, hops=0, moves=8))
    assert math.isfinite(alone.cost) and moved.cost < alone.cost - 3.0
    assert hp.audit_track(judged_scenario(sc), moved.nodes).passed
    assert "move" in moved.start


def test_the_best_reached_at_equal_time_by_hand():
    from hybrid_planner.studies.spso.compare import at_equal_time, reached

    spso = {"algorithm": "spso", "seconds": 4.0, "times": [1.0, 2.0, 3.0, 4.0],
            "history": [10.0, 8.0, 8.0, 7.0]}
    slow = {"algorithm": "hybrid", "seconds": 10.0, "times": [6.0, 10.0], "history": [9.0, 5.0]}
    assert reached(spso, 0.5) == math.inf and reached(spso, 1.0) == 10.0
    assert reached(spso, 2.5) == 8.0 and reached(spso, 99) == 7.0
    assert reached(slow, 5.9) == math.inf and reached(slow, 6.0) == 9.0
    times, medians = at_equal_time([spso, slow], shares=(0.5, 1.0))
    assert times == [2.0, 4.0, 10.0]  # half and all of SPSO's time, and the hybrid's own
    assert medians == {"spso": [8.0, 7.0, 7.0], "hybrid": [math.inf, math.inf, 5.0]}
