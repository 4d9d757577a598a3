"""A window larger than memory is read to disk strip by strip, never thinned (issue 25): the
exact surface over it is the DEM's own (against tests/dem_reference.py, the raster read whole
by rasterio), and every whole-window check (voids, the height range, the steepest rises) is
made in strips with the same verdict as in memory."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dem_reference import SourceSurface
from hybrid_planner.errors import InputError
from hybrid_planner.earth.frame import Origin
from hybrid_planner.earth.terrain import window
from hybrid_planner.earth.terrain.dem import load_terrain

ORIGIN = Origin(46.5, 7.5, 0.0)


def _utm_dem(path, h, size=4.0):
    import rasterio
    from pyproj import Transformer
    from rasterio.transform import from_origin

    e0, n0 = Transformer.from_crs(4326, 32632, always_xy=True).transform(7.5, 46.5)
    n_rows, n_cols = h.shape
    t = from_origin(e0 - size * n_cols / 2, n0 + size * n_rows / 2, size, size)
    with rasterio.open(path, "w", driver="GTiff", height=n_rows, width=n_cols, count=1,
                       dtype=str(h.dtype), crs="EPSG:32632", transform=t,
                       nodata=-9999.0) as dst:
        dst.write(h, 1)
    return path


def _on_disk(monkeypatch):
    # Small limits stand for a window of billions of pixels: strips of a few rows.
    monkeypatch.setattr(window, "IN_MEMORY_PX", 100_000)
    monkeypatch.setattr(window, "STRIP_PX", 40_000)


def _wall(n=1500):
    y, x = np.mgrid[0:n, 0:n]
    h = (500.0 + 40.0 * np.sin(x / 37.0) * np.cos(y / 53.0)).astype("float32")
    h[:, n // 2] = 900.0  # a one-pixel wall 400 m over the plain
    return h


def test_a_window_over_the_memory_limit_is_read_to_disk_at_native_resolution(tmp_path,
                                                                           monkeypatch):
    path = _utm_dem(tmp_path / "wall.tif", _wall())
    bounds = [[-2.5, -2.5], [2.5, 2.5]]
    in_memory = load_terrain(path, bounds, ORIGIN)
    _on_disk(monkeypatch)
    surface = load_terrain(path, bounds, ORIGIN)
    assert isinstance(surface.heights.base, np.memmap) and "held on disk" in surface.describe
    assert not isinstance(in_memory.heights.base, np.memmap)
    # The same pixels, the same stated bound: nothing thinned.
    assert surface.heights.shape == in_memory.heights.shape
    assert np.array_equal(surface.heights, in_memory.heights)
    assert surface.rises == in_memory.rises and surface.error_m == in_memory.error_m
    # Against the raster read whole by rasterio and placed by its own geotransform.
    ref = SourceSurface(path, ORIGIN.lat, ORIGIN.lon)
    pts = np.random.default_rng(3).uniform(-2.5, 2.5, size=(5_000, 2))
    assert np.abs(surface.height(pts) - ref.height(pts)).max() <= surface.error_m + 1e-9
    # The wall is seen whole: 560 m AMSL is 340 m under its top.
    p, q = np.array([-2.0, 0.3, 560.0]), np.array([2.0, -0.2, 560.0])
    band = surface.band(p, q)
    assert band.lowest == pytest.approx(560.0 - 900.0, abs=0.01)
    assert ref.agl_range(np.array([p, q]), step_m=0.5)[0] >= band.lowest - 1e-9


def test_voids_and_impossible_heights_are_found_in_any_strip(tmp_path, monkeypatch):
    bounds = [[-2.0, -2.0], [2.0, 2.0]]
    h = _wall()
    h[1100, 333] = -9999.0  # a void far down the window, in a late strip
    path = _utm_dem(tmp_path / "void.tif", h)
    with pytest.raises(InputError) as in_memory:
        load_terrain(path, bounds, ORIGIN)
    filled_in_memory = load_terrain(path, bounds, ORIGIN, fill_voids=True)
    _on_disk(monkeypatch)
    with pytest.raises(InputError) as on_disk:
        load_terrain(path, bounds, ORIGIN)
    assert "row 1100, column 333" in str(on_disk.value) and str(on_disk.value) == str(in_memory.value)
    filled = load_terrain(path, bounds, ORIGIN, fill_voids=True)
    assert isinstance(filled.heights.base, np.memmap)
    assert np.array_equal(filled.heights, filled_in_memory.heights)
    # The harmonic fill of one pixel is the mean of its four neighbours (read from the file).
    ref = SourceSurface(path, ORIGIN.lat, ORIGIN.lon)
    col, row = ref.pixels(np.zeros((1, 2)))
    c0, r0 = np.round(np.array([col[0], row[0]]) - filled.to_pixels(np.zeros(2))).astype(int)
    r, c = 1100 - r0, 333 - c0
    around = [h[1101, 333], h[1099, 333], h[1100, 334], h[1100, 332]]
    assert filled.heights[r, c] == pytest.approx(float(np.mean(around)), abs=1e-4)
    spike = _wall()
    spike[1200, 900] = 20_000.0
    with pytest.raises(InputError, match="cannot be metres above sea level"):
        load_terrain(_utm_dem(tmp_path / "spike.tif", spike), bounds, ORIGIN)


def test_a_window_the_disk_cannot_hold_is_refused_before_anything_is_written(tmp_path,
                                                                          monkeypatch):
    from collections import namedtuple

    path = _utm_dem(tmp_path / "wall.tif", _wall(600))
    _on_disk(monkeypatch)
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(window.shutil, "disk_usage", lambda where: usage(10**9, 10**9, 1000))
    with pytest.raises(InputError, match=r"terrain\.dem: cannot read the window under the "
                                         r"bounds \(the window needs .* GB on disk"):
        load_terrain(path, [[-1.0, -1.0], [1.0, 1.0]], ORIGIN)


@settings(max_examples=40, deadline=None)
@given(rows=st.integers(1, 30), cols=st.integers(1, 30), strip=st.integers(1, 200),
       seed=st.integers(0, 10**6))
def test_strip_measures_are_the_whole_arrays(rows, cols, strip, seed):
    h = np.random.default_rng(seed).normal(500, 50, size=(rows, cols))
    h[np.random.default_rng(seed + 1).random((rows, cols)) < 0.02] = np.nan
    old = window.STRIP_PX
    try:
        window.STRIP_PX = strip
        void = window.first_void(h)
        rises = window.max_rises(np.nan_to_num(h, nan=500.0))
        lo_hi = window.height_range(np.nan_to_num(h, nan=500.0))
    finally:
        window.STRIP_PX = old
    nans = np.argwhere(np.isnan(h))
    assert void == (tuple(int(v) for v in nans[0]) if len(nans) else None)
    g = np.nan_to_num(h, nan=500.0)
    assert rises == (float(np.abs(np.diff(g, axis=1)).max()) if cols > 1 else 0.0,
                     float(np.abs(np.diff(g, axis=0)).max()) if rows > 1 else 0.0)
    assert lo_hi == (float(g.min()), float(g.max()))
