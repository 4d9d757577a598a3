"""The convex stage's subproblem laid out for Clarabel by hand (refine/socp.py) against the
same problem stated in cvxpy, written out here plainly as a second computation, on the
subproblems real plans ask and on perturbed ones. Both solve to Clarabel's default
tolerances: the optima agree to 1e-6 of the objective, the nodes to NODE_TOL (the objective
is flat to second order round its minimum, so nodes agree to about the square root of the
solver's gap tolerance)."""

import dataclasses

import numpy as np
import pytest

import hybrid_planner as hp
from hybrid_planner.refine import socp
from hybrid_planner.refine.cvxpy_import import load_cvxpy
from hybrid_planner.status import Status

cp = load_cvxpy()

#: Unit coordinates (|T - S| = 1): 5e-4 of the paper's 92 km is 46 m.
NODE_TOL = 5e-4


def cvxpy_reference(n: int, k: int, v: socp.Shared):
    """(objective, free nodes, slack sum) of the subproblem, as cvxpy states and solves it."""
    P = cp.Variable((n - 1, 2))
    Z = cp.vstack([np.zeros((1, 2)), P, np.asarray(v.goal, float)[None, :]])
    U = Z[1:] - Z[:-1]
    s_clear = cp.Variable(n * k, nonneg=True)
    s_len = cp.Variable(n, nonneg=True)
    s_turn = cp.Variable(n - 1, nonneg=True)
    s_total = cp.Variable(2, nonneg=True)
    s_head = cp.Variable(nonneg=True)
    cons = []
    for i in range(n):
        for s in range(k):
            a, b = v.normals[i * k + s], v.offsets[i * k + s]
            cons += [a @ Z[i] >= b - s_clear[i * k + s], a @ Z[i + 1] >= b - s_clear[i * k + s]]
        cons.append(v.dirs[i] @ U[i] >= v.lmin - s_len[i])
    for i in range(n - 1):
        for j in (i, i + 1):
            cons.append(v.cos_half * cp.norm(U[j]) <= v.refs[i] @ U[j] + s_turn[i])
    cons += [sum(cp.norm(U[i]) for i in range(n)) <= v.lmax + s_total[0],
             sum(v.dirs[i] @ U[i] for i in range(n)) >= v.ltotal_min - s_total[1],
             v.cos_heading * cp.norm(U[0]) <= v.heading @ U[0] + s_head,
             P >= np.tile(v.lo, (n - 1, 1)), P <= np.tile(v.hi, (n - 1, 1)),
             cp.abs(P - v.center) <= v.rho]
    slack = cp.sum(s_clear) + cp.sum(s_len) + cp.sum(s_turn) + cp.sum(s_total) + s_head
    prob = cp.Problem(cp.Minimize(n * cp.sum_squares(U) + socp.PENALTY * slack), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob.status, prob.value, P.value, slack.value


@pytest.fixture(scope="module")
def asked():
    """(n, k, Shared) of every subproblem the convex stage asks in the paper plan, in a
    generated zones scenario and in a re-plan with a heading."""
    seen = []
    real = socp.solve

    def record(n, k, values):
        seen.append((n, k, values))
        return real(n, k, values)

    socp.solve = record
    try:
        hp.plan(hp.load_scenario(), seed=1)
        hp.plan(hp.load_scenario("scenarios/generated-zones/zones-7-01.toml"), seed=1)
    finally:
        socp.solve = real
    return seen


def test_the_real_subproblems_match_cvxpys(asked):
    assert len(asked) > 5  # not vacuous
    for n, k, values in asked[::max(1, len(asked) // 8)]:
        answer = socp.solve(n, k, values)
        status, objective, inner, slack = cvxpy_reference(n, k, values)
        assert status == "optimal" and answer.status is Status.OPTIMAL
        assert answer.objective == pytest.approx(objective, rel=1e-6, abs=1e-7)
        assert np.allclose(answer.inner, inner, atol=NODE_TOL)
        assert answer.slack == pytest.approx(slack, abs=1e-6)


def test_perturbed_subproblems_with_a_heading_and_active_slacks_match_cvxpys(asked):
    rng = np.random.default_rng(3)
    n, k, base = asked[0]
    for trial in range(4):
        heading = rng.normal(size=2)
        values = dataclasses.replace(
            base, dirs=base.dirs + rng.normal(0, 0.05, base.dirs.shape),
            offsets=base.offsets + rng.normal(0, 0.02, base.offsets.shape),
            heading=heading / np.linalg.norm(heading), cos_heading=0.5,
            # A length budget below the straight way: its slack must carry the rest.
            lmax=0.9 if trial % 2 else base.lmax, rho=0.02 + 0.05 * trial)
        answer = socp.solve(n, k, values)
        status, objective, inner, slack = cvxpy_reference(n, k, values)
        assert status == "optimal" and answer.status is Status.OPTIMAL
        assert answer.objective == pytest.approx(objective, rel=1e-6, abs=1e-7)
        assert np.allclose(answer.inner, inner, atol=NODE_TOL)
        if trial % 2:
            assert slack > 1e-3 and answer.slack == pytest.approx(slack, rel=1e-5)


def test_a_trust_region_outside_the_box_is_infeasible_as_cvxpy_says(asked):
    n, k, base = asked[0]
    values = dataclasses.replace(base, center=base.center + 10.0, rho=0.01)
    answer = socp.solve(n, k, values)
    assert answer.status is Status.INFEASIBLE and answer.inner is None
    assert cvxpy_reference(n, k, values)[0] == "infeasible"
