"""Contract tests over every registered search, and the Gradient PSO specifics."""

import numpy as np
import pytest

from hybrid_planner.registry import ALGORITHMS as REGISTRY
from hybrid_planner.search import ALGORITHMS, Problem, SearchSettings, optimizer, run_search
from hybrid_planner.search.common import convergence_generation, schedule
from hybrid_planner.search.swarm import _line_search
from hybrid_planner.model.scenario import ALGORITHM_NAMES

SMALL = SearchSettings(swarm=40, iterations=40)


def test_registry_is_the_one_source_of_names():
    from hybrid_planner.search.peers import PEERS

    assert set(ALGORITHM_NAMES) == set(REGISTRY)  # scenario validation reads the registry
    assert set(ALGORITHMS) | set(PEERS) == set(REGISTRY)  # every name has an implementation
    assert {n for n, a in REGISTRY.items() if a.peer} == set(PEERS)
    for name in REGISTRY:
        assert callable(optimizer(name))


def test_every_registered_algorithm_is_accepted_everywhere(paper, tmp_path):

    from hybrid_planner.cli.main import _parser

    plan_action = next(a for a in _parser()._subparsers._group_actions[0].choices["plan"]._actions
                       if "--algorithm" in a.option_strings)
    assert set(plan_action.choices) == set(REGISTRY)  # plan --algorithm cmaes is accepted now
    from hybrid_planner.search import parse_algorithms

    assert parse_algorithms(",".join(REGISTRY)) == list(REGISTRY)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_same_seed_same_result(paper, name):
    a = run_search(paper, name, seed=11, settings=SMALL)
    b = run_search(paper, name, seed=11, settings=SMALL)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.history, b.history)
    assert a.evaluations == b.evaluations
    c = run_search(paper, name, seed=12, settings=SMALL)
    assert not np.array_equal(a.x, c.x)


@pytest.mark.parametrize("name", sorted(REGISTRY))
@pytest.mark.parametrize("budget", [400, 1003])
def test_budget_respected(paper, name, budget):
    r = run_search(paper, name, seed=1, settings=SMALL.replace(budget=budget))
    assert r.evaluations <= budget
    # and not wasted: less than one generation is left unused
    assert r.evaluations > budget - SMALL.swarm


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_never_worse_than_initial_and_history_monotone(paper, name):
    r = run_search(paper, name, seed=5, settings=SMALL)
    assert r.fitness <= r.history[0]
    assert np.all(np.diff(r.history) <= 0)
    assert r.history[-1] == pytest.approx(r.fitness)
    assert len(r.history) == r.generations


@pytest.mark.parametrize("name", sorted(ALGORITHMS))
def test_feasible_on_paper_scenario(paper, name):
    # Paper settings (200 x 250); three seeds each.
    for seed in (1, 2, 3):
        r = run_search(paper, name, seed=seed)
        assert r.feasible, (name, seed)
        assert r.cost < 1.2e5


def test_alpha_schedule_values():
    assert schedule((1.0, 0.1), 0, 250) == 1.0
    assert schedule((1.0, 0.1), 125, 250) == pytest.approx(0.55)
    assert schedule((1.0, 0.1), 250, 250) == pytest.approx(0.1)
    assert schedule((0.9, 0.4), 500, 250) == pytest.approx(0.4)  # held at the end


class _Quadratic:
    """A stand-in problem to watch the line search: F = (x - 5.5)^2 in one dimension."""

    def __init__(self):
        self.evaluations = 0
        self.lower, self.upper = np.array([-100.0]), np.array([100.0])

    def fitness(self, x):
        x = np.atleast_2d(x)
        self.evaluations += len(x)
        return ((x[:, 0] - 5.5) ** 2)

    def clip(self, x):
        return np.clip(x, self.lower, self.upper)


@pytest.mark.parametrize("batch", [1, 2, 4, 7])
def test_line_search_walks_while_falling(batch):
    p = _Quadratic()
    x, fx = _line_search(p, np.array([0.0]), 30.25, np.array([1.0]), batch, 1000)
    # 1, 2, ..., 5 fall; 6 ties 5 (not better): stop at 5, whatever the batch.
    assert x[0] == 5.0 and fx == 0.25
    assert p.evaluations >= 6 and p.evaluations < 6 + batch
    p = _Quadratic()
    _line_search(p, np.array([0.0]), 30.25, np.array([1.0]), batch, 3)
    assert p.evaluations == 3  # the budget caps it


class _Flat(Problem):
    """Constant fitness: the generation best never improves, so no gradient step is taken."""

    def fitness(self, x):
        x = np.atleast_2d(x)
        self.evaluations += x.shape[0]
        self.sizes.append(x.shape[0])
        return np.ones(x.shape[0])


class _Recording(Problem):
    def fitness(self, x):
        x = np.atleast_2d(x)
        self.sizes.append(x.shape[0])
        self.calls.append(x.copy())
        return super().fitness(x)


def test_gradient_step_only_after_improvement(paper):
    flat = _Flat(paper)
    flat.sizes = []
    ALGORITHMS["gpso"](flat, SMALL, np.random.default_rng(0))
    assert set(flat.sizes) == {SMALL.swarm}  # population evaluations only
    rec = _Recording(paper)
    rec.sizes, rec.calls = [], []
    ALGORITHMS["gpso"](rec, SMALL, np.random.default_rng(0))
    assert any(s < SMALL.swarm for s in rec.sizes)  # the real fitness improves: steps happen
    pso = _Recording(paper)
    pso.sizes, pso.calls = [], []
    ALGORITHMS["pso"](pso, SMALL, np.random.default_rng(0))
    assert set(pso.sizes) == {SMALL.swarm}


@pytest.mark.parametrize("update", ["printed", "standard"])
def test_both_readings_of_eq7(paper, update):
    s = SMALL.replace(update=update, swarm=8, iterations=3)
    rec = _Recording(paper)
    rec.sizes, rec.calls = [], []
    ALGORITHMS["pso"](rec, s, np.random.default_rng(4))
    gens = [c for c in rec.calls if len(c) == s.swarm]
    x0, x1 = gens[0], gens[1]
    vmax = s.vmax_fraction * (rec.upper - rec.lower)
    f0 = rec.model.fitness(rec.encoding.decode(x0))
    gbest = x0[np.argmin(f0)]
    # First update: printed starts every particle at the global best, standard at itself.
    anchor = gbest if update == "printed" else x0
    assert np.all(np.abs(x1 - anchor) <= vmax + 1e-9)
    other = x0 if update == "printed" else gbest
    assert not np.all(np.abs(x1 - other) <= vmax + 1e-9)


def test_convergence_generation():
    h = np.array([10.0, 5.0, 2.0, 1.0005, 1.0002, 1.0])
    assert convergence_generation(h) == 4  # first within 0.1% of 1.0
    assert convergence_generation(np.array([3.0, 3.0])) == 1


def test_free_encoding_keeps_nodes_in_bounds(paper):
    r = run_search(paper, "gpso", seed=2, settings=SMALL, encoding="free")
    assert r.x.shape == (2 * (paper.planner.segments - 1),)
    (x0, y0), (x1, y1) = paper.bounds
    assert np.all((r.nodes >= [x0, y0]) & (r.nodes <= [x1, y1]))


@pytest.mark.parametrize("encoding", ["lateral", "free"])
def test_fast_decode_matches_decode(paper, encoding):
    from hybrid_planner.objective.cost import CostModel
    from hybrid_planner.space.track import make_encoding

    enc = make_encoding(paper, encoding)
    x = np.random.default_rng(0).uniform(enc.lower, enc.upper, (17, enc.dimension))
    nodes = enc.decode(x)
    xs, ys = enc.decode_xy(x)
    assert np.array_equal(xs, nodes[..., 0]) and np.array_equal(ys, nodes[..., 1])
    model = CostModel.from_scenario(paper)
    assert np.array_equal(model.evaluate_xy(xs, ys).fitness, model.fitness(nodes))
    assert np.allclose(enc.encode(nodes), x)
