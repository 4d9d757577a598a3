"""The paper's J, the fitness and the exact exposure against independent references."""

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings, strategies as st
from scipy.integrate import quad

from hybrid_planner.objective.cost import CostModel
from hybrid_planner.geometry import chord_lengths, turn_angles
from hybrid_planner.model.scenario import Constraints, PlannerSettings, Scenario, Threat


def make(threats, start=(0.0, 0.0), goal=(100.0, 0.0), n=4, **cons):
    c = Constraints(**{"min_segment_length": 1.0, "max_turn_angle_deg": 60.0,
                       "max_track_length": 1000.0, "clearance_margin": 0.0, **cons})
    return Scenario(name="t", start=start, goal=goal, bounds=((-1000.0, -1000.0), (1000.0, 1000.0)),
                    threats=tuple(threats), constraints=c, planner=PlannerSettings(segments=n))


def test_chord_through_centre_and_offset():
    c, r = np.array([[5.0, 0.0]]), np.array([2.0])
    # Through the centre: the chord is the diameter.
    assert chord_lengths(np.array([0.0, 0.0]), np.array([10.0, 0.0]), c, r)[0] == pytest.approx(4.0)
    # At offset 1 from the centre: 2 sqrt(r^2 - 1).
    got = chord_lengths(np.array([0.0, 1.0]), np.array([10.0, 0.0]), c, r)[0]
    assert got == pytest.approx(2 * math.sqrt(3.0))
    # Ending at the centre: half the diameter; missing: zero.
    assert chord_lengths(np.array([0.0, 0.0]), np.array([5.0, 0.0]), c, r)[0] == pytest.approx(2.0)
    assert chord_lengths(np.array([0.0, 3.0]), np.array([10.0, 0.0]), c, r)[0] == 0.0


def test_chords_against_shapely_on_random_segments():
    rng = np.random.default_rng(7)
    p0 = rng.uniform(-20, 20, (3000, 2))
    d = rng.uniform(-30, 30, (3000, 2))
    c = rng.uniform(-10, 10, (5, 2))
    r = rng.uniform(1, 12, 5)
    mine = chord_lengths(p0, d, c, r)
    lines = shapely.linestrings(np.stack([p0, p0 + d], axis=1))
    discs = shapely.buffer(shapely.points(c), r, quad_segs=256)
    ref = shapely.length(shapely.intersection(lines[:, None], discs[None, :]))
    # The polygonal discs are inscribed, so chords are a little shorter: compare loosely.
    assert np.allclose(mine, ref, atol=2e-3 * r.max())


def test_straight_track_without_threats_costs_sum_of_squares():
    s = make([], n=4)
    nodes = np.array([[0.0, 0.0], [10.0, 0.0], [30.0, 0.0], [60.0, 0.0], [100.0, 0.0]])
    ev = CostModel.from_scenario(s).evaluate(nodes)
    assert ev.cost[0] == pytest.approx(10 ** 2 + 20 ** 2 + 30 ** 2 + 40 ** 2)
    assert ev.violation[0] == 0.0 and ev.fitness[0] == ev.cost[0]


@pytest.mark.parametrize("offset,index", [
    (3.0, 1.0e6 / 3 ** 4),             # the middle sample at distance 3
    (0.0, 1.0e6 / (1e-3 * 10) ** 4),   # through the centre: distance clamped at 1e-3 R
])
def test_segment_threat_by_hand(offset, index):
    # One segment of length 100 along the x axis through a disc centred at (50, offset), R = 10.
    s = make([Threat("A", "radar", (50.0, offset), 10.0, 1.0e6)], n=1)
    nodes = np.array([[0.0, 0.0], [100.0, 0.0]])
    chord = 2 * math.sqrt(100 - offset ** 2)
    # Samples at x = 20, 50, 80: only x = 50 is inside the disc.
    expected = chord * index / 3
    got = CostModel.from_scenario(s).evaluate(nodes)
    assert got.threat_cost[0] == pytest.approx(expected)
    assert got.cost[0] == pytest.approx(100 ** 2 + expected)


def test_samples_on_the_disc_boundary_count_and_outside_do_not():
    # Disc R = 15 at (35, 0): the samples at x = 20 and 50 lie on its boundary (covered, eq. 3
    # says "covered"), x = 80 outside. Shrink R by 1e-9 and both drop out: the cost is 0.
    for radius, expected in ((15.0, 30.0 * 2 * (1.0e6 / 15 ** 4) / 3), (15.0 - 1e-9, 0.0)):
        s = make([Threat("A", "radar", (35.0, 0.0), radius, 1.0e6)], n=1)
        got = CostModel.from_scenario(s).evaluate(np.array([[0.0, 0.0], [100.0, 0.0]]))
        assert got.threat_cost[0] == pytest.approx(expected, abs=1e-9)


def test_violation_terms():
    s = make([], n=3, min_segment_length=20.0, max_turn_angle_deg=60.0, max_track_length=150.0)
    # Segments 10, 90 (turn 90 deg), then 90 back: l_min, turn and length violated.
    nodes = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 90.0], [100.0, 0.0]])
    ev = CostModel.from_scenario(s).evaluate(nodes)
    l = np.linalg.norm(np.diff(nodes, axis=0), axis=1)
    th = turn_angles(nodes)
    v = (20 - 10) / 20 + sum(max(0, t - math.pi / 3) for t in th) / (math.pi / 3) + (l.sum() - 150) / 150
    assert ev.violation[0] == pytest.approx(v)
    assert ev.fitness[0] == pytest.approx(ev.cost[0] + 1e6 * v)


def _random_scenario(rng, m):
    threats = [Threat(f"T{j}", "radar", tuple(rng.uniform(10, 90, 2)), float(rng.uniform(5, 20)),
                      float(rng.uniform(1e5, 1e7))) for j in range(m)]
    return make(threats, start=(0.0, 0.0), goal=(100.0, 100.0), n=6)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), angle=st.floats(0, 2 * math.pi), shift=st.tuples(
    st.floats(-500, 500), st.floats(-500, 500)))
def test_cost_invariant_under_reversal_and_rigid_motion(seed, angle, shift):
    rng = np.random.default_rng(seed)
    s = _random_scenario(rng, 4)
    nodes = np.vstack([[0.0, 0.0], rng.uniform(0, 100, (5, 2)), [100.0, 100.0]])
    m = CostModel.from_scenario(s)
    j = m.cost(nodes)[0]
    assert m.cost(nodes[::-1])[0] == pytest.approx(j, rel=1e-9)
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    moved = nodes @ rot.T + shift
    threats = [Threat(t.name, t.kind, tuple(np.array(t.center) @ rot.T + shift), t.radius, t.strength)
               for t in s.threats]
    s2 = make(threats, start=tuple(moved[0]), goal=tuple(moved[-1]), n=6)
    assert CostModel.from_scenario(s2).cost(moved)[0] == pytest.approx(j, rel=1e-7)
    assert m.exact_exposure(nodes[::-1]) == pytest.approx(m.exact_exposure(nodes), rel=1e-9)


def test_population_evaluation_equals_one_by_one():
    rng = np.random.default_rng(3)
    s = _random_scenario(rng, 5)
    m = CostModel.from_scenario(s)
    pop = np.concatenate([np.zeros((50, 1, 2)), rng.uniform(0, 100, (50, 5, 2)),
                          np.full((50, 1, 2), 100.0)], axis=1)
    together = m.fitness(pop)
    alone = np.array([m.fitness(p)[0] for p in pop])
    assert np.array_equal(together, alone)


@pytest.mark.parametrize("offset", [0.0, 1e-4, 0.02, 3.0, 9.99])
def test_exact_exposure_against_quadrature(offset):
    R, K = 10.0, 1.0e8
    s = make([Threat("A", "radar", (50.0, offset), R, K)], n=1)
    m = CostModel.from_scenario(s)
    for a, b in [((0.0, 0.0), (100.0, 0.0)), ((45.0, 0.0), (52.0, 0.0)), ((51.0, 0.0), (58.0, 0.0))]:
        nodes = np.array([a, b])

        def f(t):
            x = np.array(a) + t * (np.array(b) - np.array(a))
            d = math.dist(x, (50.0, offset))
            return K / max(d, 1e-3 * R) ** 4 if d <= R else 0.0

        L = math.dist(a, b)
        pts = sorted({0.0, 1.0, *[min(max((50 - a[0] + dx) / (b[0] - a[0]), 0), 1)
                                  for dx in (-R, -1e-2, 0.0, 1e-2, R)]})
        ref = sum(quad(f, p, q, limit=400, epsabs=0, epsrel=1e-11)[0] for p, q in zip(pts, pts[1:])) * L
        assert m.exact_exposure(nodes) == pytest.approx(ref, rel=1e-6)


def test_bounds_violation_term():
    s = make([], n=2)  # bounds [-1000, 1000]^2, span 2000
    nodes = np.array([[0.0, 0.0], [50.0, 1300.0], [100.0, 0.0]])
    ev = CostModel.from_scenario(s).evaluate(nodes)
    turn = turn_angles(nodes)[0]
    expected = 300.0 / 2000.0 + max(0.0, turn - math.pi / 3) / (math.pi / 3) + \
        max(0.0, np.linalg.norm(np.diff(nodes, axis=0), axis=1).sum() - 1000.0) / 1000.0
    assert ev.violation[0] == pytest.approx(expected)
