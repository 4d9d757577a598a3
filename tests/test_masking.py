"""Terrain masking in the planner (SPEC §8; issue 28, items 2-4): ceiling rasters, viewsheds as
zones, LOS radars that are no discs over terrain, and a scenario whose discs close every way
planned hidden. References: the exact ceiling (tests/test_los.py holds it to brute-force sight
lines over jacksboro.tif read whole), shapely's own connectivity for "the discs close every
way", the committed Jacksboro plan as a proven-hidden witness, and the DEM read whole."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

import hybrid_planner as hp
from hybrid_planner.geometry.masking import for_planning, viewshed
from hybrid_planner.geometry.shapes import Pieces, points_clear, segment_pieces
from hybrid_planner.earth.terrain import terrain_of
from hybrid_planner.earth.terrain.los import (DEFAULT_K, EARTH_RADIUS_KM, LosRadar, ceiling,
                                        ceiling_rays, ceiling_raster, radars_of, sight,
                                        slope_bound)

from dem_reference import SourceSurface

ROOT = Path(__file__).resolve().parents[1]
MASKING = ROOT / "scenarios" / "jacksboro-masking.toml"


@pytest.fixture(scope="module")
def masked():
    sc = hp.load_scenario(MASKING)
    return sc, terrain_of(sc)


def test_the_sweep_is_the_running_maximum_written_out(masked):
    # Along each ray the sweep's ceiling at sample D is, by the definition, the least height
    # whose sight line clears every earlier sample: computed here pair by pair (O(n^2)).
    sc, surface = masked
    radar = radars_of(sc, surface)[1]
    angles, dist, m = ceiling_rays(surface, radar, step_km=0.2)
    curve = 1000.0 / (2 * DEFAULT_K * EARTH_RADIUS_KM)
    for a in angles[::17]:
        ray = np.array(radar.center) + dist[:, None] * [math.cos(a), math.sin(a)]
        h = surface.height(ray[1:]) + surface.error_m
        row = m[list(angles).index(a)]
        for i in range(2, len(dist), 5):
            d = dist[i]
            s = dist[1:i]
            # hidden iff some earlier sample s: h(s) + bulge >= z_A + (z - z_A) s / d
            need = radar.antenna_z + (h[:i - 1] + curve * s * (d - s) - radar.antenna_z) * d / s
            assert row[i] == pytest.approx(need.max(), abs=1e-6)


def test_the_raster_guides_within_metres_of_the_exact_ceiling(masked):
    sc, surface = masked
    radar = radars_of(sc, surface)[1]
    raster = ceiling_raster(surface, [radar], extent=(-8, -8, 6, 5))
    rng = np.random.default_rng(3)
    pts = rng.uniform([-8, -8], [6, 5], (400, 2))
    pts = pts[np.hypot(*(pts - radar.center).T) < radar.range_km - 0.2]
    exact = ceiling(surface, radar, pts)
    guide = raster.at(pts)
    over = guide - exact
    # The raster samples the terrain on each ray, so it misses rises between samples (it
    # lies low, the safe side); above the exact ceiling it may be by its interpolation.
    assert np.median(np.abs(over)) < 15.0
    assert (over > 2.0).mean() < 0.03
    far = np.array([[radar.center[0] + radar.range_km + 0.5, radar.center[1]]])
    assert ceiling_raster(surface, [radar], extent=(-13, -14, 13, 14)).at(far)[0] > 1e5


def test_a_viewshed_holds_the_ground_the_radar_sees_at_min_agl(masked):
    # The superset property: points the exact ceiling calls clearly seen at min_agl (5 m
    # below the vehicle) lie in the viewshed; points clearly hidden (5 m above) mostly not.
    sc, surface = masked
    radar = radars_of(sc, surface)[1]
    region = viewshed(sc, surface, sc.altitude.min_agl)[radar.name]
    rng = np.random.default_rng(5)
    pts = radar.center + rng.uniform(-6.5, 6.5, (500, 2))
    pts = pts[np.hypot(*(pts - radar.center).T) < radar.range_km - 0.1]
    m = ceiling(surface, radar, pts)
    z = surface.height(pts) + sc.altitude.min_agl
    inside = shapely.contains_xy(region, pts[:, 0], pts[:, 1])
    seen = m < z - 5.0
    hidden = m > z + 5.0
    assert seen.sum() > 20 and hidden.sum() > 20
    assert inside[seen].mean() >= 0.98
    assert inside[hidden].mean() < 0.2


def test_line_of_sight_radars_are_no_discs_over_terrain_and_discs_in_2d(masked):
    sc, _ = masked
    assert sc.disc_threats == ()
    flat = dataclasses.replace(sc, terrain=None)
    assert flat.disc_threats == flat.threats
    plain = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    assert plain.disc_threats == plain.threats  # no antenna_agl: still the prisms of §6
    work = for_planning(sc)
    names = [z.name for z in work.zones]
    assert names and all(n.startswith("viewshed of Radar") for n in names)
    assert for_planning(plain) is plain


def test_as_discs_the_scenario_has_no_way_and_masking_opens_one(masked):
    sc, surface = masked
    # The discs (grown by the clearance margin) separate S from T inside the bounds: shapely
    # finds them in different parts of the box less the discs.
    m = sc.constraints.clearance_margin
    box = shapely.box(*sc.bounds[0], *sc.bounds[1])
    free = box.difference(shapely.union_all([shapely.Point(t.center).buffer(t.radius + m, 256)
                                             for t in sc.threats]))
    parts = getattr(free, "geoms", [free])
    part_of = lambda p: next(i for i, g in enumerate(parts) if g.covers(shapely.Point(p)))
    assert part_of(sc.start) != part_of(sc.goal)
    discs = dataclasses.replace(sc, threats=tuple(dataclasses.replace(t, antenna_agl=None)
                                                  for t in sc.threats))
    from hybrid_planner.refine.bound import lower_bound

    assert not math.isfinite(lower_bound(discs).length)
    assert math.isfinite(lower_bound(sc).length)  # LOS radars drop out of the bound (§8)
    # The witness: the committed Jacksboro plan flies hidden from all three, proven.
    nodes = np.array(json.loads((ROOT / "reports" / "jacksboro" / "result.json").read_text())
                     ["stages"][-1]["nodes"])
    slope = slope_bound(surface)
    for radar in radars_of(sc, surface):
        assert sum(sight(surface, radar, p, q, slope=slope).seen_km
                   for p, q in zip(nodes[:-1], nodes[1:])) == 0.0


@pytest.mark.slow
def test_the_masked_plan_passes_hidden_over_the_dem_itself(masked):
    sc, surface = masked
    res = hp.plan(sc, seed=1)
    audit = res.final.audit
    assert audit.passed
    los = [c for c in audit.checks if c.constraint == "line_of_sight"]
    assert los and all(c.value == 0.0 for c in los)
    nodes = res.final.nodes
    # Independent: the DEM read whole, every 10 m along the track, and sight lines to the
    # antennas sampled every 20 m (a seen point would fail the SPEC's condition somewhere).
    ref = SourceSurface(ROOT / "scenarios" / "terrain" / "jacksboro.tif", *sc.geo.origin[:2])
    pts, zs = [], []
    for p, q in zip(nodes[:-1], nodes[1:]):
        n = int(math.hypot(*(q[:2] - p[:2])) * 100) + 1
        t = np.linspace(0, 1, n + 1)
        pts.append(p[:2] + t[:, None] * (q[:2] - p[:2]))
        zs.append(p[2] + t * (q[2] - p[2]))
    pts, zs = np.vstack(pts), np.concatenate(zs)
    agl = zs - ref.height(pts)
    assert agl.min() >= sc.altitude.min_agl - 1e-3
    curve = 1000.0 / (2 * DEFAULT_K * EARTH_RADIUS_KM)
    for t in sc.threats:
        a = np.array(t.center)
        z_a = float(ref.height(a[None])[0]) + t.antenna_agl
        for p, z in zip(pts[::10], zs[::10]):
            d = float(np.hypot(*(p - a)))
            if math.hypot(d, (z - z_a) / 1000) > t.radius:
                continue
            s = np.linspace(0, 1, max(int(d * 50), 8) + 1)[1:-1]
            line = z_a + s * (z - z_a)
            earth = ref.height(a + s[:, None] * (p - a)) + 1000 * s * (1 - s) * d * d * curve
            assert (line <= earth).any(), f"{t.name} sees {p} at {z:.1f} m"


pieces_strategy = st.lists(
    st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.floats(0.0, 3.0),
              st.integers(1, 6), st.integers(0, 10_000)), min_size=1, max_size=12)


@settings(max_examples=40, deadline=None)
@given(pieces_strategy, st.floats(0.0, 2.0), st.integers(0, 10_000))
def test_the_r_tree_agrees_with_the_dense_kernel(spec, need, seed):
    items = []
    for cx, cy, r, k, s in spec:
        rng = np.random.default_rng(s)
        if k < 3:  # a disc
            items.append((np.array([[cx, cy]]), max(r, 0.1), len(items)))
        else:
            v = np.array([cx, cy]) + rng.uniform(-3, 3, (k, 2))
            hull = shapely.MultiPoint(v).convex_hull
            if hull.geom_type != "Polygon":
                continue
            ring = np.asarray(shapely.geometry.polygon.orient(hull).exterior.coords)[:-1]
            items.append((ring, 0.0, len(items)))
    if not items:
        return
    pieces = Pieces.build(items, tuple(f"p{i}" for i in range(len(items))))
    pts = np.random.default_rng(seed).uniform(-25, 25, (300, 2))
    signed, _ = segment_pieces(pts, pts, pieces)
    gap = signed - need
    dense = (gap >= 0).all(axis=1)
    tree = points_clear(pts, pieces, np.full(len(pieces), need))
    ties = (np.abs(gap) < 1e-9).any(axis=1)  # on the boundary: either rounding is right
    assert (tree == dense)[~ties].all()


# --- exports of a hidden track --------------------------------------------------------------


@pytest.fixture(scope="module")
def hidden_exports(masked, tmp_path_factory):
    """The committed Jacksboro plan (proven hidden above) exported against the masking
    scenario, in every format that carries it."""
    from hybrid_planner.checks.audit import audit_track
    from hybrid_planner.interop.export import export_track
    from hybrid_planner.earth.frame import Origin

    sc, _ = masked
    nodes = np.array(json.loads((ROOT / "reports" / "jacksboro" / "result.json").read_text())
                     ["stages"][-1]["nodes"])
    audit = audit_track(sc, nodes)
    assert audit.passed
    out = tmp_path_factory.mktemp("masking")
    for fmt in ("geojson", "kml", "qgc"):
        (out / f"t.{fmt}").write_text(export_track(fmt, sc, nodes, Origin(*sc.geo.origin),
                                                   audit=audit))
    return sc, nodes, out


@pytest.mark.parametrize("fmt", ["geojson", "kml", "qgc"])
def test_a_hidden_track_exported_passes_its_own_audit(hidden_exports, fmt, capsys):
    from hybrid_planner.cli.main import main

    _, _, out = hidden_exports
    assert main(["audit", str(out / f"t.{fmt}")]) == 0
    assert "audit PASSED" in capsys.readouterr().out


def test_the_qgc_fence_leaves_out_the_line_of_sight_ranges(hidden_exports):
    # A fence round a LOS radar's range would stop the vehicle where it flies hidden.
    sc, _, out = hidden_exports
    fence = json.loads((out / "t.qgc").read_text())["geoFence"]
    assert fence["circles"] == [] and len(sc.disc_threats) == 0


def test_the_viewsheds_travel_as_polygons_and_read_back_as_nothing(hidden_exports):
    from hybrid_planner.earth.frame import Origin, to_local
    from hybrid_planner.interop.formats import read_geofile

    sc, _, out = hidden_exports
    data = json.loads((out / "t.geojson").read_text())
    sheds = [f for f in data["features"] if f["properties"].get("kind") == "viewshed"]
    assert {f["properties"]["agl_m"] for f in sheds} == {sc.altitude.min_agl, sc.altitude.max_agl}
    origin = Origin(*sc.geo.origin)
    for f in sheds:  # each inside its radar's range (and a cell of growth)
        ring = np.array(f["geometry"]["coordinates"][0])
        xy = to_local(ring[:, 1], ring[:, 0], origin)
        radar = next(t for t in sc.threats if t.name == f["properties"]["radar"])
        assert np.hypot(*(xy - radar.center).T).max() <= radar.radius + 0.3
    for fmt in ("geojson", "kml"):
        air = read_geofile(out / f"t.{fmt}")
        assert len(air.shapes) == len(sc.threats)  # the three range circles, no viewshed
        assert any("viewshed" in text for text in air.ignored)


def test_a_zone_drawn_inside_a_range_is_still_judged(hidden_exports, tmp_path, capsys):
    # Hostile edit: a no-fly square across the track inside Radar C's range. The range
    # circle is not an obstacle; this square is one.
    from hybrid_planner.cli.main import main
    from hybrid_planner.earth.frame import Origin, to_geodetic

    sc, nodes, out = hidden_exports
    data = json.loads((out / "t.geojson").read_text())
    radar = next(t for t in sc.threats if t.name == "Radar C")
    inside = [p for p in nodes[:, :2] if np.hypot(*(p - radar.center)) < radar.radius - 1]
    c = inside[len(inside) // 2]
    square = c + np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3]])
    lat, lon = to_geodetic(square, Origin(*sc.geo.origin))
    data["features"].append({"type": "Feature", "properties": {"name": "edited no-fly"},
                             "geometry": {"type": "Polygon",
                                          "coordinates": [[[b, a] for a, b in zip(lat, lon)]]}})
    edited = tmp_path / "edited.geojson"
    edited.write_text(json.dumps(data))
    assert main(["audit", str(edited)]) != 0
    assert "edited no-fly" in capsys.readouterr().out


def test_generate_radars_writes_certified_masking_scenarios(tmp_path, capsys):
    from hybrid_planner.cli.main import main
    from hybrid_planner.refine.bound import lower_bound
    from hybrid_planner.geometry.masking import as_discs

    assert main(["generate", "--terrain", "--radars", "--count", "1", "--seed", "3",
                 "--out", str(tmp_path)]) == 0
    (path,) = sorted(tmp_path.glob("*.toml"))
    sc = hp.load_scenario(path)
    assert sc.threats and all(t.line_of_sight for t in sc.threats)
    assert not math.isfinite(lower_bound(as_discs(sc)).length)  # as discs: no way at all
    assert math.isfinite(lower_bound(sc).length)
    assert main(["generate", "--radars", "--out", str(tmp_path / "x")]) == 2
    assert "--radars" in capsys.readouterr().err


@pytest.mark.slow
def test_a_pop_up_line_of_sight_radar_is_re_planned_round_hidden():
    from hybrid_planner.errors import InputError
    from hybrid_planner.planning.planner import Planner

    sc = hp.load_scenario(ROOT / "scenarios" / "jacksboro.toml")
    nodes = np.array(json.loads((ROOT / "reports" / "jacksboro" / "result.json").read_text())
                     ["stages"][-1]["nodes"])
    p = nodes[14, :2]
    popup = {"name": "Pop-up", "kind": "radar", "center": [float(p[0]) + 0.5, float(p[1])],
             "radius": 3.0, "strength": 10.0, "antenna_agl": 10.0}
    planner = Planner(sc)
    res = planner.replan_track(sc, nodes, 8, [popup])
    assert res.final.audit.passed
    # No track the search and the usual seeds give holds the band below the new ceilings:
    # the finer graph's is asked before the NLP and polished first, and the rest get only
    # the repair budget (they took 300, 140 and 125 iterations when it came last).
    from hybrid_planner.planning.pipeline import FINER_SOURCE, REPAIR_ITERATIONS

    assert res.candidates[res.winner].source == FINER_SOURCE
    assert all(c.stages["refined"].iterations <= REPAIR_ITERATIONS
               for c in res.candidates if c.source != FINER_SOURCE)
    seen = [c for c in res.final.audit.checks if c.constraint == "line_of_sight"]
    assert any("Pop-up" in c.item for c in seen) and all(c.value == 0.0 for c in seen)
    # The new radar's disc crosses the old remainder: hidden now means the proof said so.
    from hybrid_planner.earth.terrain.los import radars_of

    surface = terrain_of(res.scenario)
    (radar,) = radars_of(res.scenario, surface)
    assert np.hypot(*(nodes[8:, :2] - radar.center).T).min() < radar.range_km
    with pytest.raises(InputError, match="center"):
        planner.replan_track(sc, nodes, 8, [{**popup, "center": [40.0, 0.0]}])


def test_the_waypoint_table_gives_each_hidden_margin_as_the_sight_lines_do(hidden_exports):
    # Independent: the DEM read whole and each sight line sampled (tests/test_los.py's brute
    # force): 3 m above the margin a waypoint is seen, 3 m below it hidden.
    from hybrid_planner.report.waypoints import csv_text, waypoints

    from test_los import seen_by_brute_force

    sc, nodes, _ = hidden_exports
    ref = SourceSurface(ROOT / "scenarios" / "terrain" / "jacksboro.tif", *sc.geo.origin[:2])
    wps = waypoints(sc, nodes)
    finite = [(i, w.hidden) for i, w in enumerate(wps) if np.isfinite(w.hidden)]
    assert finite and all(m > 0 for _, m in finite)  # the witness is hidden at every node
    assert any(np.isnan(w.hidden) for w in wps)      # and out of every range at some
    checked = 0
    for i, margin in finite:
        p, z = nodes[i, :2], nodes[i, 2]
        near = []
        for t in sc.threats:
            a = np.array(t.center)
            z_a = float(ref.height(a[None])[0]) + t.antenna_agl
            top = math.hypot(float(np.hypot(*(p - a))), (z + margin + 3.0 - z_a) / 1000.0)
            if top < t.radius:  # the point 3 m over the margin is still within slant range
                near.append((a, z_a))
        if not near:
            continue
        # The lowest ceiling's radar sees the point 3 m above; none sees it 3 m below.
        assert any(seen_by_brute_force(ref, a, z_a, p, z + margin + 3.0) for a, z_a in near)
        assert not any(seen_by_brute_force(ref, a, z_a, p, z + margin - 3.0) for a, z_a in near)
        checked += 1
    assert checked >= 1
    assert csv_text(wps).splitlines()[0].endswith(",hidden_margin_m")


def test_a_radar_of_absurd_range_costs_what_the_map_does(masked):
    # Hostile: the radius validation allows 1e7 km. The rays stop at the DEM's farthest
    # corner and the raster keeps at most MAX_NODES_SIDE nodes a side.
    from hybrid_planner.earth.terrain.los import MAX_NODES_SIDE, MAX_RAY_STEPS

    sc, surface = masked
    radar = radars_of(sc, surface)[1]
    huge = LosRadar(radar.name, radar.center, radar.antenna_z, 1.0e7)
    angles, dist, m = ceiling_rays(surface, huge)
    assert len(dist) <= MAX_RAY_STEPS + 1 and dist[-1] < 30.0
    raster = ceiling_raster(surface, [huge], extent=(-500, -500, 500, 500))
    assert max(raster.values.shape) <= MAX_NODES_SIDE + 1
    # Within the DEM the huge range agrees with a range that reaches the far corner.
    near = LosRadar(radar.name, radar.center, radar.antenna_z, float(dist[-1]))
    a = ceiling_raster(surface, [huge], extent=(-8, -8, 6, 5)).values
    b = ceiling_raster(surface, [near], extent=(-8, -8, 6, 5)).values
    assert np.array_equal(a, b)


def test_the_slope_near_a_triangle_bounds_the_dem_s_own_gradient_there(masked):
    # Independent: jacksboro.tif read whole (tests/dem_reference.py), its gradient by central
    # differences 1 m apart at random points inside triangles; the bound holds them all and
    # is at most the whole map's.
    from hybrid_planner.earth.terrain.los import slope_near

    sc, surface = masked
    ref = SourceSurface(ROOT / "scenarios" / "terrain" / "jacksboro.tif", *sc.geo.origin[:2])
    rng = np.random.default_rng(11)
    whole = slope_bound(surface)
    tighter = 0
    for _ in range(12):
        tri = rng.uniform([-12, -13], [12, 13], (3, 2))
        bound = slope_near(surface, tri)
        w = rng.dirichlet([1, 1, 1], 300)
        pts = w @ tri
        e = 0.001
        gx = (ref.height(pts + [e, 0]) - ref.height(pts - [e, 0])) / (2 * e)
        gy = (ref.height(pts + [0, e]) - ref.height(pts - [0, e])) / (2 * e)
        assert np.hypot(gx, gy).max() <= bound
        assert bound <= whole + 1e-9
        tighter += bound < 0.8 * whole
    assert tighter > 0  # somewhere it is the tighter bound it is for


@pytest.mark.slow
def test_a_terrain_frame_leg_is_judged_as_flown_against_brute_force_sight_lines(masked):
    # Independent: the DEM read whole, the flown path (the terrain plus the height above it
    # interpolated between the ends) sampled every 50 m, each point's sight line by brute
    # force. The proof's seen length bounds the sampled one; where it proves a leg hidden no
    # sample is seen; and high legs are seen somewhere (the check can fail).
    from test_los import seen_by_brute_force

    sc, surface = masked
    ref = SourceSurface(ROOT / "scenarios" / "terrain" / "jacksboro.tif", *sc.geo.origin[:2])
    nodes = np.array(json.loads((ROOT / "reports" / "jacksboro-masking" / "result.json")
                                .read_text())["stages"][-1]["nodes"])
    seen_somewhere = 0
    for agl in (40.0, 150.0):
        for i in range(8, 16):
            p, q = nodes[i].copy(), nodes[i + 1].copy()
            p[2] = float(surface.height(p[None, :2])[0]) + agl
            q[2] = float(surface.height(q[None, :2])[0]) + agl
            for radar, t in zip(radars_of(sc, surface), sc.threats):
                proof = sight(surface, radar, p, q, following=True)
                length = float(np.hypot(*(q[:2] - p[:2])))
                s = np.linspace(0, 1, max(int(length * 20), 2) + 1)
                flown = p[:2] + s[:, None] * (q[:2] - p[:2])
                z = ref.height(flown) + agl
                a = np.array(radar.center)
                z_a = float(ref.height(a[None])[0]) + t.antenna_agl
                seen = [math.hypot(float(np.hypot(*(f - a))), (zz - z_a) / 1000) <= radar.range_km
                        and seen_by_brute_force(ref, a, z_a, f, zz, step_m=20.0)
                        for f, zz in zip(flown, z)]
                sampled = np.mean(seen) * length
                if proof.seen_km == 0.0:
                    assert not any(seen), (i, radar.name, agl)
                assert sampled <= proof.seen_km + 2 * length / len(s) + 1e-9
                seen_somewhere += proof.seen_km > 0
    assert seen_somewhere > 0


@pytest.mark.slow
def test_an_end_a_radar_sees_is_a_certificate_that_no_track_passes(masked):
    # A 200 m mast 0.7 km from S: S is seen, so every track is seen near it. The plan says so
    # at once (no refinement stages) and the audit's own proof agrees on the coarse track:
    # it is seen from S for at least the length the certificate claims for every track.
    import re

    from hybrid_planner.model.scenario import Threat

    sc, surface = masked
    mast = Threat("Mast", "radar", (-10.5, 7.5), 3.0, 10.0, antenna_agl=200.0)
    bad = dataclasses.replace(sc, threats=sc.threats + (mast,))
    res = hp.plan(bad, seed=1)
    assert [s.name for s in res.stages] == ["coarse"] and not res.final.audit.passed
    (note,) = [n for n in res.notes if "no plan can pass" in n]
    assert note.startswith("S is seen by Mast")
    least_m = float(re.search(r"at least (\d+) m", note).group(1))
    radar = [r for r in radars_of(bad, surface) if r.name == "Mast"][0]
    first = sight(surface, radar, res.final.nodes[0], res.final.nodes[1])
    assert first.seen_km * 1000 >= least_m
    assert hp.plan(dataclasses.replace(bad, constraints=dataclasses.replace(
        bad.constraints, max_seen_km=1.0)), seed=1, settings=hp.PlanSettings(refine=False)
    ).notes == ()  # allowed to be seen over a km: no certificate


def test_a_polygon_marked_viewshed_that_no_carried_radar_casts_is_a_zone(hidden_exports, tmp_path,
                                                                         capsys):
    # Hostile edit: a no-fly square across the track, marked as a viewshed of a radar the
    # carried scenario does not have. It is judged as the zone it is, not read as nothing.
    from hybrid_planner.cli.main import main
    from hybrid_planner.earth.frame import Origin, to_geodetic

    sc, nodes, out = hidden_exports
    data = json.loads((out / "t.geojson").read_text())
    c = nodes[12, :2]
    square = c + np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3]])
    lat, lon = to_geodetic(square, Origin(*sc.geo.origin))
    data["features"].append({"type": "Feature",
                             "properties": {"name": "fake shed", "kind": "viewshed",
                                            "radar": "Nobody"},
                             "geometry": {"type": "Polygon",
                                          "coordinates": [[[b, a] for a, b in zip(lat, lon)]]}})
    edited = tmp_path / "edited.geojson"
    edited.write_text(json.dumps(data))
    assert main(["audit", str(edited)]) != 0
    assert "fake shed" in capsys.readouterr().out
