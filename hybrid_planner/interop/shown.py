"""What a file shows against the scenario it carries (SPEC §7: what a file shows is judged).

A mission planner edits the fence in QGroundControl, not the scenario our export hides in the
file; the vehicle enforces the fence. So a file is judged against both:

- the carried scenario, with its margin, as planned;
- every shape the file shows. A shown shape the carried scenario already covers (an exclusion
  inside a carried threat or zone grown by the margin, as our exports write them; a fence that
  holds the carried fences) is judged as the boundary it is, without margin; a shape it does
  not cover (added or moved in another tool) is judged with the scenario's margin, as
  importing it would plan it, and is named as a difference.

Shown fences form their own union: a fence added in QGroundControl can only narrow where the
track may go, never widen the carried fences.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import shapely

from ..earth.frame import Origin
from ..errors import InputError
from ..model.scenario import Scenario, Zone
from .formats.common import project

#: Containment is tested to within this (km); circles are exact against discs and 1024-gons
#: elsewhere (the polygons' error, 5e-6 of a radius, is added to the tolerance).
COVER_TOL_KM = 1e-3
_QUAD = 256


@dataclasses.dataclass(frozen=True)
class Judged:
    """One scenario a track is judged against, and how its checks are labelled."""

    label: str
    """Empty for the first (the carried scenario with the uncovered shapes): every check of
    it counts; of the others only the clearance checks (`Audit.combined`)."""
    scenario: Scenario


def shown_zones(scenario: Scenario, air) -> list[Zone]:
    """The file's shapes as zones in the scenario's local frame (threats become discs)."""
    if not air.shapes:
        return []
    if scenario.geo is None:
        raise InputError(scenario.source or air.source, "geo.origin", "is missing: the airspace "
                         f"{air.source} shows needs the scenario's [geo] origin")
    zones, threats = project(air.shapes, Origin(*scenario.geo.origin))
    out = []
    for z in zones + threats:
        poly = tuple(tuple(v) for v in z["polygon"]) if "polygon" in z else None
        # The kind names where the file shows it, for the difference lines.
        out.append(Zone(name=f"shown: {z['name']}", polygon=poly,
                        center=None if poly else tuple(z["center"]),
                        radius=None if poly else z["radius"],
                        inclusion=bool(z.get("inclusion", False)), kind=z["where"]))
    return out


def _region(z: Zone, grow: float = 0.0, outer: bool = False):
    """The zone as a shapely region, grown by `grow`; a circle as a polygon inside it, or
    (outer) grown so that it holds the circle."""
    if z.is_circle:
        r = z.radius + grow
        if outer:
            r /= math.cos(math.pi / (4 * _QUAD))
        return shapely.Point(z.center).buffer(max(r, 0.0), quad_segs=_QUAD)
    poly = shapely.Polygon(z.polygon)
    return poly.buffer(grow, quad_segs=_QUAD) if grow else poly


def _carried_exclusions(scenario: Scenario, grow: float):
    regions = [shapely.Point(t.center).buffer(t.radius + grow, quad_segs=_QUAD)
               for t in scenario.disc_threats]
    regions += [_region(z, grow) for z in scenario.exclusions]
    return shapely.union_all(regions) if regions else None


def _tolerance(scenario: Scenario, shown: list[Zone]) -> float:
    radii = [t.radius for t in scenario.threats] + [z.radius for z in scenario.zones + tuple(shown)
                                                     if z.is_circle]
    return COVER_TOL_KM + 1e-5 * (max(radii) if radii else 0.0)


def _in_a_disc(z: Zone, scenario: Scenario, m: float) -> bool:
    """Exactly: does one carried threat or circular zone, grown by the margin, hold z?"""
    discs = [(t.center, t.radius + m) for t in scenario.disc_threats]
    discs += [(c.center, c.radius + m) for c in scenario.exclusions if c.is_circle]
    for center, radius in discs:
        if z.is_circle:
            if math.dist(z.center, center) + z.radius <= radius + COVER_TOL_KM:
                return True
        elif max(math.dist(v, center) for v in z.polygon) <= radius + COVER_TOL_KM:
            return True
    return False


def _a_range(z: Zone, scenario: Scenario) -> bool:
    """Is z a line-of-sight radar's range circle, as the exports draw it (every vertex on
    the circle within the polygon's sag)? Only that circle: a zone drawn inside a range is
    a zone."""
    for t in scenario.sight_radars:
        slack = COVER_TOL_KM + 2e-3 * t.radius
        if z.is_circle:
            if math.dist(z.center, t.center) <= slack and abs(z.radius - t.radius) <= slack:
                return True
        elif all(abs(math.dist(v, t.center) - t.radius) <= slack for v in z.polygon):
            return True
    return False


def split(scenario: Scenario, shown: list[Zone]) -> tuple[list[Zone], list[Zone], bool, list[str]]:
    """(covered exclusions, uncovered exclusions, whether the shown fences hold the carried
    ones, the differences in words)."""
    m = scenario.constraints.clearance_margin
    grown = None
    covered, uncovered, words = [], [], []
    for z in (z for z in shown if not z.inclusion):
        if _a_range(z, scenario):
            continue  # a line-of-sight radar's range as exported: judged by what it sees
        if _in_a_disc(z, scenario, m):
            covered.append(z)
            continue
        if grown is None:
            grown = _carried_exclusions(scenario, m + _tolerance(scenario, shown)) or False
        if grown is not False and grown.covers(_region(z, outer=True)):
            covered.append(z)
        else:
            uncovered.append(z)
            words.append(f"{z.name[len('shown: '):]} at {z.kind} (a no-fly zone the carried "
                         f"scenario does not hold: judged with the {m:g} km margin)")
    fences = [z for z in shown if z.inclusion]
    fences_hold = True
    if fences:
        carried = [_region(z) for z in scenario.fences]
        union = shapely.union_all([_region(z, COVER_TOL_KM) for z in fences])
        inner = shapely.union_all(carried).buffer(-m) if carried else None
        fences_hold = inner is not None and union.covers(inner)
        if not fences_hold:
            words.append(f"{', '.join(z.name[len('shown: '):] for z in fences)} (geofences "
                         f"narrower than the carried ones: judged with the {m:g} km margin)")
    words += _not_shown(scenario, shown)
    return covered, uncovered, fences_hold, words


def _not_shown(scenario: Scenario, shown: list[Zone]) -> list[str]:
    """Carried obstacles that no shown shape holds (deleted in another tool): still judged,
    but the vehicle will not enforce them. A circle drawn as a polygon (GeoJSON, KML: 72
    vertices) shows its disc within the polygon's sag, 0.1% of the radius."""
    if not shown:
        return []
    excl = [_region(z) for z in shown if not z.inclusion]
    union = shapely.union_all(excl) if excl else None
    out = []
    inner = [(t.name, shapely.Point(t.center).buffer(t.radius, quad_segs=_QUAD), t.radius)
             for t in scenario.disc_threats]
    inner += [(z.name, _region(z), z.radius or 0.0) for z in scenario.exclusions]
    for name, region, radius in inner:
        slack = COVER_TOL_KM + 2e-3 * radius
        if union is None or not union.buffer(slack).covers(region):
            out.append(f"{name} (carried, but the file no longer shows it: judged all the same)")
    fences = [z for z in shown if z.inclusion]
    if scenario.fences and not fences:
        out.append("the carried geofences (the file shows none: judged all the same)")
    return out


def judged(scenario: Scenario, air) -> tuple[list[Judged], list[str]]:
    """The scenarios a file's track is judged against, and the differences in words."""
    shown = shown_zones(scenario, air)
    if not shown:
        return [Judged("", scenario)], []
    covered, uncovered, fences_hold, words = split(scenario, shown)
    c = scenario.constraints
    out = [Judged("", dataclasses.replace(scenario, zones=scenario.zones + tuple(uncovered)))]
    if covered:
        out.append(Judged("as shown, no margin", dataclasses.replace(
            scenario, threats=(), zones=tuple(covered),
            constraints=dataclasses.replace(c, clearance_margin=0.0))))
    fences = tuple(z for z in shown if z.inclusion)
    if fences:
        margin = 0.0 if fences_hold else c.clearance_margin
        out.append(Judged("shown geofences", dataclasses.replace(
            scenario, threats=(), zones=fences,
            constraints=dataclasses.replace(c, clearance_margin=margin))))
    return out, words


def with_shown(scenario: Scenario, air) -> tuple[Scenario, list[str]]:
    """The carried scenario, with every shown shape it does not cover added as a zone (for
    planning a file again: nothing it shows is lost)."""
    shown = shown_zones(scenario, air)
    if not shown:
        return scenario, []
    _, uncovered, fences_hold, words = split(scenario, shown)
    zones = scenario.zones + tuple(uncovered)
    if not fences_hold:
        # A narrower fence the planner must keep to: where both it and the carried fences
        # allow, in place of the carried fences.
        zones = tuple(z for z in zones if not z.inclusion) + tuple(
            _narrowed_fences(scenario, [z for z in shown if z.inclusion]))
    return dataclasses.replace(scenario, zones=zones), words


def _narrowed_fences(scenario: Scenario, fences: list[Zone]) -> list[Zone]:
    """Fences as zones the planner can take: the shown fences where no carried fence exists,
    else their intersection with the carried union (as polygons)."""
    if not scenario.fences:
        return list(fences)
    both = shapely.union_all([_region(z) for z in fences]).intersection(
        shapely.union_all([_region(z) for z in scenario.fences]))
    parts = getattr(both, "geoms", [both])
    out = []
    for k, p in enumerate(parts):
        if p.geom_type != "Polygon" or p.area <= 0:
            continue
        out.append(Zone(name=f"shown geofence {k + 1}", kind="shown",
                        polygon=tuple(tuple(map(float, v)) for v in np.asarray(p.exterior.coords)[:-1]),
                        inclusion=True))
    return out
