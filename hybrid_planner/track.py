"""Encodings between decision vectors (what a metaheuristic moves) and tracks (nodes).

Both encodings keep every node inside the scenario's bounds for any vector inside
[lower, upper], so the searches only have to clip to a box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Scenario


@dataclass(frozen=True, eq=False)
class LateralEncoding:
    """Node i sits at S + (i/n)(T - S) + y_i * normal: n-1 lateral offsets (the default)."""

    start: np.ndarray
    goal: np.ndarray
    segments: int
    lower: np.ndarray
    upper: np.ndarray
    base: np.ndarray
    normal: np.ndarray

    @classmethod
    def from_scenario(cls, s: Scenario) -> LateralEncoding:
        start, goal = np.array(s.start, float), np.array(s.goal, float)
        n = s.planner.segments
        axis = goal - start
        normal = np.array([-axis[1], axis[0]]) / np.linalg.norm(axis)
        frac = np.arange(1, n)[:, None] / n
        base = start + frac * axis  # (n-1, 2)
        lo_box, hi_box = np.array(s.bounds[0], float), np.array(s.bounds[1], float)
        # Offsets y with lo_box <= base + y normal <= hi_box, per axis, intersected.
        with np.errstate(divide="ignore", invalid="ignore"):
            ya = (lo_box - base) / normal
            yb = (hi_box - base) / normal
        lo = np.where(normal != 0, np.minimum(ya, yb), -np.inf).max(axis=1)
        hi = np.where(normal != 0, np.maximum(ya, yb), np.inf).min(axis=1)
        # A node off the ellipse |P-S| + |P-T| <= L_max makes every track through it too long,
        # so offsets beyond the ellipse's half-height are cut without losing a feasible track.
        a = s.constraints.max_track_length / 2
        c = np.linalg.norm(axis) / 2
        b = np.sqrt(max(a * a - c * c, 0.0))
        along = (frac[:, 0] - 0.5) * 2 * c
        half = b * np.sqrt(np.maximum(1 - (along / a) ** 2, 0.0))
        lo, hi = np.maximum(lo, -half), np.minimum(hi, half)
        return cls(start, goal, n, lo, hi, base, normal)

    @property
    def dimension(self) -> int:
        return self.segments - 1

    def decode(self, x: np.ndarray) -> np.ndarray:
        """(pop, n-1) offsets -> (pop, n+1, 2) tracks."""
        x = np.atleast_2d(x)
        inner = self.base + x[..., None] * self.normal
        pop = x.shape[0]
        ends = np.broadcast_to(self.start, (pop, 1, 2)), np.broadcast_to(self.goal, (pop, 1, 2))
        return np.concatenate([ends[0], inner, ends[1]], axis=1)

    @property
    def frame(self) -> np.ndarray:
        """S, T, the normal and every base point in one flat array (the compiled kernel
        decodes offsets itself; layout in _fastcost.c, lateral_cost_violation)."""
        return np.concatenate([self.start, self.goal, self.normal, self.base.ravel()]).astype(float)

    def decode_xy(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(pop, n-1) offsets -> node x and y as two contiguous (pop, n+1) arrays."""
        x = np.atleast_2d(x)
        pop = x.shape[0]
        xs = np.empty((pop, self.segments + 1))
        ys = np.empty((pop, self.segments + 1))
        xs[:, 0], ys[:, 0] = self.start
        xs[:, -1], ys[:, -1] = self.goal
        np.multiply(x, self.normal[0], out=xs[:, 1:-1])
        xs[:, 1:-1] += self.base[:, 0]
        np.multiply(x, self.normal[1], out=ys[:, 1:-1])
        ys[:, 1:-1] += self.base[:, 1]
        return xs, ys

    def encode(self, nodes: np.ndarray) -> np.ndarray:
        """Tracks -> offsets (the projection onto the normals; exact for decoded tracks)."""
        return (np.asarray(nodes)[..., 1:-1, :] - self.base) @ self.normal


@dataclass(frozen=True, eq=False)
class FreeEncoding:
    """Every interior node is a free point of the bounds box: 2(n-1) coordinates."""

    start: np.ndarray
    goal: np.ndarray
    segments: int
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def from_scenario(cls, s: Scenario) -> FreeEncoding:
        n = s.planner.segments
        lo = np.tile(np.array(s.bounds[0], float), n - 1)
        hi = np.tile(np.array(s.bounds[1], float), n - 1)
        return cls(np.array(s.start, float), np.array(s.goal, float), n, lo, hi)

    @property
    def dimension(self) -> int:
        return 2 * (self.segments - 1)

    def decode(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(x)
        pop = x.shape[0]
        inner = x.reshape(pop, self.segments - 1, 2)
        return np.concatenate([np.broadcast_to(self.start, (pop, 1, 2)), inner,
                               np.broadcast_to(self.goal, (pop, 1, 2))], axis=1)

    def decode_xy(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nodes = self.decode(x)
        return np.ascontiguousarray(nodes[..., 0]), np.ascontiguousarray(nodes[..., 1])

    def encode(self, nodes: np.ndarray) -> np.ndarray:
        nodes = np.asarray(nodes)
        return nodes[..., 1:-1, :].reshape(*nodes.shape[:-2], -1)


Encoding = LateralEncoding | FreeEncoding

ENCODINGS = {"lateral": LateralEncoding, "free": FreeEncoding}


def make_encoding(s: Scenario, name: str | None = None) -> Encoding:
    return ENCODINGS[name or s.planner.encoding].from_scenario(s)


def straight_track(s: Scenario, segments: int | None = None) -> np.ndarray:
    """S to T in n equal segments (n+1, 2)."""
    n = segments or s.planner.segments
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return np.array(s.start) + t * (np.array(s.goal) - np.array(s.start))
