"""Independent constraint audit: recomputes every constraint from the nodes alone.

It never trusts a solver and shares no kernel with the optimisers: lengths and clearances come
from shapely's geometry, turn angles from atan2 of cross and dot products, node by node. Each constraint
instance gets its value, limit, slack ("margin", positive when satisfied) and pass/fail.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import shapely

from ..earth.terrain import terrain_of
from ..earth.terrain.files import dem_digest, dem_name
from ..geometry.corners import arc_distance, fillets
from ..model.scenario import Scenario
from ..space import nodes as layout
from ..space.altitude import altitude_checks
from ..tolerance import REPEATED_NODE_KM, TOLERANCE

ORDER = ("start", "via", "goal", "shown_waypoints", "mission_end", "clearance", "line_of_sight",
         "loiter_clearance",
         "min_agl", "max_agl", "max_climb_angle", "max_descent_angle",
         "max_climb_rate", "max_descent_rate", "max_turn_angle", "min_segment_length", "max_track_length", "min_track_length",
         "bounds", "corner_fit", "fillet_clearance")
#: Checks of the distance to threats and zones (the others are the paper's flight checks, the
#: corner fit, and what a file itself shows).
CLEARANCES = frozenset({"clearance", "line_of_sight", "loiter_clearance", "fillet_clearance"})
#: The checks of a track's heights over the terrain (3-D scenarios).
ALTITUDE_CHECKS = frozenset({"min_agl", "max_agl", "max_climb_angle", "max_descent_angle",
                             "max_climb_rate", "max_descent_rate"})
#: The loosest tolerance a caller may ask for (km, or radians for turns): beyond it a verdict
#: would say PASSED for tracks that visibly break their limits.
MAX_TOLERANCE = 1e-3


@dataclass(frozen=True)
class Check:
    constraint: str
    """One of ORDER: start, goal, clearance, max_turn_angle, min_segment_length, ..."""
    item: str
    """Which instance: 'segment 3', 'node 7', 'segment 4 / Radar 2', 'track'."""
    value: float
    limit: float
    margin: float
    """Slack: positive when satisfied, in the constraint's unit (km or degrees)."""
    passed: bool


@dataclass(frozen=True)
class Audit:
    checks: tuple[Check, ...]
    min_segment_length: float
    max_turn_angle_deg: float
    track_length: float
    min_clearance: float
    """Smallest segment-to-boundary distance over all threats and zones (negative inside a
    threat or exclusion zone, or outside the geofences)."""
    flight_ok: bool
    """The paper's g(gamma) = 0: every flight constraint holds (clearance aside)."""
    passed: bool
    """Every flight constraint and the clearance margin hold, within TOLERANCE."""
    flyable: bool
    """passed, and (with a vehicle turn radius) every corner fits and its fillet clears."""
    blind_crossings: tuple[str, ...]
    """Segment/threat pairs that cross a disc while the paper's 3-point rule sees no threat."""
    altitudes: tuple = ()
    """3-D tracks: per segment, its altitude.SegmentAltitude (heights above the terrain, climb,
    and what QGroundControl's 30 m sampling would see)."""
    terrain: str = ""
    """3-D tracks: the surface judged (the DEM's own grid, its CRS and size), the bound its
    heights are within, added to every band, and the vertical datum."""

    def summary(self) -> dict:
        """The result.json audit block (SPEC §3)."""
        return {"min_segment_length": self.min_segment_length,
                "max_turn_angle_deg": self.max_turn_angle_deg,
                "track_length": self.track_length, "min_clearance": self.min_clearance,
                "passed": self.passed}

    def failures(self) -> list[Check]:
        return [c for c in self.checks if not c.passed]

    def combined(self, others: list[tuple[str, "Audit"]], extra: list[Check]) -> "Audit":
        """This audit with the clearance checks of `others` (the same track judged against
        more airspace, labelled) and `extra` checks: it passes only if all of them pass."""
        checks = list(self.checks) + list(extra)
        for label, other in others:
            for c in other.checks:
                if c.constraint in CLEARANCES:
                    checks.append(Check(c.constraint, f"{c.item} ({label})" if label else c.item,
                                        c.value, c.limit, c.margin, c.passed))
        bad = [c for c in checks[len(self.checks):] if not c.passed]
        # As in audit_track: fillets count for flyable only, clearances not for flight_ok.
        passed_bad = [c for c in bad if c.constraint != "fillet_clearance"]
        flight_bad = [c for c in passed_bad if c.constraint not in CLEARANCES]
        checks.sort(key=lambda ch: (ch.passed, ORDER.index(ch.constraint), ch.margin))
        return Audit(checks=tuple(checks), min_segment_length=self.min_segment_length,
                     max_turn_angle_deg=self.max_turn_angle_deg, track_length=self.track_length,
                     min_clearance=self.min_clearance, flight_ok=self.flight_ok and not flight_bad,
                     passed=self.passed and not passed_bad, flyable=self.flyable and not bad,
                     blind_crossings=self.blind_crossings, altitudes=self.altitudes,
                     terrain=self.terrain)

    def to_dict(self) -> dict:
        out = self.summary()
        out.update(flight_ok=self.flight_ok, flyable=self.flyable, blind_crossings=list(self.blind_crossings),
                   checks=[asdict(c) for c in self.checks])
        if self.altitudes:
            out["altitudes"] = [asdict(a) for a in self.altitudes]
            out["terrain"] = self.terrain
        return out


def _turn_angles_deg(nodes: np.ndarray) -> np.ndarray:
    """Turn at each interior node, degrees, between the nearest segments on either side that
    have a direction: a repeated node (zero-length segment) must not hide the turn across it."""
    d = np.diff(nodes, axis=0)
    n = len(d)
    moving = np.linalg.norm(d, axis=1) > REPEATED_NODE_KM
    turns = np.zeros(max(n - 1, 0))
    for node in range(1, n):
        before = [k for k in range(node - 1, -1, -1) if moving[k]]
        after = [k for k in range(node, n) if moving[k]]
        if not before or not after:
            continue  # S or T repeated: there is no turn to fly on that side
        (ux, uy), (vx, vy) = d[before[0]], d[after[0]]
        # atan2 of |cross| and dot: accurate at 0 and 180 deg, where arccos loses digits.
        turns[node - 1] = math.degrees(math.atan2(abs(ux * vy - uy * vx), ux * vx + uy * vy))
    return turns


def _check_arguments(scenario, nodes, tolerance) -> np.ndarray:
    """Arguments that would change a verdict are checked, not trusted: a TypeError for a wrong
    type, a ValueError for a value no honest audit takes."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    if isinstance(tolerance, bool) or not isinstance(tolerance, (int, float, np.floating, np.integer)):
        raise TypeError(f"tolerance must be a number, got {type(tolerance).__name__}")
    if not (0 <= float(tolerance) <= MAX_TOLERANCE):
        raise ValueError(f"tolerance must lie in [0, {MAX_TOLERANCE:g}], got {tolerance!r}")
    try:
        arr = np.asarray(nodes, dtype=float)
    except (TypeError, ValueError):
        raise TypeError("nodes must be a (k, 2) array of numbers") from None
    dim = layout.dims(scenario)
    if arr.ndim != 2 or arr.shape[1] != dim or len(arr) < 2:
        what = " (x, y km; z m AMSL: the scenario has terrain)" if dim == 3 else ""
        raise ValueError(f"nodes must be a (k, {dim}) array{what} with k >= 2, got shape "
                         f"{arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError("nodes must be finite")
    return arr


def audit_track(scenario: Scenario, nodes: np.ndarray, tolerance: float = TOLERANCE,
                loiters=(), following=None) -> Audit:
    """Every constraint of a track recomputed from its nodes alone (shapely geometry).

    Parameters
    ----------
    scenario : Scenario
    nodes : (k, 2) array
        The track in local km, S first; it must start at S and pass through T.
    tolerance : float
        Each check passes within this (km, or radians for turns), at most MAX_TOLERANCE.
    loiters : sequence of (node, radius km)
        Circles flown round a node (a mission's loiters): the whole disc must keep the margin.
    following : (k-1,) bools, optional
        3-D: segments flown at a height above the terrain the autopilot holds along them
        (MAVLink's terrain frame), judged over the terrain instead of as straight lines.

    Examples
    --------
    >>> import numpy as np, hybrid_planner as hp
    >>> sc = hp.load_scenario()
    >>> straight = np.linspace(sc.start, sc.goal, 21)
    >>> a = hp.audit_track(sc, straight)
    >>> a.passed, a.failures()[0].constraint
    (False, 'clearance')
    """
    nodes = _check_arguments(scenario, nodes, tolerance)
    tolerance = float(tolerance)
    # 3-D tracks: the horizontal projection is judged as a 2-D track, lengths in 3-D.
    nodes3, nodes = (nodes, layout.ground(nodes)) if layout.has_heights(nodes) \
        else (None, nodes)
    checks: list[Check] = []

    def add(constraint: str, item: str, value: float, limit: float, margin: float,
            tol: float) -> None:
        checks.append(Check(constraint, item, float(value), float(limit), float(margin),
                            bool(margin >= -tol)))

    _end_checks(scenario, nodes, add, tolerance)
    segs = shapely.linestrings(np.stack([nodes[:-1], nodes[1:]], axis=1))
    flat_lengths = shapely.length(segs)  # corners are flown in the horizontal plane
    lengths, turns, total, altitudes = _flight_checks(scenario, nodes, nodes3, flat_lengths,
                                                      add, tolerance, following)
    flight_ok = all(ch.passed for ch in checks)
    min_clearance, blind = _clearance_checks(scenario, nodes, segs, loiters, add, tolerance)
    passed = all(ch.passed for ch in checks)
    if scenario.vehicle.min_turn_radius > 0:
        _corner_checks(scenario, nodes, flat_lengths, add, tolerance)
    flyable = all(ch.passed for ch in checks)
    # Failures first, then by constraint, tightest first within each (units differ across).
    checks.sort(key=lambda ch: (ch.passed, ORDER.index(ch.constraint), ch.margin))
    return Audit(checks=tuple(checks), min_segment_length=float(lengths.min()),
                 max_turn_angle_deg=float(turns.max()) if len(turns) else 0.0,
                 track_length=total, min_clearance=min_clearance, flight_ok=flight_ok,
                 passed=passed, flyable=flyable, blind_crossings=tuple(blind),
                 altitudes=altitudes, terrain=_terrain_note(scenario) if altitudes else "")


def _end_checks(scenario: Scenario, nodes: np.ndarray, add, tolerance: float) -> None:
    """S at node 0, the via points in order, then T."""
    # The track must be the one between S and T: a mission cut short is not a pass.
    off = float(np.linalg.norm(nodes[0] - np.asarray(scenario.start)))
    add("start", "node 0", off, 0.0, -off, tolerance)
    after = 0  # via points in order: each at a node at or after the one before it
    for j, v in enumerate(scenario.via):
        d = np.linalg.norm(nodes[after:] - np.asarray(v), axis=1)
        hits = np.nonzero(d <= tolerance)[0]
        k = int(hits[0] if len(hits) else np.argmin(d))
        add("via", f"via {j + 1} (node {after + k})", d[k], 0.0, -d[k], tolerance)
        after += k
    to_goal = np.linalg.norm(nodes[after:] - np.asarray(scenario.goal), axis=1)
    k = int(np.argmin(to_goal))
    add("goal", f"node {after + k} (nearest T)", to_goal[k], 0.0, -to_goal[k], tolerance)


def _flight_checks(scenario: Scenario, nodes: np.ndarray, nodes3, flat_lengths: np.ndarray,
                   add, tolerance: float, following) -> tuple:
    """Segment lengths, turns, the track length, the bounds and (3-D) the altitude checks:
    (lengths, turns, total, altitudes)."""
    c = scenario.constraints
    lengths = flat_lengths
    altitudes = ()
    if nodes3 is not None:
        lengths, altitudes = altitude_checks(scenario, nodes3, lengths, add, tolerance,
                                             following)
    for i, length in enumerate(lengths, start=1):
        add("min_segment_length", f"segment {i}", length, c.min_segment_length,
            length - c.min_segment_length, tolerance)
    turns = _turn_angles_deg(nodes)
    tol_deg = math.degrees(tolerance)
    for i, turn in enumerate(turns, start=1):
        add("max_turn_angle", f"node {i}", turn, c.max_turn_angle_deg,
            c.max_turn_angle_deg - turn, tol_deg)
    if scenario.heading is not None:  # mid-flight: the turn from the heading flown into S
        entry = _turn_angles_deg(np.vstack([np.asarray(scenario.start) - scenario.heading, nodes]))
        first = float(entry[0]) if len(entry) else 0.0
        add("max_turn_angle", "node 0", first, c.max_turn_angle_deg,  # S: from the heading
            c.max_turn_angle_deg - first, tol_deg)
        turns = np.concatenate([[first], turns])
    total = float(lengths.sum()) if nodes3 is not None else \
        float(shapely.length(shapely.linestrings(nodes)))
    add("max_track_length", "track", total, c.max_track_length, c.max_track_length - total,
        tolerance)
    if c.min_track_length > 0:
        add("min_track_length", "track", total, c.min_track_length, total - c.min_track_length,
            tolerance)
    (x0, y0), (x1, y1) = scenario.bounds
    box = shapely.box(x0, y0, x1, y1)
    points = shapely.points(nodes)
    # Signed distance to the box boundary: positive inside, negative outside.
    away = shapely.distance(points, box.exterior)
    signed = np.where(shapely.covers(box, points), away, -away)
    for i, value in enumerate(signed.tolist()):
        add("bounds", f"node {i}", value, 0.0, value, tolerance)
    return lengths, turns, total, altitudes


def _clearance_checks(scenario: Scenario, nodes: np.ndarray, segs, loiters, add,
                      tolerance: float) -> tuple[float, list[str]]:
    """Every segment against every threat and zone, and the loiters' discs: (the smallest
    clearance, the crossings the paper's 3-point rule does not see)."""
    c = scenario.constraints
    min_clearance = math.inf
    blind: list[str] = []
    discs = scenario.disc_threats  # line-of-sight radars: by what they see (altitude.los_checks)
    if discs:
        centres = shapely.points([t.center for t in discs])
        dist = shapely.distance(segs[:, None], centres[None, :])  # (n, m)
        radii = np.array([t.radius for t in discs])
        clearance = dist - radii
        min_clearance = float(clearance.min())
        for j, t in enumerate(discs):
            i = int(np.argmin(clearance[:, j]))
            add("clearance", f"segment {i + 1} / {t.name}", clearance[i, j],
                c.clearance_margin, clearance[i, j] - c.clearance_margin, tolerance)
        blind = _blind_crossings(discs, nodes, clearance)
    for name, values in _zone_clearances(scenario, segs):
        i = int(np.argmin(values))
        min_clearance = min(min_clearance, float(values[i]))
        add("clearance", f"segment {i + 1} / {name}", values[i], c.clearance_margin,
            values[i] - c.clearance_margin, tolerance)
    for k, radius in loiters:
        for name, value in _point_clearances(scenario, nodes[int(k)]):
            add("loiter_clearance", f"node {int(k)} loiter r={radius:g} / {name}", value - radius,
                c.clearance_margin, value - radius - c.clearance_margin, tolerance)
    return min_clearance, blind


def _terrain_note(scenario) -> str:
    t = terrain_of(scenario)
    datum = scenario.terrain.vertical_datum or getattr(t, "vertical", "") or \
        "not stated (SRTM and most DEMs: EGM96 geoid heights, as MAVLink's AMSL)"
    what = getattr(t, "describe", "") or "a local grid"

    name = dem_name(scenario.terrain.dem)
    digest = scenario.terrain.sha256 or dem_digest(scenario.terrain.dem)
    return (f"over the DEM's own surface ({name}, sha256 {digest[:16]}…: {what}); heights within "
            f"{t.error_m * 1000:.2f} mm of it, added to every band; vertical datum {datum}")


def _corner_checks(scenario: Scenario, nodes: np.ndarray, lengths: np.ndarray, add,
                   tolerance: float) -> None:
    """Turn-radius checks: cuts fit in each segment, and each fillet clears every threat."""
    r = scenario.vehicle.min_turn_radius
    fs = fillets(nodes, r)
    cuts = np.zeros(len(nodes))
    for f in fs:
        cuts[f.node] = f.cut
    for i, length in enumerate(lengths, start=1):
        need = cuts[i - 1] + cuts[i]
        add("corner_fit", f"segment {i}", need, length, length - need, tolerance)
    margin = scenario.constraints.clearance_margin
    for f in fs:
        if f.center is None:
            continue
        gaps = [(arc_distance(f, np.array(t.center)) - t.radius, t.name)
                for t in scenario.disc_threats]
        if scenario.zones:
            # Zones against the arc as a polyline whose chords sag at most `sag` from it:
            # the arc's clearance is at least the polyline's less the sag.
            sag = 1e-7
            step = 2 * math.acos(max(1 - sag / r, -1.0))
            pts = f.points(step)
            segs = shapely.linestrings(np.stack([pts[:-1], pts[1:]], axis=1))
            gaps += [(float(values.min()) - sag, name) for name, values in _zone_clearances(scenario, segs)]
        if not gaps:
            continue
        gap, name = min(gaps, key=lambda g: g[0])
        add("fillet_clearance", f"node {f.node} / {name}", gap, margin, gap - margin, tolerance)


def _zone_clearances(scenario: Scenario, segs: np.ndarray):
    """(name, per-segment signed clearance) for every exclusion zone, and one entry for the
    geofences: distance outside an exclusion zone / inside the fences' union, negative by the
    depth of a violation (sampled along the offending part: its sign is exact)."""
    for z in scenario.exclusions:
        if z.is_circle:
            values = shapely.distance(segs, shapely.Point(z.center)) - z.radius
        else:
            poly = shapely.Polygon(z.polygon)
            values = shapely.distance(segs, poly.boundary)
            # Only segments that meet the polygon need the slower signed depth.
            for i in np.nonzero(shapely.intersects(segs, poly))[0]:
                values[i] = _signed(segs[i], poly, outside=True)
        yield z.name, values
    fences = scenario.fences
    if len(fences) == 1 and fences[0].is_circle:  # exact: the far end is the worst point
        z = fences[0]
        c = np.array(z.center)
        far = np.maximum(np.linalg.norm(shapely.get_coordinates(segs).reshape(-1, 2, 2) - c,
                                        axis=2).max(axis=1), 0.0)
        yield z.name, z.radius - far
    elif fences:
        # Circles as 2048-gons inscribed: a track inside is inside the circle (conservative).
        union = shapely.union_all([shapely.Point(z.center).buffer(z.radius, quad_segs=512)
                                   if z.is_circle else shapely.Polygon(z.polygon) for z in fences])
        name = fences[0].name if len(fences) == 1 else "geofences"
        values = shapely.distance(segs, union.boundary)
        for i in np.nonzero(~shapely.contains_properly(union, segs))[0]:
            values[i] = _signed(segs[i], union, outside=False)
        yield name, values


def _point_clearances(scenario: Scenario, p: np.ndarray):
    """(name, signed clearance) of one point from every threat, exclusion zone and the
    geofences' union (negative inside a threat or zone, outside the fences)."""
    for t in scenario.disc_threats:
        yield t.name, math.dist(p, t.center) - t.radius
    point = shapely.linestrings([[p, p]])
    for name, values in _zone_clearances(scenario, point):
        yield name, float(values[0])


def _signed(seg, region, outside: bool) -> float:
    """Clearance of a segment from the boundary of `region`, positive on the side it must keep
    (outside an exclusion zone, inside a fence), negative by the sampled depth otherwise."""
    bad = seg.intersection(region) if outside else seg.difference(region)
    if bad.length == 0:  # no stretch on the wrong side (it may touch the boundary)
        mid = seg.interpolate(0.5, normalized=True)  # a zero-length segment is a point
        wrong = region.contains(mid) if outside else not region.covers(mid)
        gap = float(seg.distance(region.boundary))
        return -gap if wrong else gap
    pts = shapely.points(shapely.get_coordinates(shapely.segmentize(bad, bad.length / 64)))
    return -float(shapely.distance(pts, region.boundary).max())


def _blind_crossings(discs, nodes: np.ndarray, clearance: np.ndarray) -> list[str]:
    """Pairs whose segment enters the disc although no 3-point sample (eq. 4) lies inside."""
    out = []
    for i, j in zip(*np.nonzero(clearance < 0)):
        t = discs[j]
        p, q = nodes[i], nodes[i + 1]
        samples = [p + f * (q - p) for f in (0.2, 0.5, 0.8)]
        if all(math.dist(s, t.center) > t.radius for s in samples):
            out.append(f"segment {i + 1} / {t.name}")
    return out
