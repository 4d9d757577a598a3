"""Digital elevation models in, as their own surface (terrain/source.py).

Three sources: GeoTIFF in any CRS (rasterio: band scale and offset, GDAL's mask - nodata, mask
band or alpha -, feet, compound CRSs, rotated geotransforms, datum shifts through pyproj), SRTM
`.hgt` tiles (1" and 3", voids -32768) and `.npz` lon/lat grids (matplotlib's Jacksboro sample:
keys `elevation`, `xmin`, `xmax`, `ymin`, `ymax`, the outer edges, row 0 at `ymin`). Only the
window under the scenario's bounds is read, at native resolution (to disk where it is larger
than memory should hold: terrain/window.py). The exact stages and the
audit ask the source grid's bilinear surface; the searches and figures a regular local grid
sampled from it (`DemSurface.grid`).
"""

from __future__ import annotations

import contextlib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from ...errors import InputError
from ..frame import Origin, local_crs, to_geodetic
from . import window as windows
from .files import DEM_SUFFIXES as SUFFIXES, dem_files
from .mosaic import mosaic
from .source import LATTICE_KM, LATTICE_MAX_SIDE, MAP_CHECK_STRIDE, MAP_ERROR_SAFETY, DemSurface
from .surface import Terrain
from .voids import fill

#: Heights outside this range (m) are not metres above sea level of any terrain on Earth.
HEIGHT_RANGE = (-500.0, 9000.0)
#: Largest side (nodes) of the searches' local grid copy (the exact surface is never thinned).
MAX_SIDE = 2400
#: Source pixels read at most (a larger window than .window.IN_MEMORY_PX is read to disk).
MAX_WINDOW = 1_000_000_000


@dataclass(frozen=True)
class _Raster:
    """A source raster: `read(rows, cols)` gives the window's heights in metres (float, NaN for
    voids), `pixels(X, Y)` the fractional (col, row) of coordinates in its CRS, pixel centres
    at integers; `period` is a geographic CRS's full turn in its own units (else 0) and
    `centre_x` its centre's X, so that longitudes are taken on the raster's side of the
    antimeridian."""

    shape: tuple[int, int]
    crs: object
    """pyproj CRS of the raster's horizontal coordinates."""
    pixels: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
    read: Callable[[slice, slice], np.ndarray]
    period: float = 0.0
    centre_x: float = 0.0
    vertical: str = ""
    """The vertical datum the file names (or "")."""
    tiles: int = 1
    """Files it is read from (a mosaic's tiles)."""
    missing: Callable[[float, float], str] | None = None
    """A mosaic's: what is missing to hold the pixel (col, row) (the tile, or the place)."""


def load_terrain(path: str | Path | tuple, bounds, origin: Origin, field: str = "terrain.dem",
                 fill_voids: bool = False) -> DemSurface:
    """The DEM's own surface under `bounds` (local km, [[x0, y0], [x1, y1]]): of one file, or
    of tiles (a folder of them, or a tuple of paths) mosaicked on their common grid.

    Raises InputError naming the file for a DEM that cannot be read, has no CRS, does not
    cover the bounds, has voids there, or heights that cannot be metres; for tiles, also a
    tile missing under the bounds (by name where tiles are SRTM's) and tiles not on one grid."""
    files = dem_files(path)
    if len(files) > 1:  # the first by name is read where tiles overlap, whatever the order
        files = tuple(sorted(files, key=lambda f: (f.name, str(f))))
    source = str(path) if not isinstance(path, (tuple, list)) else f"{len(files)} DEM tiles"
    if not files:
        raise InputError(source, field, "a folder with no DEM tiles")
    for p in files:
        if not p.is_file():
            raise InputError(str(p), field, "no such DEM file")
        if p.suffix.lower() not in SUFFIXES:
            raise InputError(str(p), field, f"unknown DEM format {p.suffix!r} (use GeoTIFF "
                                            ".tif, SRTM .hgt or .npz)")
    bounds = np.asarray(bounds, float)
    with contextlib.ExitStack() as stack:
        rasters = [stack.enter_context(_opener(p)(p)) for p in files]
        if len(files) == 1 and not Path(path).is_dir():
            return _surface(rasters[0], bounds, origin, source, fill_voids)

        return _surface(mosaic(rasters, files, source), bounds, origin, source, fill_voids)


def _opener(p: Path):
    return {".hgt": _hgt, ".npz": _npz}.get(p.suffix.lower(), _geotiff)


def _surface(raster: _Raster, bounds: np.ndarray, origin: Origin, source: str,
             fill_voids: bool = False) -> DemSurface:
    (x0, y0), (x1, y1) = bounds
    to_pixels = _exact_map(raster, origin, source)
    nx = min(max(int(math.ceil((x1 - x0) / LATTICE_KM)), 1) + 1, LATTICE_MAX_SIDE)
    ny = min(max(int(math.ceil((y1 - y0) / LATTICE_KM)), 1) + 1, LATTICE_MAX_SIDE)
    xs, ys = np.linspace(x0, x1, nx), np.linspace(y0, y1, ny)
    gx, gy = np.meshgrid(xs, ys)
    P = to_pixels(gx, gy)
    rows, cols = raster.shape
    tol = 1e-6  # pixels: bounds on the pixel centres themselves cover (SPSO's whole map)
    inside = np.isfinite(P).all(axis=-1) & (P[..., 0] >= -tol) & (P[..., 0] <= cols - 1 + tol) \
        & (P[..., 1] >= -tol) & (P[..., 1] <= rows - 1 + tol)
    if not inside.all():
        outside = P[~inside][0]
        if raster.missing is not None and np.isfinite(outside).all():
            raise InputError(source, "terrain.dem", raster.missing(*outside)
                             + " under the scenario's bounds")
        raise InputError(source, "terrain.dem", "does not cover the scenario's bounds (its "
                                                "pixel centres must): give a DEM that does")
    map_error = _map_error(to_pixels, P, xs, ys)
    r0 = max(int(np.floor(P[..., 1].min() - map_error)), 0)
    c0 = max(int(np.floor(P[..., 0].min() - map_error)), 0)
    r1 = min(int(np.floor(P[..., 1].max() + map_error)) + 2, rows)
    c1 = min(int(np.floor(P[..., 0].max() + map_error)) + 2, cols)
    if (r1 - r0) * (c1 - c0) > MAX_WINDOW:
        raise InputError(source, "terrain.dem", f"the window under the bounds is {r1 - r0:,} x "
                                                f"{c1 - c0:,} pixels, more than {MAX_WINDOW:,}: "
                                                "give a coarser DEM or smaller bounds")
    window, filled, on_disk = _window(raster, slice(r0, r1), slice(c0, c1), source, fill_voids)
    lo, hi = windows.height_range(window)
    if lo < HEIGHT_RANGE[0] or hi > HEIGHT_RANGE[1]:
        raise InputError(source, "terrain.dem", f"heights {lo:,.1f} to {hi:,.1f} cannot be metres "
                                                "above sea level")
    P = P - np.array([c0, r0], float)
    pixel_km = _pixel_km(P, xs, ys)
    lattice = (x0, y0, (x1 - x0) / (nx - 1), (y1 - y0) / (ny - 1))

    corners = np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]])
    lat, lon = to_geodetic(corners, origin)
    extent = (f"read under the bounds, lat {lat.min():.5f} to {lat.max():.5f}, lon "
              f"{lon.min():.5f} to {lon.max():.5f}")
    describe = f"{raster.crs.name}, {cols:,} x {rows:,} px of {pixel_km * 1000:.1f} m, " \
        f"{extent}" + \
        (f", a mosaic of {raster.tiles} tiles" if raster.tiles > 1 else "") + \
        (f", a window of {window.size:,} px held on disk" if on_disk else "") + \
        (f"; {sum(n for n, _, _ in filled):,} void pixels in {len(filled)} voids filled by "
         f"harmonic interpolation, not measured (the largest {max(filled)[0]} px at row "
         f"{max(filled)[1]}, column {max(filled)[2]})" if filled else "")
    surface = DemSurface(window, lattice, P, map_error, grid=None, source=source,
                         pixel_km=pixel_km, describe=describe, vertical=raster.vertical,
                         rises=windows.max_rises(window))
    if filled:  # where the report marks them: each void's first pixel, in the local frame
        at = surface.to_local(np.array([[c - c0, r - r0] for _, r, c in filled], float))
        surface.filled_voids = tuple((n, float(x), float(y)) for (n, _, _), (x, y) in
                                     zip(filled, at))
    surface.grid = _search_grid(surface, bounds, pixel_km, source)
    return surface


def _window(raster: _Raster, rows: slice, cols: slice, source: str, fill_voids: bool):
    """The source window's heights (in memory or on disk), its filled voids as (pixels, row,
    col) in the file's pixels, and whether it is on disk; InputError for voids not filled."""
    r0, c0 = rows.start, cols.start
    try:
        read = windows.read(raster.read, rows, cols)
    except OSError as exc:
        raise InputError(source, "terrain.dem", f"cannot read the window under the bounds "
                                                f"({exc})") from None
    window, filled = read.heights, []
    void = windows.first_void(window)
    if void is not None:
        i, j = void
        if not fill_voids:
            raise InputError(source, "terrain.dem", f"has voids (no-data pixels) under the "
                                                    f"bounds, first at row {r0 + i}, column "
                                                    f"{c0 + j}: fill them first, or set "
                                                    "[terrain] fill_voids = true for small ones")

        try:
            window, filled = fill(window, in_place=read.on_disk)
        except ValueError as exc:
            raise InputError(source, "terrain.fill_voids", f"cannot fill {exc} (window rows "
                                                           f"from {r0}, columns from {c0})") from None
        filled = [(n, r0 + r, c0 + c) for n, r, c in filled]
    return window, filled, read.on_disk


def _exact_map(raster: _Raster, origin: Origin, source: str):
    """local km (x, y arrays) -> fractional (col, row) (..., 2), projected by pyproj from the
    local frame straight into the raster's CRS (its datum shift included)."""
    from pyproj import Transformer

    try:
        to_crs = Transformer.from_crs(local_crs(origin), raster.crs, always_xy=True)
    except Exception as exc:  # pyproj raises its own errors for CRSs it cannot relate
        raise InputError(source, "terrain.dem", f"its CRS cannot be related to WGS84 "
                                                f"({str(exc).splitlines()[0][:100]})") from None

    def to_pixels(x_km: np.ndarray, y_km: np.ndarray) -> np.ndarray:
        X, Y = to_crs.transform(np.asarray(x_km, float) * 1000.0, np.asarray(y_km, float) * 1000.0)
        X, Y = np.asarray(X, float), np.asarray(Y, float)
        if raster.period:
            X = X + raster.period * np.round((raster.centre_x - X) / raster.period)
        col, row = raster.pixels(X, Y)
        return np.stack([np.asarray(col, float), np.asarray(row, float)], axis=-1)

    return to_pixels


def _map_error(to_pixels, P: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> float:
    """How far (pixels, per coordinate) the lattice's piecewise-affine map can be from the
    exact one, times MAP_ERROR_SAFETY: the larger of the error measured at the midpoints of
    the edges (rows, columns and the triangles' diagonals) of every MAP_CHECK_STRIDE-th lattice
    cell each way, and the bound a smooth map gives from the lattice's own second differences
    along every edge (|f(a) - 2 f(m) + f(b)| / 8 is the chord's error at the midpoint; a map
    that jumps between nodes, across a CRS's edge, shows there too)."""
    second = 0.0
    for d2 in (P[:, :-2] - 2 * P[:, 1:-1] + P[:, 2:], P[:-2] - 2 * P[1:-1] + P[2:],
               P[:-2, :-2] - 2 * P[1:-1, 1:-1] + P[2:, 2:]):
        if d2.size:
            second = max(second, float(np.abs(d2).max()) / 8)
    k = MAP_CHECK_STRIDE
    sx, sy = np.arange(0, len(xs) - 1, k), np.arange(0, len(ys) - 1, k)
    mx, my = (xs[sx] + xs[sx + 1]) / 2, (ys[sy] + ys[sy + 1]) / 2
    measured = 0.0
    for gx, gy, a, b in (
            (*np.meshgrid(mx, ys[sy]), P[np.ix_(sy, sx)], P[np.ix_(sy, sx + 1)]),     # rows
            (*np.meshgrid(xs[sx], my), P[np.ix_(sy, sx)], P[np.ix_(sy + 1, sx)]),     # columns
            (*np.meshgrid(mx, my), P[np.ix_(sy, sx)], P[np.ix_(sy + 1, sx + 1)])):   # diagonals
        if gx.size:
            measured = max(measured, float(np.abs(to_pixels(gx, gy) - (a + b) / 2).max()))
    return MAP_ERROR_SAFETY * max(measured, second)


def _pixel_km(P: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> float:
    """The smaller ground side (km) of a pixel at the lattice's centre."""
    i, j = min(len(ys) // 2, len(ys) - 2), min(len(xs) // 2, len(xs) - 2)
    du = (P[i, j + 1] - P[i, j]) / (xs[j + 1] - xs[j])
    dv = (P[i + 1, j] - P[i, j]) / (ys[i + 1] - ys[i])
    jac = np.column_stack([du, dv])  # d(col, row) / d(x, y), pixels per km
    km_per_pixel = np.linalg.inv(jac)  # columns: the local step of one column, one row
    return float(np.min(np.linalg.norm(km_per_pixel, axis=0)))


def _search_grid(surface: DemSurface, bounds: np.ndarray, pixel_km: float, source: str) -> Terrain:
    """A regular local grid of the DEM's surface at about its resolution, for the searches
    and figures (the exact stages and the audit ask the surface itself)."""
    (x0, y0), (x1, y1) = bounds
    nx = min(max(int(math.ceil((x1 - x0) / pixel_km)), 1) + 1, MAX_SIDE)
    ny = min(max(int(math.ceil((y1 - y0) / pixel_km)), 1) + 1, MAX_SIDE)
    gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
    heights = surface.height(np.stack([gx, gy], axis=-1))
    return Terrain(x0=x0, y0=y0, dx=(x1 - x0) / (nx - 1), dy=(y1 - y0) / (ny - 1),
                   heights=heights, source=source)


class _Open:
    """A context manager around a raster and what closes it."""

    def __init__(self, raster: _Raster, close: Callable[[], None] = lambda: None) -> None:
        self.raster, self.close = raster, close

    def __enter__(self) -> _Raster:
        return self.raster

    def __exit__(self, *exc) -> None:
        self.close()


def _wgs84():
    from pyproj import CRS

    return CRS.from_epsg(4326)


def _lonlat_raster(shape, west: float, north: float, dlon: float, dlat: float, read) -> _Raster:
    """A raster on a WGS84 lon/lat grid: pixel (0, 0)'s centre at (west, north), steps in
    degrees."""
    def pixels(lon, lat):
        return (np.asarray(lon) - west) / dlon, (north - np.asarray(lat)) / dlat

    return _Raster(shape, _wgs84(), pixels, read, period=360.0,
                   centre_x=west + dlon * (shape[1] - 1) / 2, vertical="")


#: Vertical units a GeoTIFF may name, and their metres.
_UNITS_M = {"m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
            "ft": 0.3048, "foot": 0.3048, "feet": 0.3048, "international foot": 0.3048,
            "us survey foot": 1200 / 3937, "us_survey_foot": 1200 / 3937, "ftus": 1200 / 3937,
            "us-ft": 1200 / 3937}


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
        gcps, _ = ds.gcps
        if ds.count >= 1 and ds.crs is None and gcps:
            raise InputError(str(p), "terrain.dem", f"is placed by {len(gcps)} ground control "
                                                    "points, not a geotransform: warp it first "
                                                    "(gdalwarp -t_srs EPSG:4326)")
        if ds.count < 1 or ds.crs is None:
            raise InputError(str(p), "terrain.dem", "has no CRS: the DEM cannot be placed "
                                                    "(give a GeoTIFF with its coordinate system)")
        from rasterio.enums import ColorInterp

        if ds.colorinterp and ds.colorinterp[0] in (ColorInterp.red, ColorInterp.green,
                                                    ColorInterp.blue, ColorInterp.palette):
            raise InputError(str(p), "terrain.dem", f"band 1 is the {ds.colorinterp[0].name} "
                                                    "of an image, not heights")
        if not np.issubdtype(np.dtype(ds.dtypes[0]), np.number) or \
                np.issubdtype(np.dtype(ds.dtypes[0]), np.complexfloating):
            raise InputError(str(p), "terrain.dem", f"band 1 is {ds.dtypes[0]}, not heights")
        crs, vertical, unit_m = _crs_parts(ds, p)
        t = ds.transform
        if not all(map(math.isfinite, (t.a, t.b, t.c, t.d, t.e, t.f))) or \
                abs(t.a * t.e - t.b * t.d) == 0:
            raise InputError(str(p), "terrain.dem", "its geotransform is degenerate (pixels of "
                                                    "no area)")
        inverse = ~t

        def pixels(x, y):
            col = inverse.a * x + inverse.b * y + inverse.c
            row = inverse.d * x + inverse.e * y + inverse.f
            return col - 0.5, row - 0.5  # pixel centres at integers

        scale = ds.scales[0] if ds.scales and ds.scales[0] is not None else 1.0
        offset = ds.offsets[0] if ds.offsets and ds.offsets[0] is not None else 0.0
        if not (math.isfinite(scale) and math.isfinite(offset)) or scale == 0:
            raise InputError(str(p), "terrain.dem", f"band 1's scale {scale!r} and offset "
                                                    f"{offset!r} do not give heights")

        alpha = [k + 1 for k, ci in enumerate(ds.colorinterp) if ci == ColorInterp.alpha and k > 0]

        def read(rows: slice, cols: slice) -> np.ndarray:
            from rasterio.windows import Window

            window = Window(cols.start, rows.start, cols.stop - cols.start, rows.stop - rows.start)
            a = ds.read(1, window=window).astype(float)
            # GDAL's mask: nodata, an internal mask band or an alpha band, whichever the file has.
            bad = (ds.read_masks(1, window=window) == 0) | ~np.isfinite(a)
            # GDAL takes an alpha band as the mask of byte and uint16 rasters only; a float
            # DEM's alpha band is honoured here too.
            for k in alpha:
                bad |= ds.read(k, window=window) == 0
            a = (a * scale + offset) * unit_m
            a[bad] = np.nan
            return a

        period, centre_x = 0.0, 0.0
        if crs.is_geographic:
            radians_per_unit = crs.axis_info[0].unit_conversion_factor or math.pi / 180
            period = 2 * math.pi / radians_per_unit
            centre_x = t.c + t.a * ds.width / 2 + t.b * ds.height / 2
        return _Open(_Raster((ds.height, ds.width), crs, pixels, read, period, centre_x,
                             vertical), ds.close)
    except BaseException:
        ds.close()
        raise


def _crs_parts(ds, p: Path):
    """The raster's horizontal CRS (pyproj), its vertical datum's name and the heights' unit
    in metres, or InputError for units that are not lengths."""
    from pyproj import CRS

    crs = CRS.from_wkt(ds.crs.to_wkt())
    vertical = ""
    unit = (ds.units[0] or "").strip().lower() if ds.units else ""
    if crs.is_compound:
        horizontal = [c for c in crs.sub_crs_list if not c.is_vertical]
        heights = [c for c in crs.sub_crs_list if c.is_vertical]
        if heights:
            vertical = heights[0].name
            if not unit and heights[0].axis_info:
                unit = heights[0].axis_info[0].unit_name.strip().lower()
        crs = horizontal[0] if horizontal else crs
    if unit and unit not in _UNITS_M:
        raise InputError(str(p), "terrain.dem", f"heights are in {unit!r}: give them in metres "
                                                "or feet")
    return crs, vertical, _UNITS_M.get(unit, 1.0)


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
