"""Polygons of real size (thousands of vertices: digitised arcs, coastlines) made small enough
to plan with, without losing certification.

The stages plan around an *outer* simplification Q of every large exclusion polygon P (Q holds
P, within 1.5 eps of it), and inside an *inner* one of every large fence: a track that keeps the
margin from Q keeps it from P, so the audit, which judges P itself, is never weakened. The
lower bound takes the opposite side (inner for exclusions, outer for fences): every track that
avoids P avoids that smaller obstacle too, so the shortest path around it is still a valid
lower bound. Each side is checked after it is built (containment by shapely, simple, S and T
still clear); where a check fails the polygon is kept as it is.
"""

from __future__ import annotations

import dataclasses
import math

import shapely

from ..model.scenario import Scenario, Zone

#: Polygons with more vertices than this are simplified.
MAX_VERTICES = 64
#: A simplified shape with more vertices than this is offset further, doubling the offset up
#: to this share of the margin (_coarser).
COARSE_VERTICES = 150
COARSE_SHARE = 0.4

#: The offset as a share of the clearance margin (or, with no margin, of the polygon's size),
#: for planning and (coarser: only the gap depends on it) for the bound.
MARGIN_SHARE = {"plan": 0.05, "bound": 0.1}
SIZE_SHARE = {"plan": 1e-3, "bound": 2e-3}


def simplified(scenario: Scenario, side: str) -> Scenario:
    """The scenario with large polygons replaced: side = "plan" (outer exclusions, inner
    fences) or "bound" (inner exclusions, outer fences). Unchanged when nothing is large."""
    if side not in ("plan", "bound"):
        raise ValueError(f"side must be 'plan' or 'bound', got {side!r}")
    if not any(z.polygon is not None and len(z.polygon) > MAX_VERTICES for z in scenario.zones):
        return scenario
    zones = tuple(_zone(z, scenario, side) for z in scenario.zones)
    return dataclasses.replace(scenario, zones=zones)


def _zone(z: Zone, scenario: Scenario, side: str) -> Zone:
    if z.polygon is None or len(z.polygon) <= MAX_VERTICES:
        return z

    poly = shapely.Polygon(z.polygon)
    size = math.sqrt(poly.area)
    margin = scenario.constraints.clearance_margin
    eps = MARGIN_SHARE[side] * margin if margin > 0 else SIZE_SHARE[side] * size
    eps = min(eps, SIZE_SHARE[side] * 10 * size)
    grow = (side == "plan") != z.inclusion  # outer for planning round an exclusion, ...
    if not z.inclusion:
        hull = _by_hull(poly, eps, scenario, z, side)
        if hull is not None:
            return dataclasses.replace(z, polygon=hull)
        if side == "plan":  # S or T in a bay: fill the bays no track needs (a superset still)
            poly = _filled(poly, eps, scenario, z)
    for attempt in range(4):
        e = eps / 2 ** attempt
        q = _offset(poly, e if grow else -e)
        if q is not None and _acceptable(q, poly, grow, scenario, z, side):
            q = _coarser(q, poly, e, grow, scenario, z, side)
            return dataclasses.replace(z, polygon=tuple(
                (float(x), float(y)) for x, y in list(q.exterior.coords)[:-1]))
    return z


def _coarser(q, poly, e: float, grow: bool, scenario: Scenario, z: Zone, side: str):
    """A shape still within COARSE_SHARE of the margin of the zone, with at most
    COARSE_VERTICES vertices where one is found by doubling the offset: a wiggly coast the
    track must follow (S in one of its bays) gave the NLP hundreds of pieces. The plan keeps
    the margin from it (a superset) and the bound goes round a subset, so both stay valid; the
    certified gap says what the coarser shape costs."""
    m = scenario.constraints.clearance_margin
    while len(q.exterior.coords) - 1 > COARSE_VERTICES and m > 0 and e < COARSE_SHARE * m:
        e = min(2 * e, COARSE_SHARE * m)
        wider = _offset(poly, e if grow else -e)
        if wider is None or not _acceptable(wider, poly, grow, scenario, z, side):
            break
        q = wider
    return q


def _others(scenario: Scenario, z: Zone) -> list:
    """What a track may have to pass beside in a bay of zone z: the via points, the threats'
    discs, the other exclusion zones and the fences' edges (shapely geometries)."""
    out = [shapely.Point(v) for v in scenario.via]
    out += [shapely.Point(t.center).buffer(t.radius, quad_segs=8) for t in scenario.disc_threats]
    for o in scenario.zones:
        if o is z:
            continue
        region = shapely.Polygon(o.polygon) if o.polygon is not None else \
            shapely.Point(o.center).buffer(o.radius, quad_segs=32)
        out.append(region.boundary if o.inclusion else region)
    return out


def _filled(poly, eps: float, scenario: Scenario, z: Zone):
    """The zone with the bays of its hull filled where nothing lies within twice the margin
    of them (S, T, via points, threats, other zones): a superset to plan round, whose
    wiggles are left only where a track may have to follow them."""
    m = scenario.constraints.clearance_margin
    reach = 2 * m + 2 * eps
    bays = poly.convex_hull.difference(poly)
    things = [shapely.Point(p) for p in (scenario.start, scenario.goal)] + _others(scenario, z)
    tree = shapely.STRtree(things)
    fill = [b for b in getattr(bays, "geoms", [bays]) if b.area > 0
            and not len(tree.query(b, predicate="dwithin", distance=reach))]
    if not fill:
        return poly
    out = shapely.union_all([poly, *fill])
    return out if out.geom_type == "Polygon" and not len(out.interiors) else poly


def _by_hull(poly, eps: float, scenario: Scenario, z: Zone, side: str):
    """An exclusion zone's convex hull, simplified (outwards to plan round, inwards for the
    bound), when S and T keep the margin from the hull and its bays hold nothing else.

    Then the hull changes no shortest path: a track from outside the hull that enters a bay
    leaves it by the mouth it came in by (a bay's only opening), and the mouth's chord is no
    longer than the way through the bay and is free (nothing else lies within twice the margin
    of a bay, and the margin grows the hull into hull(P + margin)). So the plan loses nothing,
    and the bound, over a shape inside the hull, stays a lower bound on every track round the
    zone. A planning shape that follows every wiggle of a coastline gave the NLP hundreds of
    pieces and the bound a tangent graph of thousands of circles (a 2,000-vertex fractal coast
    took 6 to 70 s; the audit always judges the zone as given)."""
    hull = poly.convex_hull
    m = scenario.constraints.clearance_margin
    bays = hull.difference(poly)
    if not bays.is_empty:
        reach = 2 * m + 2 * eps
        # Distances, not a buffer of the bays (a 2,000-spike star's took half a second).
        if any(bays.distance(g) < reach for g in _others(scenario, z)):
            return None
    (x0, y0), (x1, y1) = scenario.bounds
    if not shapely.box(x0, y0, x1, y1).covers(hull):
        return None  # the bound's box: a mouth outside it is no way
    for p in (scenario.start, scenario.goal):
        if hull.distance(shapely.Point(p)) < m + 2 * eps:
            return None
    outward = side == "plan"
    for attempt in range(4):
        e = eps / 2 ** attempt
        q = _offset(hull, e if outward else -e)
        if q is None or len(q.exterior.coords) - 1 < 3:
            continue
        if outward and _acceptable(q, poly, True, scenario, z, "plan"):
            return tuple((float(x), float(y)) for x, y in list(q.exterior.coords)[:-1])
        if not outward and hull.covers(q):
            return tuple((float(x), float(y)) for x, y in list(q.exterior.coords)[:-1])
    return None


def _offset(poly, e: float):
    """poly offset by e (outwards when > 0), then simplified within 0.6 |e|: the offset's
    boundary lies at least cos(22.5 deg) |e| = 0.92 |e| from poly's (round joins of two chords
    per quarter), so the simplified one stays on the same side."""
    q = poly.buffer(e, quad_segs=2, join_style="round")
    if e < 0 and q.geom_type == "MultiPolygon":
        # Inwards a wiggly polygon parts at its thin necks: its largest part is still inside
        # it (for the bound, a smaller obstacle; for a fence, a smaller region).
        q = max(q.geoms, key=lambda g: g.area)
    if q.is_empty or q.geom_type != "Polygon":
        return None
    q = q.simplify(0.6 * abs(e), preserve_topology=True)
    if q.is_empty or q.geom_type != "Polygon" or not q.is_valid or len(q.interiors):
        return None
    return q


def _acceptable(q, poly, grow: bool, scenario: Scenario, z: Zone, side: str) -> bool:
    if not (q.covers(poly) if grow else poly.covers(q)):
        return False
    if len(q.exterior.coords) - 1 < 3 or len(q.exterior.coords) - 1 >= len(z.polygon):
        return False
    if side == "plan":  # S and T must still clear the planning shape, as the scenario's check asks
        m = scenario.constraints.clearance_margin
        for p in (scenario.start, scenario.goal):
            pt = shapely.Point(p)
            if z.inclusion and not (q.contains(pt) and q.boundary.distance(pt) >= m):
                return False
            if not z.inclusion and q.distance(pt) < m:
                return False
    return True
