"""Certified lower bound (SPEC §2): the shortest S -> T path around the inflated discs.

Any track that clears every threat by its margin has length >= L*, the length of the shortest
path around the discs inflated by the margin, and then by Cauchy-Schwarz
J = w1 sum l_i^2 >= w1 (sum l_i)^2 / n >= w1 L*^2 / n. L* comes from the tangent visibility
graph: tangent segments between S, T and the circles, arcs along the circles, Dijkstra.
Bounds and turn limits are dropped, which keeps the bound valid (a relaxation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import segment_point_distance


@dataclass(frozen=True)
class LowerBound:
    length: float
    """L*, km."""
    cost: float
    """w1 max(L*, L_min)^2 / n: no clearance-safe track costs less."""
    path: np.ndarray
    """The shortest path as a polyline (arcs sampled), for figures."""


def _tangent_angles_point(p: np.ndarray, c: np.ndarray, r: float) -> list[float]:
    d = math.dist(p, c)
    if d <= r:
        return []
    base = math.atan2(p[1] - c[1], p[0] - c[0])
    off = math.acos(r / d)
    return [base + off, base - off]


def _bitangents(ci: np.ndarray, ri: float, cj: np.ndarray, rj: float) -> list[tuple[float, float]]:
    """Angles (on circle i, on circle j) of the tangent points of the four common tangents."""
    d = math.dist(ci, cj)
    phi = math.atan2(cj[1] - ci[1], cj[0] - ci[0])
    out = []
    if d > abs(ri - rj):
        t = math.acos((ri - rj) / d)
        out += [(phi + t, phi + t), (phi - t, phi - t)]
    if d > ri + rj:
        t = math.acos((ri + rj) / d)
        out += [(phi + t, phi + t + math.pi), (phi - t, phi - t + math.pi)]
    return out


def shortest_path(start, goal, centers: np.ndarray, radii: np.ndarray,
                  arc_step: float = 0.05) -> tuple[float, np.ndarray]:
    """Length and polyline of the shortest path from start to goal avoiding open discs."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    start, goal = np.asarray(start, float), np.asarray(goal, float)
    centers = np.asarray(centers, float).reshape(-1, 2)
    radii = np.asarray(radii, float)
    m = len(radii)
    points = [start, goal]
    on_circle: list[list[tuple[float, int]]] = [[] for _ in range(m)]
    cand: list[tuple[int, int]] = []

    def add(p: np.ndarray, circle: int | None, angle: float) -> int:
        points.append(p)
        k = len(points) - 1
        if circle is not None:
            on_circle[circle].append((angle % (2 * math.pi), k))
        return k

    def on(i: int, angle: float) -> np.ndarray:
        return centers[i] + radii[i] * np.array([math.cos(angle), math.sin(angle)])

    cand.append((0, 1))
    for i in range(m):
        for which in (0, 1):
            for ang in _tangent_angles_point(points[which], centers[i], radii[i]):
                cand.append((which, add(on(i, ang), i, ang)))
        for j in range(i + 1, m):
            for ai, aj in _bitangents(centers[i], radii[i], centers[j], radii[j]):
                cand.append((add(on(i, ai), i, ai), add(on(j, aj), j, aj)))
    pts = np.array(points)
    cand_arr = np.array(cand)
    p0 = pts[cand_arr[:, 0]]
    d = pts[cand_arr[:, 1]] - p0
    scale = max(1.0, float(np.abs(pts).max()))
    ok = np.ones(len(cand_arr), bool)
    if m:
        dist = segment_point_distance(p0, d, centers)  # (E, m)
        ok = (dist >= radii - 1e-9 * scale).all(axis=1)
    rows, cols, weights = [], [], []
    for (a, b), good, dd in zip(cand_arr, ok, d):
        if good:
            w = float(np.hypot(*dd))
            rows += [a, b]
            cols += [b, a]
            weights += [w, w]
    arcs: dict[tuple[int, int], tuple[int, float, float]] = {}
    for i in range(m):
        nodes = sorted(on_circle[i])
        if len(nodes) < 2:
            continue
        blocked = _blocked_intervals(i, centers, radii)
        for (a0, k0), (a1, k1) in zip(nodes, nodes[1:] + [(nodes[0][0] + 2 * math.pi, nodes[0][1])]):
            if a1 - a0 <= 0 or _arc_blocked(a0, a1, blocked):
                continue
            w = radii[i] * (a1 - a0)
            rows += [k0, k1]
            cols += [k1, k0]
            weights += [w, w]
            arcs[(k0, k1)] = arcs[(k1, k0)] = (i, a0, a1)
    # Zero-length edges are dropped by sparse matrices: nudge them so they stay edges.
    weights = [max(w, 1e-12) for w in weights]
    n_pts = len(points)
    graph = coo_matrix((weights, (rows, cols)), shape=(n_pts, n_pts)).tocsr()
    dist_all, pred = dijkstra(graph, indices=0, return_predecessors=True, min_only=False)
    length = float(dist_all[1])
    if not math.isfinite(length):
        return math.inf, np.array([start, goal])
    order = [1]
    while order[-1] != 0:
        order.append(int(pred[order[-1]]))
    order.reverse()
    poly = [pts[order[0]]]
    for a, b in zip(order, order[1:]):
        if (a, b) in arcs:
            i, a0, a1 = arcs[(a, b)]
            steps = max(2, int(math.ceil((a1 - a0) / arc_step)))
            angles = np.linspace(a0, a1, steps + 1)
            if math.isclose(points[a][0], on(i, a1)[0]) and math.isclose(points[a][1], on(i, a1)[1]):
                angles = angles[::-1]
            poly += [on(i, t) for t in angles[1:]]
        else:
            poly.append(pts[b])
    return length, np.array(poly)


def _blocked_intervals(i: int, centers: np.ndarray, radii: np.ndarray) -> list[tuple[float, float]]:
    """Angular intervals of circle i that lie inside another disc."""
    out = []
    for k in range(len(radii)):
        if k == i:
            continue
        d = math.dist(centers[i], centers[k])
        if d >= radii[i] + radii[k]:
            continue
        if d + radii[i] <= radii[k]:
            return [(0.0, 4 * math.pi)]
        if d + radii[k] <= radii[i]:
            continue  # disc k lies inside circle i and touches no point of it
        psi = math.atan2(centers[k][1] - centers[i][1], centers[k][0] - centers[i][0])
        cos_b = (radii[i] ** 2 + d * d - radii[k] ** 2) / (2 * radii[i] * d)
        beta = math.acos(max(-1.0, min(1.0, cos_b)))
        lo = (psi - beta) % (2 * math.pi)
        out += [(lo, lo + 2 * beta), (lo - 2 * math.pi, lo - 2 * math.pi + 2 * beta),
                (lo + 2 * math.pi, lo + 2 * math.pi + 2 * beta)]
    return out


def _arc_blocked(a0: float, a1: float, blocked: list[tuple[float, float]]) -> bool:
    return any(lo < a1 and hi > a0 for lo, hi in blocked)


def lower_bound(scenario, inflate: float = -1e-6) -> LowerBound:
    """The certified bound for a scenario (discs inflated by the margin, less a hair so that a
    track that passes the audit within its 1e-6 tolerance is still covered)."""
    c = scenario.constraints
    centers = np.array([t.center for t in scenario.threats], float).reshape(-1, 2)
    radii = np.array([t.radius + c.clearance_margin + inflate for t in scenario.threats])
    length, path = shortest_path(scenario.start, scenario.goal, centers, radii)
    effective = max(length, c.min_track_length)
    cost = scenario.cost.w_length * effective ** 2 / scenario.planner.segments
    return LowerBound(length=length, cost=cost, path=path)
