"""The source window under the bounds, read at native resolution (terrain/dem.py).

A window of up to IN_MEMORY_PX pixels is held in memory. A larger one is read strip by strip
into a float64 array mapped from an unlinked file on disk: the exact surface asks a few pixels
per segment piece, so the pages it touches stay resident and the rest stay on disk, and
resident memory does not grow with the window. Nothing is ever thinned. Every whole-window
measure (voids, the height range, the steepest pixel-to-pixel rises) is taken strip by strip,
so no full-size temporary is made either.
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from typing import Callable

import numpy as np

#: Pixels a window may hold in memory (a float64 window of 320 MB); a larger one is read
#: into a file on disk.
IN_MEMORY_PX = 40_000_000
#: Pixels read, and measured, at a time.
STRIP_PX = 4_000_000


@dataclass(frozen=True)
class Window:
    heights: np.ndarray
    """(rows, cols) metres, NaN for voids; an np.memmap when read to disk."""
    on_disk: bool


def read(reader: Callable[[slice, slice], np.ndarray], rows: slice, cols: slice) -> Window:
    """The window rows x cols of `reader` (heights in metres, NaN for voids): in memory, or
    strip by strip into a file on disk when it holds more than IN_MEMORY_PX pixels. Raises
    OSError where the disk has no room for it (before anything is written)."""
    n_rows, n_cols = rows.stop - rows.start, cols.stop - cols.start
    if n_rows * n_cols <= IN_MEMORY_PX:
        return Window(np.asarray(reader(rows, cols), float), False)
    size = n_rows * n_cols * 8
    where = tempfile.gettempdir()
    free = shutil.disk_usage(where).free
    if size > free:
        raise OSError(f"the window needs {size / 1e9:.1f} GB on disk in {where}, which has "
                      f"{free / 1e9:.1f} GB free")
    with tempfile.TemporaryFile(dir=where) as f:
        # Reserved up front: a page written to a full disk through a mapping is a SIGBUS.
        if hasattr(os, "posix_fallocate"):
            os.posix_fallocate(f.fileno(), 0, size)
        heights = np.memmap(f, dtype=np.float64, mode="w+", shape=(n_rows, n_cols))
    for r in _strips(n_rows, n_cols):
        heights[r] = reader(slice(rows.start + r.start, rows.start + r.stop), cols)
    return Window(heights, True)


def _strips(n_rows: int, n_cols: int, overlap: int = 0):
    """Row slices of about STRIP_PX pixels covering n_rows (each reaching `overlap` rows into
    the next)."""
    step = max(STRIP_PX // max(n_cols, 1), 1)
    for r0 in range(0, n_rows, step):
        yield slice(r0, min(r0 + step + overlap, n_rows))


def first_void(h: np.ndarray) -> tuple[int, int] | None:
    """(row, col) of the first NaN in row-major order, or None."""
    for r in _strips(*h.shape):
        void = np.isnan(h[r])
        if void.any():
            i, j = np.argwhere(void)[0]
            return r.start + int(i), int(j)
    return None


def height_range(h: np.ndarray) -> tuple[float, float]:
    lo, hi = math.inf, -math.inf
    for r in _strips(*h.shape):
        lo, hi = min(lo, float(h[r].min())), max(hi, float(h[r].max()))
    return lo, hi


def max_rises(h: np.ndarray) -> tuple[float, float]:
    """The steepest rise (m) between neighbouring pixel centres along columns and along rows:
    the bilinear surface's derivative in pixel units never exceeds these."""
    rows, cols = h.shape
    rise_col = rise_row = 0.0
    for r in _strips(rows, cols, overlap=1):
        part = h[r]
        if cols > 1:
            rise_col = max(rise_col, float(np.abs(np.diff(part, axis=1)).max()))
        if part.shape[0] > 1:
            rise_row = max(rise_row, float(np.abs(np.diff(part, axis=0)).max()))
    return rise_col, rise_row
