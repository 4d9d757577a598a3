"""The planner's own swarms (Gradient PSO, PSO, GA) on the SPSO benchmark's MyCost, and the
hybrid: the swarm's best path polished locally on MyCost, then given the MyCost-optimal
altitudes that hold the band for every point of every segment (spso/refine.py).

Genes are the free nodes' x, y (pixels) and z (m above the terrain), node by node, inside
SPSO_MAIN.m's Cartesian bounds. A path MyCost calls infinite (inside a threat's R + 1 px,
below the ground) gets a finite penalty instead, so that the swarms' arithmetic stays finite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...search import SearchSettings, optimizer
from .cost import my_cost

#: Stands for MyCost's infinity in the swarms (far above any finite MyCost here, ~1e4).
INFINITE = 1e9


@dataclass
class _Evaluation:
    fitness: np.ndarray
    cost: np.ndarray
    feasible: np.ndarray


class _Model:
    penalty = 1.0

    def __init__(self, model) -> None:
        self.model = model

    def evaluate(self, nodes: np.ndarray) -> _Evaluation:
        inner = np.asarray(nodes, float)[None, 1:-1] if np.ndim(nodes) == 2 else nodes[:, 1:-1]
        f = my_cost(self.model, inner[..., 0], inner[..., 1], inner[..., 2])
        return _Evaluation(np.where(np.isfinite(f), f, INFINITE), f, np.isfinite(f))


class _Encoding:
    def __init__(self, model) -> None:
        self.model = model
        self.segments = model.n + 1

    def decode(self, x: np.ndarray) -> np.ndarray:
        """(pop, 3n) genes -> (pop, n+2, 3) paths, start and end included (z above terrain)."""
        x = np.atleast_2d(x)
        inner = x.reshape(len(x), self.model.n, 3)
        ends = [np.broadcast_to(p, (len(x), 1, 3)) for p in (self.model.start, self.model.end)]
        return np.concatenate([ends[0], inner, ends[1]], axis=1)


class _Scenario:
    three_d = False  # finish() reads it: the cost here is MyCost, not the planner's 3-D terms


class MyCostProblem:
    """What the planner's searches ask of a problem (search.common.Problem's interface)."""

    def __init__(self, model) -> None:
        self.model_ = model
        n = model.n
        self.lower = np.tile([1.0, 1.0, model.zmin], n)
        self.upper = np.tile([float(model.xmax), float(model.ymax), model.zmax], n)
        self.dimension = 3 * n
        self.evaluations = 0
        self.encoding = _Encoding(model)
        self.model = _Model(model)
        self.scenario = _Scenario()

    def fitness(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(x)
        self.evaluations += len(x)
        g = x.reshape(len(x), self.model_.n, 3)
        f = my_cost(self.model_, g[..., 0], g[..., 1], g[..., 2])
        return np.where(np.isfinite(f), f, INFINITE)

    def clip(self, x: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(x, self.lower), self.upper)

    def random(self, rng: np.random.Generator, count: int, kind: str = "uniform") -> np.ndarray:
        """Uniform in the box, or ('smooth') the straight start-end line at mid-band bent by
        random low-frequency curves, as the planner's searches start."""
        if kind == "uniform":
            return rng.uniform(self.lower, self.upper, size=(count, self.dimension))
        m, n = self.model_, self.model_.n
        t = np.arange(1, n + 1) / (n + 1)
        base = np.column_stack([m.start[0] + t * (m.end[0] - m.start[0]),
                                m.start[1] + t * (m.end[1] - m.start[1]),
                                np.full(n, (m.zmin + m.zmax) / 2)])
        half = (self.upper - self.lower).reshape(n, 3) / 2
        modes = np.arange(1, 4)
        amp = rng.uniform(-1, 1, size=(count, 3, len(modes))) / modes
        curve = np.einsum("pck,kn->pnc", amp, np.sin(np.pi * np.outer(modes, t)))
        return self.clip((base + curve * half).reshape(count, -1))


def search(model, algorithm: str, seed: int, swarm: int = 500, iterations: int = 200):
    """One run of a registered search on MyCost with SPSO's budget (swarm x iterations)."""
    problem = MyCostProblem(model)
    settings = SearchSettings(swarm=swarm, iterations=iterations)
    return optimizer(algorithm)(problem, settings, np.random.default_rng(seed))


def polish(model, genes: np.ndarray, evaluations: int = 6000) -> np.ndarray:
    """A local search on MyCost from `genes` (Powell's method, inside the bounds)."""
    from scipy.optimize import minimize

    problem = MyCostProblem(model)
    out = minimize(lambda g: float(problem.fitness(g)[0]), np.asarray(genes, float),
                   method="Powell", bounds=list(zip(problem.lower, problem.upper)),
                   options={"maxfev": evaluations, "xtol": 1e-3, "ftol": 1e-9})
    return out.x if out.fun <= problem.fitness(genes)[0] else np.asarray(genes, float)
