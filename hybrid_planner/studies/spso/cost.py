"""The SPSO repository's MyCost.m for a population of paths at once, in its own units.

cost = 5 J1 + J2 + 10 J3 + J4 with
- J1: 3-D length (x, y pixels and z metres mixed, as the repository sums them), altitudes
  above sea level = z + H(round(y), round(x)) at each node;
- J2: per threat and segment, 0 beyond R + 11 px of the segment's ground projection, inf
  within R + 1, else R + 11 - d;
- J3: sum over the free nodes of |z - (zmin + zmax) / 2|, inf below the ground (z < 0);
- J4: at each interior node, a horizontal turn over 45 deg or a change of climb angle over
  45 deg adds its degrees (a zero-length projection borrows the nearest segment's, as the
  repository's loops do).
tests/test_spso.py checks it against a plain transcription of MyCost.m's loops.
"""

from __future__ import annotations

import numpy as np

B1, B2, B3, B4 = 5.0, 1.0, 10.0, 1.0
DRONE_SIZE = 1.0
DANGER = 10.0 * DRONE_SIZE
TURN_MAX = CLIMB_MAX = 45.0


def _point_segment(c: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """DistP2S.m for points c (2,) and segments a -> b (..., 2)."""
    ab = a - b
    d_ab = np.linalg.norm(ab, axis=-1)
    d_ax = np.linalg.norm(a - c, axis=-1)
    d_bx = np.linalg.norm(b - c, axis=-1)
    inside = np.sum(ab * (c - b), axis=-1) * np.sum(-ab * (c - a), axis=-1) >= 0
    ba, xa = b - a, c - a
    det = np.abs(ba[..., 0] * xa[..., 1] - ba[..., 1] * xa[..., 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        line = det / d_ab
    dist = np.where(inside, line, np.minimum(d_ax, d_bx))
    return np.where(d_ab != 0, dist, d_ax)


def terms(model, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, ...]:
    """J1..J4 of paths with free nodes x, y, z (pop, n); z above the terrain."""
    x, y, z = (np.atleast_2d(np.asarray(v, float)) for v in (x, y, z))
    pop = x.shape[0]
    xs, ys, zs = model.start
    xf, yf, zf = model.end
    xa = np.column_stack([np.full(pop, xs), x, np.full(pop, xf)])
    ya = np.column_stack([np.full(pop, ys), y, np.full(pop, yf)])
    za = np.column_stack([np.full(pop, zs), z, np.full(pop, zf)])
    z_abs = za + model.ground(xa, ya)
    dx, dy, dz = np.diff(xa, axis=1), np.diff(ya, axis=1), np.diff(z_abs, axis=1)
    j1 = np.sqrt(dx * dx + dy * dy + dz * dz).sum(axis=1)

    a = np.stack([xa[:, :-1], ya[:, :-1]], axis=-1)
    b = np.stack([xa[:, 1:], ya[:, 1:]], axis=-1)
    j2 = np.zeros(pop)
    for tx, ty, _, radius in model.threats:
        d = _point_segment(np.array([tx, ty]), a, b)
        cost = np.where(d > radius + DRONE_SIZE + DANGER, 0.0,
                        np.where(d < radius + DRONE_SIZE, np.inf,
                                 radius + DRONE_SIZE + DANGER - d))
        j2 += cost.sum(axis=1)

    mid = (model.zmax + model.zmin) / 2
    j3 = np.where(z < 0, np.inf, np.abs(z - mid)).sum(axis=1)

    # J4: the projection before node i+1 is the last non-zero one at or before segment i, the
    # one after is the first non-zero one at or after segment i+1 (segment 0 / the last when
    # there is none, as the MATLAB loops leave them).
    segs = dx.shape[1]
    nonzero = (dx != 0) | (dy != 0)
    k = np.arange(segs)
    last = np.maximum.accumulate(np.where(nonzero, k, -1), axis=1)
    first = np.minimum.accumulate(np.where(nonzero, k, segs)[:, ::-1], axis=1)[:, ::-1]
    i = np.arange(segs - 1)
    s1 = np.where(last[:, i] >= 0, last[:, i], 0)
    s2 = np.where(first[:, i + 1] < segs, first[:, i + 1], segs - 1)
    rows = np.arange(pop)[:, None]
    u = np.stack([dx[rows, s1], dy[rows, s1]], axis=-1)
    v = np.stack([dx[rows, s2], dy[rows, s2]], axis=-1)
    climb1 = np.degrees(np.arctan2(dz[:, i], np.linalg.norm(u, axis=-1)))
    climb2 = np.degrees(np.arctan2(dz[:, i + 1], np.linalg.norm(v, axis=-1)))
    turn = np.degrees(np.arctan2(np.abs(u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]),
                                 np.sum(u * v, axis=-1)))
    change = np.abs(climb2 - climb1)
    j4 = (np.where(np.abs(turn) > TURN_MAX, np.abs(turn), 0.0)
          + np.where(change > CLIMB_MAX, change, 0.0)).sum(axis=1)
    return j1, j2, j3, j4


def my_cost(model, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """MyCost of each path (pop,): 5 J1 + J2 + 10 J3 + J4 (inf for a collision)."""
    j1, j2, j3, j4 = terms(model, x, y, z)
    return B1 * j1 + B2 * j2 + B3 * j3 + B4 * j4
