"""The terrain as the stages and the audit ask it: heights, gradients, exact segment bands.

The surface is the bilinear interpolation of a regular grid in the local frame (x east,
y north, km; heights m AMSL), what ArduPilot flies. Inside one grid cell the terrain under a
straight segment is a quadratic in the segment parameter, so the lowest and highest height
above the terrain of a whole segment are exact: found cell by cell, never sampled (SPEC §6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import bilinear


@dataclass(frozen=True)
class Band:
    """Height above the terrain of one straight segment, over all its points (m)."""

    lowest: float
    lowest_at: float
    """Segment parameter t in [0, 1] of the lowest point."""
    highest: float
    highest_at: float


class Surface:
    """What every terrain surface answers from its `height` and `pieces`: exact segment bands
    (widened by `error_m`, the bound on how far the surface asked can be from the one meant)
    and profiles for figures. `grid` is a regular local grid of it for the searches."""

    error_m: float = 0.0
    extent: tuple[float, float, float, float]

    def covers(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, float).reshape(-1, 2)
        x0, y0, x1, y1 = self.extent
        return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)

    def band(self, p: np.ndarray, q: np.ndarray) -> Band:
        """Lowest and highest height above the terrain of every point of the 3-D segment
        p -> q (x, y km; z m AMSL): exact, from the quadratic on each cell the segment crosses,
        less and plus `error_m`."""
        t, h3 = self.pieces(p, q)
        z0, z1 = float(p[2]), float(q[2])
        ts = np.stack([t[:-1], (t[:-1] + t[1:]) / 2, t[1:]], axis=1)
        agl = z0 + ts * (z1 - z0) - h3  # the clearance is a quadratic on each piece too
        a, b, c = agl[:, 0], agl[:, 1], agl[:, 2]
        # q(s) = a + s(-3a + 4b - c) + s^2 (2a - 4b + 2c) for s in [0, 1] along the piece.
        lin, quad = -3 * a + 4 * b - c, 2 * a - 4 * b + 2 * c
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(quad != 0, -lin / (2 * quad), -1.0)
        inside = (s > 0) & (s < 1)
        s = np.where(inside, s, 0.0)
        vertex = np.where(inside, a + s * lin + s * s * quad, a)
        cand = np.concatenate([a, c, vertex])
        where = np.concatenate([ts[:, 0], ts[:, 2], ts[:, 0] + s * (ts[:, 2] - ts[:, 0])])
        lo, hi = int(np.argmin(cand)), int(np.argmax(cand))
        e = self.error_m
        return Band(float(cand[lo]) - e, float(where[lo]), float(cand[hi]) + e, float(where[hi]))

    def bands(self, nodes: np.ndarray) -> list[Band]:
        nodes = np.asarray(nodes, float)
        return [self.band(nodes[i], nodes[i + 1]) for i in range(len(nodes) - 1)]

    def profile(self, nodes: np.ndarray, step_km: float | None = None) -> tuple[np.ndarray, ...]:
        """Distance along the track (km), terrain and track heights (m) at least every
        `step_km` (default: a tenth of a cell; then at every grid-line crossing too): for
        figures."""
        nodes = np.asarray(nodes, float)
        step = step_km or self.cell_km / 10
        dist, ground, track = [], [], []
        offset = 0.0
        for p, q in zip(nodes[:-1], nodes[1:]):
            length = float(np.hypot(*(q[:2] - p[:2])))
            fine = np.linspace(0, 1, max(int(length / step), 1) + 1)
            # Grid-line crossings too, unless they are far denser than the figure needs.
            t = np.unique(np.concatenate([self.pieces(p, q)[0], fine])) \
                if step <= self.cell_km else fine
            xy = p[:2] + t[:, None] * (q[:2] - p[:2])
            dist.append(offset + t * length)
            ground.append(self.height(xy))
            track.append(p[2] + t * (q[2] - p[2]))
            offset += length
        return np.concatenate(dist), np.concatenate(ground), np.concatenate(track)


@dataclass(frozen=True, eq=False)
class Terrain(Surface):
    """Heights (ny, nx) m AMSL at x0 + j dx, y0 + i dy (km): row i north of row i - 1. A local
    grid: the surface itself for synthetic terrain, the searches' copy of a DEM's."""

    x0: float
    y0: float
    dx: float
    dy: float
    heights: np.ndarray
    source: str = ""

    def __post_init__(self) -> None:
        h = np.ascontiguousarray(self.heights, dtype=float)
        h.setflags(write=False)
        object.__setattr__(self, "heights", h)

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights.shape

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """xmin, ymin, xmax, ymax (km) the grid covers."""
        ny, nx = self.heights.shape
        return self.x0, self.y0, self.x0 + (nx - 1) * self.dx, self.y0 + (ny - 1) * self.dy

    @property
    def grid(self) -> Terrain:
        return self

    @property
    def cell_km(self) -> float:
        return min(self.dx, self.dy)

    def _cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Cell indices (clipped to the grid) and the fractions inside it."""
        return bilinear.cell((xy[..., 0] - self.x0) / self.dx, (xy[..., 1] - self.y0) / self.dy,
                            self.heights.shape)

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Terrain height (m AMSL) at local points (..., 2) km."""
        return bilinear.heights_at(self.heights, np.asarray(xy, float)[..., :2],
                                   (self.x0, self.y0, self.dx, self.dy))

    def gradient(self, xy: np.ndarray) -> np.ndarray:
        """dH/dx, dH/dy (m per km) at local points (..., 2): the surface's own derivative
        inside the cell (one-sided on a cell edge)."""
        i, j, fu, fv = self._cell(np.asarray(xy, float))
        du, dv = bilinear.slopes(bilinear.corners(self.heights, i, j), fu, fv)
        return np.stack([du / self.dx, dv / self.dy], axis=-1)

    def pieces(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The segment p -> q (km) cut where it crosses a grid line: breakpoints t (k+1,) and
        the terrain's quadratic on each piece, as heights at its start, middle and end (k, 3)."""
        p, q = np.asarray(p, float)[:2], np.asarray(q, float)[:2]
        u0, v0 = (p[0] - self.x0) / self.dx, (p[1] - self.y0) / self.dy
        u1, v1 = (q[0] - self.x0) / self.dx, (q[1] - self.y0) / self.dy
        ts = [np.array([0.0, 1.0])]
        for a, b in ((u0, u1), (v0, v1)):
            if a != b:
                lines = np.arange(np.ceil(min(a, b)), np.floor(max(a, b)) + 1)
                ts.append((lines - a) / (b - a))
        t = np.unique(np.clip(np.concatenate(ts), 0.0, 1.0))
        mid = (t[:-1] + t[1:]) / 2
        # Each piece lies in one cell: evaluate that cell's polynomial at its three points (a
        # point on a grid line belongs to both cells, where both polynomials agree).
        cell_xy = p + mid[:, None] * (q - p)
        i, j, _, _ = self._cell(cell_xy)
        three = np.stack([t[:-1], mid, t[1:]], axis=1)
        xy = p + three[..., None] * (q - p)
        u = (xy[..., 0] - self.x0) / self.dx - j[:, None]
        v = (xy[..., 1] - self.y0) / self.dy - i[:, None]
        heights = bilinear.blend(bilinear.corners(self.heights, i[:, None], j[:, None]), u, v)
        return t, heights
