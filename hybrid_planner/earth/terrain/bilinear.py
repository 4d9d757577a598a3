"""The bilinear interpolation of a regular grid, once (SPEC §6): the DEM's own surface in
pixel space (`source`), the local grid of the searches (`surface`) and the masking-ceiling
raster (`los.CeilingRaster`) all blend their four corners here, so that the three agree to
the last bit where their grids coincide. The C kernel (`_fastcost.c`) has its own copy, for
speed; its tests hold it to this one.

Coordinates are fractional grid positions: `u` along the columns, `v` along the rows, node
(row i, column j) at (u, v) = (j, i)."""

from __future__ import annotations

import numpy as np

Corners = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def cell(u: np.ndarray, v: np.ndarray, shape: tuple[int, int]
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The cell (row i, column j of its lower corner) holding each position, clipped to the
    grid's cells, and the fractions inside it (past 0 or 1 outside the grid: the edge cell's
    surface carried on)."""
    rows, cols = shape
    # minimum/maximum rather than np.clip, whose Python wrapper costs more than the work on
    # the searches' small arrays.
    j = np.minimum(np.maximum(np.floor(u).astype(np.int64), 0), cols - 2)
    i = np.minimum(np.maximum(np.floor(v).astype(np.int64), 0), rows - 2)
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
