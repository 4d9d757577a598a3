"""What every geographic format reads into: the airspace a file shows, the path a vehicle
would fly, the metadata our own exports carry, and what was taken and what was left.

Positions stay in lat/lon here (degrees, WGS84); `project` takes a file's shapes to the local
frame (for `geofiles` and `shown`), `trackio` its paths. Every field that cannot be read is one InputError naming the file and the field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from ...earth.frame import ground_radius_km, to_local
from ...errors import InputError

#: Key under which the project's exports carry their metadata (scenario, stage, audit verdict).
META_KEY = "hybrid_planner"
#: Positions are written with 9 decimals (0.1 mm), so that the audit's 1e-6 km tolerance
#: survives a round trip.
DECIMALS = 9
#: At most this many vertices in one file (all shapes and waypoints): beyond it a file is
#: refused rather than read into memory the planner cannot use.
MAX_VERTICES = 200_000


@dataclass
class Shape:
    """One airspace shape as a file shows it."""

    name: str
    where: str
    """The file's field, for messages: 'geoFence.circles[2]'."""
    polygon: list[tuple[float, float]] | None = None
    """(lat, lon) vertices, open ring."""
    center: tuple[float, float] | None = None
    radius_m: float | None = None
    inclusion: bool = False
    kind: str = "zone"
    strength: float | None = None
    """Set: a threat (a disc with the paper's threat cost), else a hard zone."""

    @property
    def is_threat(self) -> bool:
        return self.strength is not None


@dataclass
class Waypoint:
    """A point of the path a vehicle flies, in order."""

    lat: float
    lon: float
    label: str
    """Where it comes from: 'home', 'mission.items[3] (WAYPOINT)', 'RTL of items[9]'."""
    loiter_m: float = 0.0
    """Radius of a loiter flown round this point (0: none)."""
    alt: float | None = None
    """Altitude, m above mean sea level, where the file gives one (None: it does not)."""
    agl: float | None = None
    """Height above the terrain, where the file gives the altitude that way (MAVLink frame 10,
    KML relativeToGround)."""
    follow: bool = False
    """The leg to this point is flown at a height above the terrain the autopilot holds along
    it (MAVLink's terrain frame, 10 and 11), not on a straight line between AMSL altitudes."""
    shown: Height | None = None
    """What the file's editor shows of the altitude and would send again from it, where that
    can differ from what it flies (QGC's `Altitude` in its `AltitudeMode`): trackio judges
    both."""
    over_land: bool = False
    """`agl` holds only over land (KML relativeToSeaFloor: above the sea floor, which over
    land Google Earth takes as the ground; over the sea a DEM does not give the floor)."""


@dataclass(frozen=True)
class Height:
    """An altitude as a file states it: m above mean sea level, or above the terrain."""

    value: float
    ref: str
    """amsl or agl."""
    follow: bool = False
    """Above the terrain all along the leg to it (a terrain-frame leg)."""


@dataclass
class GeoFile:
    """Everything one geographic file holds that the planner or the audit reads."""

    source: str
    kind: str
    """qgc, geojson, kml, wpl, csv."""
    shapes: list[Shape] = field(default_factory=list)
    start: tuple[float, float] | None = None
    goal: tuple[float, float] | None = None
    home_alt: float = 0.0
    path: list[Waypoint] | None = None
    """The flown path, home or S first (None: the file holds no track)."""
    meta: dict | None = None
    """Our own exports' metadata (stage, audit verdict, scenario)."""
    disagreements: list[tuple[str, float]] = field(default_factory=list)
    """(what, metres) where the file shows one path two ways that differ (GeoJSON Points
    against the LineString): the audit fails on each."""
    endless: str | None = None
    """Set when the mission never ends (a DO_JUMP repeated forever): which item."""
    rtl_alternatives: list[tuple[str, tuple[float, float], tuple[float, float]]] = \
        field(default_factory=list)
    """(label, from, to) lat/lon: the RTL legs to the destinations other than the nearest.
    Which one an autopilot flies to depends on parameters the file does not hold (PX4's
    RTL_TYPE, ArduPilot's RALLY_INCL_HOME), so every one is judged."""
    not_airspace: list[tuple[str, str]] = field(default_factory=list)
    """(field, geometry type) of features that are neither airspace nor one of our tracks:
    an import refuses them (they could be zones in a form not read), an audit notes them."""
    took: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)
    mission: dict | None = None
    """A QGC mission's items and settings, kept so that an export can give them back."""

    def summary(self) -> str:
        """One line of what was taken and, per thing, what was ignored."""
        took = ", ".join(self.took) if self.took else "nothing"
        text = f"{self.source}: took {took}"
        if self.ignored:
            text += "; ignored " + "; ".join(self.ignored)
        return text


@dataclass(frozen=True)
class ExportContext:
    """What every format's `write(nodes, context)` is given beside the track."""

    scenario: object
    """The Scenario the track was planned on (its airspace goes into the file)."""
    origin: object
    """The frame.Origin of the local (0, 0)."""
    meta: dict
    """What the file carries for hybrid_planner: the stage, the verdict, the scenario."""
    altitude: float | None = None
    """A 2-D track's flight altitude, m above home (None: the format's default; for a
    scenario imported from a .plan, each leg's mission item)."""
    frame: str = "amsl"
    """A 3-D track's heights in a .plan or WPL file: amsl, relative or terrain."""


def rd(x: float) -> float:
    return round(float(x), DECIMALS)


def number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) \
        and math.isfinite(value)


def latlon(value: object, source: str, where: str) -> tuple[float, float]:
    """A [lat, lon, ...] pair of numbers in range."""
    if not (isinstance(value, (list, tuple)) and len(value) >= 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value[:2])):
        raise InputError(source, where, "must be [lat, lon], all numbers")
    return check_latlon(float(value[0]), float(value[1]), source, where)


def lonlat(value: object, source: str, where: str) -> tuple[float, float]:
    """A GeoJSON / KML [lon, lat, ...] position, returned as (lat, lon)."""
    if not (isinstance(value, (list, tuple)) and len(value) >= 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value[:2])):
        raise InputError(source, where, "must be a [lon, lat] position, all numbers")
    lat, lon = float(value[1]), float(value[0])
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise InputError(source, where, f"[lon, lat] out of range: [{lon:g}, {lat:g}]")
    return lat, lon


def check_latlon(lat: float, lon: float, source: str, where: str) -> tuple[float, float]:
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise InputError(source, where, f"latitude/longitude out of range: {lat:g}, {lon:g}")
    return lat, lon


def ring(points: list[tuple[float, float]], source: str, where: str) -> list[tuple[float, float]]:
    """A polygon's vertices (lat, lon): at least 3, simple; a repeated closing vertex dropped."""
    if len(points) > 1 and points[0] == points[-1]:
        points = points[:-1]
    if len(points) < 3:
        raise InputError(source, where, f"has {len(points)} vertices; a polygon needs at least 3")
    if len(points) > MAX_VERTICES:
        raise InputError(source, where, f"has {len(points):,} vertices; at most "
                         f"{MAX_VERTICES:,} are read")
    ring_ = shapely.LinearRing([(lon, lat) for lat, lon in points])
    if not ring_.is_simple:
        raise InputError(source, where, "intersects itself")
    if shapely.Polygon(ring_).area <= 0:
        raise InputError(source, where, "has no area")
    return points


#: The largest ground circle (m): a quarter of the Earth's circumference, a circle round a
#: hemisphere; beyond it "a disc round a centre" no longer means anything on the ground.
MAX_GROUND_RADIUS_M = 1.0e7


def radius_m(value: object, source: str, where: str) -> float:
    if not number(value) or value <= 0:
        raise InputError(source, where, f"must be a positive number of metres, got {value!r}")
    if value > MAX_GROUND_RADIUS_M:
        raise InputError(source, where, f"{float(value):g} m is larger than any circle on the "
                         f"ground (at most {MAX_GROUND_RADIUS_M:g} m, a hemisphere)")
    return float(value)


def flag(value: object, source: str, where: str, default: bool = False) -> bool:
    if value is None:
        return default
    if not isinstance(value, bool):
        raise InputError(source, where, f"must be true or false, got {value!r}")
    return value


def strength(value: object, source: str, where: str) -> float:
    if not number(value) or value < 0:
        raise InputError(source, where, f"must be a number >= 0, got {value!r}")
    return float(value)


def name_text(value: object, fallback: str, source: str = "", where: str = "") -> str:
    """A display name: whitespace runs (a KML name over several lines) become one space; none
    given, the fallback; anything but text (a list, a number) is refused."""
    if value is None:
        return fallback
    if not isinstance(value, str):
        raise InputError(source, where, f"must be text, got {type(value).__name__}")
    text = " ".join(value.split())
    return text or fallback


def count(n: int, what: str) -> str:
    return f"{n} {what}" if n == 1 else f"{n} {what}s"


def agree_altitude(out: GeoFile, label: str, shown: float | None, track: float | None,
                   index: int) -> None:
    """A waypoint shown at another altitude than the track's vertex is a disagreement: either
    may be what gets flown. Where one side gives no altitude it shows nothing to compare (a
    3-D audit refuses a track vertex without one)."""
    if shown is not None and track is not None and abs(shown - track) > ALTITUDE_AGREE_M:
        out.disagreements.append((f"{label} is {shown - track:+.3f} m off the altitude of the "
                                  f"track's vertex {index}", abs(shown - track)))


#: Shown and flown altitudes agree within this (m): both are written to a millimetre.
ALTITUDE_AGREE_M = 1e-3


def project(shapes, origin) -> tuple[list[dict], list[dict]]:
    """(zones, threats) as scenario entries in the local frame of `origin`; a circle is grown
    by the frame's scale so that the ground circle stays inside what the planner avoids, and a
    polygon threat becomes the smallest disc that holds it."""
    def local(points) -> list[list[float]]:
        pts = np.asarray(points, float).reshape(-1, 2)
        xy = to_local(pts[:, 0], pts[:, 1], origin)
        return [[round(float(x), 9), round(float(y), 9)] for x, y in xy]

    zones, threats = [], []
    for z in shapes:
        if z.polygon is not None:
            shape = {"polygon": local(z.polygon)}
        else:
            c = local([z.center])[0]
            shape = {"center": c, "radius": ground_radius_km(np.array(c), z.radius_m)}
        if not z.is_threat:
            zones.append({"name": z.name, "kind": z.kind, "inclusion": z.inclusion, **shape,
                          "where": z.where})
            continue
        if "polygon" in shape:
            pts = shapely.MultiPoint(shape["polygon"])
            c = shapely.minimum_bounding_circle(pts).centroid
            shape = {"center": [c.x, c.y],
                     "radius": float(shapely.minimum_bounding_radius(pts)) * (1 + 1e-9)}
        threats.append({"name": z.name, "kind": z.kind, "strength": z.strength, **shape,
                        "where": z.where})
    return zones, threats


def carried_los_radar(meta, name) -> bool:
    """Whether the scenario a file carries (its meta) has a line-of-sight radar of this name:
    only then is a viewshed feature the file shows derived, and read as nothing. A polygon
    marked as a viewshed in any other file (or naming no such radar) is judged as a zone."""
    scenario = meta.get("scenario") if isinstance(meta, dict) else None
    threats = scenario.get("threats") if isinstance(scenario, dict) else None
    return isinstance(name, str) and isinstance(threats, list) and any(
        isinstance(t, dict) and t.get("name") == name and t.get("antenna_agl") is not None
        for t in threats)
