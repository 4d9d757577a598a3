"""The one bilinear interpolation (earth/terrain/bilinear.py): hand-computed values, scipy's
interpolator as a second computation, and the grids that blend through it agreeing."""

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from hybrid_planner.earth.terrain import bilinear
from hybrid_planner.earth.terrain.los import FREE, CeilingRaster
from hybrid_planner.earth.terrain.surface import Terrain

#: rows are v, columns u: (u, v) = (0, 0) -> 0, (1, 0) -> 10, (0, 1) -> 20, (1, 1) -> 40.
SQUARE = np.array([[0.0, 10.0], [20.0, 40.0]])


@pytest.mark.parametrize(("u", "v", "want"), [
    (0.0, 0.0, 0.0), (1.0, 0.0, 10.0), (0.0, 1.0, 20.0), (1.0, 1.0, 40.0),
    (0.5, 0.5, 17.5),     # the corners' mean
    (0.25, 0.0, 2.5),     # along the lower edge
    (1.0, 0.5, 25.0),     # along the right edge
    (2.0, 0.0, 20.0),     # past the grid: the edge cell's surface carried on
])
def test_hand_values(u, v, want):
    assert bilinear.at(SQUARE, np.array([u]), np.array([v]))[0] == pytest.approx(want, abs=1e-12)


def test_slopes_by_hand():
    i, j, fu, fv = bilinear.cell(np.array([0.5]), np.array([0.5]), SQUARE.shape)
    du, dv = bilinear.slopes(bilinear.corners(SQUARE, i, j), fu, fv)
    # d/du = 10 (1 - v) + 20 v and d/dv = 20 (1 - u) + 30 u at (0.5, 0.5)
    assert (du[0], dv[0]) == (15.0, 25.0)


def test_against_scipy_inside_and_beyond():
    rng = np.random.default_rng(4)
    grid = rng.uniform(100, 900, (7, 11))
    u = rng.uniform(-2, 12, 500)
    v = rng.uniform(-2, 8, 500)
    ref = RegularGridInterpolator((np.arange(7.0), np.arange(11.0)), grid, bounds_error=False,
                                  fill_value=None)(np.column_stack([v, u]))
    assert np.allclose(bilinear.at(grid, u, v), ref, rtol=0, atol=1e-9)


def test_plane_is_exact_everywhere():
    rows, cols = np.mgrid[0:5, 0:6].astype(float)
    plane = 3.0 + 2.0 * cols - 0.5 * rows
    u = np.linspace(-3, 9, 40)
    v = np.linspace(-3, 7, 40)
    assert np.allclose(bilinear.at(plane, u, v), 3.0 + 2.0 * u - 0.5 * v, atol=1e-12)


def test_local_grid_and_ceiling_raster_agree_to_the_bit():
    rng = np.random.default_rng(5)
    values = rng.uniform(200, 600, (9, 12))
    terrain = Terrain(x0=1.0, y0=-2.0, dx=0.09, dy=0.09, heights=values)
    ceiling = CeilingRaster(1.0, -2.0, 0.09, values.copy())
    xy = np.column_stack([rng.uniform(1.0, 1.0 + 11 * 0.09, 300),
                          rng.uniform(-2.0, -2.0 + 8 * 0.09, 300)])
    assert np.array_equal(terrain.height(xy), ceiling.at(xy))


def test_ceiling_holds_its_edge_values_outside_and_its_reach_at_a_range_edge():
    values = np.array([[300.0, 320.0], [340.0, FREE]])
    ceiling = CeilingRaster(0.0, 0.0, 1.0, values)
    # Outside the raster: the nearest edge's values (not a plane carried on).
    assert ceiling.at(np.array([[-5.0, 0.0]]))[0] == 300.0
    # In a cell with a FREE corner: the lowest reached corner, not a blend with 1e6.
    assert ceiling.at(np.array([[0.5, 0.5]]))[0] == 300.0


@pytest.mark.skipif(bilinear._native is None, reason="the C kernel is not built here")
@pytest.mark.parametrize("grid", [(0.0, 0.0, 1.0, 1.0), (-3.25, 1.5, 0.09, 0.0925)])
def test_the_c_kernel_gives_the_numpy_blend_to_the_bit(monkeypatch, grid):
    # Inside, on grid lines, beyond the edges, far beyond (past 2^63 cells), and NaN.
    rng = np.random.default_rng(7)
    values = rng.uniform(-50, 3000, (37, 53))
    x0, y0, dx, dy = grid
    u = np.r_[rng.uniform(-5, 58, 4000), np.arange(53), 1e19, -1e300, np.inf, np.nan]
    v = np.r_[rng.uniform(-5, 42, 4000), np.full(53, 36.0), 3.0, np.nan, -np.inf, 2.0]
    pts = np.stack([x0 + u * dx, y0 + v * dy], -1)
    fast = bilinear.heights_at(values, pts, grid)
    monkeypatch.setattr(bilinear, "_native", None)
    with np.errstate(invalid="ignore"):
        slow = bilinear.heights_at(values, pts, grid)
    assert np.array_equal(fast, slow, equal_nan=True)
    inside = (u >= 0) & (u <= 52) & (v >= 0) & (v <= 36)
    want = RegularGridInterpolator((np.arange(37), np.arange(53)), values)(np.c_[v, u][inside])
    assert np.allclose(fast[inside], want, rtol=0, atol=1e-9)
