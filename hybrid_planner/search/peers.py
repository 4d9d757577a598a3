"""Stronger peers at the same budget, for `compare --algorithms ...,cmaes,de`.

CMA-ES (package `cma`, an optional extra) and scipy's differential evolution, both over the
same encoding, fitness and evaluation budget as the swarms. They are imported only when asked.
"""

from __future__ import annotations

import time

import numpy as np

from .common import Optimizer, Problem, SearchResult, SearchSettings, finish


def cmaes(problem: Problem, settings: SearchSettings, rng: np.random.Generator) -> SearchResult:
    try:
        import cma
    except ImportError as exc:  # optional extra
        raise RuntimeError("CMA-ES needs the 'cma' package: pip install 'hybrid_planner[peers]'") from exc
    t0 = time.perf_counter()
    lo, hi = problem.lower, problem.upper
    x0 = problem.random(rng, 1, settings.init)[0]
    sigma = 0.3
    # cma works best on a [0, 1] scaling of each variable.
    span = hi - lo
    # CMA-ES's own default population (4 + 3 ln d): what a user of it would pick; a
    # 200-strong population wastes most of the budget on a 19-dimensional problem.
    popsize = 4 + int(3 * np.log(problem.dimension))
    opts = {"bounds": [0.0, 1.0], "popsize": popsize, "verbose": -9,
            "seed": int(rng.integers(1, 2 ** 31 - 1)), "maxfevals": settings.evaluation_budget,
            "tolfun": 0, "tolx": 0, "tolfunhist": 0, "tolstagnation": 10 ** 9,
            "tolflatfitness": 10 ** 9}
    es = cma.CMAEvolutionStrategy(((x0 - lo) / span).tolist(), sigma, opts)
    history, mean_history = [], []
    best_x, best_f = x0, np.inf
    while problem.evaluations + popsize <= settings.evaluation_budget and not es.stop():
        asked = np.array(es.ask())
        xs = lo + np.clip(asked, 0, 1) * span
        f = problem.fitness(xs)
        es.tell(asked.tolist(), f.tolist())
        i = int(np.argmin(f))
        if f[i] < best_f:
            best_x, best_f = xs[i].copy(), float(f[i])
        history.append(best_f)
        mean_history.append(float(f.mean()))
    pop = lo + np.clip(np.array(es.ask()), 0, 1) * span
    return finish("cmaes", problem, best_x, history, mean_history, len(history),
                  time.perf_counter() - t0, pop, np.full(len(pop), np.inf))


def de(problem: Problem, settings: SearchSettings, rng: np.random.Generator) -> SearchResult:
    from scipy.optimize import differential_evolution

    t0 = time.perf_counter()
    dim = problem.dimension
    popsize = max(1, settings.swarm // dim)
    pop_n = popsize * dim
    init = problem.random(rng, pop_n, settings.init)
    history, mean_history = [], []

    def fun(x: np.ndarray) -> np.ndarray:
        # vectorized=True hands (dim, S); the budget is enforced by maxiter below.
        f = problem.fitness(x.T)
        mean_history.append(float(f.mean()))
        return f

    def callback(intermediate_result) -> None:
        history.append(float(intermediate_result.fun))

    maxiter = max(1, settings.evaluation_budget // pop_n - 1)
    res = differential_evolution(fun, list(zip(problem.lower, problem.upper)), maxiter=maxiter,
                                 init=init, rng=rng, polish=False, tol=0, atol=0,
                                 vectorized=True, updating="deferred", callback=callback)
    # mean_history records every call (the initial population included): one per generation.
    mean_history = mean_history[1:len(history) + 1]
    return finish("de", problem, res.x, history, mean_history, len(history),
                  time.perf_counter() - t0, init, np.full(len(init), np.inf))


PEERS: dict[str, Optimizer] = {"cmaes": cmaes, "de": de}
