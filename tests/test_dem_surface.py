"""The terrain guarantee over the DEM's own grid (issue 25, SPEC §6): heights and segment bands
against an independent reference (tests/dem_reference.py: the raster read whole, placed by its
own geotransform, brute-force sampled every metre or finer), and every DEM encoding read or
refused: scale and offset, masks, feet, datums that are not WGS84, the antimeridian, rotated
geotransforms, bounds on the pixel centres."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_planner as hp
from dem_reference import SourceSurface
from hybrid_planner.errors import InputError
from hybrid_planner.earth.frame import Origin, to_geodetic
from hybrid_planner.earth.terrain.dem import load_terrain

ROOT = Path(__file__).resolve().parents[1]
JACKSBORO = ROOT / "scenarios/terrain/jacksboro.tif"
J_ORIGIN = Origin(36.5896, -84.2458, 0.0)
J_BOUNDS = [[-13.5, -14.5], [13.5, 14.5]]


@pytest.fixture(scope="module")
def jacksboro():
    return load_terrain(JACKSBORO, J_BOUNDS, J_ORIGIN), SourceSurface(JACKSBORO, J_ORIGIN.lat,
                                                                      J_ORIGIN.lon)


def test_heights_are_the_dems_own_surface_within_the_stated_bound(jacksboro):
    surface, ref = jacksboro
    pts = np.random.default_rng(0).uniform([-13.5, -14.5], [13.5, 14.5], size=(20_000, 2))
    diff = np.abs(surface.height(pts) - ref.height(pts))
    # The stated bound is what every band is widened by; it is a millimetre or so on a 3" grid.
    assert 0 < surface.error_m < 5e-3
    assert diff.max() <= surface.error_m + 1e-9
    # The searches' local copy is a different surface (this is what the audit used to judge).
    copy = np.abs(surface.grid.height(pts) - ref.height(pts))
    assert copy.max() > 1.0


@settings(max_examples=25, deadline=None)
@given(a=st.tuples(st.floats(-13, 13), st.floats(-14, 14)),
       d=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)),
       z=st.tuples(st.floats(300, 900), st.floats(300, 900)))
def test_segment_bands_are_exact_about_the_dem(jacksboro, a, d, z):
    surface, ref = jacksboro
    p = np.array([a[0], a[1], z[0]])
    q = np.array([a[0] + d[0], a[1] + d[1], z[1]])
    band = surface.band(p, q)
    step = 0.05  # m
    lo, hi = ref.agl_range(np.array([p, q]), step_m=step)
    # A true bound on both sides, and within the sampling's reach of the samples: the
    # steepest rise between neighbouring pixel centres on this DEM is 60 m in 70 m.
    slack = step + surface.error_m
    assert band.lowest <= lo + 1e-9 and band.lowest >= lo - slack
    assert band.highest >= hi - 1e-9 and band.highest <= hi + slack


def test_the_copy_judged_plan_fails_over_the_dem_itself():
    """The Jacksboro track committed before this issue: 30.0008 m above the resampled copy at
    its lowest, 22.5 m above jacksboro.tif. The audit now says so."""
    nodes = np.array(json.loads((ROOT / "tests/data/jacksboro_resampled_plan.json").read_text())["nodes"])
    sc = hp.load_scenario(ROOT / "scenarios/jacksboro.toml")
    audit = hp.audit_track(sc, nodes)
    lowest = min(r.lowest_agl for r in audit.altitudes)
    ref_lo, ref_hi = SourceSurface(JACKSBORO, J_ORIGIN.lat, J_ORIGIN.lon).agl_range(nodes)
    assert lowest == pytest.approx(22.55, abs=0.1) and lowest <= ref_lo
    assert not audit.passed
    assert any(c.constraint == "min_agl" for c in audit.failures())
    assert max(r.highest_agl for r in audit.altitudes) >= ref_hi


@pytest.mark.slow
def test_jacksboro_plan_holds_the_band_over_the_dem_brute_force_sampled():
    sc = hp.load_scenario(ROOT / "scenarios/jacksboro.toml")
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed
    ref = SourceSurface(JACKSBORO, J_ORIGIN.lat, J_ORIGIN.lon)
    lo, hi = ref.agl_range(res.final.nodes, step_m=1.0)
    assert lo >= 30.0 and hi <= 150.0
    assert min(r.lowest_agl for r in res.final.audit.altitudes) <= lo


# --- DEMs written by GDAL in every encoding -------------------------------------------------

ORIGIN = Origin(46.5, 7.5, 0.0)
BOUNDS = [[-3, -3], [3, 3]]


def _plane(lon, lat):
    return 500.0 + 2000.0 * (lon - 7.5) + 3000.0 * (lat - 46.5)


def _write(path, data, transform, crs="EPSG:4326", **kw):
    import rasterio

    data = np.atleast_3d(data) if data.ndim == 2 else data
    if data.ndim == 3 and data.shape[0] not in (1, 2, 3, 4):
        data = data.transpose(2, 0, 1)
    profile = dict(driver="GTiff", height=data.shape[1], width=data.shape[2], count=data.shape[0],
                   dtype=str(data.dtype), crs=crs, transform=transform)
    profile.update({k: v for k, v in kw.items() if k in ("nodata", "photometric", "alpha")})
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data)
        if "scale" in kw or "offset" in kw:
            dst.scales = (kw.get("scale", 1.0),) * data.shape[0]
            dst.offsets = (kw.get("offset", 0.0),) * data.shape[0]
        if "units" in kw:
            dst.set_band_unit(1, kw["units"])
        if "mask" in kw:
            dst.write_mask(kw["mask"])
    return path


def _lonlat_grid(n=300, west=7.4, north=46.6):
    from rasterio.transform import from_origin

    step = 1 / 1200
    lons = west + step / 2 + step * np.arange(n)
    lats = north - step / 2 - step * np.arange(n)
    return np.meshgrid(lons, lats), from_origin(west, north, step, step)


def _judge(path, atol=0.05):
    surface = load_terrain(path, BOUNDS, ORIGIN)
    pts = np.random.default_rng(5).uniform(-3, 3, size=(300, 2))
    lat, lon = to_geodetic(pts, ORIGIN)
    assert np.allclose(surface.height(pts), _plane(lon, lat), atol=atol)
    return surface


def test_band_scale_and_offset_are_applied(tmp_path):
    (glon, glat), t = _lonlat_grid()
    decimetres = np.round(_plane(glon, glat) * 10).astype("int16")
    _judge(_write(tmp_path / "dm.tif", decimetres[None], t, scale=0.1), atol=0.06)
    above = np.round(_plane(glon, glat) - 300).astype("uint16")
    _judge(_write(tmp_path / "off.tif", above[None], t, offset=300.0), atol=0.6)


def test_heights_in_feet_are_converted(tmp_path):
    (glon, glat), t = _lonlat_grid()
    feet = (_plane(glon, glat) / 0.3048).astype("float32")
    _judge(_write(tmp_path / "ft.tif", feet[None], t, units="ft"))


def test_a_mask_band_and_an_alpha_band_are_voids(tmp_path):
    (glon, glat), t = _lonlat_grid()
    h = _plane(glon, glat).astype("float32")
    h[140:160, 140:160] = 0.0  # what the file stores under its mask: not the ground
    mask = np.full(h.shape, 255, "uint8")
    mask[140:160, 140:160] = 0
    masked = _write(tmp_path / "mask.tif", h[None], t, mask=mask)
    with pytest.raises(InputError, match="has voids"):
        load_terrain(masked, BOUNDS, ORIGIN)
    alpha = np.stack([h, np.where(mask > 0, 1.0, 0.0).astype("float32") * 255])
    path = _write(tmp_path / "alpha.tif", alpha, t, alpha="YES")
    with pytest.raises(InputError, match="has voids"):
        load_terrain(path, BOUNDS, ORIGIN)


@pytest.mark.parametrize("epsg", [4807, 4301, 4230])
def test_geographic_crss_on_other_datums_are_shifted_to_wgs84(tmp_path, epsg):
    """The DEM's pixel centres are in NTF Paris (grads, Paris meridian), Tokyo or ED50; the
    heights are a plane in WGS84 lon/lat at the positions those centres are on the ground."""
    from pyproj import CRS, Transformer
    from rasterio.transform import from_origin

    crs = CRS.from_epsg(epsg)
    to_dem = Transformer.from_crs(4326, crs, always_xy=True)
    to_wgs = Transformer.from_crs(crs, 4326, always_xy=True)
    cx, cy = to_dem.transform(7.5, 46.5)
    unit = 400 / 360 if "grad" in crs.axis_info[0].unit_name else 1.0
    step = unit / 1200
    n = 300
    west, north = cx - step * n / 2, cy + step * n / 2
    xs = west + step / 2 + step * np.arange(n)
    ys = north - step / 2 - step * np.arange(n)
    gx, gy = np.meshgrid(xs, ys)
    lon, lat = to_wgs.transform(gx, gy)
    h = _plane(np.asarray(lon), np.asarray(lat)).astype("float64")
    path = _write(tmp_path / f"{epsg}.tif", h[None], from_origin(west, north, step, step),
                  crs=crs.to_wkt())
    _judge(path)


def test_an_epsg4326_grid_across_the_antimeridian(tmp_path):
    from rasterio.transform import from_origin

    step = 1 / 1200
    n = 480
    west, north = 179.8, -16.6  # Fiji: longitudes 179.8 to 180.2
    lons = west + step / 2 + step * np.arange(n)
    lats = north - step / 2 - step * np.arange(n)
    glon, glat = np.meshgrid(lons, lats)
    h = (100 + 3000 * (glon - 180) + 2000 * (glat + 16.7)).astype("float64")
    path = _write(tmp_path / "fiji.tif", h[None], from_origin(west, north, step, step))
    origin = Origin(-16.7, 180.0, 0.0)
    surface = load_terrain(path, BOUNDS, origin)
    pts = np.random.default_rng(6).uniform(-3, 3, size=(300, 2))
    lat, lon = to_geodetic(pts, origin)
    lon = np.where(lon < 0, lon + 360, lon)
    assert np.allclose(surface.height(pts), 100 + 3000 * (lon - 180) + 2000 * (lat + 16.7), atol=0.05)


@pytest.mark.parametrize("degrees", [90.0, 30.0, -135.0])
def test_rotated_geotransforms_at_any_angle(tmp_path, degrees):
    """A UTM grid whose rows run at an angle (GDAL's rotation terms), a plane in easting."""
    from affine import Affine
    from pyproj import Transformer

    to_utm = Transformer.from_crs(4326, 32632, always_xy=True)
    e0, n0 = to_utm.transform(7.5, 46.5)
    size, n = 30.0, 360
    centre = Affine.translation(e0, n0) @ Affine.rotation(degrees) @ Affine.scale(size, -size) \
        @ Affine.translation(-n / 2, -n / 2)
    cols, rows = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    east = centre.c + centre.a * cols + centre.b * rows
    north = centre.f + centre.d * cols + centre.e * rows
    h = (800.0 + 0.05 * (east - e0) - 0.02 * (north - n0)).astype("float64")
    path = _write(tmp_path / "rot.tif", h[None], centre, crs="EPSG:32632")
    surface = load_terrain(path, BOUNDS, ORIGIN)
    pts = np.random.default_rng(7).uniform(-3, 3, size=(300, 2))
    lat, lon = to_geodetic(pts, ORIGIN)
    e, nn = to_utm.transform(lon, lat)
    assert np.allclose(surface.height(pts), 800.0 + 0.05 * (e - e0) - 0.02 * (nn - n0), atol=0.05)


def test_bounds_on_the_outermost_pixel_centres_are_covered(tmp_path):
    """SPSO's own scenario takes its bounds as the whole map: a DEM covers the bounds when its
    pixel centres do, without a pixel round them."""
    from rasterio.transform import from_origin

    # Transverse Mercator about the origin: its grid is the local one to a few millimetres here.
    crs = "+proj=tmerc +lat_0=46.5 +lon_0=7.5 +k=1 +x_0=0 +y_0=0 +datum=WGS84 +units=m +no_defs"
    size, n = 20.0, 201
    half = size * (n - 1) / 2  # the outermost pixel centres, m from the centre
    h = np.full((n, n), 640.0)
    path = _write(tmp_path / "edge.tif", h[None], from_origin(-half - size / 2, half + size / 2,
                                                             size, size), crs=crs)
    edge = half / 1000 - 0.001  # a metre inside the outermost centres
    surface = load_terrain(path, [[-edge, -edge], [edge, edge]], ORIGIN)
    assert float(surface.height(np.array([[edge, -edge]]))[0]) == pytest.approx(640.0)
    beyond = half / 1000 + 0.005
    with pytest.raises(InputError, match="does not cover"):
        load_terrain(path, [[-beyond, -beyond], [beyond, beyond]], ORIGIN)


@pytest.mark.slow
def test_a_thin_ridge_is_never_flown_under(tmp_path):
    """A 4 m DEM of 4,400 px a side with a one-pixel wall 400 m high: a segment that passes
    under its top fails the audit; the exact band sees the wall the searches' copy thins."""
    from pyproj import Transformer
    from rasterio.transform import from_origin

    to_utm = Transformer.from_crs(4326, 32632, always_xy=True)
    e0, n0 = to_utm.transform(7.5, 46.5)
    size, n = 4.0, 4400
    west, north = e0 - size * n / 2, n0 + size * n / 2
    h = np.full((n, n), 500.0, "float32")
    h[:, n // 2] = 900.0
    path = _write(tmp_path / "wall.tif", h[None], from_origin(west, north, size, size),
                  crs="EPSG:32632")
    surface = load_terrain(path, [[-8, -8], [8, 8]], ORIGIN)
    # 560 m AMSL: 60 m above the plain, 340 m below the wall's top.
    p, q = np.array([-5.0, 0.3, 560.0]), np.array([5.0, -0.2, 560.0])
    band = surface.band(p, q)
    assert band.lowest == pytest.approx(560.0 - 900.0, abs=0.01)
    ref = SourceSurface(path, ORIGIN.lat, ORIGIN.lon)
    assert ref.agl_range(np.array([p, q]), step_m=0.5)[0] >= band.lowest
    assert surface.grid.band(p, q).lowest > band.lowest + 50  # the copy is thinned
    # A plan across it climbs over the wall's top, held over the DEM itself.
    scenario = tmp_path / "wall.toml"
    scenario.write_text('name = "wall"\nstart = [-6.0, 0.5]\ngoal = [6.0, -0.5]\n'
                        'bounds = [[-8.0, -8.0], [8.0, 8.0]]\n\n[constraints]\n'
                        'min_segment_length = 0.1\nmax_track_length = 40.0\n'
                        'clearance_margin = 0.1\n\n[planner]\nsegments = 16\nswarm = 40\n'
                        'iterations = 40\n\n[geo]\norigin = [46.5, 7.5, 0.0]\n\n[terrain]\n'
                        'dem = "wall.tif"\n\n[altitude]\nmin_agl = 30.0\nmax_agl = 600.0\n'
                        'max_climb_deg = 30.0\nmax_descent_deg = 30.0\n')
    res = hp.plan(hp.load_scenario(scenario), seed=1)
    assert res.final.audit.passed
    lo, _ = ref.agl_range(res.final.nodes, step_m=0.5)
    assert lo >= 30.0


def _holds_over_the_dem(scenario, result):
    """Every plan the audit passes holds the band over the DEM's own surface, brute-force
    sampled every metre (the reference reads the raster another way)."""
    if not result.final.audit.passed:
        return None
    alt = scenario.altitude
    ref = SourceSurface(scenario.terrain.dem, *scenario.geo.origin[:2])
    lo, hi = ref.agl_range(result.final.nodes, step_m=1.0)
    assert lo >= alt.min_agl and hi <= alt.max_agl, (scenario.name, lo, hi)
    return lo


@pytest.mark.slow
def test_spso_christmas_plan_holds_the_band_over_the_dem():
    sc = hp.load_scenario(ROOT / "scenarios/spso-christmas.toml")
    res = hp.plan(sc, seed=1)
    assert _holds_over_the_dem(sc, res) is not None


@pytest.mark.slow
def test_generated_terrain_plans_hold_the_band_over_the_dem(tmp_path):
    from hybrid_planner.studies.generate_terrain import write_terrain_suite

    paths = write_terrain_suite(tmp_path, 3, seed=11)
    held = [_holds_over_the_dem(sc, hp.plan(sc, seed=1))
            for sc in (hp.load_scenario(p) for p in paths)]
    assert any(h is not None for h in held)


def test_a_dem_placed_by_control_points_or_an_image_is_refused_by_name(tmp_path):
    import rasterio
    from rasterio.control import GroundControlPoint

    (glon, glat), t = _lonlat_grid()
    h = _plane(glon, glat).astype("float32")
    gcps = [GroundControlPoint(row=0, col=0, x=7.4, y=46.6),
            GroundControlPoint(row=0, col=300, x=7.65, y=46.6),
            GroundControlPoint(row=300, col=0, x=7.4, y=46.35)]
    path = tmp_path / "gcp.tif"
    with rasterio.open(path, "w", driver="GTiff", height=300, width=300, count=1,
                       dtype="float32", gcps=gcps, crs="EPSG:4326") as dst:
        dst.write(h[None])
    with pytest.raises(InputError, match="ground control points"):
        load_terrain(path, BOUNDS, ORIGIN)
    rgb = np.stack([np.clip(h / 4, 0, 255)] * 3).astype("uint8")
    image = _write(tmp_path / "rgb.tif", rgb, t, photometric="RGB")
    with pytest.raises(InputError, match="band 1 is the red of an image"):
        load_terrain(image, BOUNDS, ORIGIN)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(crs=st.sampled_from(["EPSG:4326", "EPSG:32632", "EPSG:3035", "EPSG:2056", "EPSG:4230",
                            "+proj=lcc +lat_1=44 +lat_2=49 +lat_0=46 +lon_0=7 +datum=WGS84 +units=m"]),
       degrees=st.floats(-180, 180), size_m=st.floats(15.0, 120.0),
       scale=st.sampled_from([1.0, 0.1, 0.5]), offset=st.sampled_from([0.0, 300.0, -20.0]),
       seed=st.integers(0, 10_000))
def test_any_grid_gdal_writes_reads_as_its_own_surface(tmp_path_factory, crs, degrees, size_m,
                                                       scale, offset, seed):
    """The class, not the case: a rough random DEM in any of several CRSs (geographic on
    other datums, projected, a custom conic), rotated at any angle, any pixel size, with a
    band scale and offset. Its heights agree with the reference (rasterio's own reading and
    geotransform) within the stated bound, and a segment's band bounds the reference's
    samples every 25 cm."""
    from affine import Affine
    from pyproj import CRS, Transformer

    rng = np.random.default_rng(seed)
    c = CRS.from_user_input(crs)
    to_dem = Transformer.from_crs(4326, c, always_xy=True)
    cx, cy = to_dem.transform(7.5, 46.5)
    if c.is_geographic:
        unit = 1.0 / (111_320.0 * (1.0 if "grad" not in c.axis_info[0].unit_name else 0.9))
        step = size_m * unit
    else:
        step = size_m
    # Covers +-3 km local at any rotation (a degree of longitude is cos(46.5 deg) as long).
    n = int(np.ceil(2 * 4300 / size_m / (0.68 if c.is_geographic else 1.0))) + 4
    t = Affine.translation(cx, cy) @ Affine.rotation(degrees) @ Affine.scale(step, -step) \
        @ Affine.translation(-n / 2, -n / 2)
    stored = rng.normal(0, 1, (n, n)).cumsum(axis=0).cumsum(axis=1)
    stored = (stored - stored.min()) / (np.ptp(stored) or 1.0) * 1500.0  # metres, rough
    raw = ((stored - offset) / scale).astype("float64")
    path = _write(tmp_path_factory.mktemp("any") / "dem.tif", raw[None], t, crs=c.to_wkt(),
                  scale=scale, offset=offset)
    surface = load_terrain(path, BOUNDS, ORIGIN)
    ref = SourceSurface(path, ORIGIN.lat, ORIGIN.lon)
    pts = rng.uniform(-3, 3, size=(500, 2))
    assert np.abs(surface.height(pts) - ref.height(pts)).max() <= surface.error_m + 1e-6
    p = np.r_[rng.uniform(-2.5, 2.5, 2), 900.0]
    q = np.r_[p[:2] + rng.uniform(-0.5, 0.5, 2), 1100.0]
    band = surface.band(p, q)
    lo, hi = ref.agl_range(np.array([p, q]), step_m=0.25)
    slope = 1500.0 / size_m  # no pixel-to-pixel rise exceeds the whole relief
    assert band.lowest <= lo + 1e-6 and band.highest >= hi - 1e-6
    assert band.lowest >= lo - 0.25 * slope - surface.error_m


def test_the_vertical_datum_key_is_checked_and_stated(tmp_path):
    from test_terrain import hill_scenario

    path = hill_scenario(tmp_path)
    text = path.read_text()
    for value, reason in (("5", "must be a string"), ('""', "must name"),
                          ('"x\\u0007"', "control character")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text.replace('dem = "hill.tif"', f'dem = "hill.tif"\nvertical_datum = {value}'))
        with pytest.raises(InputError, match=reason):
            hp.load_scenario(bad)
    good = tmp_path / "good.toml"
    good.write_text(text.replace('dem = "hill.tif"', 'dem = "hill.tif"\nvertical_datum = "EGM2008"'))
    sc = hp.load_scenario(good)
    nodes = hp.plan(sc, seed=1).final.nodes
    assert "vertical datum EGM2008" in hp.audit_track(sc, nodes).terrain
    # Left out of the definition when absent: older scenarios keep their content hash.
    assert "vertical_datum" not in hp.load_scenario(path).to_dict()["terrain"]


def test_small_voids_are_filled_by_harmonic_interpolation_when_asked(tmp_path):
    # A plane is harmonic: filled, the void holds the plane itself (the reference: the same
    # formula at pyproj's lon/lat); a void too large is refused by name; by default, refused.
    (glon, glat), t = _lonlat_grid()
    h = _plane(glon, glat).astype("float64")
    h[140:150, 145:152] = -9999.0  # 70 pixels
    path = _write(tmp_path / "void.tif", h[None], t, nodata=-9999.0)
    with pytest.raises(InputError, match="fill_voids = true"):
        load_terrain(path, BOUNDS, ORIGIN)
    surface = load_terrain(path, BOUNDS, ORIGIN, fill_voids=True)
    assert "70 void pixels in 1 voids filled by harmonic interpolation" in surface.describe
    # Points over the void and round it, taken to lon/lat by PROJ's aeqd written out here
    # (not the project's frame), where the plane's formula gives the reference.
    from pyproj import Transformer

    aeqd = (f"+proj=aeqd +lat_0={ORIGIN.lat} +lon_0={ORIGIN.lon} +x_0=0 +y_0=0 "
            "+ellps=WGS84 +units=m")
    to_ll = Transformer.from_crs(aeqd, "EPSG:4326", always_xy=True)
    lon0, lat0 = glon[140:150, 145:152].mean(), glat[140:150, 145:152].mean()
    cx, cy = to_ll.transform(lon0, lat0, direction="INVERSE")
    pts = np.array([cx, cy]) / 1000 + np.random.default_rng(2).uniform(-0.4, 0.4, (200, 2))
    lon, lat = to_ll.transform(pts[:, 0] * 1000, pts[:, 1] * 1000)
    assert np.allclose(surface.height(pts), _plane(np.asarray(lon), np.asarray(lat)),
                       atol=1e-6 + surface.error_m)
    big = _plane(glon, glat).astype("float64")
    big[100:130, 100:130] = -9999.0  # 900 pixels
    with pytest.raises(InputError, match=r"terrain\.fill_voids: cannot fill a void of 900 pixels"):
        load_terrain(_write(tmp_path / "big.tif", big[None], t, nodata=-9999.0), BOUNDS, ORIGIN,
                     fill_voids=True)


def test_fill_voids_is_a_key_of_terrain_that_travels_with_the_scenario(tmp_path):
    from hybrid_planner.model.scenario import parse_scenario, scenario_to_toml

    (glon, glat), t = _lonlat_grid()
    h = _plane(glon, glat).astype("float64")
    h[140:150, 145:152] = -9999.0
    _write(tmp_path / "void.tif", h[None], t, nodata=-9999.0)
    data = {"name": "v", "start": [-2.0, -2.0], "goal": [2.0, 2.0], "bounds": BOUNDS,
            "geo": {"origin": [ORIGIN.lat, ORIGIN.lon, 0.0]},
            "terrain": {"dem": "void.tif", "fill_voids": True},
            "altitude": {"min_agl": 30.0, "max_agl": 150.0}}
    sc = parse_scenario(data, str(tmp_path / "s.toml"))
    assert sc.terrain.fill_voids and sc.to_dict()["terrain"]["fill_voids"] is True
    assert "fill_voids = true" in scenario_to_toml(sc)
    audit = hp.audit_track(sc, np.array([[-2.0, -2.0, 0.0], [2.0, 2.0, 0.0]]))
    assert "filled by harmonic interpolation, not measured" in audit.terrain
    data["terrain"]["fill_voids"] = "yes"
    with pytest.raises(InputError, match="fill_voids: must be true or false"):
        parse_scenario(data, str(tmp_path / "s.toml"))


def test_filled_voids_are_placed_and_marked_on_the_map(tmp_path):
    """Each filled void's first pixel, placed in the local frame by inverting the lattice map,
    against the pixel's centre from the raster's own geotransform taken to the local frame by
    PROJ's aeqd written out here; the report's map marks them and says how many pixels."""
    from matplotlib.figure import Figure
    from pyproj import Transformer

    from hybrid_planner.report.figures import _hillshade
    from hybrid_planner.model.scenario import parse_scenario

    (glon, glat), t = _lonlat_grid()
    h = _plane(glon, glat).astype("float64")
    h[140:150, 145:152] = -9999.0  # 70 pixels, first at row 140, column 145
    h[100, 100] = -9999.0  # and one more pixel
    _write(tmp_path / "void.tif", h[None], t, nodata=-9999.0)
    surface = load_terrain(tmp_path / "void.tif", BOUNDS, ORIGIN, fill_voids=True)
    aeqd = (f"+proj=aeqd +lat_0={ORIGIN.lat} +lon_0={ORIGIN.lon} +x_0=0 +y_0=0 "
            "+ellps=WGS84 +units=m")
    to_local = Transformer.from_crs("EPSG:4326", aeqd, always_xy=True)
    expected = {}
    for n, row, col in ((70, 140, 145), (1, 100, 100)):
        lon, lat = t @ (col + 0.5, row + 0.5)  # the pixel's centre by its geotransform
        x, y = to_local.transform(lon, lat)
        expected[n] = (x / 1000, y / 1000)
    assert sorted(v[0] for v in surface.filled_voids) == [1, 70]
    for n, x, y in surface.filled_voids:
        assert math.hypot(x - expected[n][0], y - expected[n][1]) * 1000 < 0.5  # m
    data = {"name": "v", "start": [-2.0, -2.0], "goal": [2.0, 2.0], "bounds": BOUNDS,
            "geo": {"origin": [ORIGIN.lat, ORIGIN.lon, 0.0]},
            "terrain": {"dem": "void.tif", "fill_voids": True},
            "altitude": {"min_agl": 30.0, "max_agl": 150.0}}
    sc = parse_scenario(data, str(tmp_path / "s.toml"))
    ax = Figure().add_subplot()
    _hillshade(ax, sc)
    marks = [line for line in ax.get_lines() if line.get_label().startswith("filled voids")]
    assert len(marks) == 1 and marks[0].get_label() == "filled voids (71 px interpolated)"
    assert sorted(zip(*marks[0].get_data())) == sorted((x, y) for _, x, y in surface.filled_voids)
