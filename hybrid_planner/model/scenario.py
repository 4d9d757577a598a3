"""Scenario files (TOML) loaded into frozen, validated objects.

Validation is strict: unknown keys, wrong types, non-finite numbers and out-of-range values are
errors, and the geometric checks (start inside a threat, an unreachable length budget, ...) run
here, before any optimisation, so a bad file never costs a search.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, replace
from importlib import import_module, resources
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.validation import explain_validity

from ..earth.frame import Origin
from ..earth.terrain import terrain_of
from ..earth.terrain.files import DEM_SUFFIXES, MAX_TILES, auto_dem, dem_digest, dem_files
from ..errors import InputError
from ..registry import ALGORITHMS
from . import schema
from .schema import MAX_AGL, MAX_FACTOR, MAX_KM, Reader as _Reader, key as _key, toml_string

PAPER_SCENARIO = "paper"
#: Coarse search algorithms a scenario may name: the registry's.
ALGORITHM_NAMES = tuple(ALGORITHMS)
#: The tallest antenna mast a line-of-sight radar may have above its terrain (m).
MAX_ANTENNA_AGL = 1000.0
#: The smallest effective earth-radius factor taken (strong sub-refraction).
MIN_REFRACTION_K = 0.5


@dataclass(frozen=True)
class Threat:
    name: str = _key("text", file_default="Threat N", doc='display name, e.g. "Radar 1"')
    kind: str = _key("text", file_default="threat", doc="free text: radar, artillery, ...")
    center: tuple[float, float] = _key("point", doc="centre c_j, km")
    radius: float = _key("number", lo=0.0, lo_open=True, hi=MAX_KM,
                         doc="effective radius R_j, km (a line-of-sight radar's slant range)")
    strength: float = _key("number", file_default=1.0e9, lo=0.0, hi=MAX_FACTOR,
                           doc="K_j of the threat index K_j / d^4")
    antenna_agl: float | None = _key(
        "number", None, lo=0.0, lo_open=True, hi=MAX_ANTENNA_AGL, written="given",
        hashed="given", doc="m above the terrain at the centre: the radar sees along lines of "
                            "sight over the DEM (SPEC §8)")

    @property
    def line_of_sight(self) -> bool:
        return self.antenna_agl is not None


@dataclass(frozen=True)
class Zone:
    """A hard no-fly zone or geofence (SPEC §4): no threat cost, the clearance margin applies."""

    # Read by _zones (a polygon or a circle, not both); hashed where given.
    name: str = _key("text", file_default="Zone N", hashed="given", doc="display name")
    polygon: tuple[tuple[float, float], ...] | None = _key(
        "polygon", None, hashed="given",
        doc="vertices in local km of a simple polygon (convex or not); or center and radius")
    center: tuple[float, float] | None = _key("point", None, hashed="given",
                                              doc="centre of a circular zone, km")
    radius: float | None = _key("number", None, lo=0.0, lo_open=True, hi=MAX_KM,
                                hashed="given", doc="radius of a circular zone, km")
    inclusion: bool = _key("flag", False, hashed="given",
                           doc="true: a geofence; the whole track stays inside (the union of) "
                               "them by the margin")
    kind: str = _key("text", "zone", hashed="given", doc="free text (e.g. the source file's type)")

    @property
    def is_circle(self) -> bool:
        return self.polygon is None


@dataclass(frozen=True)
class Constraints:
    min_segment_length: float = _key("number", 20.0, lo=0.0, hi=MAX_KM, doc="l_min, km")
    max_turn_angle_deg: float = _key("number", 60.0, lo=0.0, hi=180.0, lo_open=True,
                                     hi_open=True, doc="theta_max, degrees")
    max_track_length: float = _key("number", 1800.0, lo=0.0, lo_open=True, hi=MAX_KM,
                                   doc="L_max, km")
    min_track_length: float = _key("number", 0.0, lo=0.0, hi=MAX_KM, written="set",
                                   doc="L_min, km (0: none)")
    clearance_margin: float = _key("number", 1.0, lo=0.0, hi=MAX_KM,
                                   doc="every point of every segment stays at least R_j + "
                                       "margin from c_j, km")
    los_margin_m: float = _key("number", 0.0, lo=0.0, hi=MAX_AGL, written="set", hashed="set",
                               doc="a point is hidden from a line-of-sight radar only where the "
                                   "terrain rises this far above the sight line, m")
    max_seen_km: float = _key("number", 0.0, lo=0.0, hi=MAX_KM, written="set", hashed="set",
                              doc="track length line-of-sight radars may see in all, km (0: "
                                  "the track stays hidden)")

    @property
    def max_turn_angle(self) -> float:
        """theta_max in radians."""
        return math.radians(self.max_turn_angle_deg)


@dataclass(frozen=True)
class CostWeights:
    w_length: float = _key("number", 1.0, lo=0.0, hi=MAX_FACTOR,
                           doc="omega_1, weight of sum l_i^2")
    w_threat: float = _key("number", 1.0, lo=0.0, hi=MAX_FACTOR,
                           doc="omega_2, weight of the threat cost")
    w_agl: float = _key("number", 0.0, lo=0.0, hi=MAX_FACTOR, written="set", hashed="set",
                        doc="3-D only: adds w_agl * sum_i l_i * mean AGL_i / 1000 (flying low, "
                            "SPEC §6)")


@dataclass(frozen=True)
class PlannerSettings:
    segments: int = _key("integer", 20, lo=2,
                         doc='n, the number of track segments, or "auto" (the planner adds '
                             'segments until the plan passes; the default over terrain)')
    algorithm: str = _key("text", "gpso", choices=ALGORITHM_NAMES, written="changed",
                          doc="the coarse search")
    swarm: int = _key("integer", 200, lo=4, written="changed", doc="population size")
    iterations: int = _key("integer", 250, lo=2, written="changed",
                           doc="generations; the evaluation budget is swarm x iterations")
    encoding: str = _key("text", "lateral", choices=("lateral", "free"), written="changed",
                         doc="lateral (offsets across S->T) or free (2-D nodes)")
    candidates: int = _key("integer", 2, lo=1, written="changed",
                           doc="coarse candidates of distinct homotopy classes refined (besides "
                               "the graph seed); 2 by measurement (bench_candidates.py)")
    auto_segments: bool = False
    """`segments = "auto"`: start from `segments` (in 2-D at least the clear chords the way
    round takes, refine/links.py) and add segments while the plan does not pass
    (pipeline.AUTO_GROWTH)."""


@dataclass(frozen=True)
class Geo:
    origin: tuple[float, float, float] = _key(
        "lat, lon, alt", doc="latitude, longitude (deg) and altitude (m) of the local (0, 0); "
                             "x east, y north, km")


@dataclass(frozen=True)
class TerrainSpec:
    # Read by _terrain (a path, a list of tiles or "auto", resolved and digested).
    dem: str | tuple[str, ...] = _key(
        "path", doc="the DEM (GeoTIFF, SRTM .hgt, .npz), a folder of tiles, a list of tiles, "
                    "or \"auto\" (the tile cache); relative to the scenario's folder")
    sha256: str | None = _key("text", None, written="never",
                              doc="the DEM's SHA-256 as the scenario was planned over it "
                                  "(carried scenarios hold it)")
    vertical_datum: str | None = _key("text", None, written="given", hashed="given",
                                      doc="what the heights are above (EGM96, EGM2008, NAVD88, "
                                          "...): stated in the audit")
    fill_voids: bool = _key("flag", False, written="set", hashed="set",
                            doc="fill voids of at most 400 pixels by harmonic interpolation")
    refraction_k: float | None = _key("number", None, lo=MIN_REFRACTION_K, hi=1000.0,
                                      written="given", hashed="given",
                                      doc="effective earth-radius factor of line-of-sight "
                                          "radars' bulge (default 4/3)")


@dataclass(frozen=True)
class Altitude:
    """The altitude band and climb limits of a 3-D scenario (SPEC §6), metres and degrees."""

    min_agl: float = _key("number", lo=0.0, hi=MAX_AGL, written="given", hashed="given",
                          doc="the band's floor above the terrain, m")
    max_agl: float = _key("number", lo=0.0, lo_open=True, hi=MAX_AGL, written="given",
                          hashed="given", doc="the band's ceiling above the terrain, m")
    max_climb_deg: float = _key("number", 90.0, lo=0.0, hi=90.0, lo_open=True, written="given",
                                hashed="given",
                                doc="flight-path angle of every segment, up (90: no limit)")
    max_descent_deg: float = _key("number", 90.0, lo=0.0, hi=90.0, lo_open=True,
                                  written="given", hashed="given", doc="likewise, down")
    start_agl: float | None = _key("number", None, lo=0.0, hi=MAX_AGL, written="given",
                                   hashed="given", doc="height of S above its terrain "
                                                       "(default min_agl)")
    goal_agl: float | None = _key("number", None, lo=0.0, hi=MAX_AGL, written="given",
                                  hashed="given", doc="height of T above its terrain "
                                                      "(default min_agl)")
    rate_climb_deg: float | None = None
    """The climb angle [vehicle] max_climb_rate_ms allows at the cruise speed (set by the
    reader from [vehicle]; not a key of [altitude])."""
    rate_descent_deg: float | None = None

    @property
    def climb_limit_deg(self) -> float:
        """What every segment may climb: max_climb_deg, or less where a climb rate limits it."""
        return min(self.max_climb_deg, 90.0 if self.rate_climb_deg is None else self.rate_climb_deg)

    @property
    def descent_limit_deg(self) -> float:
        return min(self.max_descent_deg,
                   90.0 if self.rate_descent_deg is None else self.rate_descent_deg)

    @property
    def start_height(self) -> float:
        return self.min_agl if self.start_agl is None else self.start_agl

    @property
    def goal_height(self) -> float:
        return self.min_agl if self.goal_agl is None else self.goal_agl


@dataclass(frozen=True)
class Vehicle:
    min_turn_radius: float = _key("number", 0.0, lo=0.0, hi=MAX_KM,
                                  doc="smallest turn radius the vehicle can fly, km (0: corners "
                                      "are points)")
    cruise_speed: float | None = _key("number", None, lo=0.0, lo_open=True, hi=1e5,
                                      written="given", hashed="given",
                                      doc="cruise speed over ground, m/s (reports give flight "
                                          "times)")
    max_climb_rate_ms: float | None = _key("number", None, lo=0.0, lo_open=True, hi=1e4,
                                           written="given", hashed="given",
                                           doc="fastest climb at the cruise speed, m/s (over "
                                               "terrain: a climb angle limit)")
    max_descent_rate_ms: float | None = _key("number", None, lo=0.0, lo_open=True, hi=1e4,
                                             written="given", hashed="given",
                                             doc="fastest descent at the cruise speed, m/s")


@dataclass(frozen=True)
class Scenario:
    # The file's top level (read by parse_scenario; its tables by their own dataclasses).
    name: str = _key("text", doc="the scenario's name")
    start: tuple[float, float] = _key("point", doc="S, local km")
    goal: tuple[float, float] = _key("point", doc="T, local km")
    bounds: tuple[tuple[float, float], tuple[float, float]] = _key(
        "box", doc="[[x0, y0], [x1, y1]], local km: every node stays inside")
    threats: tuple[Threat, ...] = _key("tables", doc="[[threats]]: radars and artillery")
    constraints: Constraints = _key("table", factory=Constraints, doc="[constraints]")
    zones: tuple[Zone, ...] = _key("tables", (), hashed="set",
                                   doc="[[zones]]: no-fly zones and geofences (SPEC §4)")
    heading: tuple[float, float] | None = _key(
        "point", None, hashed="given",
        doc="direction the UAV already flies at S (a re-plan starts mid-flight): the first "
            "segment turns at most max_turn_angle_deg from it (default: any)")
    cost: CostWeights = _key("table", factory=CostWeights, doc="[cost]")
    planner: PlannerSettings = _key("table", factory=PlannerSettings, doc="[planner]")
    description: str = _key("text", "", doc="free text, several lines allowed")
    geo: Geo | None = _key("table", None, doc="[geo]: where the local frame lies on the Earth")
    vehicle: Vehicle = _key("table", factory=Vehicle, doc="[vehicle]")
    via: tuple[tuple[float, float], ...] = _key(
        "points", (), hashed="set",
        doc="points the track passes through, in order, between S and T (SPEC §7), km")
    via_nodes: tuple[int, ...] = _key(
        "integers", (), hashed="set",
        doc="the node index of each via point (default: the planner shares the segments out)")
    mission: str | None = _key(
        "text", None, hashed="set",
        doc="the mission software's own mission this was imported from (QGC items and "
            "settings, as JSON text), so that an export can give it back whole")
    terrain: TerrainSpec | None = _key("table", None, hashed="set",
                                       doc="[terrain]: a DEM under the airspace (3-D, SPEC §6)")
    altitude: Altitude | None = _key("table", None, hashed="set",
                                     doc="[altitude]: the band and climb limits (with terrain)")
    source: str = ""
    """Where it was read from (for messages); not part of the content hash."""

    def fixed_points(self) -> list[tuple[str, tuple[float, float]]]:
        """S, the via points and T with their field names, in flight order."""
        return [("start", self.start), *((f"via[{i}]", v) for i, v in enumerate(self.via)),
                ("goal", self.goal)]

    def to_dict(self) -> dict[str, Any]:
        """The definition as the content hash counts it: each table's keys kept by their
        schema's `hashed` rule, so that keys added later leave older scenarios' hashes as
        they were."""
        data = schema.hashed(Scenario, asdict(self))
        for name, cls in (("constraints", Constraints), ("cost", CostWeights),
                          ("planner", PlannerSettings), ("vehicle", Vehicle),
                          ("terrain", TerrainSpec), ("altitude", Altitude)):
            if name in data:
                data[name] = schema.hashed(cls, data[name])
        data["threats"] = [schema.hashed(Threat, t) for t in data["threats"]]
        if self.zones:
            data["zones"] = [schema.hashed(Zone, z) for z in data["zones"]]
        if self.terrain is not None:  # the bytes planned over travel with the definition
            data["terrain"]["sha256"] = self.terrain.sha256 or dem_digest(self.terrain.dem)
        if self.planner.auto_segments:  # written as the file says it
            data["planner"]["segments"] = AUTO_SEGMENTS
        return data

    @property
    def three_d(self) -> bool:
        """Planned over terrain: nodes are (x km, y km, z m AMSL)."""
        return self.terrain is not None

    @property
    def disc_threats(self) -> tuple[Threat, ...]:
        """The threats that are discs (prisms over terrain): all of them in 2-D; over terrain
        those without antenna_agl. A line-of-sight radar (SPEC §8) is no obstacle of its own:
        it is judged by what it sees (altitude.los_checks) and planned round by its viewshed."""
        return tuple(t for t in self.threats if not (self.three_d and t.line_of_sight))

    @property
    def sight_radars(self) -> tuple[Threat, ...]:
        """The threats judged by what they see along lines of sight over the terrain (SPEC
        §8): those with antenna_agl, in a 3-D scenario (in 2-D every threat is a disc). The
        complement of disc_threats."""
        return tuple(t for t in self.threats if self.three_d and t.line_of_sight)

    @property
    def exclusions(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if not z.inclusion)

    @property
    def fences(self) -> tuple[Zone, ...]:
        return tuple(z for z in self.zones if z.inclusion)

    def content_hash(self) -> str:
        """Stable hash of everything that changes a plan (used as a batch key): a DEM counts
        by its bytes, wherever it lies."""
        data = self.to_dict()
        if "terrain" in data:
            data["terrain"].pop("dem")
        blob = json.dumps(data, sort_keys=True, default=list)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# --- reading -----------------------------------------------------------------------------------


def _point(r: _Reader, key: str) -> tuple[float, float]:
    x, y = r.vector(key, 2)
    return (x, y)


TOP_KEYS = schema.keys(Scenario)
# Each table's keys, from its dataclass (schema.py): one place per key.
THREAT_KEYS = schema.keys(Threat)
ZONE_KEYS = schema.keys(Zone)
CONSTRAINT_KEYS = schema.keys(Constraints)
COST_KEYS = schema.keys(CostWeights)
TERRAIN_KEYS = schema.keys(TerrainSpec)
ALTITUDE_KEYS = schema.keys(Altitude)
PLANNER_KEYS = schema.keys(PlannerSettings)
GEO_KEYS = schema.keys(Geo)
VEHICLE_KEYS = schema.keys(Vehicle)
#: The scenario file's tables and the dataclass whose fields are their keys.
TABLES = {"threats": Threat, "zones": Zone, "constraints": Constraints, "cost": CostWeights,
          "planner": PlannerSettings, "geo": Geo, "vehicle": Vehicle, "terrain": TerrainSpec,
          "altitude": Altitude}


def _tables(r: _Reader, key: str, keys: tuple[str, ...]):
    """(index, reader) of each table of the array of tables `key` ([[threats]], [[zones]])."""
    items = r.raw(key, [])
    if not isinstance(items, list):
        raise r.fail(key, f"must be an array of tables ([[{key}]])")
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise r.fail(f"{key}[{i}]", "must be a table")
        yield i, _Reader(r.source, item, f"{key}[{i}]", keys)


def _threats(r: _Reader) -> tuple[Threat, ...]:
    threats = []
    for i, t in _tables(r, "threats", THREAT_KEYS):
        threats.append(Threat(**schema.read(t, Threat, defaults={"name": f"Threat {i + 1}"})))
        t.close()
    return tuple(threats)


def _zones(r: _Reader) -> tuple[Zone, ...]:
    zones = []
    for i, z in _tables(r, "zones", ZONE_KEYS):
        name = z.text("name", f"Zone {i + 1}")
        kind = z.text("kind", "zone")
        inclusion = z.raw("inclusion", False)
        if not isinstance(inclusion, bool):
            raise z.fail("inclusion", f"must be true or false, got {type(inclusion).__name__}")
        if z.has("polygon") == (z.has("center") or z.has("radius")):
            raise r.fail(f"zones[{i}]", "needs either polygon = [[x, y], ...] or center and radius")
        if z.has("polygon"):
            raw = z.raw("polygon")
            if not isinstance(raw, list) or len(raw) < 3:
                raise z.fail("polygon", "must be a list of at least 3 [x, y] vertices")
            pts = _Reader(r.source, {f"[{k}]": v for k, v in enumerate(raw)}, z.path("polygon"))
            verts = tuple(_point(pts, f"[{k}]") for k in range(len(raw)))
            if len(verts) > 3 and verts[0] == verts[-1]:
                verts = verts[:-1]  # a closed ring: the repeated first vertex is dropped
            zones.append(Zone(name=name, polygon=verts, inclusion=inclusion, kind=kind))
        else:
            zones.append(Zone(name=name, center=_point(z, "center"),
                              radius=z.number("radius", lo=0.0, lo_open=True, hi=MAX_KM),
                              inclusion=inclusion, kind=kind))
        z.close()
    return tuple(zones)


#: At most this many via points: each is a leg planned on its own.
MAX_VIA = 200
#: Pop-ups one re-plan takes (`replan --add`, Planner.replan): each is an obstacle of the
#: quick re-plan's NLP.
MAX_POPUPS = 200


def _via(r: "_Reader") -> tuple[tuple[float, float], ...]:
    if not r.has("via"):
        return ()
    raw = r.raw("via")
    if not isinstance(raw, list):
        raise r.fail("via", "must be a list of [x, y] points")
    if len(raw) > MAX_VIA:
        raise r.fail("via", f"has {len(raw)} points; at most {MAX_VIA} are planned")
    pts = _Reader(r.source, {str(i): v for i, v in enumerate(raw)}, r.path("via"))
    return tuple(_point(pts, str(i)) for i in range(len(raw)))


def _via_nodes(r: "_Reader", via: tuple, segments: int) -> tuple[int, ...]:
    if not r.has("via_nodes"):
        return ()
    raw = r.raw("via_nodes")
    if not via:
        raise r.fail("via_nodes", "needs via points")
    if not isinstance(raw, list) or any(isinstance(k, bool) or not isinstance(k, int) for k in raw):
        raise r.fail("via_nodes", "must be a list of node indices (integers)")
    if len(raw) != len(via):
        raise r.fail("via_nodes", f"has {len(raw)} indices for {len(via)} via points")
    if any(b - a < 2 for a, b in zip([0, *raw], [*raw, segments])):
        # A leg is planned as a track of its own, whose search needs an interior node.
        raise r.fail("via_nodes", f"must rise by at least 2 from 0 to planner.segments = "
                                  f"{segments} (each leg at least two segments), got {raw}")
    return tuple(raw)


def parse_scenario(data: dict[str, Any], source: str = "<scenario>", check: bool = True) -> Scenario:
    """Build and validate a Scenario from a parsed TOML document (`check=False` skips only the
    geometric checks of S, T and the length budget: for judging a track that has no answer)."""
    r = _Reader(source, data, known=TOP_KEYS)
    name = r.text("name")
    description = r.text("description", "", multiline=True)
    start = _point(r, "start")
    goal = _point(r, "goal")
    heading = _point(r, "heading") if r.has("heading") else None
    if heading is not None and math.hypot(*heading) == 0.0:
        raise r.fail("heading", "must be a non-zero direction [dx, dy]")
    via = _via(r)
    mission = _mission(r)
    bounds = _bounds(r, source)
    threats = _threats(r)
    zones = _zones(r)
    constraints = _constraints(r)
    cost = _cost(r, source)
    planner = _planner(r)
    geo = _geo(r)
    vehicle = _vehicle(r)
    terrain, altitude = _terrain(r, geo, bounds)
    if altitude is not None:
        altitude = _rate_limits(altitude, vehicle)
    planner_table = data.get("planner") if isinstance(data.get("planner"), dict) else {}
    if terrain is not None and "segments" not in planner_table and "via_nodes" not in data:
        # Over terrain the count a leg needs to hold the band is not known before planning:
        # by default the planner chooses it (SPEC §6; a number in the file fixes it).
        planner = replace(planner, segments=AUTO_START, auto_segments=True)
    via_nodes = _via_nodes(r, via, planner.segments)
    r.close()

    scenario = Scenario(name=name, description=description, start=start, goal=goal, heading=heading,
                        via=via, via_nodes=via_nodes, mission=mission,
                        bounds=bounds, threats=threats, zones=zones, constraints=constraints, cost=cost,
                        planner=planner, geo=geo, vehicle=vehicle, terrain=terrain,
                        altitude=altitude, source=source)
    if planner.auto_segments and via_nodes:
        raise InputError(source, "planner.segments", "'auto' cannot keep via_nodes (they fix "
                                                     "each leg's segments): give a number")
    if cost.w_agl and terrain is None:
        raise InputError(source, "cost.w_agl", "needs a [terrain] section (it weighs the "
                                               "height above the terrain)")
    if check:
        check_geometry(scenario)
        if scenario.three_d:  # the DEM is read now (and kept), so a bad one costs no search
            surface = terrain_of(scenario)
            for i, t in enumerate(scenario.threats):
                if t.line_of_sight and not surface.covers(np.array([t.center]))[0]:
                    raise InputError(source, f"threats[{i}].center", f"{t.name}'s antenna "
                                     "stands outside the DEM read under the bounds: its line of "
                                     "sight cannot be judged (widen the bounds)")
    return scenario


def _mission(r: _Reader) -> str | None:
    """The source mission a scenario imported from a .plan carries, as JSON text."""
    mission = None
    if r.has("mission"):
        mission = r.raw("mission")
        if isinstance(mission, dict):  # a carried definition (result.json) holds it parsed
            mission = json.dumps(mission)
        if not isinstance(mission, str):
            raise r.fail("mission", "must be the source mission as JSON text")
        try:
            if not isinstance(json.loads(mission), dict):
                raise ValueError
        except (ValueError, RecursionError):
            raise r.fail("mission", "must be a JSON object (the source mission)") from None
    return mission


def _bounds(r: _Reader, source: str) -> tuple:
    """The planning box [[xmin, ymin], [xmax, ymax]]."""
    b = r.raw("bounds")
    if not isinstance(b, list) or len(b) != 2:
        raise r.fail("bounds", "must be [[xmin, ymin], [xmax, ymax]]")
    lo = _Reader(source, {"0": b[0], "1": b[1]}, "bounds")
    bounds = (_point(lo, "0"), _point(lo, "1"))
    if not (bounds[0][0] < bounds[1][0] and bounds[0][1] < bounds[1][1]):
        raise r.fail("bounds", "the minimum corner must be below and left of the maximum corner")
    return bounds


def _constraints(r: _Reader) -> Constraints:
    """The [constraints] table."""
    constraints = Constraints()
    if (c := r.table_of("constraints", CONSTRAINT_KEYS)) is not None:
        constraints = Constraints(**schema.read(c, Constraints))
        c.close()
    return constraints


def _cost(r: _Reader, source: str) -> CostWeights:
    """The [cost] table."""
    cost = CostWeights()
    if (w := r.table_of("cost", COST_KEYS)) is not None:
        cost = CostWeights(**schema.read(w, CostWeights))
        w.close()
        if cost.w_length == 0.0 and cost.w_threat == 0.0:
            raise InputError(source, "cost", "w_length and w_threat cannot both be 0")
    return cost


#: `[planner] segments = "auto"`, and the count it starts from.
AUTO_SEGMENTS = "auto"
AUTO_START = 20


def _planner(r: _Reader) -> PlannerSettings:
    """The [planner] table."""
    planner = PlannerSettings()
    if (p := r.table_of("planner", PLANNER_KEYS)) is not None:
        auto = p.raw("segments", None) == AUTO_SEGMENTS
        if auto:
            p.used.add("segments")
        read = schema.read(p, PlannerSettings, skip=("segments",) if auto else ())
        planner = PlannerSettings(**read, **({"segments": AUTO_START} if auto else {}),
                                  auto_segments=auto)
        p.close()
    return planner


def _geo(r: _Reader) -> Geo | None:
    """The [geo] table."""
    geo = None
    if (g := r.table_of("geo", GEO_KEYS)) is not None:
        lat, lon, alt = g.vector("origin", 3)
        if not -90.0 <= lat <= 90.0:
            raise g.fail("origin[0]", f"latitude must be in [-90, 90], got {lat:g}")
        if not -180.0 <= lon <= 180.0:
            raise g.fail("origin[1]", f"longitude must be in [-180, 180], got {lon:g}")
        geo = Geo(origin=(lat, lon, alt))
        g.close()
    return geo


def _rate_limits(altitude: Altitude, vehicle: Vehicle) -> Altitude:
    """The climb and descent angles the vehicle's rates allow at its cruise speed:
    vertical speed = speed x sin(flight-path angle)."""
    def angle(rate):
        return None if rate is None else \
            math.degrees(math.asin(min(1.0, rate / vehicle.cruise_speed)))

    return replace(altitude, rate_climb_deg=angle(vehicle.max_climb_rate_ms),
                   rate_descent_deg=angle(vehicle.max_descent_rate_ms))


def _vehicle(r: _Reader) -> Vehicle:
    """The [vehicle] table."""
    vehicle = Vehicle()
    if (v := r.table_of("vehicle", VEHICLE_KEYS)) is not None:
        vehicle = Vehicle(**schema.read(v, Vehicle))
        rates = ("max_climb_rate_ms", "max_descent_rate_ms")
        if vehicle.cruise_speed is None and any(getattr(vehicle, k) is not None for k in rates):
            rate = next(k for k in rates if getattr(vehicle, k) is not None)
            raise v.fail(rate, "needs cruise_speed: a rate limits the climb angle at that speed")
        v.close()
    return vehicle


def _terrain(r: _Reader, geo: Geo | None, bounds) -> tuple[TerrainSpec | None, Altitude | None]:
    """[terrain] and [altitude]: both or neither; the DEM path is resolved against the
    scenario's folder and must exist (it is read when the scenario is planned or audited)."""
    t = r.table_of("terrain", TERRAIN_KEYS)
    a = r.table_of("altitude", ALTITUDE_KEYS)
    if t is None and a is None:
        return None, None
    if t is None:
        raise r.fail("altitude", "needs a [terrain] section with the DEM it is measured over")
    dem = t.raw("dem")
    if isinstance(dem, list):
        if not 0 < len(dem) <= MAX_TILES:
            raise t.fail("dem", f"must list 1 to {MAX_TILES} tiles, got {len(dem)}")
        listed = [_Reader(r.source, {f"dem[{k}]": d}, t.prefix).text(f"dem[{k}]")
                  for k, d in enumerate(dem)]
    else:
        listed = None
        dem = t.text("dem")  # a file or a folder of tiles (refused here if not text)
        if not dem.strip():
            raise t.fail("dem", "must name a DEM file, a folder of tiles or \"auto\"")
    planned = t.text("sha256").lower() if t.has("sha256") else None
    if planned is not None and not (len(planned) == 64 and all(c in "0123456789abcdef"
                                                                for c in planned)):
        raise t.fail("sha256", "must be a SHA-256 digest (64 hex digits)")
    # Below 0.5 the bulge would hide everything (a blind radar makes every track "hidden"):
    # sub-refraction reaches about 0.5, super-refraction flattens the earth (large k).
    simple = schema.read(t, TerrainSpec, skip=("dem", "sha256", "vertical_datum"))
    refraction, fill = simple["refraction_k"], simple["fill_voids"]
    datum = t.text("vertical_datum").strip() if t.has("vertical_datum") else None
    if datum is not None and not 0 < len(datum) <= 80:  # (text() refuses control characters)
        raise t.fail("vertical_datum", "must name the heights' datum (EGM96, EGM2008, NAVD88, "
                                       "...), at most 80 characters")
    t.close()
    if geo is None:
        raise r.fail("terrain", "needs [geo] origin = [lat, lon, alt] to place the DEM")
    folder = Path(r.source).parent if r.source and not r.source.startswith("<") else None
    if listed is None and dem == AUTO_DEM:
        listed = [str(p) for p in auto_dem(r.source, Origin(*geo.origin), bounds)]
    if listed is not None:
        return _tiles_spec(r, listed, folder, planned, datum, fill, refraction), _altitude(r, a)
    path = Path(dem)
    if not path.is_absolute() and folder is not None:
        path = folder / path
    if path.is_dir():
        if not dem_files(path):
            raise InputError(r.source, "terrain.dem", f"{dem!r}: a folder with no DEM tiles "
                             f"({', '.join(DEM_SUFFIXES)})")
        _check_digest(r, path, planned)
        return TerrainSpec(dem=str(path.resolve()), sha256=planned, vertical_datum=datum,
                           fill_voids=fill, refraction_k=refraction), \
            _altitude(r, a)
    # A report folder handed on with its DEM beside result.json: the DEM travels by name, but
    # only where the file carries its digest, so that a stranger of that name is not judged.
    beside = (folder / path.name if folder is not None and path.name and planned is not None
              else None)
    if not path.is_file() and beside is not None and beside.is_file():
        path = beside
    if not path.is_file():
        hint = f" (nor {path.name!r} beside it)" if beside not in (None, path) else ""
        raise InputError(r.source, "terrain.dem", f"{dem!r}: no such file{hint}")
    _check_digest(r, path, planned)
    return TerrainSpec(dem=str(path.resolve()), sha256=planned, vertical_datum=datum,
                       fill_voids=fill, refraction_k=refraction), \
        _altitude(r, a)


#: `[terrain] dem = "auto"`: the SRTM tiles under the bounds, from the local tile cache.
AUTO_DEM = "auto"


def _tiles_spec(r: _Reader, listed: list[str], folder, planned, datum,
                fill: bool = False, refraction: float | None = None) -> TerrainSpec:
    paths = []
    for k, name in enumerate(listed):
        path = Path(name)
        if not path.is_absolute() and folder is not None:
            path = folder / path
        if not path.is_file():
            raise InputError(r.source, f"terrain.dem[{k}]", f"{name!r}: no such file")
        paths.append(path.resolve())
    if len(set(paths)) != len(paths):
        raise InputError(r.source, "terrain.dem", "names a tile twice")
    _check_digest(r, tuple(paths), planned)
    return TerrainSpec(dem=tuple(str(p) for p in paths), sha256=planned, vertical_datum=datum,
                       fill_voids=fill, refraction_k=refraction)


def _check_digest(r: _Reader, dem, planned: str | None) -> None:
    if planned is not None and dem_digest(dem) != planned:
        shown = str(dem) if not isinstance(dem, tuple) else f"the {len(dem)} tiles"
        raise InputError(r.source, "terrain.sha256",
                         f"{shown!r} is not the DEM this was planned over (its SHA-256 "
                         f"differs); give --scenario to judge it over another")


def _altitude(r: _Reader, a) -> Altitude:
    """The [altitude] table (required with [terrain])."""
    if a is None:
        raise r.fail("altitude", "is required with [terrain]: min_agl and max_agl at least")
    altitude = Altitude(**schema.read(a, Altitude))
    a.close()
    if altitude.max_agl <= altitude.min_agl:
        raise InputError(r.source, "altitude.max_agl", f"{altitude.max_agl:g} must exceed "
                                                       f"min_agl {altitude.min_agl:g}")
    for key in ("start_agl", "goal_agl"):
        v = getattr(altitude, key)
        if v is not None and not altitude.min_agl <= v <= altitude.max_agl:
            raise InputError(r.source, f"altitude.{key}", f"{v:g} lies outside the band "
                                                          f"[{altitude.min_agl:g}, {altitude.max_agl:g}]")
    return altitude


def check_geometry(s: Scenario) -> None:
    """Reject scenarios that no track can satisfy, before any search is spent on them."""
    src = s.source
    (x0, y0), (x1, y1) = s.bounds
    points = s.fixed_points()
    for (before, a), (key, b) in zip(points, points[1:]):
        if a == b:
            raise InputError(src, key, f"equals {before}" if before == "start" else
                             f"({b[0]:g}, {b[1]:g}) repeats {before}")
    for key, (px, py) in points:
        if not (x0 <= px <= x1 and y0 <= py <= y1):
            raise InputError(src, key, f"({px:g}, {py:g}) lies outside the bounds")
        for i, t in enumerate(s.threats):
            d = math.dist((px, py), t.center)
            if d < t.radius + s.constraints.clearance_margin:
                raise InputError(src, key, f"lies inside threats[{i}] ({t.name}) with its "
                                 f"clearance margin: distance {d:g} < {t.radius + s.constraints.clearance_margin:g}")
    if s.zones:
        check_zones(s)
    direct = sum(math.dist(a, b) for (_, a), (_, b) in zip(points, points[1:]))
    if direct == 0.0:
        raise InputError(src, "goal", "equals start")
    c = s.constraints
    if c.max_track_length < direct:
        raise InputError(src, "constraints.max_track_length",
                         f"{c.max_track_length:g} is below the straight-line distance {direct:g}")
    n = s.planner.segments
    if n * c.min_segment_length > c.max_track_length:
        raise InputError(src, "constraints.min_segment_length",
                         f"segments x min_segment_length = {n * c.min_segment_length:g} exceeds "
                         f"max_track_length {c.max_track_length:g}")
    if c.min_track_length > c.max_track_length:
        raise InputError(src, "constraints.min_track_length",
                         f"{c.min_track_length:g} exceeds max_track_length {c.max_track_length:g}")


def zone_shapes(s: Scenario) -> list:
    """Each zone as a shapely shape; InputError for a polygon that is not simple with an
    area (one that intersects itself is named with the place). The library's plan asks this
    of a Scenario built in code, which no reader has checked: shapely's triangulation of
    such a polygon raised from inside the stages."""
    shapes = []
    for i, z in enumerate(s.zones):
        if z.is_circle:
            shapes.append(shapely.Point(z.center).buffer(z.radius, quad_segs=64))
            continue
        ring = shapely.LinearRing(z.polygon)
        if not ring.is_simple:
            raise InputError(s.source, f"zones[{i}].polygon", f"({z.name}) intersects itself: "
                             f"{explain_validity(shapely.Polygon(z.polygon))}")
        shape = shapely.Polygon(z.polygon)
        if not shape.is_valid or shape.area <= 0.0:
            raise InputError(s.source, f"zones[{i}].polygon", f"({z.name}) is not a simple "
                             f"polygon with an area: {explain_validity(shape)}")
        shapes.append(shape)
    return shapes


def check_zones(s: Scenario) -> None:
    """Polygons must be simple with an area; S and T clear every exclusion zone by the margin
    and lie inside the fences (their union) by the margin."""
    margin = s.constraints.clearance_margin
    src = s.source
    fences = []
    for i, (z, shape) in enumerate(zip(s.zones, zone_shapes(s))):
        if z.inclusion:
            fences.append(shape)
            continue
        for key, p in s.fixed_points():
            d = _zone_distance(z, shape, p)
            inside = d < 0.0 if z.is_circle else shape.contains(shapely.Point(p))
            if inside:  # whatever the margin (with none, a polygon's distance 0 hid it)
                raise InputError(src, key, f"lies inside zones[{i}] ({z.name})")
            if d < margin:
                raise InputError(src, key, f"lies inside zones[{i}] ({z.name}) with its clearance "
                                 f"margin: distance {max(d, 0.0):g} < {margin:g}")
    if fences:
        union = shapely.union_all(fences)
        for key, p in s.fixed_points():
            pt = shapely.Point(p)
            inside = union.contains(pt) and union.boundary.distance(pt) >= margin
            if not inside:
                raise InputError(src, key, "lies outside the inclusion zones (geofences) or "
                                 f"within {margin:g} km of their boundary")


def _zone_distance(z: Zone, shape, p: tuple[float, float]) -> float:
    """Distance from p to an exclusion zone (0 inside): exact for circles and polygons."""
    if z.is_circle:
        return math.dist(p, z.center) - z.radius
    return float(shapely.distance(shape, shapely.Point(p)))


def paper_scenario() -> Scenario:
    """The paper's scenario, shipped with the package."""
    text = resources.files("hybrid_planner").joinpath("data/paper.toml").read_text()
    return parse_scenario(tomllib.loads(text), "paper.toml")


def scenario_from_result(data: dict[str, Any], source: str) -> Scenario:
    """The scenario a result.json was planned on (it carries its definition)."""
    definition = data.get("scenario_definition")
    if isinstance(definition, dict):
        clean = {k: v for k, v in definition.items() if v is not None}
        return parse_scenario(json.loads(json.dumps(clean)), f"{source} (scenario_definition)")
    if data.get("scenario") == PAPER_SCENARIO:
        return paper_scenario()
    raise InputError(source, "scenario_definition", "is missing: pass --scenario FILE")


def scenario_to_toml(s: Scenario) -> str:
    """Write a scenario back in the file format (used by `generate` and `import`): each
    table's keys by their schema's `written` rule."""
    def vec(v: Any) -> str:
        return schema.toml_value(v, "point")

    lines = [f"name = {toml_string(s.name)}", f"description = {toml_string(s.description)}",
             f"start = {vec(s.start)}", f"goal = {vec(s.goal)}",
             *([f"heading = {vec(s.heading)}"] if s.heading is not None else []),
             *([f"via = [{', '.join(vec(v) for v in s.via)}]"] if s.via else []),
             *([f"via_nodes = {list(s.via_nodes)}"] if s.via_nodes else []),
             *([f"mission = {toml_string(s.mission)}"] if s.mission else []),
             f"bounds = [{vec(s.bounds[0])}, {vec(s.bounds[1])}]", ""]
    for t in s.threats:
        lines += ["[[threats]]", *schema.toml_lines(t), ""]
    for z in s.zones:
        lines += ["[[zones]]", f"name = {toml_string(z.name)}", f"kind = {toml_string(z.kind)}"]
        if z.is_circle:
            lines += [f"center = {vec(z.center)}", f"radius = {float(z.radius)!r}"]
        else:
            lines.append("polygon = [" + ", ".join(vec(v) for v in z.polygon) + "]")
        lines += [f"inclusion = {'true' if z.inclusion else 'false'}", ""]
    segments = f'"{AUTO_SEGMENTS}"' if s.planner.auto_segments else f"{s.planner.segments}"
    lines += ["[constraints]", *schema.toml_lines(s.constraints), "",
              "[cost]", *schema.toml_lines(s.cost), "",
              "[planner]", f"segments = {segments}",
              *schema.toml_lines(s.planner, skip=("segments",)), ""]
    if s.geo is not None:
        lines += ["[geo]", f"origin = {vec(s.geo.origin)}", ""]
    if s.terrain is not None and s.altitude is not None:
        dem = s.terrain.dem
        dem_text = toml_string(dem) if isinstance(dem, str) else \
            "[" + ", ".join(toml_string(d) for d in dem) + "]"
        lines += ["[terrain]", f"dem = {dem_text}", *schema.toml_lines(s.terrain, skip=("dem",)),
                  "", "[altitude]", *schema.toml_lines(s.altitude), ""]
    if s.vehicle.min_turn_radius or s.vehicle.cruise_speed is not None:
        lines += ["[vehicle]", *schema.toml_lines(s.vehicle), ""]
    return "\n".join(lines)


#: Names that moved out of this module (the scenario is plain data; files are read above the
#: formats): the old import path keeps working.
_MOVED = {"load_scenario": "hybrid_planner.interop.loading"}


def __getattr__(name: str):
    if name in _MOVED:
        return getattr(import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
