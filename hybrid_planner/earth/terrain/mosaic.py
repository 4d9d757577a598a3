"""DEM tiles as one raster: tiles on one pixel grid (the same CRS, pixel size and orientation,
offset by whole pixels, as SRTM's tiles and any GeoTIFFs cut from one grid are), read where
the window asks, never resampled. Where tiles overlap (SRTM's share their edge rows and
columns) the first tile by name is read. A pixel under the window that no tile holds names
the tile that is missing: SRTM's by its name, any other by the place (lat, lon) it would hold.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...errors import InputError

#: Tiles' pixel sizes must agree to this share, and their offsets be whole pixels to this.
GRID_TOLERANCE = 1e-6


def _affine(raster) -> np.ndarray:
    """(col, row) = A @ (X, Y) + c of a raster's pixel map, as a 2 x 3 array [A | c]."""
    c0 = np.array(raster.pixels(np.array(0.0), np.array(0.0)), float)
    cx = np.array(raster.pixels(np.array(1.0), np.array(0.0)), float) - c0
    cy = np.array(raster.pixels(np.array(0.0), np.array(1.0)), float) - c0
    return np.column_stack([cx, cy, c0])


def mosaic(rasters: list, files: list[Path], source: str):
    """One raster over the tiles' common grid, in the first tile's pixels shifted to the
    union's corner."""
    first = rasters[0]
    base = _affine(first)
    A0, c0 = base[:, :2], base[:, 2]
    inv0 = np.linalg.inv(A0)
    offsets = []
    for raster, path in zip(rasters, files):
        if raster.crs != first.crs:
            raise InputError(str(path), "terrain.dem", f"is in {raster.crs.name}, the first tile "
                             f"({files[0].name}) in {first.crs.name}: tiles must share one CRS")
        a = _affine(raster)
        A, c = a[:, :2], a[:, 2]
        if not np.allclose(A, A0, rtol=GRID_TOLERANCE, atol=0):
            raise InputError(str(path), "terrain.dem", f"its pixels differ from those of "
                             f"{files[0].name} in size or orientation: tiles must share one grid")
        # Its pixel (0, 0) in the first tile's pixels: a whole number of pixels away.
        origin = -np.linalg.solve(A, c)
        if first.period:
            origin[0] += first.period * round((first.centre_x - origin[0]) / first.period)
        at = A0 @ origin + c0
        if np.abs(at - np.round(at)).max() > GRID_TOLERANCE * max(1.0, np.abs(at).max()):
            raise InputError(str(path), "terrain.dem", f"is offset from {files[0].name} by "
                             f"{at[0]:.6f} x {at[1]:.6f} pixels, not whole pixels: tiles must "
                             "share one grid")
        offsets.append((int(round(at[1])), int(round(at[0]))))
    r_min = min(r for r, _ in offsets)
    c_min = min(c for _, c in offsets)
    r_max = max(r + raster.shape[0] for (r, _), raster in zip(offsets, rasters))
    c_max = max(c + raster.shape[1] for (_, c), raster in zip(offsets, rasters))
    places = [(r - r_min, c - c_min) for r, c in offsets]
    hgt = all(p.suffix.lower() == ".hgt" for p in files)

    def pixels(X, Y):
        col, row = first.pixels(X, Y)
        return col - c_min, row - r_min

    def where(col: float, row: float) -> tuple[float, float]:
        """(lat, lon) of a union pixel."""
        from pyproj import Transformer

        X, Y = inv0 @ (np.array([col + c_min, row + r_min], float) - c0)
        lon, lat = Transformer.from_crs(first.crs, "EPSG:4326", always_xy=True).transform(X, Y)
        return float(lat), float(lon)

    def missing(col: float, row: float) -> str:
        lat, lon = where(col, row)
        if hgt:
            name = (f"{'N' if lat >= 0 else 'S'}{abs(math.floor(lat)):02d}"
                    f"{'E' if lon >= 0 else 'W'}{abs(math.floor(lon)):03d}.hgt")
            return f"tile {name} is missing (it holds {lat:.4f}, {lon:.4f})"
        return f"no tile holds {lat:.4f}, {lon:.4f}"

    def read(rows: slice, cols: slice) -> np.ndarray:
        shape = (rows.stop - rows.start, cols.stop - cols.start)
        out = np.full(shape, np.nan)
        held = np.zeros(shape, bool)
        for (r, c), raster in zip(places, rasters):
            r0, r1 = max(rows.start, r), min(rows.stop, r + raster.shape[0])
            c0_, c1 = max(cols.start, c), min(cols.stop, c + raster.shape[1])
            if r0 >= r1 or c0_ >= c1:
                continue
            part = raster.read(slice(r0 - r, r1 - r), slice(c0_ - c, c1 - c))
            sub = (slice(r0 - rows.start, r1 - rows.start), slice(c0_ - cols.start, c1 - cols.start))
            take = ~held[sub]  # the first tile by name where they overlap
            out[sub][take] = part[take]
            held[sub] = True
        if not held.all():
            i, j = np.argwhere(~held)[0]
            raise InputError(source, "terrain.dem", missing(cols.start + j, rows.start + i)
                             + " under the scenario's bounds")
        return out

    centre = np.array([(c_max - c_min - 1) / 2 + c_min, (r_max - r_min - 1) / 2 + r_min])
    centre_x = float((inv0 @ (centre - c0))[0]) if first.period else first.centre_x
    return replace(first, shape=(r_max - r_min, c_max - c_min), pixels=pixels, read=read,
                   centre_x=centre_x, tiles=len(rasters), missing=missing)
