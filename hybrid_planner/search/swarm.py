"""Gradient PSO (paper §3.2) and plain PSO: one swarm loop, the gradient search switched on/off.

Reading of the paper used here (SPEC §2):
- p_g^k is the best particle of generation k (after its line search). When
  F(p_g^k) < F(p_g^{k-1}), GPSO walks from p_g^k along dx = alpha(k)(p_g^k - p_g^{k-1}) while F
  keeps falling and takes the end point as the new p_g^k (it also updates the global best).
- alpha(k) falls linearly from alpha_max to alpha_min over the generations (eq. 6).
- Eq. 7: v = w v + c1 r1 (p_i - x) + c2 r2 (g - x); x_new = g + v as printed, or x + v.
"""

from __future__ import annotations

import time

import numpy as np

from .common import Problem, SearchResult, SearchSettings, finish, schedule


def _line_search(problem: Problem, x: np.ndarray, fx: float, dx: np.ndarray, batch: int,
                 remaining: int) -> tuple[np.ndarray, float]:
    """Walk x + dx, x + 2dx, ... while F falls; steps are evaluated `batch` at a time.

    The result equals a one-step-at-a-time walk; evaluations past the first rise are spent
    (and counted) only within the last batch.
    """
    steps = np.arange(1, batch + 1)[:, None]
    while remaining > 0:
        take = min(batch, remaining)
        trial = problem.clip(x + steps[:take] * dx)
        ft = problem.fitness(trial)
        remaining -= take
        prev = np.concatenate([[fx], ft[:-1]])
        falling = ft < prev
        run = take if falling.all() else int(np.argmin(falling))
        if run == 0:
            break
        x, fx = trial[run - 1], float(ft[run - 1])
        if run < take:
            break
    return x, fx


def run_swarm(problem: Problem, settings: SearchSettings, rng: np.random.Generator,
              gradient: bool) -> SearchResult:
    t0 = time.perf_counter()
    name = "gpso" if gradient else "pso"
    s = settings
    budget = s.evaluation_budget
    span = problem.upper - problem.lower
    vmax = s.vmax_fraction * span
    k_max = s.iterations

    def new_generation() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x = problem.random(rng, s.swarm, s.init)
        v = rng.uniform(-vmax, vmax, size=x.shape)
        return x, v, problem.fitness(x)

    x, v, f = new_generation()
    pbest, pbest_f = x.copy(), f.copy()
    history: list[float] = []
    mean_history = [float(f.mean())]
    i = int(np.argmin(f))
    gen_best, gen_best_f = x[i].copy(), float(f[i])
    if gradient:
        # Step 1 of the paper: a second random generation, so that the first gradient exists.
        history.append(float(pbest_f.min()))
        x, v, f = new_generation()
        mean_history.append(float(f.mean()))
    k = len(history)
    gbest, gbest_f = pbest[0].copy(), np.inf

    while True:
        if gradient:
            i = int(np.argmin(f))
            cur, cur_f = x[i].copy(), float(f[i])
            remaining = budget - problem.evaluations
            if cur_f < gen_best_f and remaining > 0:
                alpha = schedule(s.alpha, k, k_max)
                cur, cur_f = _line_search(problem, cur, cur_f, alpha * (cur - gen_best),
                                          s.line_batch, remaining)
                x[i], f[i] = cur, cur_f
            gen_best, gen_best_f = cur, cur_f
        better = f < pbest_f
        pbest[better], pbest_f[better] = x[better], f[better]
        g = int(np.argmin(pbest_f))
        if pbest_f[g] < gbest_f:
            gbest, gbest_f = pbest[g].copy(), float(pbest_f[g])
        history.append(gbest_f)
        k += 1
        if problem.evaluations + s.swarm > budget:
            break
        w = schedule(s.inertia, k, k_max)
        c1 = schedule(s.c1, k, k_max)
        c2 = schedule(s.c2, k, k_max)
        # One draw for both factors is the same stream as two; in-place updates keep the
        # same arithmetic order, so results are bit-identical, with fewer temporaries.
        r1, r2 = rng.random((2, *x.shape))
        v *= w
        v += c1 * r1 * (pbest - x)
        v += c2 * r2 * (gbest - x)
        np.maximum(v, -vmax, out=v)
        np.minimum(v, vmax, out=v)
        x = problem.clip((gbest if s.update == "printed" else x) + v)
        f = problem.fitness(x)
        mean_history.append(float(f.mean()))
    return finish(name, problem, gbest, history, mean_history, k, time.perf_counter() - t0,
                  pbest, pbest_f)


def gpso(problem: Problem, settings: SearchSettings, rng: np.random.Generator) -> SearchResult:
    """Gradient PSO of the paper."""
    return run_swarm(problem, settings, rng, gradient=True)


def pso(problem: Problem, settings: SearchSettings, rng: np.random.Generator) -> SearchResult:
    """The same swarm without the gradient search."""
    return run_swarm(problem, settings, rng, gradient=False)
