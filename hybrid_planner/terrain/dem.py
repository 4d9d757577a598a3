"""Digital elevation models in, resampled into the scenario's local frame.

Three sources: GeoTIFF in any CRS (rasterio), SRTM `.hgt` tiles (1" and 3", voids -32768) and
`.npz` lon/lat grids (matplotlib's Jacksboro sample: keys `elevation`, `xmin`, `xmax`, `ymin`,
`ymax`, the outer edges, row 0 at `ymin`). Each gives a raster and a way to put local points
on it; only the window under the scenario's bounds is read, then sampled bilinearly (between
pixel centres) on a regular local grid at about the source's resolution. That grid's bilinear
surface is the terrain every stage and the audit use.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import InputError
from ..frame import Origin, to_geodetic
from .surface import Terrain

#: Heights outside this range (m) are not metres above sea level of any terrain on Earth.
HEIGHT_RANGE = (-500.0, 9000.0)
#: Largest local grid side (nodes): a finer source is sampled at this many nodes a side.
MAX_SIDE = 2400
#: Source pixels read at most (a float64 window of 320 MB).
MAX_WINDOW = 40_000_000
#: Local grid nodes between exactly projected ones (see _pixel_grid).
STRIDE = 16
SUFFIXES = (".tif", ".tiff", ".hgt", ".npz")


@dataclass(frozen=True)
class _Raster:
    """A source raster: `read(rows, cols)` gives the window's heights (float, NaN for voids),
    `pixels(lon, lat)` the fractional (col, row) of positions, pixel centres at integers."""

    shape: tuple[int, int]
    pixels: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    read: Callable[[slice, slice], np.ndarray]
    pixel_m: float
    """The pixel's ground size, m (the smaller side)."""


def load_terrain(path: str | Path, bounds, origin: Origin, field: str = "terrain.dem") -> Terrain:
    """The DEM's window under `bounds` (local km, [[x0, y0], [x1, y1]]) as a Terrain.

    Raises InputError naming the file for a DEM that cannot be read, has no CRS, does not
    cover the bounds, has voids there, or heights that cannot be metres."""
    p = Path(path)
    source = str(p)
    if not p.is_file():
        raise InputError(source, field, "no such DEM file")
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise InputError(source, field, f"unknown DEM format {p.suffix!r} (use GeoTIFF .tif, "
                                        "SRTM .hgt or .npz)")
    opener = {".hgt": _hgt, ".npz": _npz}.get(suffix, _geotiff)
    with opener(p) as raster:
        return _resample(raster, np.asarray(bounds, float), origin, source)


def _resample(raster: _Raster, bounds: np.ndarray, origin: Origin, source: str) -> Terrain:
    (x0, y0), (x1, y1) = bounds
    step = raster.pixel_m / 1000.0
    # One source pixel beyond the bounds on every side, so a node on the edge has its cell.
    x0, y0, x1, y1 = x0 - step, y0 - step, x1 + step, y1 + step
    nx = min(int(math.ceil((x1 - x0) / step)) + 1, MAX_SIDE)
    ny = min(int(math.ceil((y1 - y0) / step)) + 1, MAX_SIDE)
    col, row = _pixel_grid(raster, origin, np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
    rows, cols = raster.shape
    if not (np.all(np.isfinite(col)) and col.min() >= 0 and col.max() <= cols - 1
            and row.min() >= 0 and row.max() <= rows - 1):
        raise InputError(source, "terrain.dem", "does not cover the scenario's bounds (with one "
                                                "pixel round them): give a DEM that does")
    r0, c0 = int(np.floor(row.min())), int(np.floor(col.min()))
    r1, c1 = min(int(np.floor(row.max())) + 2, rows), min(int(np.floor(col.max())) + 2, cols)
    if (r1 - r0) * (c1 - c0) > MAX_WINDOW:
        raise InputError(source, "terrain.dem", f"the window under the bounds is {r1 - r0:,} x "
                                                f"{c1 - c0:,} pixels, more than {MAX_WINDOW:,}: "
                                                "give a coarser DEM or smaller bounds")
    window = raster.read(slice(r0, r1), slice(c0, c1))
    if np.isnan(window).any():
        i, j = np.argwhere(np.isnan(window))[0]
        raise InputError(source, "terrain.dem", f"has voids (no-data pixels) under the bounds, "
                                                f"first at row {r0 + i}, column {c0 + j}: fill them first")
    lo, hi = float(window.min()), float(window.max())
    if lo < HEIGHT_RANGE[0] or hi > HEIGHT_RANGE[1]:
        raise InputError(source, "terrain.dem", f"heights {lo:,.1f} to {hi:,.1f} cannot be metres "
                                                "above sea level")
    heights = _bilinear(window, row - r0, col - c0).reshape(ny, nx)
    return Terrain(x0=x0, y0=y0, dx=(x1 - x0) / (nx - 1), dy=(y1 - y0) / (ny - 1),
                   heights=heights, source=source)


def _pixel_grid(raster: _Raster, origin: Origin, xs: np.ndarray, ys: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Fractional source (col, row) of every local grid node, flattened row by row. The map
    from the local frame to the source's pixels is smooth over a DEM window, so it is
    projected exactly on a lattice of every STRIDE-th node and interpolated bilinearly in
    between (the error is far below a millimetre; projecting a million nodes takes a second)."""
    sx = np.unique(np.concatenate([np.arange(0, len(xs), STRIDE), [len(xs) - 1]]))
    sy = np.unique(np.concatenate([np.arange(0, len(ys), STRIDE), [len(ys) - 1]]))
    gx, gy = np.meshgrid(xs[sx], ys[sy])
    lat, lon = to_geodetic(np.column_stack([gx.ravel(), gy.ravel()]), origin)
    col, row = (np.asarray(a, float).reshape(len(sy), len(sx)) for a in raster.pixels(lon, lat))
    fx = np.interp(np.arange(len(xs)), sx, np.arange(len(sx)))
    fy = np.interp(np.arange(len(ys)), sy, np.arange(len(sy)))
    r, c = np.meshgrid(fy, fx, indexing="ij")
    return (_bilinear(col, r.ravel(), c.ravel()), _bilinear(row, r.ravel(), c.ravel()))


def _bilinear(a: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
    rows, cols = a.shape
    i = np.clip(np.floor(r).astype(np.int64), 0, max(rows - 2, 0))
    j = np.clip(np.floor(c).astype(np.int64), 0, max(cols - 2, 0))
    fr, fc = r - i, c - j
    i1, j1 = np.minimum(i + 1, rows - 1), np.minimum(j + 1, cols - 1)
    return (a[i, j] * (1 - fr) * (1 - fc) + a[i, j1] * (1 - fr) * fc
            + a[i1, j] * fr * (1 - fc) + a[i1, j1] * fr * fc)


class _Open:
    """A context manager around a raster and what closes it."""

    def __init__(self, raster: _Raster, close: Callable[[], None] = lambda: None) -> None:
        self.raster, self.close = raster, close

    def __enter__(self) -> _Raster:
        return self.raster

    def __exit__(self, *exc) -> None:
        self.close()


def _lonlat_raster(shape, west: float, north: float, dlon: float, dlat: float, read) -> _Raster:
    """A raster on a lon/lat grid: pixel (0, 0)'s centre at (west, north), steps in degrees."""
    def pixels(lon, lat):
        return (np.asarray(lon) - west) / dlon, (north - np.asarray(lat)) / dlat

    return _Raster(shape, pixels, read, _degree_pixel_m(dlon, dlat, north - dlat * shape[0] / 2))


def _degree_pixel_m(dlon: float, dlat: float, lat: float) -> float:
    """The smaller ground side (m) of a dlon x dlat degree pixel at latitude `lat`."""
    metres = 6371008.8 * math.radians(1.0)
    return min(dlat * metres, dlon * metres * math.cos(math.radians(lat)))


def _geotiff(p: Path) -> _Open:
    try:
        import rasterio
        from rasterio.errors import RasterioError
    except ImportError:  # pragma: no cover - a dependency
        raise InputError(str(p), "terrain.dem", "reading GeoTIFF needs rasterio "
                                                "(pip install rasterio)") from None
    try:
        ds = rasterio.open(p)
    except (RasterioError, OSError) as exc:
        raise InputError(str(p), "terrain.dem", f"not a readable GeoTIFF ({str(exc).splitlines()[0][:120]})") from None
    try:
        if ds.count < 1 or ds.crs is None:
            raise InputError(str(p), "terrain.dem", "has no CRS: the DEM cannot be placed "
                                                    "(give a GeoTIFF with its coordinate system)")
        units = (ds.units[0] or "").strip().lower() if ds.units else ""
        if units and units not in ("m", "metre", "meter", "metres", "meters"):
            raise InputError(str(p), "terrain.dem", f"heights are in {units!r}: give them in metres")
        if not np.issubdtype(np.dtype(ds.dtypes[0]), np.number) or \
                np.issubdtype(np.dtype(ds.dtypes[0]), np.complexfloating):
            raise InputError(str(p), "terrain.dem", f"band 1 is {ds.dtypes[0]}, not heights")
        inverse = ~ds.transform
        if ds.crs.is_geographic:
            to_crs = None
        else:
            from pyproj import CRS, Transformer

            to_crs = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_wkt(ds.crs.to_wkt()),
                                          always_xy=True)

        def pixels(lon, lat):
            x, y = (lon, lat) if to_crs is None else to_crs.transform(lon, lat)
            x, y = np.asarray(x, float), np.asarray(y, float)
            col = inverse.a * x + inverse.b * y + inverse.c
            row = inverse.d * x + inverse.e * y + inverse.f
            return col - 0.5, row - 0.5  # pixel centres at integers

        nodata = ds.nodata

        def read(rows: slice, cols: slice) -> np.ndarray:
            from rasterio.windows import Window

            a = ds.read(1, window=Window(cols.start, rows.start, cols.stop - cols.start,
                                         rows.stop - rows.start)).astype(float)
            bad = ~np.isfinite(a)
            if nodata is not None:
                bad |= np.isclose(a, nodata, rtol=1e-6) if math.isfinite(nodata) else a == nodata
            a[bad] = np.nan
            return a

        res_x, res_y = abs(ds.transform.a), abs(ds.transform.e)
        if ds.crs.is_geographic:
            pixel_m = _degree_pixel_m(res_x, res_y, ds.bounds.bottom / 2 + ds.bounds.top / 2)
        else:
            pixel_m = min(res_x, res_y) * float(ds.crs.linear_units_factor[1])
        return _Open(_Raster((ds.height, ds.width), pixels, read, pixel_m), ds.close)
    except BaseException:
        ds.close()
        raise


_HGT_NAME = re.compile(r"^([NS])(\d{2})([EW])(\d{3})$", re.IGNORECASE)


def _hgt(p: Path) -> _Open:
    m = _HGT_NAME.match(p.stem)
    if not m:
        raise InputError(str(p), "terrain.dem", "an SRTM tile is named by its south-west corner, "
                                                "like N46E007.hgt")
    lat = int(m.group(2)) * (1 if m.group(1).upper() == "N" else -1)
    lon = int(m.group(4)) * (1 if m.group(3).upper() == "E" else -1)
    size = p.stat().st_size
    side = {3601 * 3601 * 2: 3601, 1201 * 1201 * 2: 1201}.get(size)
    if side is None:
        raise InputError(str(p), "terrain.dem", f"{size:,} bytes is neither a 1\" (3601 x 3601) "
                                                "nor a 3\" (1201 x 1201) SRTM tile")
    grid = np.memmap(p, dtype=">i2", mode="r", shape=(side, side))
    step = 1.0 / (side - 1)

    def read(rows: slice, cols: slice) -> np.ndarray:
        a = np.asarray(grid[rows, cols], dtype=float)
        a[a == -32768] = np.nan
        return a

    # Rows run north to south; the tile's edge rows and columns are on the whole degrees.
    return _Open(_lonlat_raster((side, side), lon, lat + 1, step, step, read))


def _npz(p: Path) -> _Open:
    try:
        with np.load(p, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as exc:
        raise InputError(str(p), "terrain.dem", f"not a readable .npz ({exc})") from None
    for key in ("elevation", "xmin", "xmax", "ymin", "ymax"):
        if key not in arrays:
            raise InputError(str(p), f"terrain.dem: {key}", "missing (a lon/lat grid needs "
                                                            "elevation, xmin, xmax, ymin, ymax)")
    z = arrays["elevation"]
    if z.ndim != 2 or min(z.shape) < 2 or not np.issubdtype(z.dtype, np.number) \
            or np.issubdtype(z.dtype, np.complexfloating):
        raise InputError(str(p), "terrain.dem: elevation", "must be a 2-D grid of numbers")
    try:
        west, east, first, last = (float(arrays[k]) for k in ("xmin", "xmax", "ymin", "ymax"))
    except (TypeError, ValueError):
        raise InputError(str(p), "terrain.dem", "xmin, xmax, ymin, ymax must be numbers") from None
    if not all(map(math.isfinite, (west, east, first, last))) or east <= west or first == last \
            or not (-180 <= west < east <= 180 and all(-90 <= v <= 90 for v in (first, last))):
        raise InputError(str(p), "terrain.dem", "xmin < xmax and ymin != ymax must be longitudes "
                                                "and latitudes (degrees)")
    rows, cols = z.shape
    dlon, dlat = (east - west) / cols, abs(last - first) / rows
    for key, given, derived in (("dx", arrays.get("dx"), dlon), ("dy", arrays.get("dy"), dlat)):
        if given is not None and not math.isclose(float(given), derived, rel_tol=1e-6):
            raise InputError(str(p), f"terrain.dem: {key}", f"is {float(given):g} but the edges "
                                                            f"give {derived:g} per pixel")
    heights = z.astype(float)
    if last > first:  # row 0 at the southern edge: flip so that rows run north to south
        heights = heights[::-1]
    north = max(first, last)
    # xmin..ymax are the outer edges (pixel is area): pixel centres half a step inside.
    return _Open(_lonlat_raster(z.shape, west + dlon / 2, north - dlat / 2, dlon, dlat,
                                lambda r, c: heights[r, c]))
