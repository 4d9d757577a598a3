"""What every coarse search shares: settings, the counted problem, the result type."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Protocol

import numpy as np

from ..model.scenario import Scenario
from ..objective.cost import CostModel
from ..space import kernel, nodes as layout
from ..space.altitude import search_terms
from ..space.track import Encoding, LateralEncoding, make_encoding, straight_track
from ..status import Status

#: A run "has converged" at the first generation whose best is within this of its final best.
CONVERGENCE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class SearchSettings:
    """Settings of all coarse searches; each algorithm reads the fields it needs."""

    swarm: int = 200
    """Population size."""
    iterations: int = 250
    """Generations; with `budget` unset the evaluation budget is swarm x iterations."""
    budget: int | None = None
    """Fitness evaluations allowed (GPSO's line-search evaluations count)."""
    inertia: tuple[float, float] = (0.9, 0.4)
    """Inertia weight w, falling linearly from the first to the second value."""
    c1: tuple[float, float] = (2.5, 0.5)
    """Cognitive learning factor, start -> end (asynchronous learning factors)."""
    c2: tuple[float, float] = (0.5, 2.5)
    """Social learning factor, start -> end."""
    alpha: tuple[float, float] = (1.0, 0.1)
    """GPSO line-search step (alpha_max, alpha_min) of eq. 6; the paper gives none."""
    update: str = "printed"
    """'printed': x^{k+1} = x_g^k + v^{k+1} as eq. 7 prints it; 'standard': x^k + v^{k+1}."""
    vmax_fraction: float = 0.2
    """Velocity clamp as a fraction of each variable's range."""
    line_batch: int = 4
    """GPSO evaluates this many line-search steps per call (same steps, fewer calls)."""
    tournament: int = 2
    """GA tournament size."""
    crossover_rate: float = 0.9
    """GA probability that a pair is recombined (SBX)."""
    sbx_eta: float = 15.0
    """GA simulated binary crossover distribution index."""
    mutation_eta: float = 20.0
    """GA polynomial mutation distribution index."""
    mutation_rate: float | None = None
    """GA per-gene mutation probability (default 1/dimension)."""
    elite: int = 2
    """GA individuals carried over unchanged."""
    init: str = "smooth"
    """Random initial generations: 'uniform' in the box, or 'smooth' (random low-frequency
    offset curves: random tracks that do not zigzag; every algorithm uses the same)."""

    def __post_init__(self) -> None:
        if self.init not in ("uniform", "smooth"):
            raise ValueError(f"init must be 'uniform' or 'smooth', got {self.init!r}")
        if self.update not in ("printed", "standard"):
            raise ValueError(f"update must be 'printed' or 'standard', got {self.update!r}")
        if self.swarm < 4 or self.iterations < 2:
            raise ValueError("swarm must be >= 4 and iterations >= 2")

    @property
    def evaluation_budget(self) -> int:
        return self.budget if self.budget is not None else self.swarm * self.iterations

    def replace(self, **changes: object) -> SearchSettings:
        unknown = set(changes) - {f.name for f in fields(self)}
        if unknown:
            raise ValueError(f"unknown search settings: {', '.join(sorted(unknown))}")
        return type(self)(**{**{f.name: getattr(self, f.name) for f in fields(self)}, **changes})


class Problem:
    """The penalised fitness over decision vectors, counting every evaluation."""

    def __init__(self, scenario: Scenario, encoding: Encoding | None = None,
                 model: CostModel | None = None) -> None:
        self.scenario = scenario
        self.encoding = encoding or make_encoding(scenario)
        self.model = model or CostModel.from_scenario(scenario)
        self.lower = self.encoding.lower
        self.upper = self.encoding.upper
        self.dimension = self.encoding.dimension
        self.evaluations = 0
        # The compiled kernel decodes lateral offsets itself (zones need the decoded nodes).
        self._frame = (self.encoding.frame if isinstance(self.encoding, LateralEncoding)
                       and not len(self.model.zones) else None)
        self._altitude = None  # 3-D: altitude.search_terms, looked up once, not per call
        if scenario.three_d:
            self._altitude = search_terms

    def fitness(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(x)
        self.evaluations += x.shape[0]
        if self._altitude is not None:  # 3-D: the horizontal F, the altitude terms and V
            nodes = self.encoding.decode(x)
            cost, violation = self._altitude(self.scenario, self.encoding.terrain, nodes)
            flat = self.model.fitness_xy(np.ascontiguousarray(nodes[..., 0]),
                                         np.ascontiguousarray(nodes[..., 1]))
            return flat + cost + self.model.penalty * violation
        if self._frame is not None and kernel.compiled is not None:
            return self.model.fitness_lateral(x, self._frame)
        return self.model.fitness_xy(*self.encoding.decode_xy(x))

    def clip(self, x: np.ndarray) -> np.ndarray:
        # maximum-then-minimum is np.clip's arithmetic at a third less call overhead.
        out = np.maximum(x, self.lower)
        return np.minimum(out, self.upper, out=out)

    def random(self, rng: np.random.Generator, count: int, kind: str = "uniform") -> np.ndarray:
        """Random decision vectors inside the box.

        'smooth' adds to the straight S -> T track, in each coordinate, sum_k a_k sin(k pi t),
        k = 1..3, with a_k uniform in +-half-range/k: random tracks whose turns are moderate,
        so a random generation is not almost all infeasible zigzags.
        """
        if kind == "uniform":
            return rng.uniform(self.lower, self.upper, size=(count, self.dimension))

        mid = self.clip(self.encoding.encode(straight_track(self.scenario, self.encoding.segments)))
        half = (self.upper - self.lower) / 2
        half = np.where(np.isfinite(half), half, 1.0)
        per_node = self.encoding.segments - 1
        comps = self.dimension // per_node
        t = np.arange(1, per_node + 1) / (per_node + 1)
        modes = np.arange(1, 4)
        amp = rng.uniform(-1, 1, size=(count, comps, len(modes))) / modes
        curve = np.einsum("pck,kn->pnc", amp, np.sin(np.pi * np.outer(modes, t)))
        x = mid + curve.reshape(count, -1) * half
        return self.clip(x)


@dataclass(frozen=True, eq=False)
class SearchResult:
    algorithm: str
    x: np.ndarray
    """Best decision vector."""
    nodes: np.ndarray
    """Best track (n+1, 2), S and T included."""
    fitness: float
    """F of the best track."""
    cost: float
    """The paper's J of the best track."""
    feasible: bool
    """g(gamma) = 0 for the best track."""
    history: np.ndarray
    """Best F so far after each generation."""
    mean_history: np.ndarray
    """Mean F of each generation's population."""
    evaluations: int
    generations: int
    seconds: float
    population: np.ndarray = field(repr=False)
    """Final memory of the search (personal bests / population), (pop, dim)."""
    population_fitness: np.ndarray = field(repr=False)

    @property
    def convergence_generation(self) -> int:
        return convergence_generation(self.history)

    # The vocabulary every result shares (stages too): nodes, cost, status, message, success,
    # iterations, evaluations, seconds, to_dict.
    @property
    def status(self):
        return Status.OPTIMAL if self.feasible else Status.INFEASIBLE

    @property
    def success(self) -> bool:
        """A track that meets every flight constraint was found."""
        return self.feasible

    @property
    def iterations(self) -> int:
        return self.generations

    @property
    def message(self) -> str:
        return (f"{self.algorithm}: {self.generations} generations, {self.evaluations} evaluations"
                + ("" if self.feasible else "; no track meets the flight constraints"))

    def __repr__(self) -> str:
        return (f"SearchResult({self.algorithm}, J={self.cost:,.1f}, status={self.status.value}, "
                f"{self.generations} generations, {self.evaluations} evaluations, {self.seconds:.3f} s)")

    def to_dict(self) -> dict:
        return {"algorithm": self.algorithm, "nodes": self.nodes.tolist(), "cost": self.cost,
                "fitness": self.fitness, "status": self.status.value, "message": self.message,
                "success": self.success, "iterations": self.iterations,
                "evaluations": self.evaluations, "seconds": self.seconds,
                "convergence_generation": self.convergence_generation,
                "history": self.history.tolist()}


def convergence_generation(history: np.ndarray, tolerance: float = CONVERGENCE_TOLERANCE) -> int:
    """First generation (1-based) whose best is within `tolerance` (relative) of the final."""
    history = np.asarray(history)
    final = history[-1]
    close = history <= final + tolerance * abs(final)
    return int(np.argmax(close)) + 1


class Optimizer(Protocol):
    def __call__(self, problem: Problem, settings: SearchSettings,
                 rng: np.random.Generator) -> SearchResult: ...


def finish(name: str, problem: Problem, best_x: np.ndarray, history: list[float],
           mean_history: list[float], generations: int, seconds: float,
           population: np.ndarray, population_fitness: np.ndarray) -> SearchResult:
    nodes = problem.encoding.decode(best_x)[0]
    # Over terrain J is of the ground track; a model of its own (MyCost) takes the nodes whole.
    ev = problem.model.evaluate(layout.ground(nodes) if problem.scenario.three_d else nodes)
    fitness, cost, feasible = float(ev.fitness[0]), float(ev.cost[0]), bool(ev.feasible[0])
    if problem.scenario.three_d:
        extra, violation = search_terms(problem.scenario, problem.encoding.terrain, nodes[None])
        cost += float(extra[0])
        fitness += float(extra[0]) + problem.model.penalty * float(violation[0])
        feasible = feasible and float(violation[0]) == 0.0
    return SearchResult(
        algorithm=name, x=np.array(best_x), nodes=nodes, fitness=fitness,
        cost=cost, feasible=feasible, history=np.array(history),
        mean_history=np.array(mean_history), evaluations=problem.evaluations,
        generations=generations, seconds=seconds, population=population,
        population_fitness=population_fitness)


def schedule(bounds: tuple[float, float], k: int, k_max: int) -> float:
    """Linear schedule from bounds[0] at k = 0 to bounds[1] at k = k_max (eq. 6 and friends)."""
    first, last = bounds
    return first - (first - last) * min(k, k_max) / k_max
