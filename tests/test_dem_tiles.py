"""DEM tiles mosaicked at native resolution (issue 27 §1): a folder or a list of SRTM tiles
or GeoTIFFs on one grid reads as one surface; a tile missing under the bounds is named.

The reference is independent of the loader: the tiles hold a plane in lon/lat (integer
heights, exact in int16), whose bilinear surface is the plane itself, evaluated at points
taken to lon/lat by pyproj from a PROJ string written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import cli
from hybrid_planner.errors import InputError
from hybrid_planner.model.scenario import parse_scenario

SIDE = 1201  # 3" tiles
STEP = 1.0 / (SIDE - 1)
WEST, NORTH = -85.0, 38.0  # the 2 x 2 block N36W085 ... N37W084


def plane(lon, lat):
    """Heights of the block: one metre a pixel eastwards, two a pixel southwards."""
    return 200.0 + (np.asarray(lon) - WEST) / STEP + 2.0 * (NORTH - np.asarray(lat)) / STEP


def write_tiles(folder, skip=()):
    folder.mkdir(exist_ok=True)
    for lat in (36, 37):
        for lon in (-85, -84):
            name = f"N{lat:02d}W{-lon:03d}.hgt"
            if name in skip:
                continue
            rows = np.arange(SIDE)
            lats = lat + 1 - rows * STEP
            lons = lon + np.arange(SIDE) * STEP
            h = np.rint(plane(lons[None, :], lats[:, None])).astype(">i2")
            (folder / name).write_bytes(h.tobytes())
    return folder


def scenario(dem, folder, origin=(37.0, -84.0, 0.0), half=6.0):
    return parse_scenario({
        "name": "tiles", "start": [-half + 1, -half + 1], "goal": [half - 1, half - 1],
        "bounds": [[-half, -half], [half, half]],
        "constraints": {"min_segment_length": 0.2, "max_turn_angle_deg": 60.0,
                        "max_track_length": 40.0, "clearance_margin": 0.1},
        "planner": {"segments": 12},
        "geo": {"origin": list(origin)},
        "terrain": {"dem": dem}, "altitude": {"min_agl": 30.0, "max_agl": 150.0}},
        str(folder / "s.toml"))


def reference_heights(xy_km, origin):
    from pyproj import Transformer

    lat0, lon0, _ = origin
    local = f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
    lon, lat = Transformer.from_crs(local, "EPSG:4326", always_xy=True).transform(
        xy_km[:, 0] * 1000, xy_km[:, 1] * 1000)
    return plane(lon, lat)


@pytest.fixture(scope="module")
def tiles(tmp_path_factory):
    return write_tiles(tmp_path_factory.mktemp("srtm") / "tiles")


def test_a_folder_of_four_tiles_reads_as_the_plane_they_hold(tiles):
    from hybrid_planner.earth.terrain import terrain_of

    sc = scenario("tiles", tiles.parent)
    surface = terrain_of(sc)
    assert "a mosaic of 4 tiles" in surface.describe
    # The extent named is the bounds' own, in degrees (pyproj's, written out here).
    from pyproj import Transformer

    local = "+proj=aeqd +lat_0=37.0 +lon_0=-84.0 +x_0=0 +y_0=0 +ellps=WGS84 +units=m"
    lon, lat = Transformer.from_crs(local, "EPSG:4326", always_xy=True).transform(
        [-6000.0, 6000.0], [-6000.0, 6000.0])
    assert f"lat {min(lat):.5f} to {max(lat):.5f}" in surface.describe
    rng = np.random.default_rng(3)
    xy = rng.uniform(-6, 6, (2000, 2))
    got = surface.height(xy)
    want = reference_heights(xy, sc.geo.origin)
    assert np.abs(got - want).max() <= surface.error_m + 1e-6
    # The four tiles meet at the origin: points on every side of it, each tile's own.
    quads = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], float) * 0.5
    assert np.abs(surface.height(quads) - reference_heights(quads, sc.geo.origin)).max() \
        <= surface.error_m + 1e-6


def test_a_list_of_tiles_is_the_folder(tiles):
    from hybrid_planner.earth.terrain import terrain_of

    names = sorted(p.name for p in tiles.iterdir())
    listed = scenario([f"tiles/{n}" for n in reversed(names)], tiles.parent)
    folder = scenario("tiles", tiles.parent)
    xy = np.random.default_rng(4).uniform(-6, 6, (500, 2))
    assert np.array_equal(terrain_of(listed).height(xy), terrain_of(folder).height(xy))
    assert len(listed.terrain.dem) == 4
    # The carried definition lists the tiles again and reads back as the same scenario.
    from hybrid_planner.model.scenario import scenario_from_result

    again = scenario_from_result({"scenario_definition": listed.to_dict()},
                                 str(tiles.parent / "r.json"))
    assert again.terrain.dem == listed.terrain.dem
    assert again.content_hash() == listed.content_hash()


def test_the_digest_of_tiles_changes_with_any_tile(tmp_path):
    from hybrid_planner.earth.terrain.files import dem_digest

    folder = write_tiles(tmp_path / "t")
    before = dem_digest(folder)
    tile = folder / "N37W084.hgt"
    data = bytearray(tile.read_bytes())
    data[100] ^= 1
    tile.write_bytes(bytes(data))
    assert dem_digest(folder) != before


@pytest.mark.slow
def test_a_scenario_across_four_tiles_plans_and_passes_over_the_dem(tiles):
    import hybrid_planner as hp

    sc = scenario("tiles", tiles.parent)
    res = hp.plan(sc, seed=1)
    assert res.final.audit.passed
    # Brute-force: the track's height above the plane every 5 m of every segment.
    nodes = res.final.nodes
    lows = []
    for a, b in zip(nodes[:-1], nodes[1:]):
        n = max(int(math.hypot(*(b[:2] - a[:2])) / 0.005), 2)
        t = np.linspace(0, 1, n)[:, None]
        p = a + t * (b - a)
        lows.append((p[:, 2] - reference_heights(p[:, :2], sc.geo.origin)).min())
    assert min(lows) >= sc.altitude.min_agl - 1e-3


def test_a_missing_tile_is_named(tmp_path):
    write_tiles(tmp_path / "t", skip=("N37W084.hgt",))
    with pytest.raises(InputError, match=r"tile N37W084\.hgt is missing"):
        scenario("t", tmp_path)


def test_a_missing_tile_beyond_the_others_is_named(tmp_path):
    # Without the eastern column the tiles end at the origin's meridian: the bounds' east half
    # is outside them all (the cover check, not a hole in the mosaic).
    write_tiles(tmp_path / "t", skip=("N36W084.hgt", "N37W084.hgt"))
    with pytest.raises(InputError, match=r"tile N3[67]W084\.hgt is missing"):
        scenario("t", tmp_path)


def test_a_missing_tile_is_one_line_and_exit_2(tmp_path):
    write_tiles(tmp_path / "t", skip=("N36W085.hgt",))
    (tmp_path / "s.toml").write_text(
        'name = "tiles"\nstart = [-5.0, -5.0]\ngoal = [5.0, 5.0]\nbounds = [[-6.0, -6.0], [6.0, 6.0]]\n'
        '[constraints]\nmin_segment_length = 0.2\nmax_turn_angle_deg = 60.0\n'
        'max_track_length = 40.0\nclearance_margin = 0.1\n[planner]\nsegments = 12\n'
        '[geo]\norigin = [37.0, -84.0, 0.0]\n[terrain]\ndem = "t"\n'
        '[altitude]\nmin_agl = 30.0\nmax_agl = 150.0\n')
    out = cli("plan", str(tmp_path / "s.toml"), "--out", str(tmp_path / "o"))
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "N36W085.hgt is missing" in out.stderr
    assert not (tmp_path / "o").exists()


def test_tiles_off_one_grid_or_crs_are_refused(tmp_path):
    rasterio = pytest.importorskip("rasterio")
    from rasterio.transform import from_origin

    from hybrid_planner.earth.terrain import terrain_of

    def tif(name, west, north, crs="EPSG:4326"):
        h = np.full((400, 400), 300.0, "float32")
        with rasterio.open(tmp_path / name, "w", driver="GTiff", width=400, height=400, count=1,
                           dtype="float32", crs=crs, transform=from_origin(west, north, 0.001, 0.001)) as ds:
            ds.write(h, 1)

    tif("a.tif", -84.2, 37.2)
    tif("b.tif", -84.2 + 0.4 - 0.0005, 37.2)  # half a pixel off the first's grid
    with pytest.raises(InputError, match="not whole pixels"):  # read as the scenario loads
        scenario(["a.tif", "b.tif"], tmp_path, half=4.0)
    tif("c.tif", -84.2 + 0.4, 37.2, crs="EPSG:4269")
    with pytest.raises(InputError, match="share one CRS"):
        scenario(["a.tif", "c.tif"], tmp_path, half=4.0)
    tif("d.tif", -84.2 + 0.4 - 0.001, 37.2)  # on the grid, overlapping one column: read
    surface = terrain_of(scenario(["a.tif", "d.tif"], tmp_path, half=4.0))
    assert np.allclose(surface.height(np.array([[0.0, 0.0], [3.0, 1.0]])), 300.0)


def test_a_folder_without_tiles_and_bad_lists_are_refused(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match="no DEM tiles"):
        scenario("empty", tmp_path)
    with pytest.raises(InputError, match=r"terrain\.dem\[1\]"):
        scenario(["a.hgt", 3], tmp_path)
    with pytest.raises(InputError, match="1 to"):
        scenario([], tmp_path)
    with pytest.raises(InputError, match="must name a DEM file"):
        scenario("", tmp_path)


def test_auto_reads_the_tiles_under_the_bounds_from_the_cache(tmp_path, monkeypatch):
    from hybrid_planner.earth.terrain import terrain_of
    from hybrid_planner.earth.terrain.files import tiles_under

    cache = write_tiles(tmp_path / "cache")
    (cache / "N10E010.hgt").write_bytes(b"")  # a tile elsewhere is not read
    monkeypatch.setenv("HYBRID_PLANNER_DEM_DIR", str(cache))
    sc = scenario("auto", tmp_path)
    assert sorted(p.rsplit("/", 1)[-1] for p in sc.terrain.dem) == \
        ["N36W084.hgt", "N36W085.hgt", "N37W084.hgt", "N37W085.hgt"]
    xy = np.random.default_rng(5).uniform(-6, 6, (300, 2))
    assert np.abs(terrain_of(sc).height(xy) - reference_heights(xy, sc.geo.origin)).max() < 1e-3
    # Bounds inside one tile ask for that tile alone.
    assert tiles_under([[-30.0, -30.0], [-20.0, -20.0]], sc_origin()) == ["N36W085.hgt"]
    (cache / "N37W085.hgt").unlink()
    with pytest.raises(InputError, match=r"'auto': N37W085\.hgt under the bounds is not in"):
        scenario("auto", tmp_path)
    monkeypatch.delenv("HYBRID_PLANNER_DEM_DIR")
    with pytest.raises(InputError, match="HYBRID_PLANNER_DEM_DIR"):
        scenario("auto", tmp_path)


def sc_origin():
    from hybrid_planner.earth.frame import Origin

    return Origin(37.0, -84.0, 0.0)


def test_import_dem_auto_writes_the_tiles_it_found(tmp_path, monkeypatch):
    import json

    from hybrid_planner.cli.main import main
    from hybrid_planner.interop.loading import load_scenario

    cache = write_tiles(tmp_path / "cache")
    monkeypatch.setenv("HYBRID_PLANNER_DEM_DIR", str(cache))

    def wp(lat, lon):
        return {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
                "params": [0, 0, 0, None, lat, lon, 100.0], "AltitudeMode": 1, "Altitude": 100.0}

    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "firmwareType": 12, "vehicleType": 1, "cruiseSpeed": 15,
                        "hoverSpeed": 5, "plannedHomePosition": [36.97, -84.03, 300.0],
                        "items": [wp(37.03, -83.97)]},
            "geoFence": {"version": 2, "circles": [], "polygons": []},
            "rallyPoints": {"version": 2, "points": []}}
    src = tmp_path / "m.plan"
    src.write_text(json.dumps(plan))
    out = tmp_path / "scen" / "s.toml"
    out.parent.mkdir()
    assert main(["import", str(src), "--out", str(out), "--dem", "auto", "--no-via"]) == 0
    text = out.read_text()
    assert 'dem = ["../cache/N36W084.hgt", "../cache/N36W085.hgt"' in text
    monkeypatch.delenv("HYBRID_PLANNER_DEM_DIR")  # the written scenario needs no cache
    sc = load_scenario(out)
    assert sc.three_d and len(sc.terrain.dem) == 4
