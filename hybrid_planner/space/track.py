"""Encodings between decision vectors (what a metaheuristic moves) and tracks (nodes).

Both encodings keep every node inside the scenario's bounds for any vector inside
[lower, upper], so the searches only have to clip to a box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..earth.terrain import end_heights, terrain_of
from ..model.scenario import Scenario
from . import kernel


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


@dataclass(frozen=True, eq=False)
class AltitudeEncoding:
    """A horizontal encoding plus one altitude gene a in [0, 1] per interior node, node by
    node ([horizontal genes of node 1, a_1, ...]): z = H(node) + min_agl + a (max_agl - min_agl),
    within the band over the terrain under the node (SPEC §6). S and T sit at their heights."""

    flat: LateralEncoding | FreeEncoding
    terrain: object
    """terrain.Terrain: heights under the nodes."""
    floor: float
    """min_agl, m."""
    band: float
    """max_agl - min_agl, m."""
    ends: tuple[float, float]
    """z of S and T, m AMSL."""
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def from_scenario(cls, s: Scenario, flat: LateralEncoding | FreeEncoding) -> AltitudeEncoding:
        terrain = terrain_of(s)
        ends = end_heights(s, terrain)
        terrain = terrain.grid  # the searches fly over the DEM's local grid copy (SPEC §6)
        per = flat.dimension // (flat.segments - 1)
        lo = np.column_stack([flat.lower.reshape(-1, per), np.zeros(flat.segments - 1)]).ravel()
        hi = np.column_stack([flat.upper.reshape(-1, per), np.ones(flat.segments - 1)]).ravel()
        alt = s.altitude
        return cls(flat, terrain, alt.min_agl, alt.max_agl - alt.min_agl,
                   ends, lo, hi)

    @property
    def segments(self) -> int:
        return self.flat.segments

    @property
    def start(self) -> np.ndarray:
        return self.flat.start

    @property
    def goal(self) -> np.ndarray:
        return self.flat.goal

    @property
    def dimension(self) -> int:
        return self.flat.dimension + self.segments - 1

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.atleast_2d(x)
        per = self.flat.dimension // (self.segments - 1) + 1
        genes = x.reshape(x.shape[0], self.segments - 1, per)
        return genes[..., :-1].reshape(x.shape[0], -1), genes[..., -1]

    def decode_xy(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.flat.decode_xy(self._split(x)[0])

    def _height(self, xy: np.ndarray) -> np.ndarray:
        # Asked once per fitness call: in C where compiled (the same values, kernel.py).
        if kernel.compiled is not None:
            return kernel.heights(self.terrain, xy)
        return self.terrain.height(xy)

    def decode(self, x: np.ndarray) -> np.ndarray:
        """(pop, dim) -> (pop, n+1, 3) tracks: x, y km; z m AMSL."""
        flat_x, a = self._split(x)
        xy = self.flat.decode(flat_x)
        z = np.empty(xy.shape[:2])
        z[:, 1:-1] = self._height(xy[:, 1:-1]) + self.floor + a * self.band
        z[:, 0], z[:, -1] = self.ends
        return np.concatenate([xy, z[..., None]], axis=-1)

    def encode(self, nodes: np.ndarray) -> np.ndarray:
        """Tracks (..., n+1, 2 or 3) -> genes; a 2-D track flies mid-band."""
        nodes = np.asarray(nodes, float)
        flat = self.flat.encode(nodes[..., :2])
        inner = nodes[..., 1:-1, :]
        if nodes.shape[-1] == 3:
            a = np.clip((inner[..., 2] - self.terrain.height(inner[..., :2]) - self.floor)
                        / self.band, 0.0, 1.0)
        else:
            a = np.full(inner.shape[:-1], 0.5)
        per = self.flat.dimension // (self.segments - 1)
        lead = flat.shape[:-1]
        out = np.concatenate([flat.reshape(*lead, self.segments - 1, per), a[..., None]], axis=-1)
        return out.reshape(*lead, -1)


Encoding = LateralEncoding | FreeEncoding | AltitudeEncoding

ENCODINGS = {"lateral": LateralEncoding, "free": FreeEncoding}


def make_encoding(s: Scenario, name: str | None = None) -> Encoding:
    flat = ENCODINGS[name or s.planner.encoding].from_scenario(s)
    return AltitudeEncoding.from_scenario(s, flat) if s.three_d else flat


def straight_track(s: Scenario, segments: int | None = None) -> np.ndarray:
    """S to T in n equal segments (n+1, 2)."""
    n = segments or s.planner.segments
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return np.array(s.start) + t * (np.array(s.goal) - np.array(s.start))


def resample(path: np.ndarray, segments: int, shares=None) -> np.ndarray:
    """n+1 points along a polyline (its first two columns), its ends kept: at equal arc
    length, or with segment i taking `shares[i]` of the length relative to the others."""
    path = np.asarray(path, float)
    step = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(step)])
    if shares is None:
        t = np.linspace(0.0, s[-1], segments + 1)
    else:
        w = np.asarray(shares, float)
        t = np.concatenate([[0.0], np.cumsum(w)]) / w.sum() * s[-1]
    out = np.column_stack([np.interp(t, s, path[:, 0]), np.interp(t, s, path[:, 1])])
    out[0], out[-1] = path[0, :2], path[-1, :2]
    return out
