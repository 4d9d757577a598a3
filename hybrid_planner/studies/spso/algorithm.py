"""Spherical-vector PSO as the repository's SPSO_MAIN.m runs it.

Each particle holds, per free node, a magnitude r, an elevation psi and an azimuth phi; the
path is the chain of those vectors from the start (SphericalToCart.m, clamped to the map and
to [zmin, zmax] above the terrain node by node). 500 particles x 200 iterations, inertia 1
damped by 0.98 each iteration, c1 = c2 = 1.5, velocities clamped to half the range, velocity
mirrored where a position leaves its range. As in the MATLAB loop, particles are updated one
after another and a particle that improves the global best is the global best for the ones
after it: computed here in vectorised passes that redo only the particles after an
improvement (the random draws of each particle are fixed per iteration, so the result is
the sequential loop's).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .cost import my_cost


@dataclass(frozen=True)
class SpsoResult:
    cost: float
    """MyCost of the best path."""
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    """Free nodes (n,): x, y pixels; z metres above the terrain."""
    history: np.ndarray
    """Best cost at the start of each iteration (the repository's BestCost)."""
    evaluations: int
    seconds: float


def to_cartesian(model, r: np.ndarray, psi: np.ndarray, phi: np.ndarray):
    """SphericalToCart.m for a population (pop, n) of (r, psi, phi)."""
    pop, n = r.shape
    x, y, z = np.empty((pop, n)), np.empty((pop, n)), np.empty((pop, n))
    px, py, pz = (np.full(pop, v) for v in model.start)
    for i in range(n):
        px = np.clip(px + r[:, i] * np.cos(psi[:, i]) * np.sin(phi[:, i]), 1, model.xmax)
        py = np.clip(py + r[:, i] * np.cos(psi[:, i]) * np.cos(phi[:, i]), 1, model.ymax)
        pz = np.clip(pz + r[:, i] * np.sin(psi[:, i]), model.zmin, model.zmax)
        x[:, i], y[:, i], z[:, i] = px, py, pz
    return x, y, z


def bounds(model) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of (r, psi, phi), each (3,), as SPSO_MAIN.m sets them."""
    span = float(np.linalg.norm(model.start - model.end))
    angle = math.pi / 4
    d = model.end - model.start
    phi0 = math.atan2(d[1], d[0])
    return (np.array([0.0, -angle, phi0 - angle]),
            np.array([2 * span / model.n, angle, phi0 + angle]))


def spso(model, rng: np.random.Generator, particles: int = 500, iterations: int = 200,
         inertia: float = 1.0, damping: float = 0.98, c1: float = 1.5, c2: float = 1.5
         ) -> SpsoResult:
    t0 = time.perf_counter()
    n = model.n
    lo, hi = bounds(model)
    lo, hi = lo[:, None], hi[:, None]  # (3, 1): r, psi, phi over the n nodes
    vmax = 0.5 * (hi - lo)
    evaluations = 0

    def cost(pos: np.ndarray) -> np.ndarray:  # pos (pop, 3, n)
        return my_cost(model, *to_cartesian(model, pos[:, 0], pos[:, 1], pos[:, 2]))

    while True:  # the repository draws the whole swarm again until one path is finite
        pos = rng.uniform(lo, hi, size=(particles, 3, n))
        f = cost(pos)
        evaluations += particles
        if np.isfinite(f).any():
            break
    vel = np.zeros_like(pos)
    best_pos, best_f = pos.copy(), f.copy()
    g = int(np.argmin(f))
    g_pos, g_f = pos[g].copy(), float(f[g])
    history = np.empty(iterations)
    w = inertia
    for it in range(iterations):
        history[it] = g_f
        r1 = rng.random((particles, 3, n))
        r2 = rng.random((particles, 3, n))
        start = 0
        new_pos, new_vel = pos.copy(), vel.copy()
        new_f = np.empty(particles)
        while start < particles:
            s = slice(start, particles)
            v = w * vel[s] + c1 * r1[s] * (best_pos[s] - pos[s]) + c2 * r2[s] * (g_pos - pos[s])
            v = np.clip(v, -vmax, vmax)
            p = pos[s] + v
            out = (p < lo) | (p > hi)
            v = np.where(out, -v, v)  # mirrored: it moves back next time
            p = np.clip(p, lo, hi)
            fc = cost(p)
            better = np.nonzero(fc < best_f[s])[0]
            improves = better[fc[better] < g_f] if len(better) else better
            # Particles up to the first that improves the global best saw the right one.
            stop = int(improves[0]) + 1 if len(improves) else particles - start
            idx = slice(start, start + stop)
            new_pos[idx], new_vel[idx], new_f[idx] = p[:stop], v[:stop], fc[:stop]
            for j in range(start, start + stop):
                if new_f[j] < best_f[j]:
                    best_pos[j], best_f[j] = new_pos[j], new_f[j]
                    if new_f[j] < g_f:
                        g_pos, g_f = new_pos[j].copy(), float(new_f[j])
            start += stop
            evaluations += stop  # a particle redone after an improvement counts once
        pos, vel = new_pos, new_vel
        w *= damping
    x, y, z = to_cartesian(model, g_pos[None, 0], g_pos[None, 1], g_pos[None, 2])
    return SpsoResult(g_f, x[0], y[0], z[0], history, evaluations, time.perf_counter() - t0)
