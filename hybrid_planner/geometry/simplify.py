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

from ..scenario import Scenario, Zone

#: Polygons with more vertices than this are simplified.
MAX_VERTICES = 64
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
    import shapely

    poly = shapely.Polygon(z.polygon)
    size = math.sqrt(poly.area)
    margin = scenario.constraints.clearance_margin
    eps = MARGIN_SHARE[side] * margin if margin > 0 else SIZE_SHARE[side] * size
    eps = min(eps, SIZE_SHARE[side] * 10 * size)
    grow = (side == "plan") != z.inclusion  # outer for planning round an exclusion, ...
    for attempt in range(4):
        e = eps / 2 ** attempt
        q = _offset(poly, e if grow else -e)
        if q is not None and _acceptable(q, poly, grow, scenario, z, side):
            return dataclasses.replace(z, polygon=tuple(
                (float(x), float(y)) for x, y in list(q.exterior.coords)[:-1]))
    return z


def _offset(poly, e: float):
    """poly offset by e (outwards when > 0), then simplified within 0.6 |e|: the offset's
    boundary lies at least cos(22.5 deg) |e| = 0.92 |e| from poly's (round joins of two chords
    per quarter), so the simplified one stays on the same side."""
    q = poly.buffer(e, quad_segs=2, join_style="round")
    if q.is_empty or q.geom_type != "Polygon":
        return None
    q = q.simplify(0.6 * abs(e), preserve_topology=True)
    if q.is_empty or q.geom_type != "Polygon" or not q.is_valid or len(q.interiors):
        return None
    return q


def _acceptable(q, poly, grow: bool, scenario: Scenario, z: Zone, side: str) -> bool:
    import shapely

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
