"""Terrain and altitude (SPEC §6): exact segment bands against independent references, DEM
readers against known surfaces, hostile DEMs, the exact profile, the 3-D audit and bound."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import RegularGridInterpolator

import hybrid_planner as hp
from hybrid_planner.errors import InputError
from hybrid_planner.earth.frame import Origin, to_geodetic
from hybrid_planner.earth.terrain import Terrain
from hybrid_planner.earth.terrain.dem import load_terrain
from hybrid_planner.refine.solvers import SolverCache

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = Origin(46.5, 7.5, 0.0)


def dense_band(terrain: Terrain, p, q, samples: int = 200_001):
    """Lowest and highest height above the terrain of p -> q by brute force, with scipy's own
    bilinear interpolation (an independent evaluation of the same surface)."""
    ny, nx = terrain.shape
    x0, y0, x1, y1 = terrain.extent
    f = RegularGridInterpolator((np.linspace(y0, y1, ny), np.linspace(x0, x1, nx)),
                                terrain.heights, method="linear")
    t = np.linspace(0, 1, samples)
    pts = np.asarray(p)[None] + t[:, None] * (np.asarray(q) - np.asarray(p))[None]
    agl = pts[:, 2] - f(np.column_stack([pts[:, 1], pts[:, 0]]))
    return agl.min(), agl.max()


def random_terrain(rng, ny=9, nx=11, relief=300.0) -> Terrain:
    return Terrain(x0=-1.0, y0=-2.0, dx=0.25, dy=0.4, heights=rng.uniform(0, relief, (ny, nx)))


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10_000), ends=st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4),
       z=st.lists(st.floats(-100.0, 600.0), min_size=2, max_size=2))
def test_band_is_exact_against_dense_sampling(seed, ends, z):
    rng = np.random.default_rng(seed)
    terrain = random_terrain(rng)
    x0, y0, x1, y1 = terrain.extent
    p = np.array([x0 + ends[0] * (x1 - x0), y0 + ends[1] * (y1 - y0), z[0]])
    q = np.array([x0 + ends[2] * (x1 - x0), y0 + ends[3] * (y1 - y0), z[1]])
    band = terrain.band(p, q)
    lo, hi = dense_band(terrain, p, q)
    # The exact extremes bound every sample, and samples 1/200,000 apart come within the
    # surface's slope times half that spacing of them.
    slack = 2 * 300.0 * (abs(x1 - x0) + abs(y1 - y0)) / min(terrain.dx, terrain.dy) / 200_000 + 1e-9
    assert band.lowest <= lo + 1e-9 and band.lowest >= lo - slack
    assert band.highest >= hi - 1e-9 and band.highest <= hi + slack
    # ... and where it says the extreme is, the surface has that height.
    at = p + band.lowest_at * (q - p)
    assert math.isclose(at[2] - float(terrain.height(at[:2])), band.lowest, abs_tol=1e-6)


def test_band_on_a_plane_is_linear_and_hand_computed():
    # h = 100 + 20 x - 10 y (m, x y km): bilinear interpolation reproduces a plane exactly.
    xs, ys = np.arange(5) * 0.5, np.arange(4) * 0.5
    gx, gy = np.meshgrid(xs, ys)
    terrain = Terrain(0.0, 0.0, 0.5, 0.5, 100 + 20 * gx - 10 * gy)
    band = terrain.band(np.array([0.1, 0.2, 150.0]), np.array([1.9, 1.3, 180.0]))
    # AGL(t) = 150 + 30 t - (100 + 20 (0.1 + 1.8 t) - 10 (0.2 + 1.1 t)) = 50 + 5 t
    assert band.lowest == pytest.approx(50.0) and band.lowest_at == pytest.approx(0.0)
    assert band.highest == pytest.approx(55.0) and band.highest_at == pytest.approx(1.0)


def test_band_finds_the_saddle_top_inside_one_cell():
    # One cell, h = 400 u v (u, v in [0, 1]): along the diagonal h = 400 t^2 ... and along the
    # anti-diagonal u = t, v = 1 - t, h = 400 t (1 - t), a ridge of 100 m at t = 1/2 that
    # neither end sees.
    terrain = Terrain(0.0, 0.0, 1.0, 1.0, np.array([[0.0, 0.0], [0.0, 400.0]]))
    band = terrain.band(np.array([0.0, 1.0, 150.0]), np.array([1.0, 0.0, 150.0]))
    assert band.lowest == pytest.approx(50.0) and band.lowest_at == pytest.approx(0.5)


def test_a_ridge_between_qgc_samples_fails_the_exact_audit_only():
    """QGroundControl samples the terrain every 30 m: a 5 m wide ridge between two samples
    is invisible to it, never to the exact band."""
    from hybrid_planner.space.altitude import segment_altitudes

    xs = np.arange(0, 0.3001, 0.005)  # 5 m cells along 300 m
    h = np.zeros((2, len(xs)))
    h[:, 3] = 200.0  # a 200 m spike at x = 15 m, between the samples at 0 and 30 m
    terrain = Terrain(0.0, 0.0, 0.005, 0.01, h)
    row = segment_altitudes(terrain, np.array([[0.0, 0.005, 100.0], [0.3, 0.005, 100.0]]))[0]
    assert row.qgc_lowest_agl == pytest.approx(100.0)  # what QGC sees: clear
    assert row.lowest_agl == pytest.approx(-100.0)  # what it flies into
    assert row.lowest_at_km == pytest.approx(0.015)


def test_gradient_is_the_surface_derivative():
    rng = np.random.default_rng(3)
    terrain = random_terrain(rng)
    pts = rng.uniform([-0.9, -1.9], [1.4, 1.1], size=(50, 2))
    g = terrain.gradient(pts)
    e = 1e-7
    num = np.column_stack([(terrain.height(pts + [e, 0]) - terrain.height(pts - [e, 0])) / (2 * e),
                           (terrain.height(pts + [0, e]) - terrain.height(pts - [0, e])) / (2 * e)])
    assert np.allclose(g, num, atol=1e-4)


# --- DEM readers -----------------------------------------------------------------------------


def _geotiff(path: Path, heights, transform, crs="EPSG:4326", nodata=None, units="m"):
    import rasterio

    with rasterio.open(path, "w", driver="GTiff", height=heights.shape[0],
                       width=heights.shape[1], count=1, dtype=str(heights.dtype), crs=crs,
                       transform=transform, nodata=nodata) as dst:
        dst.write(heights, 1)
        if units:
            dst.set_band_unit(1, units)
    return path


def _plane_lonlat(lon, lat):
    return 500.0 + 2000.0 * (lon - 7.5) + 3000.0 * (lat - 46.5)


def test_geotiff_lonlat_plane_resamples_exactly(tmp_path):
    from rasterio.transform import from_origin

    step = 1 / 1200  # 3 arc-seconds
    lons = 7.4 + step / 2 + step * np.arange(240)
    lats = 46.6 - step / 2 - step * np.arange(240)
    glon, glat = np.meshgrid(lons, lats)
    p = _geotiff(tmp_path / "plane.tif", _plane_lonlat(glon, glat).astype("float32"),
                 from_origin(7.4, 46.6, step, step))
    terrain = load_terrain(p, [[-3, -3], [3, 3]], ORIGIN)
    pts = np.random.default_rng(0).uniform(-3, 3, size=(200, 2))
    lat, lon = to_geodetic(pts, ORIGIN)
    # Bilinear between nodes of a plane in lon/lat: exact up to the local frame's curvature.
    assert np.allclose(terrain.height(pts), _plane_lonlat(lon, lat), atol=0.05)


def test_geotiff_projected_crs_places_the_raster(tmp_path):
    """A GeoTIFF in UTM (EPSG:32632): a plane in easting; local points map through lon/lat
    into UTM (pyproj) and must land on the plane."""
    from pyproj import Transformer
    from rasterio.transform import from_origin

    to_utm = Transformer.from_crs(4326, 32632, always_xy=True)
    e0, n0 = to_utm.transform(7.5, 46.5)
    size = 30.0
    cols = rows = 300
    west, north = e0 - cols * size / 2, n0 + rows * size / 2
    east = west + size / 2 + size * np.arange(cols)
    heights = np.tile(800.0 + 0.05 * (east - e0), (rows, 1)).astype("float32")
    p = _geotiff(tmp_path / "utm.tif", heights, from_origin(west, north, size, size),
                 crs="EPSG:32632")
    terrain = load_terrain(p, [[-3, -3], [3, 3]], ORIGIN)
    pts = np.random.default_rng(1).uniform(-3, 3, size=(200, 2))
    lat, lon = to_geodetic(pts, ORIGIN)
    e, _ = to_utm.transform(lon, lat)
    assert np.allclose(terrain.height(pts), 800.0 + 0.05 * (e - e0), atol=0.05)


def test_srtm_hgt_tile_reads_its_window(tmp_path):
    side = 1201
    step = 1 / 1200
    lats = 47 - step * np.arange(side)
    lons = 7 + step * np.arange(side)
    glon, glat = np.meshgrid(lons, lats)
    h = np.round(_plane_lonlat(glon, glat)).astype(">i2")
    p = tmp_path / "N46E007.hgt"
    h.tofile(p)
    terrain = load_terrain(p, [[-2, -2], [2, 2]], ORIGIN)
    pts = np.random.default_rng(2).uniform(-2, 2, size=(100, 2))
    lat, lon = to_geodetic(pts, ORIGIN)
    assert np.allclose(terrain.height(pts), _plane_lonlat(lon, lat), atol=1.0)  # int16 rounding


def test_npz_row_order_is_settled_by_the_edges(tmp_path):
    """Row 0 at ymin (the Jacksboro sample's layout, ymin north of ymax) and the flipped
    layout give the same terrain."""
    rows, cols = 120, 140
    step = 1 / 1200
    west, north = 7.44, 46.55
    lons = west + step / 2 + step * np.arange(cols)
    lats = north - step / 2 - step * np.arange(rows)
    glon, glat = np.meshgrid(lons, lats)
    z = _plane_lonlat(glon, glat)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    np.savez(a, elevation=z, xmin=west, xmax=west + cols * step, ymin=north,
             ymax=north - rows * step, dx=step, dy=step)
    np.savez(b, elevation=z[::-1], xmin=west, xmax=west + cols * step, ymin=north - rows * step,
             ymax=north)
    ta, tb = (load_terrain(f, [[-1.5, -1.5], [1.5, 1.5]], ORIGIN) for f in (a, b))
    pts = np.random.default_rng(4).uniform(-1.5, 1.5, size=(100, 2))
    lat, lon = to_geodetic(pts, ORIGIN)
    assert np.allclose(ta.height(pts), _plane_lonlat(lon, lat), atol=0.05)
    assert np.allclose(tb.height(pts), ta.height(pts), atol=1e-9)


def test_jacksboro_geotiff_matches_matplotlibs_sample(tmp_path):
    """The committed conversion holds the sample's heights, north-up at its edges, and reads
    like the sample read as an .npz directly (the reader's own row-order rule)."""
    import rasterio
    from matplotlib.cbook import get_sample_data

    dem = get_sample_data("jacksboro_fault_dem.npz")
    tif = ROOT / "scenarios/terrain/jacksboro.tif"
    with rasterio.open(tif) as ds:
        assert np.array_equal(ds.read(1), dem["elevation"])
        assert ds.bounds.top == pytest.approx(float(dem["ymin"]))
        assert ds.bounds.left == pytest.approx(float(dem["xmin"]))
    npz = tmp_path / "j.npz"
    np.savez(npz, **{k: dem[k] for k in dem.files})
    origin = Origin(36.5896, -84.2458, 0.0)
    a = load_terrain(tif, [[-5, -5], [5, 5]], origin)
    b = load_terrain(npz, [[-5, -5], [5, 5]], origin)
    # The .npz's pixel size comes from its edges, the GeoTIFF's from its stored transform:
    # they differ in the last digits, a third of a millimetre of height here.
    assert np.abs(a.heights - b.heights).max() < 1e-3


@pytest.mark.parametrize("case, reason", [
    ("outside", "does not cover the scenario's bounds"),
    ("voids", "has voids"),
    ("nocrs", "has no CRS"),
    ("furlongs", "heights are in 'furlong'"),
    ("huge", "cannot be metres"),
    ("garbage", "not a readable GeoTIFF"),
    ("badhgt", "neither a 1\""),
    ("hgtname", "named by its south-west corner"),
    ("npzkeys", "missing"),
])
def test_hostile_dems_are_refused_with_one_line(tmp_path, case, reason):
    from rasterio.transform import from_origin

    step = 1 / 1200
    good = np.full((240, 240), 500.0, "float32")
    t = from_origin(7.4, 46.6, step, step)
    if case == "outside":
        p = _geotiff(tmp_path / "x.tif", good, from_origin(8.4, 46.6, step, step))
    elif case == "voids":
        bad = good.copy()
        bad[100:110, 100:110] = -9999
        p = _geotiff(tmp_path / "x.tif", bad, t, nodata=-9999)
    elif case == "nocrs":
        p = _geotiff(tmp_path / "x.tif", good, t, crs=None)
    elif case == "furlongs":
        p = _geotiff(tmp_path / "x.tif", good, t, units="furlong")
    elif case == "huge":
        p = _geotiff(tmp_path / "x.tif", good * 100, t)
    elif case == "garbage":
        p = tmp_path / "x.tif"
        p.write_bytes(b"II*\x00not really a tiff")
    elif case == "badhgt":
        p = tmp_path / "N46E007.hgt"
        p.write_bytes(b"\x00" * 1000)
    elif case == "hgtname":
        p = tmp_path / "alps.hgt"
        p.write_bytes(b"\x00" * (1201 * 1201 * 2))
    else:
        p = tmp_path / "x.npz"
        np.savez(p, elevation=good)
    with pytest.raises(InputError) as err:
        load_terrain(p, [[-3, -3], [3, 3]], ORIGIN)
    assert reason in err.value.line() and "\n" not in err.value.line()


# --- scenarios, the profile, the audit, the bound -------------------------------------------


def hill_scenario(tmp_path: Path, extra: str = "", altitude: str | None = None) -> Path:
    """A Gaussian hill (800 m over a 300 m plain) between S and T, a radar beside it."""
    from rasterio.transform import from_origin

    step = 1 / 1200
    west, north = 7.39, 46.58
    lons = west + step / 2 + step * np.arange(264)
    lats = north - step / 2 - step * np.arange(200)
    glon, glat = np.meshgrid(lons, lats)
    dx = (glon - 7.5) * 76.6
    dy = (glat - 46.5) * 111.2
    h = 300.0 + 500.0 * np.exp(-(dx ** 2 + dy ** 2) / 2.0)
    _geotiff(tmp_path / "hill.tif", h.astype("float32"), from_origin(west, north, step, step))
    alt = altitude or "min_agl = 30.0\nmax_agl = 150.0\nmax_climb_deg = 12.0\nmax_descent_deg = 12.0"
    text = f"""name = "hill"
start = [-6.0, -1.0]
goal = [6.0, 1.5]
bounds = [[-7.0, -6.0], [7.0, 6.0]]
{extra}
[[threats]]
name = "Radar"
kind = "radar"
center = [0.0, -4.0]
radius = 1.5
strength = 10.0

[constraints]
min_segment_length = 0.2
max_track_length = 40.0
clearance_margin = 0.1

[planner]
segments = 12
swarm = 40
iterations = 40

[geo]
origin = [46.5, 7.5, 0.0]

[terrain]
dem = "hill.tif"

[altitude]
{alt}
"""
    path = tmp_path / "hill.toml"
    path.write_text(text)
    return path


def test_scenario_terrain_section_errors(tmp_path):
    path = hill_scenario(tmp_path)
    text = path.read_text()
    for old, new, reason in [
        ('dem = "hill.tif"', 'dem = "none.tif"', "no such file"),
        ("max_agl = 150.0", "max_agl = 20.0", "must exceed min_agl"),
        ("[geo]\norigin = [46.5, 7.5, 0.0]", "", "needs [geo] origin"),
        ("[terrain]\ndem = \"hill.tif\"", "", "needs a [terrain] section"),
        ("max_climb_deg = 12.0", "max_climb_deg = 0.0", "must be > 0"),
    ]:
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace(old, new))
        with pytest.raises(InputError) as err:
            hp.load_scenario(bad)
        assert reason in err.value.line()


def test_profile_over_the_hill_holds_the_band_exactly(tmp_path):
    from hybrid_planner.refine.profile import lift
    from hybrid_planner.earth.terrain import terrain_of

    sc = hp.load_scenario(hill_scenario(tmp_path, altitude="min_agl = 30.0\nmax_agl = 600.0"))
    terrain = terrain_of(sc)
    xy = np.linspace(sc.start, sc.goal, 13)
    prof = lift(sc, terrain, xy)
    assert prof.status is hp.Status.OPTIMAL
    bands = terrain.bands(prof.nodes)
    assert min(b.lowest for b in bands) >= 30.0 - 1e-6
    # The band's floor binds somewhere (it is the optimum, not merely feasible): a line over
    # the hill at the lowest admissible height touches the terrain + 30 m.
    assert min(b.lowest for b in bands) == pytest.approx(30.0, abs=0.05)
    audit = hp.audit_track(sc, prof.nodes)
    assert not [c for c in audit.failures() if c.constraint in ("min_agl", "max_agl")]


def test_audit_names_the_segment_that_dips_below_the_band(tmp_path):
    sc = hp.load_scenario(hill_scenario(tmp_path))
    from hybrid_planner.earth.terrain import end_heights
    from hybrid_planner.earth.terrain import terrain_of

    zs, zt = end_heights(sc, terrain_of(sc))
    nodes = np.column_stack([np.linspace(sc.start, sc.goal, 13), np.linspace(zs, zt, 13)])
    audit = hp.audit_track(sc, nodes)  # a level line through an 800 m hill
    bad = [c for c in audit.failures() if c.constraint == "min_agl"]
    assert bad and not audit.passed
    assert bad[0].value < 0  # inside the hill
    with pytest.raises(ValueError, match=r"\(k, 3\)"):
        hp.audit_track(sc, nodes[:, :2])


@pytest.mark.slow
def test_plan_over_the_hill_passes_and_is_reproducible(tmp_path):
    sc = hp.load_scenario(hill_scenario(tmp_path))
    a, b = hp.plan(sc, seed=3), hp.plan(sc, seed=3)
    assert a.final.audit.passed
    # The search is bit for bit; cvxpy's first solve of a shape and its cached re-solves
    # differ in the last bits, which the refinement may carry to a micrometre.
    assert np.array_equal(a.stages[0].nodes, b.stages[0].nodes)
    assert np.allclose(a.final.nodes, b.final.nodes, rtol=0, atol=1e-6)
    assert a.final.nodes.shape[1] == 3
    rows = a.final.audit.altitudes
    assert min(r.lowest_agl for r in rows) >= 30.0 - 1e-3
    assert max(r.highest_agl for r in rows) <= 150.0 + 1e-3
    assert max(abs(r.climb_deg) for r in rows) <= 12.0 + 1e-4
    # The bound: no track is shorter than sqrt(L*^2 + dz^2), and J is not below its bound.
    lb = a.lower_bound
    assert lb.track_length <= a.final.audit.track_length + 1e-9
    assert 0.0 <= a.gap < 1.0


def test_plan_command_writes_a_3d_report(tmp_path):
    from hybrid_planner.cli.main import main

    path = hill_scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out), "--seed", "2"]) == 0
    data = json.loads((out / "result.json").read_text())
    assert len(data["stages"][-1]["nodes"][0]) == 3
    assert data["lower_bound_length"] <= data["stages"][-1]["audit"]["track_length"]
    report = (out / "report.md").read_text()
    assert "Elevation profile" in report and "QGC 30 m" in report
    assert (out / "profile.svg").exists()
    header = (out / "waypoints.csv").read_text().splitlines()[0]
    assert header.endswith("amsl_m,agl_m,climb_deg")
    # The result audits again from its file, altitudes and all.
    assert main(["audit", str(out / "result.json"), "--quiet"]) == 0


# --- exports with altitudes -----------------------------------------------------------------


@pytest.fixture(scope="module")
def hill_result(tmp_path_factory):
    from hybrid_planner.cli.main import main

    d = tmp_path_factory.mktemp("hill")
    path = hill_scenario(d)
    assert main(["plan", str(path), "--out", str(d / "out"), "--seed", "1"]) == 0
    return d, path, json.loads((d / "out" / "result.json").read_text())


@pytest.mark.slow
@pytest.mark.parametrize("fmt, ext", [("qgc", "plan"), ("geojson", "geojson"), ("kml", "kml"),
                                      ("wpl", "waypoints")])
def test_3d_exports_read_back_within_a_decimetre(hill_result, fmt, ext):
    from hybrid_planner.cli.main import main
    from hybrid_planner.interop.trackio import audit_file, read_track

    d, path, data = hill_result
    out = d / f"track.{ext}"
    assert main(["export", str(d / "out" / "result.json"), "--format", fmt, "--out", str(out)]) == 0
    sc = hp.load_scenario(path)
    track = read_track(out, scenario=sc if fmt == "wpl" else None)
    planned = np.array(data["stages"][-1]["nodes"])
    assert track.nodes.shape == planned.shape
    assert np.abs(track.nodes[:, :2] - planned[:, :2]).max() < 1e-6  # km
    assert np.abs(track.nodes[:, 2] - planned[:, 2]).max() <= 0.1  # m
    assert audit_file(track, sc if fmt == "wpl" else None).passed


def test_qgc_3d_items_are_in_terrain_altitude_mode(hill_result):
    from hybrid_planner.cli.main import main
    from hybrid_planner.earth.terrain import terrain_of

    d, path, data = hill_result
    out = d / "modes.plan"
    assert main(["export", str(d / "out" / "result.json"), "--format", "qgc", "--out", str(out)]) == 0
    plan = json.loads(out.read_text())
    items = plan["mission"]["items"]
    terrain = terrain_of(hp.load_scenario(path))
    planned = np.array(data["stages"][-1]["nodes"])
    assert items[0]["command"] == 22  # take-off at S to its altitude
    for item, node in zip(items, planned):
        assert item["AltitudeMode"] == 3 and item["frame"] == 0
        assert item["params"][6] == pytest.approx(node[2], abs=1e-3)
        assert item["AMSLAltAboveTerrain"] == item["params"][6]
        assert item["Altitude"] == pytest.approx(node[2] - float(terrain.height(node[:2])), abs=2e-3)


def test_a_waypoint_lowered_in_the_file_fails_the_band(hill_result):
    """A planner edits the exported .plan and lowers WP 5 by 200 m: the audit reads the
    file's altitudes, so it fails, naming the segments that dip."""
    from hybrid_planner.cli.main import main
    from hybrid_planner.interop.trackio import audit_file, read_track

    d, path, data = hill_result
    out = d / "edited.plan"
    assert main(["export", str(d / "out" / "result.json"), "--format", "qgc", "--out", str(out)]) == 0
    plan = json.loads(out.read_text())
    item = plan["mission"]["items"][5]
    item["params"][6] -= 200.0
    item["AMSLAltAboveTerrain"] = item["params"][6]
    out.write_text(json.dumps(plan))
    audit = audit_file(read_track(out))
    assert not audit.passed
    assert {c.constraint for c in audit.failures()} & {"min_agl", "max_descent_angle",
                                                       "max_climb_angle"}


def test_a_height_lowered_as_qgc_shows_it_fails_though_the_amsl_is_kept(hill_result):
    """In AltitudeMode 3 QGC's editor shows `Altitude` (above the terrain) and computes the
    AMSL altitude again from it with its own terrain: lowering only `Altitude` (the AMSL in
    params[6] left as it was) must fail the audit, not pass on the hidden number."""
    from hybrid_planner.cli.main import main
    from hybrid_planner.interop.trackio import audit_file, read_track

    d, path, data = hill_result
    out = d / "shown.plan"
    assert main(["export", str(d / "out" / "result.json"), "--format", "qgc", "--out", str(out)]) == 0
    assert read_track(out).shown_heights is None  # as exported, shown and flown agree
    plan = json.loads(out.read_text())
    item = plan["mission"]["items"][5]
    item["Altitude"] -= 200.0
    out.write_text(json.dumps(plan))
    track = read_track(out)
    assert np.abs(track.nodes[:, 2] - np.array(data["stages"][-1]["nodes"])[:, 2]).max() <= 0.1
    audit = audit_file(track)
    assert not audit.passed
    failed = [c for c in audit.failures() if "altitudes the file shows" in c.item]
    assert failed and {c.constraint for c in failed} & {"min_agl", "max_descent_angle",
                                                        "max_climb_angle"}


def test_a_2d_track_against_a_3d_scenario_is_refused(hill_result, tmp_path, capsys):
    from hybrid_planner.cli.main import main

    d, path, data = hill_result
    csv = tmp_path / "flat.csv"
    csv.write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y, _ in data["stages"][-1]["nodes"]))
    assert main(["audit", str(csv), "--scenario", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs altitudes" in err[0]


def test_a_window_beyond_the_limit_is_refused_not_read(tmp_path, monkeypatch):
    from hybrid_planner.earth.terrain import dem

    monkeypatch.setattr(dem, "MAX_WINDOW", 1000)
    from rasterio.transform import from_origin

    step = 1 / 1200
    p = _geotiff(tmp_path / "big.tif", np.full((240, 240), 500.0, "float32"),
                 from_origin(7.4, 46.6, step, step))
    with pytest.raises(InputError, match="more than 1,000"):
        load_terrain(p, [[-3, -3], [3, 3]], ORIGIN)


@pytest.mark.slow
def test_generate_terrain_writes_certified_scenarios_that_plan(tmp_path):
    from hybrid_planner.cli.main import main

    out = tmp_path / "suite"
    assert main(["generate", "--terrain", "--count", "2", "--seed", "5", "--out", str(out)]) == 0
    files = sorted(out.glob("*.toml"))
    assert len(files) == 2 and all(f.with_suffix(".tif").exists() for f in files)
    for f in files:
        sc = hp.load_scenario(f)  # the DEM is named relative to the scenario
        assert sc.three_d and sc.altitude.max_climb_deg == 12.0
        assert hp.plan(sc, seed=1).final.audit.passed


def test_import_with_a_dem_makes_a_3d_scenario_or_refuses_one_that_does_not_cover(
        hill_result, tmp_path, capsys):
    from hybrid_planner.cli.main import main

    d, path, data = hill_result
    plan = d / "for-import.plan"
    assert main(["export", str(d / "out" / "result.json"), "--format", "qgc", "--out", str(plan)]) == 0
    # A flat mission (its carried scenario stripped, as another tool would write it) over the DEM.
    flat = json.loads(plan.read_text())
    flat.pop("hybrid_planner")
    for item in flat["mission"]["items"]:
        item["frame"], item["params"][6], item["AltitudeMode"] = 3, 100.0, 1
    src = tmp_path / "flat.plan"
    src.write_text(json.dumps(flat))
    out = tmp_path / "imported.toml"
    # Its waypoints stay via points over terrain, the segments the planner's to choose.
    kept = tmp_path / "kept.toml"
    assert main(["import", str(src), "--out", str(kept), "--dem", str(d / "hill.tif"),
                 "--band", "30-150", "--climb", "12"]) == 0
    with_via = hp.load_scenario(kept)
    waypoints = sum(it["command"] == 16 for it in flat["mission"]["items"])
    assert with_via.three_d and len(with_via.via) == waypoints - 1  # the last is T
    assert with_via.planner.auto_segments and 'segments = "auto"' in kept.read_text()
    assert main(["import", str(src), "--out", str(out), "--dem", str(d / "hill.tif"),
                 "--band", "30-150", "--climb", "12", "--no-via"]) == 0
    sc = hp.load_scenario(out)
    assert sc.three_d and sc.altitude.min_agl == 30.0 and not sc.via
    assert "hill.tif" in out.read_text() and not Path(out.read_text().split('dem = "')[1].split('"')[0]).is_absolute()
    # A DEM that does not cover the airspace: one line, exit 2, nothing written.
    from rasterio.transform import from_origin

    far = _geotiff(tmp_path / "far.tif", np.full((50, 50), 400.0, "float32"),
                   from_origin(20.0, 10.0, 1 / 1200, 1 / 1200))
    bad = tmp_path / "bad.toml"
    capsys.readouterr()
    assert main(["import", str(src), "--out", str(bad), "--dem", str(far), "--no-via"]) == 2
    assert not bad.exists()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not cover" in err[0]


def test_the_html_profile_names_each_node_on_hover(hill_result):
    d, path, data = hill_result
    html = (d / "out" / "report.html").read_text()
    assert html.count('<g id="node-') == len(data["stages"][-1]["nodes"])
    assert "m above the terrain" in html


def test_altitude_genes_keep_every_node_in_the_band_and_round_trip(tmp_path):
    from hybrid_planner.earth.terrain import terrain_of
    from hybrid_planner.space.track import make_encoding

    sc = hp.load_scenario(hill_scenario(tmp_path))
    enc = make_encoding(sc)
    rng = np.random.default_rng(0)
    x = rng.uniform(enc.lower, enc.upper, size=(50, enc.dimension))
    nodes = enc.decode(x)
    agl = nodes[:, 1:-1, 2] - terrain_of(sc).height(nodes[:, 1:-1, :2])
    assert (agl >= 30.0 - 1e-9).all() and (agl <= 150.0 + 1e-9).all()
    assert np.allclose(enc.encode(nodes), x, atol=1e-9)
    xs, ys = enc.decode_xy(x)
    assert np.array_equal(xs, nodes[..., 0]) and np.array_equal(ys, nodes[..., 1])


def test_a_3d_mission_item_without_an_altitude_is_refused_by_name(hill_result, tmp_path, capsys):
    from hybrid_planner.cli.main import main

    d, path, data = hill_result
    out = tmp_path / "noalt.plan"
    assert main(["export", str(d / "out" / "result.json"), "--format", "qgc", "--out", str(out)]) == 0
    plan = json.loads(out.read_text())
    plan["mission"]["items"][3]["params"][6] = None
    out.write_text(json.dumps(plan))
    capsys.readouterr()
    assert main(["audit", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mission.items[3]" in err[0] and "no altitude" in err[0]


@pytest.mark.parametrize("fmt, ext", [("geojson", "geojson"), ("kml", "kml")])
def test_a_waypoint_lowered_only_where_it_is_shown_fails(hill_result, fmt, ext):
    """QGIS or Google Earth moves a waypoint's Point 150 m down and leaves the LineString: the
    audit judges what is shown too (issue 17's class, in altitude)."""
    import re

    from hybrid_planner.cli.main import main
    from hybrid_planner.interop.trackio import audit_file, read_track

    d, path, data = hill_result
    out = d / f"shown-low.{ext}"
    assert main(["export", str(d / "out" / "result.json"), "--format", fmt, "--out", str(out)]) == 0
    if fmt == "geojson":
        doc = json.loads(out.read_text())
        wp = next(f for f in doc["features"] if f["properties"].get("name") == "WP4")
        wp["geometry"]["coordinates"][2] -= 150.0
        out.write_text(json.dumps(doc))
    else:
        text = out.read_text()
        m = re.search(r"<name>WP4</name>(?:(?!</Placemark>).)*?<Point><altitudeMode>absolute"
                      r"</altitudeMode><coordinates>([^,]+),([^,]+),([^<]+)</coordinates>", text)
        assert m
        low = f"{m.group(1)},{m.group(2)},{float(m.group(3)) - 150.0:.3f}"
        out.write_text(text.replace(m.group(0), m.group(0).replace(
            f"{m.group(1)},{m.group(2)},{m.group(3)}", low)))
    audit = audit_file(read_track(out))
    assert not audit.passed
    bad = [c for c in audit.failures() if c.constraint == "shown_waypoints"]
    assert bad and "-150.000 m" in bad[0].item


@pytest.mark.slow
def test_the_profile_straight_to_clarabel_is_the_cvxpy_profile(monkeypatch):
    # Two statements of one convex problem (the triplets handed to Clarabel, and cvxpy's):
    # the same altitudes, on tracks that hold the band and on ones that cannot (then both
    # give cvxpy's least excess).
    import hybrid_planner.refine.profile as profile
    from hybrid_planner.earth.terrain import terrain_of

    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    terrain = terrain_of(sc)
    res = hp.plan(sc, seed=2)
    tracks = [st.nodes for c in res.candidates for st in c.stages.values()]
    direct = [profile.lift(sc, terrain, t) for t in tracks]
    monkeypatch.setattr(profile, "_direct", lambda *a, **k: None)
    stated = [profile.lift(sc, terrain, t) for t in tracks]
    assert {p.status for p in direct} >= {hp.Status.OPTIMAL}
    for a, b in zip(direct, stated):
        assert a.status == b.status
        assert np.abs(a.nodes[:, 2] - b.nodes[:, 2]).max() < 1e-4  # m


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10**6), st.integers(3, 400), st.booleans(), st.booleans())
def test_the_profiles_hull_is_qhulls(seed, count, upper, lattice):
    # The profile keeps the band at the hull of each segment's terrain points; the hull's
    # vertices (pre-filtered, then the monotone chain) against scipy's qhull. `lattice` puts
    # the points on a coarse grid, so that many are collinear and share heights.
    from scipy.spatial import ConvexHull

    from hybrid_planner.refine.profile import _hull

    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0, 1, count))
    t[0], t[-1] = 0.0, 1.0
    t = np.unique(np.round(t * 40) / 40) if lattice else np.unique(t)
    h = np.round(rng.uniform(0, 8, len(t))) if lattice else rng.normal(0, 50, len(t))
    got = _hull(t, h, upper)
    sign = 1.0 if upper else -1.0
    assert got[0] == 0 and got[-1] == len(t) - 1 and np.all(np.diff(got) > 0)
    # Every point lies on or under (over, for the lower hull) the hull's polyline ...
    line = np.interp(t, t[got], h[got])
    assert np.all(sign * (h - line) <= 1e-9)
    # ... and its inner vertices are qhull's vertices strictly inside the t range.
    if len(t) >= 3 and np.ptp(h) > 0:
        pts = np.column_stack([t, h])
        try:
            qh = set(ConvexHull(pts).vertices.tolist())
        except Exception:  # all points collinear: no 2-D hull, so no inner vertex
            qh = set()
        inner = [k for k in qh if 0 < k < len(t) - 1
                 and sign * (h[k] - np.interp(t[k], t[got], h[got])) >= -1e-9]
        assert set(got[1:-1].tolist()) == set(inner)


def _own_jacksboro(folder: Path) -> Path:
    """jacksboro.toml with its DEM copied beside it, named relatively."""
    import shutil

    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(ROOT / "scenarios" / "terrain" / "jacksboro.tif", folder / "jacksboro.tif")
    text = (ROOT / "scenarios" / "jacksboro.toml").read_text()
    (folder / "jacksboro.toml").write_text(text.replace('dem = "terrain/jacksboro.tif"',
                                                        'dem = "jacksboro.tif"'))
    return folder / "jacksboro.toml"


@pytest.mark.slow
def test_a_report_handed_on_with_its_dem_is_judged_over_the_terrain_it_was_planned_over(
        tmp_path, capsys):
    # result.json names the DEM by its absolute path and carries its SHA-256: moved to another
    # folder (another machine) with the DEM beside it, it audits as before; with another DEM
    # of that name beside it (the same file, every height 1 m up), or none, exit 2 naming why.
    import shutil

    import rasterio

    from hybrid_planner.cli.main import main

    scenario = _own_jacksboro(tmp_path / "a")
    assert main(["plan", str(scenario), "--out", str(tmp_path / "a" / "out")]) == 0
    carried = json.loads((tmp_path / "a" / "out" / "result.json").read_text())
    digest = carried["scenario_definition"]["terrain"]["sha256"]
    assert len(digest) == 64
    moved = tmp_path / "b"
    moved.mkdir()
    shutil.copy(tmp_path / "a" / "out" / "result.json", moved / "result.json")
    (tmp_path / "a" / "jacksboro.tif").rename(moved / "jacksboro.tif")
    capsys.readouterr()
    assert main(["audit", str(moved / "result.json")]) == 0
    assert "audit PASSED" in capsys.readouterr().out
    with rasterio.open(moved / "jacksboro.tif") as src:
        profile, heights = src.profile, src.read(1)
    with rasterio.open(moved / "jacksboro.tif", "w", **profile) as dst:
        dst.write(heights + 1, 1)
    assert main(["audit", str(moved / "result.json")]) == 2
    err = capsys.readouterr().err
    assert "terrain.sha256" in err and "not the DEM this was planned over" in err
    (moved / "jacksboro.tif").unlink()
    assert main(["audit", str(moved / "result.json")]) == 2
    err = capsys.readouterr().err
    assert "terrain.dem" in err and "no such file (nor 'jacksboro.tif' beside it)" in err
    # A result.json without the digest (written before it was carried) names only its path:
    # a DEM of that name beside it is not taken on trust.
    shutil.copy(ROOT / "scenarios" / "terrain" / "jacksboro.tif", moved / "jacksboro.tif")
    del carried["scenario_definition"]["terrain"]["sha256"]
    (moved / "result.json").write_text(json.dumps(carried))
    assert main(["audit", str(moved / "result.json")]) == 2
    err = capsys.readouterr().err
    assert "terrain.dem" in err and "no such file" in err and "beside" not in err


def test_the_content_hash_counts_a_dem_by_its_bytes_not_its_path(tmp_path):
    one = hp.load_scenario(_own_jacksboro(tmp_path / "one"))
    two = hp.load_scenario(_own_jacksboro(tmp_path / "two"))
    assert one.terrain.dem != two.terrain.dem
    assert one.content_hash() == two.content_hash()
    import rasterio

    with rasterio.open(ROOT / "scenarios" / "terrain" / "jacksboro.tif") as src:
        profile, heights = src.profile, src.read(1)
    heights[0, 0] += 1  # one height of one corner
    with rasterio.open(tmp_path / "other.tif", "w", **profile) as dst:
        dst.write(heights, 1)
    text = (tmp_path / "two" / "jacksboro.toml").read_text()
    (tmp_path / "two" / "jacksboro.toml").write_text(
        text.replace('dem = "jacksboro.tif"', f'dem = "{tmp_path / "other.tif"}"'))
    assert hp.load_scenario(tmp_path / "two" / "jacksboro.toml").content_hash() != one.content_hash()
    bad = text.replace('dem = "jacksboro.tif"', 'dem = "jacksboro.tif"\nsha256 = "abc"')
    (tmp_path / "two" / "jacksboro.toml").write_text(bad)
    with pytest.raises(InputError, match="terrain.sha256"):
        hp.load_scenario(tmp_path / "two" / "jacksboro.toml")


@pytest.mark.slow
def test_terrain_linearised_convex_stage_passes_and_lowers_jacksboro_j():
    # Over the DEM's own surface (issue 25): 38.98 against 39.34 (over the resampled copy it
    # was 37.1 against 39.05; bench_terrain.py --convex-ablation).
    from hybrid_planner.refine.convex import ConvexSettings

    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    default = hp.plan(sc, seed=1)
    linearised = hp.plan(sc, seed=1, settings=hp.PlanSettings(
        convex=ConvexSettings(terrain=True)))
    convex = linearised.stages[1]
    assert "terrain linearised" in convex.message
    assert "terrain linearised" not in default.stages[1].message
    # Its own track passes the exact audit (band at every point, climb, clearance), as does
    # the plan's final one, at a lower J than the default chain's.
    assert convex.audit.passed and linearised.final.audit.passed
    assert linearised.final.cost < default.final.cost * (1 - 0.005)
    assert linearised.lower_bound.cost < linearised.final.cost


def test_terrain_convex_setting_leaves_a_flat_plan_as_it_is():
    from hybrid_planner.refine.convex import ConvexSettings

    sc = hp.load_scenario()
    a = hp.plan(sc, seed=2)
    b = hp.plan(sc, seed=2, settings=hp.PlanSettings(convex=ConvexSettings(terrain=True)))
    assert np.array_equal(a.final.nodes, b.final.nodes)
    assert "terrain" not in b.stages[1].message


@pytest.fixture(scope="module")
def jacksboro_start():
    """Jacksboro and the start the 3-D convex stage refines in a plan (the terrain seed)."""
    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    r = hp.plan(sc, seed=1)
    return sc, r.candidates[r.winner].coarse.nodes, r.final.audit.track_length


@pytest.mark.slow
def test_terrain_convex_stage_holds_a_minimum_track_length(jacksboro_start):
    # Held on the horizontal length, so the exact profile after it cannot undo it.
    import dataclasses

    from hybrid_planner.refine.common import RefineProblem
    from hybrid_planner.refine.convex3d import refine_convex3d

    sc, start, length = jacksboro_start
    longer = dataclasses.replace(sc, constraints=dataclasses.replace(
        sc.constraints, min_track_length=length * 1.05))
    out = refine_convex3d(RefineProblem.from_scenario(longer), start)
    audit = hp.audit_track(longer, out.nodes)
    assert audit.passed, [c.constraint for c in audit.failures()]
    assert audit.track_length >= length * 1.05


def test_terrain_convex_stage_turns_off_the_heading_within_the_limit(jacksboro_start):
    import dataclasses

    from hybrid_planner.refine.common import RefineProblem
    from hybrid_planner.refine.convex3d import refine_convex3d

    sc, start, _ = jacksboro_start
    d = start[1, :2] - start[0, :2]
    heading = (float(-d[1]), float(d[0]))  # 90 degrees off the start's first segment
    headed = dataclasses.replace(sc, heading=heading)
    out = refine_convex3d(RefineProblem.from_scenario(headed), start)
    u = out.nodes[1, :2] - out.nodes[0, :2]
    turn = math.degrees(math.acos(np.dot(u, heading) / np.linalg.norm(u) / np.hypot(*heading)))
    assert turn <= sc.constraints.max_turn_angle_deg + 1e-6
    assert hp.audit_track(headed, out.nodes).passed


@pytest.mark.slow
def test_a_3d_plan_holds_a_minimum_track_length(jacksboro_start):
    # The 3-D NLP held L_max but not L_min: with L_min 2% above the free track's length the
    # plan failed min_track_length; now the NLP holds it on the horizontal length.
    import dataclasses

    sc, _, length = jacksboro_start
    longer = dataclasses.replace(sc, constraints=dataclasses.replace(
        sc.constraints, min_track_length=length * 1.02))
    r = hp.plan(longer, seed=1)
    assert r.final.audit.passed, [c.constraint for c in r.final.audit.failures()]
    assert r.final.audit.track_length >= length * 1.02


def test_a_repair_budget_holds_for_every_linearisation_of_the_3d_nlp():
    """The pipeline's repair budget (max_iter below the full one) is the whole 3-D stage's,
    not each linearisation's: six of them ran up to six times the budget (0.8 s of a 2.4 s
    line-of-sight plan on Jacksboro). The full budget is left as it was."""
    from dataclasses import replace

    from hybrid_planner.refine.common import RefineProblem
    from hybrid_planner.refine.nlp import NlpSettings
    from hybrid_planner.refine.nlp3d import refine_nlp3d

    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    problem = RefineProblem.from_scenario(sc)
    straight = np.linspace(sc.start, sc.goal, sc.planner.segments + 1)  # over the ridge
    repair = refine_nlp3d(problem, straight, replace(NlpSettings(), max_iter=12))
    full = refine_nlp3d(problem, straight, NlpSettings())
    assert repair.iterations <= 12
    assert full.iterations > 12  # not vacuous: this start takes more than the budget


@pytest.mark.slow
def test_over_terrain_a_failing_candidate_above_the_best_j_skips_the_nlp():
    """Jacksboro with its radars line of sight: the 3-D NLP raises J from the lifted track it
    starts from, so a candidate not flyable yet whose J is already above the best polished
    one is not solved (it took 0.56 s of a 2 s plan and failed); the plan's track is the
    same as when it was (J 38.96)."""
    import dataclasses

    from hybrid_planner.status import Status

    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    los = dataclasses.replace(sc, threats=tuple(
        dataclasses.replace(t, antenna_agl=15.0) if t.kind == "radar" else t for t in sc.threats))
    res = hp.plan(los, seed=1)
    # Within 0.1%: the NLP stops at its sixth linearisation, so the last digits follow the
    # solver's path (choosing each slot's vertices nearest its line moved J by 0.016, with
    # 4, 6, 8 or 12 of them alike).
    assert res.final.audit.passed and res.final.cost == pytest.approx(38.96, rel=1e-3)
    best = min(c.stages["refined"].cost for c in res.candidates
               if c.stages["refined"].audit.flyable and c.stages["refined"].status.has_solution)
    above = [c for c in res.candidates
             if not c.stages["convex"].audit.flyable and c.stages["convex"].cost > best]
    assert above  # not vacuous: the swarm's candidate is one
    assert all(c.stages["refined"].status == Status.SKIPPED for c in above)


def test_the_3d_nlp_constrains_the_vertices_nearest_each_line_and_the_track_clears_the_zone(
        tmp_path, monkeypatch):
    """A 24-vertex zone across the way over the hill: the 3-D NLP's first solve of a round
    holds LAZY_VERTICES vertices a slot, not all 24 (an answer through one left out is solved
    again with all of them), and the final track clears the polygon by the margin (shapely,
    independently)."""
    from hybrid_planner.geometry.simplify import simplified
    from hybrid_planner.refine import nlp3d
    from hybrid_planner.refine.common import RefineProblem
    from hybrid_planner.refine.nlp import LAZY_VERTICES

    built = []
    real = nlp3d._Solver3d

    def recorded(n, k, K, *args, **kwargs):
        built.append(K)
        return real(n, k, K, *args, **kwargs)

    monkeypatch.setattr(nlp3d, "_Solver3d", recorded)
    ring = [[3.0 + 1.2 * math.cos(a), -0.2 + 1.2 * math.sin(a)]
            for a in np.linspace(0, 2 * math.pi, 24, endpoint=False)]
    zone = f'\n[[zones]]\nname = "Round"\npolygon = {ring}\n'
    sc = hp.load_scenario(hill_scenario(tmp_path, extra=zone))
    res = hp.plan(sc, seed=3, solvers=SolverCache())
    pieces = RefineProblem.from_scenario(simplified(sc, "plan")).pieces
    assert pieces.vertices.shape[1] > LAZY_VERTICES  # not vacuous: the zone's piece has more
    assert built and built[0] == LAZY_VERTICES
    # Besides the lazy shape, only the shape with every vertex of the widest piece.
    assert set(built) <= {LAZY_VERTICES, pieces.vertices.shape[1]}
    assert res.final.audit.passed
    track = shapely.LineString(res.final.nodes[:, :2])
    assert track.distance(shapely.Polygon(ring)) >= sc.constraints.clearance_margin - 1e-6


def test_the_terrain_seeds_grid_keeps_within_its_cell_cap_and_leaves_jacksboro_as_it_was():
    """seed_step: on any bounds the grid the seed lays (np.arange of the step, as
    terrain_seed does) has at most max_cells cells; where the cap does not bind, the step is
    the plain one (S-T / CELLS_ACROSS, no finer than the DEM), so Jacksboro's seed is as it
    was."""
    from types import SimpleNamespace

    from hybrid_planner.earth.terrain import terrain_of
    from hybrid_planner.refine.terrain_seed import CELLS_ACROSS, seed_step

    rng = np.random.default_rng(8)
    for _ in range(300):
        w, h = rng.uniform(0.05, 300.0, 2)
        cap = int(rng.integers(50, 200_000))
        sc = SimpleNamespace(bounds=((1.0, -2.0), (1.0 + w, -2.0 + h)), start=(1.0, -2.0),
                             goal=(1.0 + w, -2.0 + h))
        step = seed_step(sc, SimpleNamespace(cell_km=1e-5), CELLS_ACROSS, cap)
        nodes = len(np.arange(1.0, 1.0 + w + 1e-9, step)) * len(np.arange(-2.0, -2.0 + h + 1e-9, step))
        assert nodes <= cap, (w, h, cap, nodes)
    jb = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    terrain = terrain_of(jb)
    plain = max(math.dist(jb.start, jb.goal) / CELLS_ACROSS, terrain.cell_km)
    assert seed_step(jb, terrain) == pytest.approx(plain, rel=1e-12)
    assert seed_step(jb, terrain, max_cells=100) > 2 * plain  # and the cap does bind
