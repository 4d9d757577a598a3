"""The bilinear interpolation of a regular grid, once (SPEC §6): the DEM's own surface in
pixel space (`source`), the local grid of the searches (`surface`) and the masking-ceiling
raster (`los.CeilingRaster`) all blend their four corners here, so that the three agree to
the last bit where their grids coincide. The C kernel (`_fastcost.c`) has its own copy, for
speed, which `heights_at` uses where it is built; tests/test_bilinear.py holds the two to the
same bits.

Coordinates are fractional grid positions: `u` along the columns, `v` along the rows, node
(row i, column j) at (u, v) = (j, i)."""

from __future__ import annotations

import numpy as np

from ...native import kernel as _native

Corners = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def cell(u: np.ndarray, v: np.ndarray, shape: tuple[int, int]
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The cell (row i, column j of its lower corner) holding each position, clipped to the
    grid's cells, and the fractions inside it (past 0 or 1 outside the grid: the edge cell's
    surface carried on)."""
    rows, cols = shape
    # Clamped before the integer cast, which past 2^63 is undefined (it gave cell 0 for a
    # position far past the last); fmax/fmin send NaN to cell 0, as the C kernel does.
    # Not np.clip, whose Python wrapper costs more than the work on the searches' small arrays.
    j = np.floor(np.fmin(np.fmax(u, 0.0), cols - 2)).astype(np.int64)
    i = np.floor(np.fmin(np.fmax(v, 0.0), rows - 2)).astype(np.int64)
    return i, j, u - j, v - i


def corners(values: np.ndarray, i: np.ndarray, j: np.ndarray) -> Corners:
    """The heights at each cell's corners: (i, j), (i, j + 1), (i + 1, j), (i + 1, j + 1).
    Gathered by flat index: `take` costs about half of 2-D fancy indexing (the searches ask
    this for every particle's samples) and gives the same values."""
    cols = values.shape[1]
    k = i * cols + j
    flat = values.ravel()
    return flat.take(k), flat.take(k + 1), flat.take(k + cols), flat.take(k + cols + 1)


def blend(c: Corners, fu: np.ndarray, fv: np.ndarray) -> np.ndarray:
    """The bilinear surface at fractions (fu, fv) of the cells with corners `c`."""
    h00, h01, h10, h11 = c
    return h00 * (1 - fu) * (1 - fv) + h01 * fu * (1 - fv) + h10 * (1 - fu) * fv + h11 * fu * fv


def slopes(c: Corners, fu: np.ndarray, fv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The surface's derivatives along u and v (height per grid step) inside the cells."""
    h00, h01, h10, h11 = c
    return (h01 - h00) * (1 - fv) + (h11 - h10) * fv, (h10 - h00) * (1 - fu) + (h11 - h01) * fu


def at(values: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The bilinear surface of `values` at grid positions (u, v)."""
    i, j, fu, fv = cell(u, v, values.shape)
    return blend(corners(values, i, j), fu, fv)


def heights_at(values: np.ndarray, pts: np.ndarray, grid: tuple[float, float, float, float]
               ) -> np.ndarray:
    """The bilinear surface of `values` at points (..., 2) of a frame where node (i, j) lies at
    (x0 + j dx, y0 + i dy), grid = (x0, y0, dx, dy): `at((x - x0) / dx, (y - y0) / dy)`, in C
    where the kernel is built (the same operations in the same order: the same bits, about
    6x faster on the masking sweep's 1.6 million points)."""
    pts = np.asarray(pts, float)
    if _native is not None and values.ndim == 2 and min(values.shape) >= 2 \
            and values.dtype == np.float64 and values.flags.c_contiguous:
        pts = np.ascontiguousarray(pts)
        out = np.empty(pts.shape[:-1])
        ny, nx = values.shape
        _native.terrain_heights(out.size, pts, values, nx, ny, np.asarray(grid, float), out)
        return out
    x0, y0, dx, dy = grid
    return at(values, (pts[..., 0] - x0) / dx, (pts[..., 1] - y0) / dy)
