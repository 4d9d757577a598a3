"""The DEM's own surface, asked in the local frame (SPEC §6): the bilinear interpolation of
the source grid over its pixel centres, in the source's CRS, never a resampled copy.

A local point reaches the source's pixel space through a map that is smooth but not affine
(the local azimuthal-equidistant frame against the DEM's CRS). That map is projected exactly
(pyproj) on a lattice of local points ~100 m apart and is affine on each half of a lattice cell
(two triangles), so a straight local segment becomes a polyline in pixel space whose vertices
are exact to the map's interpolation error. On each piece of that polyline inside one pixel
cell the bilinear surface is a quadratic in the segment parameter: the band of a segment is
exact about the polyline, and the polyline is at most `map_error_px` pixels from the true
path. `error_m` bounds what that can change in height (the map error times the surface's
steepest pixel-to-pixel rise); every band widens by it, so the guarantee holds about the DEM.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from . import bilinear
from .surface import Surface, Terrain
from .window import max_rises

#: Segments whose pieces a surface keeps (least recently asked dropped): a few MB.
PIECES_KEPT = 4096
#: Local lattice step (km) on which the local -> pixel map is projected exactly.
LATTICE_KM = 0.1
#: Most lattice nodes a side: a larger window gets a coarser lattice (the measured map error
#: says what that costs, and it is added to every band).
LATTICE_MAX_SIDE = 600
#: The map error measured at every lattice edge's midpoint is multiplied by this: the
#: interpolation error of a smooth map on a triangle is at most 4/3 of its largest edge-midpoint
#: error when the map is quadratic there; 2 leaves room for the higher terms.
MAP_ERROR_SAFETY = 2.0
#: The map's error is measured at the edges of every this-many-th lattice cell each way (and
#: bounded at every edge from the lattice's second differences).
MAP_CHECK_STRIDE = 4


class DemSurface(Surface):
    """Heights (rows, cols) of the source window, pixel centres at integer (col, row); the
    lattice of exactly projected local points; a local grid copy (`grid`) for the searches."""

    def __init__(self, heights: np.ndarray, lattice: tuple[float, float, float, float],
                 pixels: np.ndarray, map_error_px: float, grid: Terrain, source: str = "",
                 pixel_km: float = 0.0, describe: str = "", vertical: str = "",
                 rises: tuple[float, float] | None = None) -> None:
        h = np.ascontiguousarray(heights, dtype=float)
        h.setflags(write=False)
        self.heights = h
        self.lx0, self.ly0, self.hx, self.hy = lattice
        p = np.ascontiguousarray(pixels, dtype=float)
        p.setflags(write=False)
        self.pixels = p
        self.map_error_px = float(map_error_px)
        self.grid = grid
        self.source = source
        self.cell_km = float(pixel_km) if pixel_km else grid.cell_km
        self.describe = describe
        self.vertical = vertical
        """The vertical datum the file names (a compound CRS's), or ""."""
        self.rises = rises if rises is not None else max_rises(h)
        """The steepest rises (m) between neighbouring pixel centres along columns and rows."""
        self.error_m = self.map_error_px * sum(self.rises)
        self.filled_voids: tuple[tuple[int, float, float], ...] = ()
        """Voids filled by interpolation ([terrain] fill_voids): (pixels, x km, y km) of each
        void's first pixel."""

    @property
    def extent(self) -> tuple[float, float, float, float]:
        ny, nx = self.pixels.shape[:2]
        return self.lx0, self.ly0, self.lx0 + (nx - 1) * self.hx, self.ly0 + (ny - 1) * self.hy

    # -- the local -> pixel map -------------------------------------------------------------
    def _triangle(self, xy: np.ndarray):
        """For local points (..., 2): the fractions (fu, fv) inside their lattice cell, whether
        they lie in its lower triangle (i, j), (i, j+1), (i+1, j+1), and that triangle's
        corners a, b, c in pixel space (b the one off the diagonal)."""
        P = self.pixels
        ny, nx = P.shape[:2]
        u = (xy[..., 0] - self.lx0) / self.hx
        v = (xy[..., 1] - self.ly0) / self.hy
        j = np.minimum(np.maximum(np.floor(u).astype(np.int64), 0), nx - 2)
        i = np.minimum(np.maximum(np.floor(v).astype(np.int64), 0), ny - 2)
        fu, fv = (u - j)[..., None], (v - i)[..., None]
        lower = fu >= fv
        b = np.where(lower, P[i, j + 1], P[i + 1, j])
        return fu, fv, lower, P[i, j], b, P[i + 1, j + 1]

    def to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Fractional (col, row) of local points (..., 2) km: affine on each lattice triangle."""
        fu, fv, lower, a, b, c = self._triangle(np.asarray(xy, float))
        return np.where(lower, a + fu * (b - a) + fv * (c - b), a + fv * (b - a) + fu * (c - b))

    def to_local(self, cr: np.ndarray) -> np.ndarray:
        """Local km (n, 2) of fractional (col, row) pixels (n, 2): the lattice map inverted by
        Newton's method from the nearest lattice node (the map is affine on each triangle, so
        a few steps land exactly on it)."""
        cr = np.asarray(cr, float).reshape(-1, 2)
        P = self.pixels.reshape(-1, 2)
        nx = self.pixels.shape[1]
        out = np.empty_like(cr)
        for k, target in enumerate(cr):
            i, j = divmod(int(np.argmin(((P - target) ** 2).sum(axis=1))), nx)
            xy = np.array([self.lx0 + j * self.hx, self.ly0 + i * self.hy])
            for _ in range(8):
                du, dv = self._jacobian(xy)
                step = np.linalg.solve(np.column_stack([du, dv]), target - self.to_pixels(xy))
                xy = xy + step
                if np.abs(step).max() < 1e-12:
                    break
            out[k] = xy
        return out

    def _jacobian(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d(col, row)/dx and d(col, row)/dy (pixels per km) of the map at local points."""
        _, _, lower, a, b, c = self._triangle(xy)
        du = np.where(lower, b - a, c - b) / self.hx
        dv = np.where(lower, c - b, b - a) / self.hy
        return du, dv

    # -- the source surface -----------------------------------------------------------------
    def _cell(self, cr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, c, _, _ = bilinear.cell(cr[..., 0], cr[..., 1], self.heights.shape)
        return r, c

    def _bilinear(self, cr: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
        return bilinear.blend(bilinear.corners(self.heights, r, c), cr[..., 0] - c, cr[..., 1] - r)

    def height(self, xy: np.ndarray) -> np.ndarray:
        """The DEM's height (m, as stored: scale and offset applied) at local points (..., 2)."""
        cr = self.to_pixels(np.asarray(xy, float)[..., :2])
        return bilinear.heights_at(self.heights, cr, (0.0, 0.0, 1.0, 1.0))  # pixel space

    def gradient(self, xy: np.ndarray) -> np.ndarray:
        """dH/dx, dH/dy (m per km) at local points (..., 2)."""
        xy = np.asarray(xy, float)[..., :2]
        cr = self.to_pixels(xy)
        r, c = self._cell(cr)
        dcol, drow = bilinear.slopes(bilinear.corners(self.heights, r, c), cr[..., 0] - c,
                                    cr[..., 1] - r)
        du, dv = self._jacobian(xy)
        return np.stack([dcol * du[..., 0] + drow * du[..., 1],
                         dcol * dv[..., 0] + drow * dv[..., 1]], axis=-1)

    def pieces(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The segment p -> q (km) cut where its pixel-space polyline crosses a lattice
        triangle's edge or a pixel line: breakpoints t (k+1,) and the surface's quadratic on
        each piece, as heights at its start, middle and end (k, 3). Kept for the last
        PIECES_KEPT segments asked (read-only): the profile, the audit and the proofs ask the
        same segments again, and a structural move changes only a few of a track's."""
        p, q = np.asarray(p, float)[:2], np.asarray(q, float)[:2]
        key = p.tobytes() + q.tobytes()
        kept = self.__dict__.setdefault("_pieces_kept", OrderedDict())
        hit = kept.get(key)
        if hit is not None:
            kept.move_to_end(key)
            return hit
        t, h = self._pieces(p, q)
        t.setflags(write=False)
        h.setflags(write=False)
        kept[key] = (t, h)
        if len(kept) > PIECES_KEPT:
            kept.popitem(last=False)
        return t, h

    def _pieces(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        u0, v0 = (p[0] - self.lx0) / self.hx, (p[1] - self.ly0) / self.hy
        u1, v1 = (q[0] - self.lx0) / self.hx, (q[1] - self.ly0) / self.hy
        # Lattice lines u = k, v = k and the triangles' diagonals u - v = k.
        knots = [np.array([0.0, 1.0])]
        for a, b in ((u0, u1), (v0, v1), (u0 - v0, u1 - v1)):
            knots.append(_crossings(a, b))
        tl = np.unique(np.clip(np.concatenate(knots), 0.0, 1.0))
        P = self.to_pixels(p + tl[:, None] * (q - p))
        cuts = [tl]
        for k in (0, 1):
            cuts.append(_polyline_crossings(tl, P[:, k]))
        t = np.unique(np.clip(np.concatenate(cuts), 0.0, 1.0))
        mid = (t[:-1] + t[1:]) / 2
        three = np.stack([t[:-1], mid, t[1:]], axis=1)
        # Between the lattice knots the map is affine along the segment: pixel positions are
        # the knots' interpolated in t.
        cr = np.stack([np.interp(three, tl, P[:, 0]), np.interp(three, tl, P[:, 1])], axis=-1)
        r, c = self._cell(cr[:, 1])
        return t, self._bilinear(cr, r[:, None], c[:, None])


def _crossings(a: float, b: float) -> np.ndarray:
    """Parameters t in [0, 1] where a + t (b - a) is an integer."""
    if a == b:
        return np.empty(0)
    lines = np.arange(np.ceil(min(a, b)), np.floor(max(a, b)) + 1)
    return (lines - a) / (b - a)


def _polyline_crossings(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Parameters where the piecewise-linear f (knots t) takes an integer value."""
    f0, f1 = f[:-1], f[1:]
    lo, hi = np.ceil(np.minimum(f0, f1)), np.floor(np.maximum(f0, f1))
    count = np.maximum(hi - lo + 1, 0).astype(np.int64)
    count[f0 == f1] = 0
    if not count.any():
        return np.empty(0)
    edge = np.repeat(np.arange(len(f0)), count)
    first = np.repeat(np.cumsum(count) - count, count)
    level = lo[edge] + (np.arange(count.sum()) - first)
    frac = (level - f0[edge]) / (f1[edge] - f0[edge])
    return t[edge] + frac * (t[edge + 1] - t[edge])
