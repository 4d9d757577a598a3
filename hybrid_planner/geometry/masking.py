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
import math

import numpy as np
import shapely

from ..earth.terrain import end_heights, terrain_of
from ..earth.terrain.los import (DEFAULT_K, EARTH_RADIUS_KM, ceiling, radars_of, slant_km,
                                 slope_bound)
from ..earth.terrain.raster_cache import ceiling_raster_of
from ..model.scenario import Scenario, Zone
from ..tolerance import TOLERANCE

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
    from affine import Affine  # rasterio's geotransform type
    from rasterio import features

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
        raster = ceiling_raster_of(scenario, terrain, [radar], k, margin, box)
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
    if not scenario.sight_radars:
        return scenario

    terrain = terrain_of(scenario)
    keep = max(scenario.constraints.clearance_margin, 0.0) + 2 * terrain.cell_km
    ends = shapely.union_all([shapely.Point(p).buffer(keep, quad_segs=8)
                              for p in (scenario.start, scenario.goal, *scenario.via)])
    zones = []
    alt = scenario.altitude
    agl = alt.min_agl + min(HEADROOM_M, (alt.max_agl - alt.min_agl) / 4)
    for name, region in viewshed(scenario, terrain, agl).items():
        parts = simple_parts(region.difference(ends), terrain.cell_km)
        for i, part in enumerate(parts, start=1):
            ring = [(float(x), float(y)) for x, y in list(part.exterior.coords)[:-1]]
            if len(ring) >= 3:
                zones.append(Zone(name=f"{PREFIX}{name} ({i})", polygon=tuple(ring),
                                  kind="viewshed"))
    return dataclasses.replace(scenario, zones=scenario.zones + tuple(zones))


def simple_parts(region, cell: float) -> list:
    """The region's polygons, holes filled, simplified within half a cell (after growing by
    it, so still a superset), merged by closing until at most MAX_PARTS remain."""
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
    if not scenario.sight_radars:
        return []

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
    if not scenario.sight_radars:
        return None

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

