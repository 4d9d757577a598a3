"""Reading a track for `audit` and `export`: a result.json stage, a CSV, or an exported file.

Geographic files (GeoJSON, KML, QGroundControl .plan, WPL 110) are judged by their lon/lat
geometry, taken back to the local frame through the scenario's origin, never by a cached copy
of local coordinates: a waypoint moved in QGIS is the waypoint the audit sees. The scenario is
the one the caller passes, else the one the file carries (result.json, and the project's own
GeoJSON, KML and .plan exports embed theirs); a file that carries none is an error asking for
--scenario, never a silent default.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..checks.audit import ALTITUDE_CHECKS, CLEARANCES, Check, audit_track
from ..earth.frame import Origin, to_local
from ..earth.terrain import terrain_of
from ..errors import InputError
from ..io import parse_json_object, read_text_file
from ..model.scenario import MAX_KM, Scenario, parse_scenario
from ..space import nodes as layout
from .formats import csv, read_geofile
from .formats.common import META_KEY
from .shown import judged

GEO_SUFFIXES = (".geojson", ".kml", ".plan", ".mission", ".waypoints", ".wpl")


@dataclass(frozen=True)
class TrackFile:
    nodes: np.ndarray
    """(k, 2) local km."""
    scenario: Scenario
    """The scenario to judge it against (given, or carried by the file)."""
    kind: str
    """result, csv, geojson, kml, qgc, wpl."""
    stage: str | None = None
    carried: Scenario | None = None
    """The scenario the file itself carries (an export's metadata, a result's definition)."""
    judged: tuple = ()
    """shown.Judged entries: the scenarios the path is judged against (empty: `scenario`)."""
    differences: tuple[str, ...] = ()
    """Where the airspace the file shows and the scenario it carries differ, in words."""
    loiters: tuple[tuple[int, float], ...] = ()
    """(node, radius km) of loiters flown round a node."""
    rtl_alternatives: tuple = ()
    """(label, (2, 2) local km) RTL legs to the destinations an autopilot may fly instead of
    the nearest (formats.common.GeoFile.rtl_alternatives): each must clear the airspace."""
    file_checks: tuple = ()
    """audit.Check entries the file itself fails or passes (shown waypoints agreeing, a
    mission that ends)."""
    shown_heights: np.ndarray | None = None
    """3-D: the AMSL altitudes (m) at the nodes that what a QGC file shows makes (its editor's
    `Altitude` in its `AltitudeMode`, over this DEM), where they differ from the altitudes it
    flies (`nodes`): QGC sends the flown ones again from what it shows, so both are judged."""
    following: np.ndarray | None = None
    """3-D: per segment, flown at a height above the terrain held along it (MAVLink's terrain
    frame): the audit judges the path over the terrain, not the straight line."""
    shown_following: np.ndarray | None = None
    """The same for the heights shown (QGC's AltitudeMode 4)."""
    notes: tuple[str, ...] = ()
    """What was taken from the file and what was ignored."""


def _json_floats(source: str, field: str, value: object, what: str) -> np.ndarray:
    """A JSON array of numbers as floats: strings, booleans and nulls are refused (numpy would
    read "12.3" as 12.3 and true as 1.0, and a hand-edited file would be judged on them)."""
    def numbers_only(v: object) -> bool:
        if isinstance(v, list):
            return all(numbers_only(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if not (isinstance(value, list) and numbers_only(value)):
        raise InputError(source, field, f"must be {what}, all numbers")
    try:
        return np.array(value, dtype=float)
    except ValueError:  # ragged
        raise InputError(source, field, f"must be {what}") from None


def _nodes(source: str, field: str, value: object) -> np.ndarray:
    arr = _json_floats(source, field, value, "a list of [x, y] (or [x, y, z]) nodes")
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or len(arr) < 2:
        raise InputError(source, field, "must be a list of at least two [x, y] pairs (or "
                                        "[x, y, z] nodes over terrain)")
    if not np.isfinite(arr).all():
        raise InputError(source, field, "has a non-finite coordinate")
    if np.abs(arr).max() > MAX_KM:
        raise InputError(source, field, f"has a coordinate beyond +-{MAX_KM:g} km")
    return arr


def read_result(path: str | Path) -> dict:
    return parse_json_object(read_text_file(path), str(path))


def stage_nodes(data: dict, source: str, stage: str) -> np.ndarray:
    stages = data.get("stages")
    if not isinstance(stages, list):
        raise InputError(source, "stages", "is missing: not a result.json")
    for i, st in enumerate(stages):
        if isinstance(st, dict) and st.get("name") == stage:
            return _nodes(source, f"stages[{i}].nodes", st.get("nodes"))
    names = [st.get("name") for st in stages if isinstance(st, dict)]
    raise InputError(source, "stages", f"has no stage {stage!r} (has {', '.join(map(str, names))})")


def whole_flight(data: dict, source: str, nodes: np.ndarray):
    """(nodes from the real start, the history before them or None): a re-plan's result.json
    holds the flight before its track (`history`, ending where the track starts)."""
    if data.get("history") is None:
        return nodes, None
    history = _nodes(source, "history", data["history"])
    if np.linalg.norm(history[-1] - nodes[0]) > 1e-9:
        raise InputError(source, "history", "does not end where the track starts")
    return np.vstack([history[:-1], nodes]), history


def embedded_scenario(definition: object, source: str, field: str) -> Scenario | None:
    """A scenario definition carried inside a file (result.json, an export's metadata)."""
    if definition is None:
        return None
    if not isinstance(definition, dict):
        raise InputError(source, field, "must be a scenario definition (an object)")
    clean = {k: v for k, v in definition.items() if v is not None}
    return parse_scenario(json.loads(json.dumps(clean)), f"{source} ({field})")


def scenario_from_result(data: dict, source: str) -> Scenario:
    """The scenario a result.json was planned on (it carries its definition)."""
    found = embedded_scenario(data.get("scenario_definition"), source, "scenario_definition")
    if found is None:
        raise InputError(source, "scenario_definition", "is missing: pass --scenario FILE")
    return found


def read_track(path: str | Path, stage: str = "refined", scenario: Scenario | None = None
               ) -> TrackFile:
    """The nodes of a track file in local km, and the scenario to judge them against."""
    source = str(path)
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return _read_csv(p, source, scenario)
    if suffix in GEO_SUFFIXES or (suffix == ".txt" and _text_head(p) == "QGC WPL"):
        return _read_geo(p, scenario)
    data = read_result(path)
    if data.get("fileType") in ("Plan", "Mission") or data.get("type") in ("FeatureCollection", "Feature"):
        return _read_geo(p, scenario)
    nodes = stage_nodes(data, source, stage)
    carried = embedded_scenario(data.get("scenario_definition"), source, "scenario_definition")
    return TrackFile(nodes, scenario or scenario_from_result(data, source), "result", stage,
                     carried)


def _text_head(p: Path) -> str:
    try:
        with p.open(encoding="utf-8-sig", errors="replace") as fh:
            return fh.read(7)
    except OSError:
        return ""


def _need_scenario(source: str, carried: Scenario | None, given: Scenario | None) -> Scenario:
    if given is not None:
        return given
    if carried is None:
        raise InputError(source, "", "carries no scenario: pass --scenario FILE")
    return carried


def _from_lonlat(lon: np.ndarray, lat: np.ndarray, scenario: Scenario, source: str,
                 field: str) -> np.ndarray:
    lon, lat = np.asarray(lon, float), np.asarray(lat, float)
    if len(lon) < 2:
        raise InputError(source, field, "needs at least two positions")
    if not (np.isfinite(lon).all() and np.isfinite(lat).all()):
        raise InputError(source, field, "has a non-finite coordinate")
    if (np.abs(lat) > 90).any() or (np.abs(lon) > 180).any():
        raise InputError(source, field, "has a latitude or longitude out of range")
    if scenario.geo is None:
        raise InputError(scenario.source or source, "geo.origin",
                         "is missing: lon/lat positions need the scenario's [geo] origin")
    return to_local(lat, lon, Origin(*scenario.geo.origin))


# --- CSV ----------------------------------------------------------------------------------------


def _read_csv(p: Path, source: str, scenario: Scenario | None) -> TrackFile:
    columns, values = csv.read(read_text_file(p), source)
    sc = _need_scenario(source, None, scenario)
    if len(values[0]) > layout.dims(sc):
        raise InputError(source, "rows", "have 3 columns (an altitude), but the scenario has no "
                         "terrain: a flat track is x,y (or lon,lat / lat,lon)")
    if columns == "km":
        return TrackFile(_nodes(source, "rows", values), sc, "csv")
    arr = np.array(values)
    lon, lat = (arr[:, 0], arr[:, 1]) if columns == "lonlat" else (arr[:, 1], arr[:, 0])
    nodes = _from_lonlat(lon, lat, sc, source, "rows")
    return TrackFile(layout.joined(nodes, layout.heights(arr)), sc, "csv")


# --- geographic files ---------------------------------------------------------------------------


def _carried(meta: object, source: str, field: str) -> tuple[Scenario | None, str | None]:
    if not isinstance(meta, dict):
        return None, None
    stage = meta.get("stage") if isinstance(meta.get("stage"), str) else None
    return embedded_scenario(meta.get("scenario"), source, f"{field}.scenario"), stage


def _read_geo(p: Path, scenario: Scenario | None) -> TrackFile:
    """A .plan, GeoJSON, KML or WPL file: the path it flies, judged against the scenario it
    carries (or the one given) and the airspace it shows."""
    return track_of(read_geofile(p), scenario)


def track_of(air, scenario: Scenario | None = None) -> TrackFile:
    """The TrackFile of a read geographic file (formats.common.GeoFile)."""
    source = air.source
    field = META_KEY if air.kind != "kml" else f"ExtendedData {META_KEY}"
    carried, stage = _carried(air.meta, source, field)
    sc = _need_scenario(source, carried, scenario)
    if not air.path:
        what = {"qgc": "no mission (plannedHomePosition and items)",
                "geojson": "no LineString track", "kml": "no track (a Placemark with a LineString)"}
        raise InputError(source, "", f"has {what.get(air.kind, 'no track')}")
    path = list(air.path)
    rtl_legs = []
    if sc.three_d and len(path) > 2 and (path[0].lat, path[0].lon) == (path[1].lat, path[1].lon):
        path = path[1:]  # home on the ground under S, then the take-off to S's altitude
    if sc.three_d and len(path) > 2 and "RETURN_TO_LAUNCH" in path[-1].label:
        # Over terrain an RTL flies at the autopilot's RTL altitude, not on a line down to
        # home's ground: its leg is judged for clearance, as the other RTL destinations are.
        last, back = path[-2], path.pop()
        rtl_legs.append((back.label, (last.lat, last.lon), (back.lat, back.lon)))
    lat = np.array([w.lat for w in path])
    lon = np.array([w.lon for w in path])
    nodes = _from_lonlat(lon, lat, sc, source, "path")
    shown_heights = following = shown_following = None
    if sc.three_d:
        for w in path:
            if w.shown is not None and w.shown.ref == "missing":
                raise InputError(source, f"{w.label}: Altitude", "is not a number, though the "
                                 "item has an AltitudeMode: QGroundControl would show and send "
                                 "no altitude for it (set Altitude, or drop AltitudeMode)")
        nodes = np.column_stack([nodes, _altitudes(path, nodes, sc, source)])
        following = np.array([w.follow for w in path[1:]], bool)
        shown_heights, shown_following = _shown_heights(path, nodes, following, sc)
        following = following if following.any() else None
    runs, differences = judged(sc, air)
    checks = [Check("shown_waypoints", what, d, 0.0, -d, False) for what, d in air.disagreements]
    if air.endless:
        checks.append(Check("mission_end", f"{air.endless} repeats forever", math.inf, 0.0,
                            -math.inf, False))
    loiters = tuple((k, w.loiter_m / 1000.0) for k, w in enumerate(path) if w.loiter_m > 0)
    alternatives = tuple(
        (label, _from_lonlat(np.array([a[1], b[1]]), np.array([a[0], b[0]]), sc, source, label))
        for label, a, b in [*rtl_legs, *air.rtl_alternatives])
    return TrackFile(nodes, sc, air.kind, stage, carried, judged=tuple(runs),
                     rtl_alternatives=alternatives,
                     differences=tuple(differences), loiters=loiters, file_checks=tuple(checks),
                     shown_heights=shown_heights, following=following,
                     shown_following=shown_following, notes=(air.summary(),))


#: Shown and flown altitudes further apart than this (m) are both judged (the export rounds to
#: a millimetre; the round trip holds to 0.1 m).
SHOWN_HEIGHT_M = 0.1


def _shown_heights(path, nodes: np.ndarray, following: np.ndarray, scenario: Scenario):
    """(AMSL at the nodes, terrain-following segments) of what the file shows, where it flies
    otherwise: an altitude further than SHOWN_HEIGHT_M from the flown one, or a leg followed
    over the terrain in one and straight in the other; else (None, None)."""
    if not any(w.shown is not None for w in path):
        return None, None

    xy, flown = layout.split(nodes)
    ground = terrain_of(scenario).height(xy)
    shown = np.array([z if w.shown is None else
                      w.shown.value + (g if w.shown.ref == "agl" else 0.0)
                      for w, g, z in zip(path, ground, flown)])
    follow = np.array([w.follow if w.shown is None else w.shown.follow for w in path[1:]], bool)
    if np.abs(shown - flown).max() <= SHOWN_HEIGHT_M and np.array_equal(follow, following):
        return None, None
    return shown, (follow if follow.any() else None)


def _altitudes(path, nodes: np.ndarray, scenario: Scenario, source: str) -> np.ndarray:
    """AMSL altitude (m) of every waypoint of a 3-D path: as the file gives it, or its height
    above the terrain plus the terrain; a waypoint with neither is refused by name."""
    out = np.empty(len(path))
    for k, w in enumerate(path):
        if w.alt is not None:
            out[k] = w.alt
        elif w.agl is not None:
            ground = float(terrain_of(scenario).height(nodes[k]))
            if w.over_land and ground <= 0.0:
                raise InputError(source, w.label, f"is {w.agl:g} m above the sea floor "
                                 f"(altitudeMode relativeToSeaFloor) where the DEM gives "
                                 f"{ground:g} m, not land: the sea floor is not known there "
                                 "(give the track absolute altitudes)")
            out[k] = ground + w.agl
        else:
            raise InputError(source, w.label, "has no altitude (the scenario has terrain: give "
                             "altitudes above mean sea level, above home with its altitude, or "
                             "above the terrain; a KML track needs an altitudeMode that says "
                             "which)")
    return out


def audit_file(track: TrackFile, scenario: Scenario | None = None):
    """The audit of a track file: the path against every scenario it is judged against (the
    carried or given one, with the shapes the file shows), with the file's own checks."""
    scenario = scenario or track.scenario
    runs = track.judged or ()
    nodes = track.nodes
    if scenario.three_d and not layout.has_heights(nodes):
        raise InputError(scenario.source or track.kind, "nodes",
                         "the scenario has terrain: the track needs altitudes (x, y km and z m "
                         "AMSL; mission files with their altitudes)")
    if not scenario.three_d:
        nodes = layout.ground(nodes)  # a flat scenario judges the ground track
    main_scenario = scenario if not runs else _with_vehicle(runs[0].scenario, scenario)
    following = track.following if layout.has_heights(nodes) else None
    main = audit_track(main_scenario, nodes, loiters=track.loiters, following=following)
    others = [(r.label or "shown", audit_track(_with_vehicle(r.scenario, scenario), nodes,
                                               loiters=track.loiters, following=following))
              for r in runs[1:]]
    extra = list(track.file_checks)
    if track.shown_heights is not None and scenario.three_d:
        shown = _shown_height_checks(main_scenario, nodes, track.shown_heights, track.loiters,
                                     track.shown_following)
        main, side_by_side = _beside(main, shown)
        extra += side_by_side
    for label, leg in track.rtl_alternatives:
        extra += _leg_clearances(label, leg, [r.scenario for r in runs] or [scenario])
    if not others and not extra:
        return main
    return main.combined(others, extra)


def _shown_height_checks(scenario: Scenario, nodes: np.ndarray, shown: np.ndarray,
                         loiters, following=None) -> list:
    """The altitude checks of the track at the heights the file shows (and would send)."""
    at_shown = layout.joined(nodes, shown)
    return [replace(c, item=f"{c.item}, at the altitudes the file shows")
            for c in audit_track(scenario, at_shown, loiters=loiters, following=following).checks
            if c.constraint in ALTITUDE_CHECKS]


def _beside(main, shown: list):
    """Each altitude check of the flown heights and the same check (constraint and segment)
    at the heights the file shows, as one check that names both and passes only if both do:
    its value is the worse of the two. Returns the flown audit without the checks so paired
    (its verdicts kept) and the paired checks with the shown ones left unpaired."""
    def key(c):
        m = re.match(r"segment (\d+)\b", c.item)
        return (c.constraint, int(m.group(1))) if m else None

    flown = {key(c): c for c in main.checks if key(c) is not None and
             c.constraint in {s.constraint for s in shown}}
    paired, out = set(), []
    for c in shown:
        f = flown.get(key(c))
        if f is None or key(c) in paired:
            out.append(c)
            continue
        paired.add(key(c))
        worse = min((f, c), key=lambda x: x.margin)
        head, at_f = _where(f.item)
        _, at_c = _where(c.item.replace(", at the altitudes the file shows", ""))
        out.append(Check(c.constraint, f"{head}: {f.value:.6g}{at_f} as flown; {c.value:.6g}"
                                       f"{at_c} at the altitudes the file shows",
                         worse.value, worse.limit, worse.margin, f.passed and c.passed))
    rest = tuple(c for c in main.checks if key(c) not in paired)
    return replace(main, checks=rest), out


def _where(item: str) -> tuple[str, str]:
    """'segment 5 at 1.007 km (m)' -> ('segment 5 (m)', ' at 1.007 km')."""
    m = re.match(r"^(segment \d+.*?)( at [-\d.e+]+ km)(.*)$", item)
    return (m.group(1) + m.group(3), m.group(2)) if m else (item, "")


def _leg_clearances(label: str, leg: np.ndarray, scenarios) -> list:
    """The clearance checks of one straight leg (an RTL to another destination) against each
    judged scenario's airspace, labelled with the leg (the ground track: over terrain, the
    heights an RTL climbs to are the autopilot's, not the file's)."""
    out = []
    for sc in scenarios:
        flat = replace(sc, terrain=None, altitude=None, start=tuple(leg[0]), goal=tuple(leg[1]),
                       via=(), via_nodes=(), vehicle=replace(sc.vehicle, min_turn_radius=0.0))
        for c in audit_track(flat, leg).checks:
            if c.constraint in CLEARANCES:
                item = c.item.replace("segment 1", f"RTL {label}", 1)
                out.append(Check(c.constraint, item, c.value, c.limit, c.margin, c.passed))
    return out


def _with_vehicle(judged: Scenario, given: Scenario) -> Scenario:
    """A judged scenario with the vehicle of the one the caller holds (--turn-radius)."""
    return replace(judged, vehicle=given.vehicle)
