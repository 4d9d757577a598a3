"""The compiled fitness kernel (_fastcost.c) against the numpy reference (CostModel.evaluate_xy)
on random populations of random scenarios: repeated nodes, sharp turns, nodes off the box, an
incoming heading, a minimum track length and zones included."""

import contextlib
import dataclasses
import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_planner.space import kernel
from hybrid_planner.objective.cost import SAMPLE_FRACTIONS, CostModel
from hybrid_planner.studies.generate import random_scenario
from hybrid_planner.interop.loading import load_scenario
from hybrid_planner.search import run_search

fastcost = pytest.importorskip("hybrid_planner._fastcost")


def test_the_compiled_kernel_is_built_and_in_use():
    # An install without a C compiler falls back to numpy; this suite's machines have one.
    if os.environ.get("HYBRID_PLANNER_KERNEL") == "numpy":
        pytest.skip("numpy kernel forced by HYBRID_PLANNER_KERNEL")
    assert kernel.NAME == "compiled" and kernel.compiled is fastcost


def _population(rng, scenario, pop, n):
    lo, hi = np.array(scenario.bounds[0], float), np.array(scenario.bounds[1], float)
    span = hi - lo
    nodes = rng.uniform(lo - 0.05 * span, hi + 0.05 * span, size=(pop, n + 1, 2))
    nodes[:, 0], nodes[:, -1] = scenario.start, scenario.goal
    # Tracks near the straight line (few violations) beside zigzags (many).
    t = np.linspace(0, 1, n + 1)[:, None]
    straight = np.asarray(scenario.start) + t * (np.asarray(scenario.goal) - scenario.start)
    calm = rng.random(pop) < 0.5
    nodes[calm] = straight + rng.normal(0, 0.02 * span.mean(), size=(calm.sum(), n + 1, 2))
    nodes[calm, 0], nodes[calm, -1] = scenario.start, scenario.goal
    # Repeated nodes, single and in runs.
    for k in range(pop):
        if rng.random() < 0.3:
            i = int(rng.integers(1, n))
            nodes[k, i:i + int(rng.integers(1, 3))] = nodes[k, i - 1]
    return nodes


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), zones=st.booleans(), heading=st.booleans(),
       min_length=st.booleans(), n=st.integers(3, 30))
def test_compiled_kernel_equals_numpy_reference(seed, zones, heading, min_length, n):
    rng = np.random.default_rng(seed)
    scenario = random_scenario(rng, "k", zones=(1, 4) if zones else (0, 0))
    if heading:
        scenario = dataclasses.replace(scenario, heading=tuple(rng.normal(size=2)))
    if min_length:
        c = scenario.constraints
        scenario = dataclasses.replace(scenario, constraints=dataclasses.replace(
            c, min_track_length=float(np.hypot(*np.subtract(scenario.goal, scenario.start))) * 1.1))
    model = CostModel.from_scenario(scenario)
    nodes = _population(rng, scenario, 64, n)
    x, y = np.ascontiguousarray(nodes[..., 0]), np.ascontiguousarray(nodes[..., 1])
    reference = model.evaluate_xy(x, y)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(kernel, "compiled", fastcost)
        fast = model.fitness_xy(x, y)
        # F = J + M V: J alone is checked too, where V would hide it.
        cost, violation = kernel.Inputs.of(model).cost_violation(x, y)
    assert np.allclose(fast, reference.fitness, rtol=1e-12, atol=1e-9)
    assert np.allclose(cost, reference.cost, rtol=1e-12, atol=1e-12)
    assert (violation > 0).any()  # the violation terms were exercised


def test_threat_index_by_hand():
    # One segment straight through one disc's centre (R = 10, K = 1, no clamp reached):
    # chord 20; samples at 0.2, 0.5, 0.8 of a 40 km segment from (-20, 0) lie at distances
    # 12 (outside), 0 (clamped to 1e-3 R = 0.01) and 12 (outside): index 1 / 0.01^4.
    scenario = load_scenario("paper")
    model = CostModel.from_scenario(scenario)
    discs = np.array([[0.0, 0.0, 10.0, 1.0]])
    params = kernel.Inputs.of(model).params.copy()
    params[0], params[1], params[-1] = 0.0, 1.0, 2  # w_length 0, w_threat 1, 2 nodes
    out = np.empty((1, 2))
    fastcost.threat_cost_violation(1, np.array([-20.0, 20.0]), np.array([0.0, 0.0]), discs,
                                   SAMPLE_FRACTIONS, params, out)
    assert math.isclose(out[0, 0], 20.0 * (1 / 0.01 ** 4) / 3, rel_tol=1e-12)


def test_bad_buffers_are_errors_not_crashes():
    params = np.zeros(16)
    params[-1] = 3
    ok = np.zeros(6)
    out = np.empty((2, 2))
    with pytest.raises(ValueError, match="x: expected 6"):
        fastcost.threat_cost_violation(2, np.zeros(5), ok, np.zeros((0, 4)), SAMPLE_FRACTIONS,
                                       params, out)
    with pytest.raises(ValueError, match="float64"):
        fastcost.threat_cost_violation(2, ok.astype(np.float32), ok, np.zeros((0, 4)),
                                       SAMPLE_FRACTIONS, params, out)
    with pytest.raises(ValueError, match="rows of 4"):
        fastcost.threat_cost_violation(2, ok, ok, np.zeros(3), SAMPLE_FRACTIONS, params, out)
    with pytest.raises(ValueError, match="params"):
        fastcost.threat_cost_violation(2, ok, ok, np.zeros((0, 4)), SAMPLE_FRACTIONS,
                                       np.zeros(15), out)
    with pytest.raises((ValueError, TypeError)):
        fastcost.threat_cost_violation(2, ok, ok, np.zeros((0, 4)), SAMPLE_FRACTIONS, params,
                                       np.empty((2, 2))[:, :1])  # not contiguous


def test_search_on_either_kernel_lands_on_the_same_track(monkeypatch):
    # Rounding differs (1e-16), so trajectories may part; the answer must not.
    scenario = load_scenario("paper")
    fast = run_search(scenario, "gpso", 1)
    monkeypatch.setattr(kernel, "compiled", None)
    slow = run_search(scenario, "gpso", 1)
    assert math.isclose(fast.cost, slow.cost, rel_tol=1e-3)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 25))
def test_compiled_zone_length_equals_shapes_reference(seed, n):
    from hybrid_planner.geometry.shapes import length_inside

    rng = np.random.default_rng(seed)
    scenario = random_scenario(rng, "z", zones=(2, 6))
    model = CostModel.from_scenario(scenario)
    # Uniform nodes: long segments that cross many grid cells and pieces.
    lo, hi = np.array(scenario.bounds[0], float), np.array(scenario.bounds[1], float)
    nodes = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), size=(40, n + 1, 2))
    # Some tracks through a zone piece's centre, so that crossings are always there.
    centres = model.zones.centroids
    nodes[:10, 1] = centres[rng.integers(0, len(centres), size=10)]
    x, y = np.ascontiguousarray(nodes[..., 0]), np.ascontiguousarray(nodes[..., 1])
    reference = length_inside(x[:, :-1], y[:, :-1], np.diff(x), np.diff(y), model.zones,
                              model.margin).sum(axis=-1)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(kernel, "compiled", fastcost)
        out = kernel.Inputs.of(model).zone_length(x, y)
    assert np.allclose(out, reference, rtol=1e-12, atol=1e-9)
    assert (reference > 0).any()  # some segments did cross a zone


def test_zone_length_by_hand():
    # The square [0, 10]^2 with margin 1 (sharp-cornered, as the reference): a horizontal
    # segment from x = -5 to 15 at y = 5 runs 12 inside; one along y = 11 (on the grown edge,
    # parallel to it) and one at y = 11.5 (parallel, beyond it) run 12 and 0.
    import dataclasses as dc

    from hybrid_planner.geometry.shapes import Pieces

    pieces = Pieces.build([(np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float), 0.0, 0)],
                          ("sq",))
    scenario = load_scenario("paper")
    model = dc.replace(CostModel.from_scenario(scenario), zones=pieces, margin=1.0)
    x = np.array([[-5.0, 15.0]] * 3)
    y = np.array([[5.0, 5.0], [11.0, 11.0], [11.5, 11.5]])
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(kernel, "compiled", fastcost)
        out = kernel.Inputs.of(model).zone_length(x, y)
    assert out.tolist() == pytest.approx([12.0, 12.0, 0.0], abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), heading=st.booleans())
def test_lateral_offsets_decoded_in_c_give_the_same_numbers(seed, heading):
    # The search's path (offsets decoded inside the kernel) against decode_xy + the kernel:
    # the same arithmetic, so equal to the last bit.
    from hybrid_planner.search import Problem

    rng = np.random.default_rng(seed)
    scenario = random_scenario(rng, "l")
    if heading:
        scenario = dataclasses.replace(scenario, heading=tuple(rng.normal(size=2)))
    problem = Problem(scenario)
    x = problem.random(rng, 50, "uniform")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(kernel, "compiled", fastcost)
        fused = problem.fitness(x)
        decoded = problem.model.fitness_xy(*problem.encoding.decode_xy(x))
    assert np.array_equal(fused, decoded)
    assert np.allclose(fused, problem.model.evaluate_xy(*problem.encoding.decode_xy(x)).fitness,
                       rtol=1e-12, atol=1e-9)


def _terrain_case(rng, ny, nx):
    from types import SimpleNamespace

    from hybrid_planner.model.scenario import Altitude
    from hybrid_planner.earth.terrain import Terrain

    heights = 300 + 200 * rng.random((ny, nx))
    terrain = Terrain(float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)),
                      float(rng.uniform(0.03, 0.5)), float(rng.uniform(0.03, 0.5)), heights)
    lo = float(rng.uniform(0, 100))
    scenario = SimpleNamespace(
        altitude=Altitude(min_agl=lo, max_agl=lo + float(rng.uniform(10, 200)),
                          max_climb_deg=float(rng.uniform(1, 90)),
                          max_descent_deg=float(rng.uniform(1, 90))),
        cost=SimpleNamespace(w_length=float(rng.uniform(0, 2)),
                             w_agl=float(rng.choice([0.0, rng.uniform(0, 1)]))))
    return scenario, terrain


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), ny=st.integers(2, 30), nx=st.integers(2, 30),
       pop=st.integers(1, 12), n=st.integers(1, 25))
def test_compiled_altitude_terms_equal_numpy_reference(seed, ny, nx, pop, n):
    from hybrid_planner.space.altitude import SEARCH_SAMPLES, search_terms_numpy

    rng = np.random.default_rng(seed)
    scenario, terrain = _terrain_case(rng, ny, nx)
    x0, y0, x1, y1 = terrain.extent
    # Nodes inside the grid, off it (clamped cells) and on its grid lines.
    span = np.array([x1 - x0, y1 - y0])
    xy = np.array([x0, y0]) + rng.uniform(-0.1, 1.1, (pop, n + 1, 2)) * span
    on_line = rng.random((pop, n + 1)) < 0.2
    xy[..., 0] = np.where(on_line, x0 + terrain.dx * rng.integers(0, nx, (pop, n + 1)),
                          xy[..., 0])
    nodes = np.concatenate([xy, rng.uniform(250, 800, (pop, n + 1, 1))], axis=-1)
    want_cost, want_v = search_terms_numpy(scenario, terrain, nodes)
    with _the_c_kernel():
        cost, v = kernel.altitude_terms(scenario, terrain, nodes, SEARCH_SAMPLES)
        heights = kernel.heights(terrain, xy)
    np.testing.assert_allclose(cost, want_cost, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v, want_v, rtol=1e-12, atol=1e-12)
    # The heights the altitude genes stand on: the same operations, the same bits.
    assert np.array_equal(heights, terrain.height(xy))


@contextlib.contextmanager
def _the_c_kernel():
    """The C kernel in use for a test of it, also where HYBRID_PLANNER_KERNEL=numpy forces the
    reference everywhere else."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(kernel, "compiled", fastcost)
        yield


def test_altitude_terms_by_hand():
    from types import SimpleNamespace

    from hybrid_planner.model.scenario import Altitude
    from hybrid_planner.earth.terrain import Terrain

    # A plane rising 10 m per km east; a level 1 km segment 100 m up at its start, 90 m at
    # its end: AGL at sample t is 100 - 10 t; with a 95-150 m band only the samples past
    # t = 0.5 are low, by 10 t - 5 m each.
    terrain = Terrain(0.0, 0.0, 1.0, 1.0, np.array([[0.0, 10.0, 20.0], [0.0, 10.0, 20.0]]))
    scenario = SimpleNamespace(
        altitude=Altitude(min_agl=95.0, max_agl=150.0, max_climb_deg=10.0,
                          max_descent_deg=10.0),
        cost=SimpleNamespace(w_length=2.0, w_agl=0.5))
    nodes = np.array([[[0.0, 0.5, 100.0], [1.0, 0.5, 100.0]]])
    t = (np.arange(8) + 0.5) / 8
    low = np.maximum(10 * t - 5, 0).sum() / (55.0 * 8)
    mean_agl = np.mean(100 - 10 * t)
    with _the_c_kernel():
        cost, v = kernel.altitude_terms(scenario, terrain, nodes, 8)
    assert math.isclose(v[0], low, rel_tol=1e-12)
    assert math.isclose(cost[0], 0.5 * 1.0 * mean_agl / 1000, rel_tol=1e-12)
    # Climbing 300 m over it: AGL 100 + 290 t, above the band past t = 50/290, and 300 m
    # against the tan(10 deg) 1000 m the limit allows.
    nodes[0, 1, 2] = 400.0
    with _the_c_kernel():
        cost, v = kernel.altitude_terms(scenario, terrain, nodes, 8)
    high = np.maximum(100 + 290 * t - 150, 0).sum() / (55.0 * 8)
    steep = (300 - math.tan(math.radians(10)) * 1000) / 55.0
    assert math.isclose(v[0], high + steep, rel_tol=1e-12)
    length = math.hypot(1000, 300) / 1000
    assert math.isclose(cost[0], 2.0 * 0.3 ** 2 + 0.5 * length * np.mean(100 + 290 * t) / 1000,
                        rel_tol=1e-12)


def test_altitude_terms_keep_a_void_as_numpy_does():
    from hybrid_planner.space.altitude import search_terms_numpy

    rng = np.random.default_rng(3)
    scenario, terrain = _terrain_case(rng, 4, 4)
    heights = terrain.heights.copy()
    heights[1:3, 1:3] = np.nan
    void = type(terrain)(terrain.x0, terrain.y0, terrain.dx, terrain.dy, heights)
    x0, y0, x1, y1 = void.extent
    nodes = np.array([[[x0, y0, 500.0], [x1, y1, 500.0]]])  # through the void
    want = search_terms_numpy(scenario, void, nodes)
    with _the_c_kernel():
        got = kernel.altitude_terms(scenario, void, nodes, 8)
    assert np.isnan(want[1][0]) and np.isnan(got[1][0])


def test_bad_terrain_buffers_are_errors_not_crashes():
    grid = np.array([0.0, 0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="2 x 2"):
        fastcost.terrain_heights(1, np.zeros(2), np.zeros(3), 3, 1, grid, np.empty(1))
    with pytest.raises(ValueError, match="heights: expected 4"):
        fastcost.terrain_heights(1, np.zeros(2), np.zeros(3), 2, 2, grid, np.empty(1))
    with pytest.raises(ValueError, match="nodes: expected 12"):
        fastcost.altitude_terms(2, 2, np.zeros(11), np.zeros(4), 2, 2, grid, np.zeros(7),
                                np.empty((2, 2)))
    with pytest.raises(ValueError, match="params"):
        fastcost.altitude_terms(2, 2, np.zeros(12), np.zeros(4), 2, 2, grid, np.zeros(6),
                                np.empty((2, 2)))
    with pytest.raises((ValueError, TypeError)):
        fastcost.altitude_terms(2, 2, np.zeros(12), np.zeros(4), 2, 2, grid, np.zeros(7),
                                np.empty((2, 3))[:, :2])  # not contiguous


def test_terrain_search_on_either_kernel_lands_on_the_same_track(monkeypatch):
    from pathlib import Path

    scenario = load_scenario(Path(__file__).parents[1] / "scenarios" / "jacksboro.toml")
    fast = run_search(scenario, "gpso", 1)
    monkeypatch.setattr(kernel, "compiled", None)
    slow = run_search(scenario, "gpso", 1)
    assert math.isclose(fast.cost, slow.cost, rel_tol=1e-3)
