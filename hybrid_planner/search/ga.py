"""Real-coded genetic algorithm baseline: tournament selection, SBX crossover, polynomial
mutation (Deb's bounded forms) and elitism, over the same encoding and fitness as the swarms."""

from __future__ import annotations

import time

import numpy as np

from .common import Problem, SearchResult, SearchSettings, finish


def _tournament(rng: np.random.Generator, f: np.ndarray, count: int, size: int) -> np.ndarray:
    entrants = rng.integers(0, len(f), size=(count, size))
    return entrants[np.arange(count), np.argmin(f[entrants], axis=1)]


def _sbx(rng: np.random.Generator, a: np.ndarray, b: np.ndarray, eta: float, rate: float,
         lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = rng.random(a.shape)
    beta = np.where(u <= 0.5, (2 * u) ** (1 / (eta + 1)), (1 / (2 * (1 - u))) ** (1 / (eta + 1)))
    mix = rng.random((a.shape[0], 1)) < rate  # whole pairs are recombined or copied
    c1 = 0.5 * ((1 + beta) * a + (1 - beta) * b)
    c2 = 0.5 * ((1 - beta) * a + (1 + beta) * b)
    return (np.clip(np.where(mix, c1, a), lo, hi), np.clip(np.where(mix, c2, b), lo, hi))


def _mutate(rng: np.random.Generator, x: np.ndarray, eta: float, rate: float,
            lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    span = hi - lo
    u = rng.random(x.shape)
    d1 = (x - lo) / span
    d2 = (hi - x) / span
    p = 1 / (eta + 1)
    left = (2 * u + (1 - 2 * u) * (1 - d1) ** (eta + 1)) ** p - 1
    right = 1 - (2 * (1 - u) + 2 * (u - 0.5) * (1 - d2) ** (eta + 1)) ** p
    delta = np.where(u < 0.5, left, right)
    hit = rng.random(x.shape) < rate
    return np.clip(np.where(hit, x + delta * span, x), lo, hi)


def ga(problem: Problem, settings: SearchSettings, rng: np.random.Generator) -> SearchResult:
    t0 = time.perf_counter()
    s = settings
    lo, hi = problem.lower, problem.upper
    rate = s.mutation_rate if s.mutation_rate is not None else 1.0 / problem.dimension
    n_children = s.swarm - s.elite
    n_children += n_children % 2
    pop = problem.random(rng, s.swarm, s.init)
    f = problem.fitness(pop)
    history = [float(f.min())]
    mean_history = [float(f.mean())]
    while problem.evaluations + n_children <= s.evaluation_budget:
        parents = _tournament(rng, f, n_children, s.tournament)
        a, b = pop[parents[0::2]], pop[parents[1::2]]
        c1, c2 = _sbx(rng, a, b, s.sbx_eta, s.crossover_rate, lo, hi)
        children = _mutate(rng, np.concatenate([c1, c2]), s.mutation_eta, rate, lo, hi)
        fc = problem.fitness(children)
        elite = np.argsort(f)[: s.elite]
        pop = np.concatenate([pop[elite], children])[: s.swarm]
        f = np.concatenate([f[elite], fc])[: s.swarm]
        history.append(float(min(f.min(), history[-1])))
        mean_history.append(float(f.mean()))
    best = int(np.argmin(f))
    return finish("ga", problem, pop[best], history, mean_history, len(history),
                  time.perf_counter() - t0, pop, f)
