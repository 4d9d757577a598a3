"""Flyable corners: a vehicle turning at radius r flies a circular fillet at every node.

At a node with turn angle theta the fillet is tangent to both segments at distance
r tan(theta/2) from the node; its centre lies on the bisector at r / cos(theta/2). A track is
flyable at radius r when every segment is long enough for the cuts at both its ends and every
fillet still clears every threat by its margin (the straight parts are subsets of segments, so
the segment clearance covers them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..space import nodes as layout


@dataclass(frozen=True)
class Fillet:
    node: int
    """Index of the node (1..n-1)."""
    turn: float
    """Turn angle, radians."""
    cut: float
    """r tan(theta/2): distance from the node to each tangent point, km."""
    entry: np.ndarray
    exit: np.ndarray
    center: np.ndarray | None
    """Arc centre (None for a straight-through node)."""
    start_angle: float
    sweep: float
    """Signed sweep of the arc, radians (= +-theta)."""

    def points(self, step: float = math.radians(5)) -> np.ndarray:
        """Points along the arc from entry to exit (both included)."""
        if self.center is None or self.sweep == 0:
            return np.array([self.entry, self.exit])
        k = max(2, int(math.ceil(abs(self.sweep) / step)))
        a = self.start_angle + np.linspace(0, self.sweep, k + 1)
        r = float(np.linalg.norm(self.entry - self.center))
        return self.center + r * np.column_stack([np.cos(a), np.sin(a)])


def fillets(nodes: np.ndarray, radius: float) -> list[Fillet]:
    nodes = np.asarray(nodes, float)
    out = []
    for i in range(1, len(nodes) - 1):
        u = nodes[i] - nodes[i - 1]
        v = nodes[i + 1] - nodes[i]
        lu, lv = np.linalg.norm(u), np.linalg.norm(v)
        cross = u[0] * v[1] - u[1] * v[0]
        theta = math.atan2(abs(cross), float(u @ v))
        cut = radius * math.tan(theta / 2)
        entry = nodes[i] - u / lu * cut
        exit_ = nodes[i] + v / lv * cut
        if theta < 1e-12 or radius == 0:
            out.append(Fillet(i, theta, cut, entry, exit_, None, 0.0, 0.0))
            continue
        side = 1.0 if cross > 0 else -1.0  # left turn: centre to the left of u
        normal = side * np.array([-u[1], u[0]]) / lu
        center = entry + radius * normal
        start = math.atan2(*(entry - center)[::-1])
        out.append(Fillet(i, theta, cut, entry, exit_, center, start, side * theta))
    return out


def arc_distance(f: Fillet, point: np.ndarray) -> float:
    """Distance from a point to the fillet arc."""
    if f.center is None:
        return float(np.linalg.norm(point - f.entry))
    r = float(np.linalg.norm(f.entry - f.center))
    d = point - f.center
    ang = math.atan2(d[1], d[0])
    rel = (ang - f.start_angle) % (2 * math.pi) if f.sweep > 0 else (f.start_angle - ang) % (2 * math.pi)
    if rel <= abs(f.sweep):
        return abs(float(np.linalg.norm(d)) - r)
    return float(min(np.linalg.norm(point - f.entry), np.linalg.norm(point - f.exit)))


def flown_path(nodes: np.ndarray, radius: float, step: float = math.radians(5)) -> np.ndarray:
    """The filleted path as a polyline: S, arcs at each node, T."""
    nodes = np.asarray(nodes, float)
    if radius <= 0:
        return nodes.copy()
    pts = [nodes[0]]
    for f in fillets(nodes, radius):
        pts.extend(f.points(step))
    pts.append(nodes[-1])
    return np.array(pts)


def flown_path3d(nodes: np.ndarray, radius: float, step: float = math.radians(5)) -> np.ndarray:
    """flown_path of a 3-D track (x, y km, z m): the straight parts keep the planned heights
    (they lie on the planned segments) and each arc climbs linearly, by its angle, from the
    height at its entry to the height at its exit."""
    nodes = np.asarray(nodes, float)
    if radius <= 0:
        return nodes.copy()
    xy, z = layout.split(nodes)

    def height_on(i: int, point: np.ndarray) -> float:
        """The planned height at a point of segment i (nodes i -> i + 1)."""
        length = float(np.linalg.norm(xy[i + 1] - xy[i]))
        t = float(np.linalg.norm(point - xy[i])) / length if length > 0 else 0.0
        return float(z[i] + t * (z[i + 1] - z[i]))

    pts = [nodes[0]]
    for f in fillets(xy, radius):
        arc = f.points(step)
        z_in, z_out = height_on(f.node - 1, f.entry), height_on(f.node, f.exit)
        share = np.linspace(0.0, 1.0, len(arc))
        pts.extend(np.column_stack([arc, z_in + share * (z_out - z_in)]))
    pts.append(nodes[-1])
    return np.array(pts)
