"""Scenario files (TOML) loaded into frozen, validated objects.

Validation is strict: unknown keys, wrong types, non-finite numbers and out-of-range values are
errors, and the geometric checks (start inside a threat, an unreachable length budget, ...) run
here, before any optimisation, so a bad file never costs a search.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from .errors import InputError
from .io import control_character
from .terrain.files import DEM_SUFFIXES, MAX_TILES, dem_digest, dem_files
from .registry import ALGORITHMS

PAPER_SCENARIO = "paper"
#: No coordinate or length may exceed this (km): ten times round the Earth, far beyond any
#: mission, yet small enough that squares and fourth powers of it stay finite.
MAX_KM = 1.0e7
#: Strengths and weights stay below this, so that costs stay finite.
MAX_FACTOR = 1.0e30
#: Coarse search algorithms a scenario may name: the registry's.
ALGORITHM_NAMES = tuple(ALGORITHMS)


@dataclass(frozen=True)
class Threat:
    name: str
    """Display name, e.g. "Radar 1"."""
    kind: str
    """Free text: radar, artillery, ..."""
    center: tuple[float, float]
    """Centre c_j in km."""
    radius: float
    """Effective radius R_j in km."""
    strength: float
    """K_j of the threat index K_j / d^4."""
    antenna_agl: float | None = None
    """m above the terrain at the centre: the radar sees along lines of sight over the DEM
    (SPEC §8; the audit proves what it sees; the planner keeps off its disc for now)."""

    @property
    def line_of_sight(self) -> bool:
        return self.antenna_agl is not None


@dataclass(frozen=True)
class Zone:
    """A hard no-fly zone or geofence (SPEC §4): no threat cost, the clearance margin applies."""

    name: str
    polygon: tuple[tuple[float, float], ...] | None = None
    """Vertices in local km of a simple polygon (convex or not), or None for a circle."""
    center: tuple[float, float] | None = None
    """Centre of a circular zone, km."""
    radius: float | None = None
    """Radius of a circular zone, km."""
    inclusion: bool = False
    """True: a geofence; the whole track stays inside (the union of) them by the margin."""
    kind: str = "zone"
    """Free text (e.g. the source file's type)."""

    @property
    def is_circle(self) -> bool:
        return self.polygon is None


@dataclass(frozen=True)
class Constraints:
    min_segment_length: float = 20.0
    """l_min, km."""
    max_turn_angle_deg: float = 60.0
    """theta_max, degrees, in (0, 180)."""
    max_track_length: float = 1800.0
    """L_max, km."""
    min_track_length: float = 0.0
    """L_min, km (0: none)."""
    clearance_margin: float = 1.0
    """Every point of every segment stays at least R_j + margin from c_j."""
    los_margin_m: float = 0.0
    """A point is hidden from a line-of-sight radar only where the terrain rises this far
    above the sight line (m): a larger margin claims less hidden (terrain/los.py)."""
    max_seen_km: float = 0.0
    """Track length line-of-sight radars may see in all (km; 0: the track stays hidden)."""

    @property
    def max_turn_angle(self) -> float:
        """theta_max in radians."""
        return math.radians(self.max_turn_angle_deg)


@dataclass(frozen=True)
class CostWeights:
    w_length: float = 1.0
    """omega_1, weight of sum l_i^2."""
    w_threat: float = 1.0
    """omega_2, weight of the threat cost."""
    w_agl: float = 0.0
    """3-D only: adds w_agl * sum_i l_i * mean AGL_i / 1000 (flying low, SPEC §6)."""


@dataclass(frozen=True)
class PlannerSettings:
    segments: int = 20
    """n, the number of track segments."""
    algorithm: str = "gpso"
    """Coarse search algorithm (a key of hybrid_planner.search.ALGORITHMS)."""
    swarm: int = 200
    """Population size."""
    iterations: int = 250
    """Generations; the evaluation budget is swarm x iterations."""
    encoding: str = "lateral"
    """'lateral' (offsets across S->T) or 'free' (2-D nodes)."""
    candidates: int = 2
    """How many coarse candidates of distinct homotopy classes are refined (besides the
    graph seed); 2 by measurement (benchmarks/bench_candidates.py)."""
    auto_segments: bool = False
    """`segments = "auto"` (over terrain): start from `segments` and add segments while the
    plan cannot hold the band or a climb limit (pipeline.AUTO_SEGMENTS)."""


@dataclass(frozen=True)
class Geo:
    origin: tuple[float, float, float]
    """Latitude, longitude (deg) and altitude (m) of the local (0, 0); x east, y north, km."""


@dataclass(frozen=True)
class TerrainSpec:
    dem: str | tuple[str, ...]
    """Path of the DEM (GeoTIFF, SRTM .hgt, .npz), of a folder of tiles, or a tuple of tile
    paths, resolved against the scenario's folder; tiles are mosaicked at native resolution."""
    sha256: str | None = None
    """The DEM's SHA-256 as the scenario was planned over it (carried scenarios: result.json
    and exports hold it, so that an audit elsewhere is judged over the same terrain)."""
    vertical_datum: str | None = None
    """What the DEM's heights are above (EGM96 for SRTM and most DEMs, as MAVLink's AMSL):
    stated in the audit; None: as the file says, else not stated."""
    refraction_k: float | None = None
    """Effective earth-radius factor of line-of-sight radars' bulge (None: 4/3)."""
    fill_voids: bool = False
    """Fill voids of at most terrain.voids.MAX_VOID_PX pixels by harmonic interpolation
    (stated in the audit); otherwise a void under the bounds is refused."""


@dataclass(frozen=True)
class Altitude:
    """The altitude band and climb limits of a 3-D scenario (SPEC §6), metres and degrees."""

    min_agl: float
    max_agl: float
    max_climb_deg: float = 90.0
    """Flight-path angle of every segment, up (90: no limit)."""
    max_descent_deg: float = 90.0
    start_agl: float | None = None
    """Height of S above its terrain (None: min_agl)."""
    goal_agl: float | None = None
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
    min_turn_radius: float = 0.0
    """Smallest turn radius the vehicle can fly, km (0: corners are points)."""
    cruise_speed: float | None = None
    """Cruise speed over ground, m/s (None: unknown; reports then give no flight times)."""
    max_climb_rate_ms: float | None = None
    """Fastest climb, m/s, at the cruise speed (over terrain: a climb angle limit)."""
    max_descent_rate_ms: float | None = None


@dataclass(frozen=True)
class Scenario:
    name: str
    start: tuple[float, float]
    goal: tuple[float, float]
    bounds: tuple[tuple[float, float], tuple[float, float]]
    threats: tuple[Threat, ...]
    constraints: Constraints = field(default_factory=Constraints)
    zones: tuple[Zone, ...] = ()
    """No-fly zones and geofences (SPEC §4)."""
    heading: tuple[float, float] | None = None
    """Direction the UAV already flies at S (a re-plan starts mid-flight): the first segment
    turns at most max_turn_angle_deg from it. None: any first direction."""
    cost: CostWeights = field(default_factory=CostWeights)
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    description: str = ""
    geo: Geo | None = None
    vehicle: Vehicle = field(default_factory=Vehicle)
    via: tuple[tuple[float, float], ...] = ()
    """Points the track passes through, in order, between S and T (SPEC §7), km."""
    via_nodes: tuple[int, ...] = ()
    """The node index of each via point (empty: the planner shares the segments out)."""
    mission: str | None = None
    """The mission software's own mission this scenario was imported from (QGC items and
    settings, as JSON text), so that an export can give it back whole."""
    terrain: TerrainSpec | None = None
    """A DEM under the airspace: the scenario is planned in 3-D (SPEC §6)."""
    altitude: Altitude | None = None
    """The band and climb limits (with terrain only)."""
    source: str = ""
    """Where it was read from (for messages); not part of the content hash."""

    def fixed_points(self) -> list[tuple[str, tuple[float, float]]]:
        """S, the via points and T with their field names, in flight order."""
        return [("start", self.start), *((f"via[{i}]", v) for i, v in enumerate(self.via)),
                ("goal", self.goal)]

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data.pop("source")
        for key in ("via", "via_nodes", "mission", "terrain", "altitude"):  # absent keys keep older
            if not data[key]:                                 # scenarios' hashes as they were
                data.pop(key)
        if not self.cost.w_agl:
            data["cost"].pop("w_agl")
        if self.terrain is not None:  # the bytes planned over travel with the definition
            data["terrain"]["sha256"] = self.terrain.sha256 or dem_digest(self.terrain.dem)
            if self.terrain.vertical_datum is None:  # older scenarios' hashes as they were
                data["terrain"].pop("vertical_datum")
            if not self.terrain.fill_voids:
                data["terrain"].pop("fill_voids")
            if self.terrain.refraction_k is None:
                data["terrain"].pop("refraction_k")
        if self.altitude is not None:  # the rate angles are [vehicle]'s, derived
            data["altitude"] = {k: v for k, v in data["altitude"].items()
                                if v is not None and not k.startswith("rate_")}
        for key in ("max_climb_rate_ms", "max_descent_rate_ms"):  # hashes as they were
            if data["vehicle"][key] is None:
                data["vehicle"].pop(key)
        if not self.zones:  # keeps the content hash of zone-free scenarios as it was
            data.pop("zones")
        else:
            data["zones"] = [{k: v for k, v in z.items() if v is not None} for z in data["zones"]]
        if self.vehicle.cruise_speed is None:  # likewise for a vehicle without a speed
            data["vehicle"].pop("cruise_speed")
        if self.heading is None:
            data.pop("heading")
        for t in data["threats"]:  # disc threats' hashes as they were
            if t["antenna_agl"] is None:
                t.pop("antenna_agl")
        for key in ("los_margin_m", "max_seen_km"):
            if not data["constraints"][key]:
                data["constraints"].pop(key)
        if data["planner"].pop("auto_segments"):  # written as the file says it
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


class _Reader:
    """Typed access to one TOML table that remembers where it is, for error messages.

    `known` lists the table's keys: an unknown one is reported before anything else (a typo
    must never surface as "required" or fall back to a default), with the nearest known key.
    """

    def __init__(self, source: str, table: dict[str, Any], prefix: str = "",
                 known: tuple[str, ...] | None = None) -> None:
        self.source, self.table, self.prefix = source, table, prefix
        self.used: set[str] = set()
        if known is not None:
            for key in table:
                if key not in known:
                    raise self.unknown(key, known)

    def path(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, reason: str) -> InputError:
        return InputError(self.source, self.path(key), reason)

    def unknown(self, key: str, known: tuple[str, ...]) -> InputError:
        """An unknown key is named in the reason; the field is the table that holds it."""
        return InputError(self.source, self.prefix, unknown_key_reason(key, known))

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default: Any = ...) -> Any:
        self.used.add(key)
        if key not in self.table:
            if default is ...:
                raise self.fail(key, "is required")
            return default
        return self.table[key]

    def number(self, key: str, default: Any = ..., *, lo: float | None = None,
               hi: float | None = None, lo_open: bool = False, hi_open: bool = False) -> float:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {type(value).__name__}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value}")
        if lo is not None and (value < lo or (lo_open and value == lo)):
            raise self.fail(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {value:g}")
        if hi is not None and (value > hi or (hi_open and value == hi)):
            raise self.fail(key, f"must be {'<' if hi_open else '<='} {hi:g}, got {value:g}")
        return value

    def integer(self, key: str, default: Any = ..., *, lo: int | None = None) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {type(value).__name__}")
        if lo is not None and value < lo:
            raise self.fail(key, f"must be >= {lo}, got {value}")
        return value

    def text(self, key: str, default: Any = ..., *, choices: tuple[str, ...] = (),
             multiline: bool = False) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, got {type(value).__name__}")
        bad = control_character(value, allow="\n\t" if multiline else "")
        if bad is not None:
            raise self.fail(key, f"contains the control character {bad!r}")
        if choices and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def vector(self, key: str, size: int, default: Any = ...) -> tuple[float, ...]:
        value = self.raw(key, default)
        if not isinstance(value, list) or len(value) != size:
            raise self.fail(key, f"must be a list of {size} numbers")
        out = []
        for i, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                raise self.fail(f"{key}[{i}]", f"must be a number, got {type(item).__name__}")
            if not math.isfinite(item):
                raise self.fail(f"{key}[{i}]", f"must be finite, got {item}")
            if abs(item) > MAX_KM:
                raise self.fail(f"{key}[{i}]", f"must be within +-{MAX_KM:g}, got {item:g}")
            out.append(float(item))
        return tuple(out)

    def table_of(self, key: str, known: tuple[str, ...]) -> _Reader | None:
        value = self.raw(key, None)
        if value is None:
            return None
        if not isinstance(value, dict):
            raise self.fail(key, "must be a table")
        return _Reader(self.source, value, self.path(key), known)

    def close(self) -> None:
        """Unknown keys are errors, not warnings: a typo must not silently fall back to a default."""
        for key in self.table:
            if key not in self.used:
                raise self.unknown(key, tuple(self.used))


def unknown_key_reason(key: str, known: tuple[str, ...]) -> str:
    close = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
    return f"unknown key {key!r}" + (f" (did you mean {close[0]!r}?)" if close else "")


def _point(r: _Reader, key: str) -> tuple[float, float]:
    x, y = r.vector(key, 2)
    return (x, y)


THREAT_KEYS = ("name", "kind", "center", "radius", "strength", "antenna_agl")
TOP_KEYS = ("name", "description", "start", "goal", "heading", "via", "via_nodes", "bounds", "threats",
            "zones", "constraints", "cost", "planner", "geo", "vehicle", "mission", "terrain",
            "altitude")
ZONE_KEYS = ("name", "kind", "polygon", "center", "radius", "inclusion")
CONSTRAINT_KEYS = ("min_segment_length", "max_turn_angle_deg", "max_track_length",
                   "min_track_length", "clearance_margin", "los_margin_m", "max_seen_km")
COST_KEYS = ("w_length", "w_threat", "w_agl")
TERRAIN_KEYS = ("dem", "sha256", "vertical_datum", "fill_voids", "refraction_k")
ALTITUDE_KEYS = ("min_agl", "max_agl", "max_climb_deg", "max_descent_deg", "start_agl",
                 "goal_agl")
#: Heights above the terrain a band may ask for (m): beyond it is not low-altitude flight.
MAX_AGL = 20000.0
PLANNER_KEYS = ("segments", "algorithm", "swarm", "iterations", "encoding", "candidates")
GEO_KEYS = ("origin",)
VEHICLE_KEYS = ("min_turn_radius", "cruise_speed", "max_climb_rate_ms", "max_descent_rate_ms")


#: The tallest antenna mast a line-of-sight radar may have above its terrain (m).
MAX_ANTENNA_AGL = 1000.0
#: The smallest effective earth-radius factor taken (strong sub-refraction).
MIN_REFRACTION_K = 0.5


def _threats(r: _Reader) -> tuple[Threat, ...]:
    items = r.raw("threats", [])
    if not isinstance(items, list):
        raise r.fail("threats", "must be an array of tables ([[threats]])")
    threats = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise r.fail(f"threats[{i}]", "must be a table")
        t = _Reader(r.source, item, f"threats[{i}]", THREAT_KEYS)
        threats.append(Threat(
            name=t.text("name", f"Threat {i + 1}"),
            kind=t.text("kind", "threat"),
            center=_point(t, "center"),
            radius=t.number("radius", lo=0.0, lo_open=True, hi=MAX_KM),
            strength=t.number("strength", 1.0e9, lo=0.0, hi=MAX_FACTOR),
            antenna_agl=t.number("antenna_agl", lo=0.0, lo_open=True, hi=MAX_ANTENNA_AGL)
            if t.has("antenna_agl") else None,
        ))
        t.close()
    return tuple(threats)


def _zones(r: _Reader) -> tuple[Zone, ...]:
    items = r.raw("zones", [])
    if not isinstance(items, list):
        raise r.fail("zones", "must be an array of tables ([[zones]])")
    zones = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise r.fail(f"zones[{i}]", "must be a table")
        z = _Reader(r.source, item, f"zones[{i}]", ZONE_KEYS)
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
            pts = _Reader(r.source, {str(k): v for k, v in enumerate(raw)}, z.path("polygon"))
            verts = tuple(_point(pts, str(k)) for k in range(len(raw)))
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
    if planner.auto_segments and terrain is None:
        raise InputError(source, "planner.segments", "'auto' applies over terrain (a [terrain] "
                                                     "section): give a number of segments")
    if cost.w_agl and terrain is None:
        raise InputError(source, "cost.w_agl", "needs a [terrain] section (it weighs the "
                                               "height above the terrain)")
    if check:
        check_geometry(scenario)
        if scenario.three_d:  # the DEM is read now (and kept), so a bad one costs no search
            import numpy as np

            from .terrain import terrain_of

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
        constraints = Constraints(
            min_segment_length=c.number("min_segment_length", Constraints.min_segment_length, lo=0.0,
                                        hi=MAX_KM),
            max_turn_angle_deg=c.number("max_turn_angle_deg", Constraints.max_turn_angle_deg,
                                        lo=0.0, hi=180.0, lo_open=True, hi_open=True),
            max_track_length=c.number("max_track_length", Constraints.max_track_length,
                                      lo=0.0, lo_open=True, hi=MAX_KM),
            min_track_length=c.number("min_track_length", 0.0, lo=0.0, hi=MAX_KM),
            clearance_margin=c.number("clearance_margin", Constraints.clearance_margin, lo=0.0,
                                      hi=MAX_KM),
            los_margin_m=c.number("los_margin_m", 0.0, lo=0.0, hi=MAX_AGL),
            max_seen_km=c.number("max_seen_km", 0.0, lo=0.0, hi=MAX_KM),
        )
        c.close()
    return constraints


def _cost(r: _Reader, source: str) -> CostWeights:
    """The [cost] table."""
    cost = CostWeights()
    if (w := r.table_of("cost", COST_KEYS)) is not None:
        cost = CostWeights(w_length=w.number("w_length", 1.0, lo=0.0, hi=MAX_FACTOR),
                           w_threat=w.number("w_threat", 1.0, lo=0.0, hi=MAX_FACTOR),
                           w_agl=w.number("w_agl", 0.0, lo=0.0, hi=MAX_FACTOR))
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
        planner = PlannerSettings(
            segments=AUTO_START if auto else p.integer("segments", 20, lo=2),
            auto_segments=auto,
            algorithm=p.text("algorithm", "gpso", choices=ALGORITHM_NAMES),
            swarm=p.integer("swarm", 200, lo=4),
            iterations=p.integer("iterations", 250, lo=2),
            encoding=p.text("encoding", "lateral", choices=("lateral", "free")),
            candidates=p.integer("candidates", 2, lo=1),
        )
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
        speed = v.number("cruise_speed", lo=0.0, lo_open=True, hi=1e5) if v.has("cruise_speed") \
            else None
        rates = {key: v.number(key, lo=0.0, lo_open=True, hi=1e4) if v.has(key) else None
                 for key in ("max_climb_rate_ms", "max_descent_rate_ms")}
        if speed is None and any(x is not None for x in rates.values()):
            key = next(k for k, x in rates.items() if x is not None)
            raise v.fail(key, "needs cruise_speed: a rate limits the climb angle at that speed")
        vehicle = Vehicle(min_turn_radius=v.number("min_turn_radius", 0.0, lo=0.0, hi=MAX_KM),
                          cruise_speed=speed, **rates)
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
    refraction = t.number("refraction_k", lo=MIN_REFRACTION_K, hi=1000.0) \
        if t.has("refraction_k") else None
    fill = t.raw("fill_voids", False)
    if not isinstance(fill, bool):
        raise t.fail("fill_voids", f"must be true or false, got {type(fill).__name__}")
    datum = t.text("vertical_datum").strip() if t.has("vertical_datum") else None
    if datum is not None and not 0 < len(datum) <= 80:  # (text() refuses control characters)
        raise t.fail("vertical_datum", "must name the heights' datum (EGM96, EGM2008, NAVD88, "
                                       "...), at most 80 characters")
    t.close()
    if geo is None:
        raise r.fail("terrain", "needs [geo] origin = [lat, lon, alt] to place the DEM")
    folder = Path(r.source).parent if r.source and not r.source.startswith("<") else None
    if listed is None and dem == AUTO_DEM:
        from .frame import Origin
        from .terrain.files import auto_dem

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
    altitude = Altitude(
        min_agl=a.number("min_agl", lo=0.0, hi=MAX_AGL),
        max_agl=a.number("max_agl", lo=0.0, lo_open=True, hi=MAX_AGL),
        max_climb_deg=a.number("max_climb_deg", 90.0, lo=0.0, hi=90.0, lo_open=True),
        max_descent_deg=a.number("max_descent_deg", 90.0, lo=0.0, hi=90.0, lo_open=True),
        start_agl=a.number("start_agl", lo=0.0, hi=MAX_AGL) if a.has("start_agl") else None,
        goal_agl=a.number("goal_agl", lo=0.0, hi=MAX_AGL) if a.has("goal_agl") else None)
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


def check_zones(s: Scenario) -> None:
    """Polygons must be simple with an area; S and T clear every exclusion zone by the margin
    and lie inside the fences (their union) by the margin."""
    import shapely
    from shapely.validation import explain_validity

    margin = s.constraints.clearance_margin
    src = s.source
    fences = []
    for i, z in enumerate(s.zones):
        if z.is_circle:
            shape = shapely.Point(z.center).buffer(z.radius, quad_segs=64)
        else:
            ring = shapely.LinearRing(z.polygon)
            if not ring.is_simple:
                raise InputError(src, f"zones[{i}].polygon", f"({z.name}) intersects itself: "
                                 f"{explain_validity(shapely.Polygon(z.polygon))}")
            shape = shapely.Polygon(z.polygon)
            if not shape.is_valid or shape.area <= 0.0:
                raise InputError(src, f"zones[{i}].polygon", f"({z.name}) is not a simple "
                                 f"polygon with an area: {explain_validity(shape)}")
        if z.inclusion:
            fences.append(shape)
            continue
        for key, p in s.fixed_points():
            d = _zone_distance(z, shape, p)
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
    import shapely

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


def toml_string(text: str) -> str:
    """A TOML basic string of `text`, written by a TOML writer (tomli-w): every character
    TOML allows as it is, the rest escaped (json.dumps would write a character beyond the
    Basic Multilingual Plane as a surrogate pair, which TOML rejects)."""
    import tomli_w

    return tomli_w.dumps({"v": text}).split("=", 1)[1].strip()


def scenario_to_toml(s: Scenario) -> str:
    """Write a scenario back in the file format (used by `generate` and `import`)."""
    def vec(v: Any) -> str:
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    lines = [f"name = {toml_string(s.name)}", f"description = {toml_string(s.description)}",
             f"start = {vec(s.start)}", f"goal = {vec(s.goal)}",
             *([f"heading = {vec(s.heading)}"] if s.heading is not None else []),
             *([f"via = [{', '.join(vec(v) for v in s.via)}]"] if s.via else []),
             *([f"via_nodes = {list(s.via_nodes)}"] if s.via_nodes else []),
             *([f"mission = {toml_string(s.mission)}"] if s.mission else []),
             f"bounds = [{vec(s.bounds[0])}, {vec(s.bounds[1])}]", ""]
    for t in s.threats:
        lines += ["[[threats]]", f"name = {toml_string(t.name)}", f"kind = {toml_string(t.kind)}",
                  f"center = {vec(t.center)}", f"radius = {float(t.radius)!r}",
                  f"strength = {float(t.strength)!r}",
                  *([f"antenna_agl = {float(t.antenna_agl)!r}"] if t.line_of_sight else []), ""]
    for z in s.zones:
        lines += ["[[zones]]", f"name = {toml_string(z.name)}", f"kind = {toml_string(z.kind)}"]
        if z.is_circle:
            lines += [f"center = {vec(z.center)}", f"radius = {float(z.radius)!r}"]
        else:
            lines.append("polygon = [" + ", ".join(vec(v) for v in z.polygon) + "]")
        lines += [f"inclusion = {'true' if z.inclusion else 'false'}", ""]
    c = s.constraints
    lines += ["[constraints]", f"min_segment_length = {c.min_segment_length!r}",
              f"max_turn_angle_deg = {c.max_turn_angle_deg!r}",
              f"max_track_length = {c.max_track_length!r}"]
    if c.min_track_length:
        lines.append(f"min_track_length = {c.min_track_length!r}")
    lines += [f"clearance_margin = {c.clearance_margin!r}",
              *([f"los_margin_m = {c.los_margin_m!r}"] if c.los_margin_m else []),
              *([f"max_seen_km = {c.max_seen_km!r}"] if c.max_seen_km else []), "",
              "[cost]", f"w_length = {s.cost.w_length!r}", f"w_threat = {s.cost.w_threat!r}",
              *([f"w_agl = {s.cost.w_agl!r}"] if s.cost.w_agl else []), "",
              "[planner]", "segments = " + (f'"{AUTO_SEGMENTS}"' if s.planner.auto_segments
                                            else f"{s.planner.segments}")]
    defaults = PlannerSettings()
    for key in PLANNER_KEYS[1:]:  # the rest only where they differ from the defaults
        value = getattr(s.planner, key)
        if value != getattr(defaults, key):
            text = toml_string(value) if isinstance(value, str) else json.dumps(value)
            lines.append(f"{key} = {text}")
    lines.append("")
    if s.geo is not None:
        lines += ["[geo]", f"origin = {vec(s.geo.origin)}", ""]
    if s.terrain is not None and s.altitude is not None:
        dem = s.terrain.dem
        dem_text = toml_string(dem) if isinstance(dem, str) else \
            "[" + ", ".join(toml_string(d) for d in dem) + "]"
        lines += ["[terrain]", f"dem = {dem_text}"]
        if s.terrain.vertical_datum is not None:
            lines.append(f"vertical_datum = {toml_string(s.terrain.vertical_datum)}")
        if s.terrain.fill_voids:
            lines.append("fill_voids = true")
        if s.terrain.refraction_k is not None:
            lines.append(f"refraction_k = {s.terrain.refraction_k!r}")
        lines += ["", "[altitude]"]
        lines += [f"{k} = {v!r}" for k, v in asdict(s.altitude).items()
                  if v is not None and not k.startswith("rate_")]
        lines.append("")
    if s.vehicle.min_turn_radius or s.vehicle.cruise_speed is not None:
        lines += ["[vehicle]", f"min_turn_radius = {s.vehicle.min_turn_radius!r}"]
        for key in VEHICLE_KEYS[1:]:
            if getattr(s.vehicle, key) is not None:
                lines.append(f"{key} = {getattr(s.vehicle, key)!r}")
        lines.append("")
    return "\n".join(lines)


#: Names that moved out of this module (the scenario is plain data; files are read above the
#: formats): the old import path keeps working.
_MOVED = {"load_scenario": "hybrid_planner.loading"}


def __getattr__(name: str):
    if name in _MOVED:
        from importlib import import_module

        return getattr(import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
