"""Refinement: the audit as certificate, monotone stages, analytic optimum, the lower bound."""

import math

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings, strategies as st

from hybrid_planner.checks.audit import audit_track
from hybrid_planner.objective.cost import CostModel
from hybrid_planner.studies.generate import certify, generate, random_scenario
from hybrid_planner.planning.pipeline import PlanSettings, plan
from hybrid_planner.refine.bound import lower_bound, shortest_path
from hybrid_planner.refine.common import RefineProblem
from hybrid_planner.refine.convex import refine_convex
from hybrid_planner.refine.nlp import NlpSettings, refine_nlp
from hybrid_planner.model.scenario import Constraints, PlannerSettings, Scenario, Threat
from hybrid_planner.search import SearchSettings
from hybrid_planner.status import Status

FAST = SearchSettings(swarm=60, iterations=60)


def one_disc(n=40, a=100.0, r=30.0, margin=1.0):
    return Scenario(name="disc", start=(-a, 0.0), goal=(a, 0.0),
                    bounds=((-2 * a, -2 * a), (2 * a, 2 * a)),
                    threats=(Threat("D", "radar", (0.0, 0.0), r, 1e9),),
                    constraints=Constraints(min_segment_length=1.0, max_turn_angle_deg=60.0,
                                            max_track_length=4 * a, clearance_margin=margin),
                    planner=PlannerSettings(segments=n))


def hugging_length(a, rho):
    phi = math.acos(rho / a)
    return 2 * math.sqrt(a * a - rho * rho) + rho * (math.pi - 2 * phi)


def test_lower_bound_one_disc_is_tangent_arc_tangent():
    s = one_disc()
    lb = lower_bound(s)
    # The bound shrinks the inflated radius by 1e-6 so tracks passing within tolerance count.
    assert lb.length == pytest.approx(hugging_length(100.0, 31.0 - 1e-6), rel=1e-12)
    assert lb.cost == pytest.approx(lb.length ** 2 / 40)
    # The polyline drawn is the same path (arcs sampled: a little shorter, inscribed).
    assert shapely.LineString(lb.path).length == pytest.approx(lb.length, rel=1e-3)


def test_lower_bound_two_overlapping_discs_goes_around_both():
    # Two overlapping discs on the axis: the path cannot slip through their waist. By hand:
    # tangent from 85 km off each centre, a short arc to the bottom, the 30 km common tangent.
    L, path = shortest_path([-100, 0], [100, 0], np.array([[-15.0, 0.0], [15.0, 0.0]]), np.array([20.0, 20.0]))
    tangent = math.sqrt(85 ** 2 - 20 ** 2)
    arc = 20 * (math.pi / 2 - math.acos(20 / 85))
    assert L == pytest.approx(2 * (tangent + arc) + 30, rel=1e-12)
    for c in ([-15.0, 0.0], [15.0, 0.0]):
        assert np.linalg.norm(path - c, axis=1).min() >= 20 - 1e-9


def test_refined_one_disc_approaches_the_analytic_optimum():
    s = one_disc(n=40)
    r = plan(s, seed=1, settings=PlanSettings(search=FAST))
    fin = r.final
    assert fin.audit.passed
    L_star = hugging_length(100.0, 31.0)
    # A 40-segment polygon around the arc is a little longer than the smooth optimum.
    assert L_star - 1e-6 <= fin.audit.track_length <= L_star * 1.002
    assert r.lower_bound.cost <= fin.cost <= r.lower_bound.cost * 1.005


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_paper_plan_is_certified(paper, seed):
    r = plan(paper, seed, PlanSettings(search=FAST))
    fin = r.final
    assert fin.audit.passed, fin.audit.failures()
    assert fin.status.has_solution
    assert r.lower_bound.cost <= fin.cost
    assert r.gap < 0.01
    conv = r.stage("convex")
    if conv.audit.passed:
        assert fin.cost <= conv.cost + 1e-9


def test_convex_never_worse_than_a_passing_input_and_nlp_never_worse_than_convex():
    checked = 0
    for s in generate(3, seed=21, certified=False):
        track = certify(s)
        if track is None:
            continue
        checked += 1
        problem = RefineProblem.from_scenario(s)
        model = CostModel.from_scenario(s)
        # A passing start: the certificate track (refined from the resampled shortest path).
        cv = refine_convex(problem, track)
        assert audit_track(s, cv.nodes).passed
        assert model.cost(cv.nodes)[0] <= model.cost(track)[0] * (1 + 1e-9)
        nl = refine_nlp(problem, cv.nodes)
        if nl.status.has_solution:
            assert audit_track(s, nl.nodes).passed
            assert model.cost(nl.nodes)[0] <= model.cost(cv.nodes)[0] * (1 + 1e-7)
    assert checked >= 2  # not vacuous: the generator's scenarios mostly have certificates


def test_convex_stage_repairs_an_infeasible_start(paper):
    # Straight through the threats, with a node pattern that breaks nothing else.
    nodes = np.linspace(paper.start, paper.goal, paper.planner.segments + 1)
    assert not audit_track(paper, nodes).passed
    cv = refine_convex(RefineProblem.from_scenario(paper), nodes)
    assert audit_track(paper, cv.nodes).passed


def test_ipopt_failure_falls_back_and_says_so(paper):
    r = plan(paper, 1, PlanSettings(search=FAST, nlp=NlpSettings(max_iter=1)))
    fin = r.final
    assert fin.status in (Status.FALLBACK, Status.ACCEPTABLE, Status.OPTIMAL)
    if fin.status is Status.FALLBACK:
        assert "carries the" in fin.message and any("fell back" in n for n in r.notes)
        assert fin.audit.passed
        assert np.array_equal(fin.nodes, r.stage("convex").nodes)
    # With one Ipopt iteration every candidate's NLP stops on its cap.
    assert all(c.refined.status is Status.ITERATION_LIMIT for c in r.candidates)
    assert fin.status is Status.FALLBACK


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 100_000))
def test_lower_bound_never_above_a_passing_track(seed):
    rng = np.random.default_rng(seed)
    s = random_scenario(rng, "prop")
    track = certify(s)
    if track is None:
        return
    assert audit_track(s, track).passed
    lb = lower_bound(s)
    J = CostModel.from_scenario(s).cost(track)[0]
    assert lb.cost <= J * (1 + 1e-12)
    assert lb.length <= audit_track(s, track).track_length + 1e-6


def test_refinement_makes_corners_flyable_for_a_large_turn_radius(paper):
    import dataclasses

    from hybrid_planner.model.scenario import Vehicle

    wide = dataclasses.replace(paper, vehicle=Vehicle(min_turn_radius=400.0))
    # Without the turn radius, the optimum's fillets at 400 km would cut into the threats.
    plain = plan(paper, 1, PlanSettings(search=FAST))
    assert not audit_track(wide, plain.final.nodes).flyable
    r = plan(wide, 1, PlanSettings(search=FAST))
    assert r.final.audit.passed and r.final.audit.flyable
    assert r.final.cost >= plain.final.cost - 1e-6  # the extra constraint costs, never gains


def test_a_solver_that_raises_degrades_to_the_earlier_stage(paper, monkeypatch):
    from hybrid_planner.refine import nlp

    def boom(*args, **kwargs):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(nlp, "refine_nlp", boom)
    r = plan(paper, 1, PlanSettings(search=FAST))
    assert r.final.status is Status.FALLBACK and r.final.audit.passed
    assert all(c.refined.status is Status.FAILED and "solver exploded" in c.refined.message
               for c in r.candidates)
    assert any("fell back" in n for n in r.notes)


def test_a_seed_gives_the_same_plan_whatever_the_process_planned_before():
    # cvxpy's warm start reused the Clarabel solver of a subproblem's last solve, and the
    # convex stage's track then depended on it (7e-9 km; the final track 1e-13 km).
    from hybrid_planner.interop.loading import load_scenario

    sc = load_scenario()
    first = plan(sc, seed=2)
    plan(sc, seed=5)
    again = plan(sc, seed=2)
    for a, b in zip(first.stages, again.stages):
        assert np.array_equal(a.nodes, b.nodes), a.name


def test_a_smaller_iteration_budget_runs_on_the_full_budgets_solver(paper):
    """The repair budget (a few dozen iterations) used to build a solver of its own per shape
    (Ipopt's max_iter is fixed when CasADi builds it); it now runs on the full budget's
    solver, stopped by an iteration callback. Held against a solver built with the small
    max_iter itself, from a start Ipopt cannot settle in that budget: the same iterate."""
    from dataclasses import replace

    from hybrid_planner.refine.solvers import SolverCache

    nodes = np.linspace(paper.start, paper.goal, paper.planner.segments + 1)  # through the threats
    small = replace(NlpSettings(), max_iter=7, rounds=1)
    alone = refine_nlp(RefineProblem.from_scenario(paper, SolverCache()), nodes, small)
    shared_cache = SolverCache()
    shared = RefineProblem.from_scenario(paper, shared_cache)
    refine_nlp(shared, nodes, replace(NlpSettings(), rounds=1))  # builds the full solver
    builds = shared_cache.builds
    budgeted = refine_nlp(shared, nodes, small)
    assert shared_cache.builds == builds  # nothing built for the smaller budget
    assert alone.status == budgeted.status == Status.ITERATION_LIMIT
    assert alone.message == budgeted.message == "Maximum_Iterations_Exceeded"
    # No restoration phase here: the very same iterate after the same 7 iterations.
    assert alone.iterations == budgeted.iterations == 7
    assert np.array_equal(alone.nodes, budgeted.nodes)


@pytest.mark.parametrize("radius, stalls", [(30.0, True), (10.0, False)])
def test_convex_stage_stops_early_only_where_its_slack_settles_far_from_a_track(radius, stalls):
    # A disc on the line S-T, grown by the 1 km margin, and L_max 101 km. The way round is
    # 2 sqrt(50^2 - g^2) + g (pi - 2 acos(g / 50)) for the grown radius g: 119.9 km at
    # g = 31, 102.43 km at g = 11, so no track holds both. 19 km short, the penalty settles
    # with slack above FAR_SLACK and the stage ends there; 1.4 km short (slack about 0.012)
    # it runs to its cap, as a track near feasible may still move towards where the NLP
    # repairs it.
    from hybrid_planner.model.scenario import parse_scenario
    from hybrid_planner.refine import convex

    g = radius + 1.0
    assert 2 * math.sqrt(50 ** 2 - g ** 2) + g * (math.pi - 2 * math.acos(g / 50)) > 102.4
    sc = parse_scenario({"name": "no way", "start": [0.0, 0.0], "goal": [100.0, 0.0],
                         "bounds": [[-10, -60], [110, 60]],
                         "threats": [{"name": "d", "center": [50.0, 0.5], "radius": radius,
                                      "strength": 1.0}],
                         "constraints": {"max_track_length": 101.0, "clearance_margin": 1.0,
                                         "min_segment_length": 1.0},
                         "planner": {"segments": 12}}, "noway.toml")
    out = refine_convex(RefineProblem.from_scenario(sc), np.linspace(sc.start, sc.goal, 13))
    assert out.status is Status.ITERATION_LIMIT and not audit_track(sc, out.nodes).passed
    cap = convex.ConvexSettings().max_iterations
    if stalls:
        assert "stalled" in out.message and out.iterations < cap, out.message
    else:
        assert "left after" in out.message and out.iterations == cap, out.message


@pytest.mark.parametrize("goal, segments", [(10.0, 20), (100.0, 20)])
def test_a_plan_failing_on_segments_too_short_for_their_count_says_what_would_fly(goal,
                                                                                   segments):
    # min_segment_length 20 km: 20 segments need 400 km of track between S and T 10 or
    # 100 km apart, folded into a 10 km-high box. The note names the count that lets a
    # straight track hold it (100 // 20 = 5), and that count then plans and passes; with
    # S-T below l_min no count does, and the note says so.
    from hybrid_planner.model.scenario import parse_scenario

    data = {"name": "fold", "start": [0.0, 0.0], "goal": [goal, 0.0],
            "bounds": [[-5.0, -5.0], [goal + 5.0, 5.0]], "planner": {"segments": segments}}
    res = plan(parse_scenario(data, "fold.toml"), 1, PlanSettings(search=FAST))
    assert not res.final.audit.flyable
    note = [n for n in res.notes if "shorter than min_segment_length" in n]
    assert note, res.notes
    if goal < 20.0:
        assert "min_segment_length below the straight way itself" in note[0]
        return
    assert "segments = 5 or fewer" in note[0]
    data["planner"]["segments"] = 5
    fixed = plan(parse_scenario(data, "fold.toml"), 1, PlanSettings(search=FAST))
    assert fixed.final.audit.passed
    assert not any("shorter than min_segment_length" in n for n in fixed.notes)
