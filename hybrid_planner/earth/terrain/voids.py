"""Small voids filled by harmonic interpolation (`[terrain] fill_voids = true`): each void
pixel takes the mean of its four neighbours, the measured pixels round the void held, so a
void in a plane is filled with the plane itself and nothing is ever higher or lower than the
ground round it. Larger voids are refused: what lies under them is not known."""

from __future__ import annotations

import numpy as np

#: Pixels a void may have and still be filled (a 20 x 20 px hole; SRTM v2's voids on steep
#: slopes are often larger, and are refused).
MAX_VOID_PX = 400


def fill(window: np.ndarray, in_place: bool = False) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """The window with its voids (NaN) filled (the window itself where `in_place`: a window
    on disk is not copied), and each void as (pixels, row, col) of its first pixel;
    ValueError naming the first void that is too large or touches no measured pixel."""
    from scipy import ndimage, sparse
    from scipy.sparse.linalg import spsolve

    void = np.isnan(window)
    labels, count = ndimage.label(void)  # 4-connected regions
    out = window if in_place else window.copy()
    regions = []
    for k, where in enumerate(ndimage.find_objects(labels), start=1):
        cells = np.argwhere(labels[where] == k) + [where[0].start, where[1].start]
        r, c = (int(v) for v in cells[0])
        if len(cells) > MAX_VOID_PX:
            raise ValueError(f"a void of {len(cells):,} pixels at row {r}, column {c} (at most "
                             f"{MAX_VOID_PX} are filled)")
        index = {tuple(p): i for i, p in enumerate(map(tuple, cells))}
        rows, cols, vals = [], [], []
        rhs = np.zeros(len(cells))
        measured = 0  # neighbours round the void that hold heights
        for i, (y, x) in enumerate(map(tuple, cells)):
            around = [(y + dy, x + dx) for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1))
                      if 0 <= y + dy < window.shape[0] and 0 <= x + dx < window.shape[1]]
            rows.append(i), cols.append(i), vals.append(float(len(around)))
            for q in around:
                if q in index:
                    rows.append(i), cols.append(index[q]), vals.append(-1.0)
                else:
                    rhs[i] += window[q]
                    measured += 1
        if not measured:
            raise ValueError(f"a void at row {r}, column {c} touches no measured pixel")
        a = sparse.csr_matrix((vals, (rows, cols)), shape=(len(cells), len(cells)))
        out[cells[:, 0], cells[:, 1]] = spsolve(a, rhs)
        regions.append((len(cells), r, c))
    return out, regions
