"""Line-of-sight radars as the planning stages see them (SPEC §8): their viewsheds as zones.

A point above (x, y) is hidden exactly below its masking ceiling (terrain/los.py), so where
the ceiling lies below the terrain plus min_agl no height of the band hides the vehicle: that
ground (the radar's viewshed at min_agl) is a no-fly zone for the horizontal stages, planned
round with the clearance margin like any zone. Over the rest of a radar's range the heights
are the altitude profile's to keep under the ceiling (refine/profile.py). Neither is trusted:
the audit proves what each radar sees (altitude.los_checks).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..scenario import Scenario, Zone

#: Zone name prefix of a viewshed (reports and messages name the radar after it).
PREFIX = "viewshed of "
#: At most this many viewshed parts a radar: more are merged by closing (a superset).
MAX_PARTS = 40
#: The zones are the viewsheds this high (m) above min_agl (at most a quarter of the band):
#: where the hidden layer above min_agl is thinner, the climb limits rarely let a track keep
#: inside it, and candidates sent there fail the profile.
HEADROOM_M = 30.0


def viewshed(scenario: Scenario, terrain, agl: float):
    """The ground over which a vehicle `agl` m above the terrain is seen by some LOS radar,
    by radar name: {name: shapely geometry} from the ceiling raster (a guide on the DEM's
    cell; every part grown by one cell so that the raster's smoothing does not leave a seen
    corner out)."""
    import shapely
    from affine import Affine
    from rasterio import features

    from ..terrain.los import DEFAULT_K, ceiling_raster, radars_of

    k = scenario.terrain.refraction_k or DEFAULT_K
    margin = scenario.constraints.los_margin_m
    (x0, y0), (x1, y1) = scenario.bounds
    out = {}
    for radar in radars_of(scenario, terrain):
        r = radar.range_km
        cx, cy = radar.center
        box = (max(x0, cx - r), max(y0, cy - r), min(x1, cx + r), min(y1, cy + r))
        if box[0] >= box[2] or box[1] >= box[3]:
            continue
        raster = ceiling_raster(terrain, [radar], k, margin, extent=box)
        ny, nx = raster.values.shape
        gx, gy = np.meshgrid(raster.x0 + raster.step * np.arange(nx),
                             raster.y0 + raster.step * np.arange(ny))
        pts = np.column_stack([gx.ravel(), gy.ravel()])
        ground = np.full(len(pts), -np.inf)  # off the DEM: outside the bounds, never flown
        on = terrain.covers(pts)
        ground[on] = terrain.height(pts[on])
        seen = (raster.values < ground.reshape(ny, nx) + agl).astype(np.uint8)
        if not seen.any():
            continue
        step = raster.step
        move = Affine(step, 0, raster.x0 - step / 2, 0, step, raster.y0 - step / 2)
        cells = [shapely.geometry.shape(g) for g, _ in features.shapes(seen, mask=seen.astype(bool),
                                                                        transform=move)]
        region = shapely.union_all(cells).buffer(step, join_style="mitre")
        out[radar.name] = region
    return out


def for_planning(scenario: Scenario) -> Scenario:
    """The scenario the horizontal stages plan: each LOS radar's viewshed at min_agl added as
    exclusion zones (holes filled, a margin-wide disc round S, T and the via points left
    open: an end the radar sees fails the audit, not the search). Unchanged in 2-D or
    without LOS radars."""
    if not scenario.three_d or not any(t.line_of_sight for t in scenario.threats):
        return scenario
    import shapely

    from ..terrain import terrain_of

    terrain = terrain_of(scenario)
    keep = max(scenario.constraints.clearance_margin, 0.0) + 2 * terrain.cell_km
    ends = shapely.union_all([shapely.Point(p).buffer(keep, quad_segs=8)
                              for p in (scenario.start, scenario.goal, *scenario.via)])
    zones = []
    alt = scenario.altitude
    agl = alt.min_agl + min(HEADROOM_M, (alt.max_agl - alt.min_agl) / 4)
    for name, region in viewshed(scenario, terrain, agl).items():
        parts = _parts(region.difference(ends), terrain.cell_km)
        for i, part in enumerate(parts, start=1):
            ring = [(float(x), float(y)) for x, y in list(part.exterior.coords)[:-1]]
            if len(ring) >= 3:
                zones.append(Zone(name=f"{PREFIX}{name} ({i})", polygon=tuple(ring),
                                  kind="viewshed"))
    return dataclasses.replace(scenario, zones=scenario.zones + tuple(zones))


def _parts(region, cell: float) -> list:
    """The region's polygons, holes filled, simplified within half a cell (after growing by
    it, so still a superset), merged by closing until at most MAX_PARTS remain."""
    import shapely

    grow = cell
    while True:
        shape = region.buffer(cell / 2, join_style="mitre").simplify(cell / 2)
        polys = [shapely.Polygon(g.exterior) for g in getattr(shape, "geoms", [shape])
                 if g.geom_type == "Polygon" and not g.is_empty]
        if len(polys) <= MAX_PARTS:
            merged = shapely.union_all(polys)
            return [shapely.Polygon(g.exterior) for g in getattr(merged, "geoms", [merged])
                    if g.geom_type == "Polygon" and not g.is_empty]
        region = region.buffer(grow, join_style="mitre")
        grow *= 2


def as_discs(scenario: Scenario) -> Scenario:
    """The same scenario with every antenna_agl removed: the radars as the discs of §1 (SPEC
    §8's reference comparison). Outside a disc a radar sees nothing (the slant range is at
    least the horizontal one), so a track that clears the discs is hidden from them."""
    if not any(t.line_of_sight for t in scenario.threats):
        return scenario
    return dataclasses.replace(scenario, threats=tuple(
        dataclasses.replace(t, antenna_agl=None) for t in scenario.threats))


def viewshed_rings(scenario: Scenario) -> list[tuple[str, float, np.ndarray]]:
    """(radar name, height above the ground m, exterior ring (k, 2) km) of each LOS radar's
    viewshed at min_agl and at max_agl, for the exports (what Google Earth and QGIS users
    open); [] in 2-D or without LOS radars."""
    if not scenario.three_d or not any(t.line_of_sight for t in scenario.threats):
        return []
    from ..terrain import terrain_of

    terrain = terrain_of(scenario)
    out = []
    for agl in (scenario.altitude.min_agl, scenario.altitude.max_agl):
        for name, region in viewshed(scenario, terrain, agl).items():
            shape = region.simplify(terrain.cell_km / 2)
            for part in getattr(shape, "geoms", [shape]):
                if part.geom_type == "Polygon" and not part.is_empty:
                    out.append((name, float(agl), np.asarray(part.exterior.coords)))
    return out


def seen_end(scenario: Scenario) -> str | None:
    """Why no track can pass when S or T is seen, or None. The hidden margin M - z is
    Lipschitz along any track, at most the map's steepest slope plus the bulge plus the
    steepest climb or descent (m per km flown), so where an end is seen by `m` metres every
    track is seen over at least m / that from it (or until it leaves the slant range):
    longer than max_seen_km, and no plan can pass. (Via points are the ends of their legs.)"""
    if not scenario.three_d or not any(t.line_of_sight for t in scenario.threats):
        return None
    import math

    from ..terrain import end_heights, terrain_of
    from ..terrain.los import (DEFAULT_K, EARTH_RADIUS_KM, ceiling, radars_of, slant_km,
                               slope_bound)
    from ..tolerance import TOLERANCE

    terrain = terrain_of(scenario)
    alt, c = scenario.altitude, scenario.constraints
    k = scenario.terrain.refraction_k or DEFAULT_K
    steep = math.radians(min(max(alt.climb_limit_deg, alt.descent_limit_deg), 89.0))
    zs, zt = end_heights(scenario, terrain)
    for label, xy, z in (("S", scenario.start, zs), ("T", scenario.goal, zt)):
        p = np.asarray(xy, float)
        for radar in radars_of(scenario, terrain):
            slant = slant_km(radar, p, z)
            if slant >= radar.range_km:
                continue
            m = float(ceiling(terrain, radar, p[None], k, c.los_margin_m)[0]) - z
            if not m < 0:
                continue
            lip = (slope_bound(terrain) + 1000.0 * radar.range_km / (k * EARTH_RADIUS_KM)
                   + 1000.0 * math.tan(steep))  # m of margin per km flown
            least = min(-m / lip, (radar.range_km - slant) * math.cos(steep))
            if least > c.max_seen_km + TOLERANCE:
                return (f"{label} is seen by {radar.name} ({-m:.1f} m above its masking "
                        f"ceiling, within its range): every track is seen over at least "
                        f"{least * 1000:.0f} m from it, more than max_seen_km = "
                        f"{c.max_seen_km:g} km allows, so no plan can pass. Move {label} "
                        f"lower or out of sight, or allow max_seen_km.")
    return None


#: Each km the least-exposed route flies through a viewshed counts as this many km flown.
EXPOSURE_WEIGHT = 50.0
#: The route's grid has about this many nodes on its longer side (or the DEM's cell).
ROUTE_NODES = 300


def open_gates(scenario: Scenario, work: Scenario) -> tuple[Scenario, np.ndarray | None, str]:
    """Where max_seen_km > 0 lets the track be seen and the viewshed zones of `work`
    (for_planning's) close every way from S to T: the least-exposed way (a shortest path on a
    grid clear of the other obstacles by the margin, each km inside a viewshed counting
    EXPOSURE_WEIGHT km), `work` with a gate cut through the viewsheds along its seen parts,
    and a note; else (work, None, ""). The profile then flies the gate as low as the band
    lets it (refine/profile.py), and the audit counts what is seen against max_seen_km."""
    c = scenario.constraints
    views = [z for z in work.zones if z.kind == "viewshed"]
    if c.max_seen_km <= 0 or not views or not scenario.three_d:
        return work, None, ""
    import shapely

    from ..refine.bound import lower_bound
    from .simplify import simplified

    if np.isfinite(lower_bound(simplified(work, "plan")).length):
        return work, None, ""  # a way round the viewsheds exists
    seen = shapely.union_all([shapely.Polygon(z.polygon) for z in views])
    route = _least_exposed(scenario, seen)
    if route is None:
        return work, None, ""
    line = shapely.LineString(route)
    exposed = line.intersection(seen).length
    gate = line.intersection(seen).buffer(max(c.clearance_margin, 0.0) + 2 * _step(scenario))
    zones = [z for z in work.zones if z.kind != "viewshed"]
    cell = _step(scenario) / 2  # the gate is 2 steps wider than the margin each side
    for z in views:
        rest = shapely.Polygon(z.polygon).difference(gate)
        if rest.is_empty:
            continue
        for k, part in enumerate(_parts(rest, cell), start=1):
            part = part.difference(gate)  # _parts grows by half a cell: the gate stays cut
            for piece in getattr(part, "geoms", [part]):
                if piece.geom_type != "Polygon" or piece.is_empty or piece.area <= 0:
                    continue
                ring = [(float(x), float(y)) for x, y in list(piece.exterior.coords)[:-1]]
                if len(ring) >= 3:
                    zones.append(dataclasses.replace(z, name=f"{z.name} {k}",
                                                     polygon=tuple(ring)))
    note = (f"The line-of-sight radars' viewsheds close every hidden way from S to T; "
            f"max_seen_km = {c.max_seen_km:g} lets the track be seen, so a gate is opened "
            f"along the least-exposed way (about {exposed:.2f} km inside the viewsheds at "
            f"{scenario.altitude.min_agl:g} m plus the headroom).")
    return dataclasses.replace(work, zones=tuple(zones)), route, note


def _step(scenario: Scenario) -> float:
    from ..terrain import terrain_of

    (x0, y0), (x1, y1) = scenario.bounds
    return max(terrain_of(scenario).cell_km, max(x1 - x0, y1 - y0) / ROUTE_NODES)


def _least_exposed(scenario: Scenario, seen) -> np.ndarray | None:
    """S -> T (k, 2) on an 8-connected grid clear of the scenario's obstacles by the margin,
    each edge weighted by its length times 1 + EXPOSURE_WEIGHT x its share inside `seen`;
    None where the grid has no way."""
    import shapely
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from .shapes import obstacle_pieces, points_clear

    (x0, y0), (x1, y1) = scenario.bounds
    h = _step(scenario)
    xs, ys = np.arange(x0, x1 + h / 2, h), np.arange(y0, y1 + h / 2, h)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    margin = max(scenario.constraints.clearance_margin, 0.0)
    ok = points_clear(pts, obstacle_pieces(scenario), margin)
    inside = shapely.contains_xy(seen, pts[:, 0], pts[:, 1]).astype(float)
    ny, nx = gx.shape
    index = np.arange(len(pts)).reshape(ny, nx)
    rows, cols, weights = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        b = index[max(0, di):ny + min(0, di) or None, max(0, dj):nx + min(0, dj) or None].ravel()
        a = index[max(0, -di):ny - max(0, di) or None, max(0, -dj):nx - max(0, dj) or None].ravel()
        keep = ok[a] & ok[b]
        a, b = a[keep], b[keep]
        length = h * float(np.hypot(di, dj))
        w = length * (1.0 + EXPOSURE_WEIGHT * (inside[a] + inside[b]) / 2)
        rows += [a, b]
        cols += [b, a]
        weights += [w, w]
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(len(pts), len(pts))).tocsr()
    ends = []
    for p in (scenario.start, scenario.goal):
        d = np.hypot(*(pts - np.asarray(p, float)).T)
        d[~ok] = np.inf
        ends.append(int(np.argmin(d)))
    dist, pred = dijkstra(graph, indices=ends[0], return_predecessors=True)
    if not np.isfinite(dist[ends[1]]):
        return None
    path, k = [], ends[1]
    while k != ends[0] and k >= 0:
        path.append(pts[k])
        k = pred[k]
    path.append(pts[ends[0]])
    route = np.vstack([np.asarray(scenario.start, float), *path[::-1],
                       np.asarray(scenario.goal, float)])
    simple = shapely.LineString(route).simplify(h / 2)
    return np.asarray(simple.coords)
