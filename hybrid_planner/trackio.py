"""Reading a track for `audit` and `export`: a result.json stage, a CSV, or an exported file.

Geographic files (GeoJSON, KML, QGroundControl .plan, WPL 110) are judged by their lon/lat
geometry, taken back to the local frame through the scenario's origin, never by a cached copy
of local coordinates: a waypoint moved in QGIS is the waypoint the audit sees. The scenario is
the one the caller passes, else the one the file carries (result.json, and the project's own
GeoJSON, KML and .plan exports embed theirs); a file that carries none is an error asking for
--scenario, never a silent default.
"""

from __future__ import annotations

import csv
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .io import parse_json_object, read_text_file
from .scenario import MAX_KM, Scenario, parse_scenario

#: Key under which the project's exports carry their metadata (scenario, stage, audit verdict).
META_KEY = "hybrid_planner"
KML_NS = "http://www.opengis.net/kml/2.2"
GEO_SUFFIXES = (".geojson", ".kml", ".plan", ".waypoints", ".wpl")
#: Commands whose parameters 5 and 6 are a position (MAV_CMD_NAV_*): waypoint, loiters,
#: land, takeoff, spline waypoint.
POSITION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 31, 82})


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
    arr = _json_floats(source, field, value, "a list of [x, y] pairs")
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 2:
        raise InputError(source, field, "must be a list of at least two [x, y] pairs")
    if not np.isfinite(arr).all():
        raise InputError(source, field, "has a non-finite coordinate")
    if np.abs(arr).max() > MAX_KM:
        raise InputError(source, field, f"has a coordinate beyond +-{MAX_KM:g} km")
    return arr


def _read_text(path: Path, source: str) -> str:
    return read_text_file(path)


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
    if suffix == ".kml":
        return _read_kml(p, source, scenario)
    if suffix in (".waypoints", ".wpl") or (suffix == ".txt" and _text_head(p) == "QGC WPL"):
        return _read_wpl(p, source, scenario)
    data = read_result(path)
    if data.get("fileType") == "Plan":
        return _read_qgc(data, source, scenario)
    if data.get("type") in ("FeatureCollection", "Feature"):
        return _read_geojson(data, source, scenario)
    nodes = stage_nodes(data, source, stage)
    carried = embedded_scenario(data.get("scenario_definition"), source, "scenario_definition")
    return TrackFile(nodes, scenario or scenario_from_result(data, source), "result", stage,
                     carried)


def _text_head(p: Path) -> str:
    try:
        with p.open(encoding="utf-8", errors="replace") as fh:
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
    from .frame import Origin, to_local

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

CSV_HEADERS = {("x", "y"): "km", ("lon", "lat"): "lonlat", ("lat", "lon"): "latlon"}


def _read_csv(p: Path, source: str, scenario: Scenario | None) -> TrackFile:
    text = _read_text(p, source)
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(source, "", "has no rows")
    line, first = rows[0]
    columns = "km"
    if not all(_is_number(c) for c in first):
        key = tuple(c.strip().lower() for c in first)
        if key not in CSV_HEADERS:
            raise InputError(source, f"line {line}", f"header {','.join(first)!r} is not one of "
                             "x,y (local km), lon,lat or lat,lon (degrees)")
        columns = CSV_HEADERS[key]
        rows = rows[1:]
    values = []
    for line, r in rows:
        if len(r) != 2:
            raise InputError(source, f"line {line}", f"has {len(r)} columns; a track has two "
                             "(x,y in km, or lon,lat / lat,lon with a header)")
        if not (_is_number(r[0]) and _is_number(r[1])):
            raise InputError(source, f"line {line}", "needs two finite numbers")
        values.append([float(r[0]), float(r[1])])
    sc = _need_scenario(source, None, scenario)
    if columns == "km":
        return TrackFile(_nodes(source, "rows", values), sc, "csv")
    arr = np.array(values).reshape(-1, 2)
    lon, lat = (arr[:, 0], arr[:, 1]) if columns == "lonlat" else (arr[:, 1], arr[:, 0])
    return TrackFile(_from_lonlat(lon, lat, sc, source, "rows"), sc, "csv")


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


# --- geographic exports -----------------------------------------------------------------------


def _carried(meta: object, source: str, field: str) -> tuple[Scenario | None, str | None]:
    if not isinstance(meta, dict):
        return None, None
    stage = meta.get("stage") if isinstance(meta.get("stage"), str) else None
    return embedded_scenario(meta.get("scenario"), source, f"{field}.scenario"), stage


def _read_geojson(data: dict, source: str, scenario: Scenario | None) -> TrackFile:
    carried, stage = _carried(data.get(META_KEY), source, META_KEY)
    sc = _need_scenario(source, carried, scenario)
    feats = data.get("features") if data.get("type") == "FeatureCollection" else [data]
    if not isinstance(feats, list):
        raise InputError(source, "features", "must be a list")
    lines = []
    for i, f in enumerate(feats):
        geom = f.get("geometry") if isinstance(f, dict) else None
        if isinstance(geom, dict) and geom.get("type") == "LineString":
            props = f.get("properties") if isinstance(f.get("properties"), dict) else {}
            lines.append((props.get("kind") == "track", i, geom.get("coordinates")))
    if not lines:
        raise InputError(source, "features", "has no LineString track")
    lines.sort(key=lambda t: not t[0])  # the feature marked kind = track first
    _, i, coords = lines[0]
    field = f"features[{i}].geometry.coordinates"
    arr = _json_floats(source, field, coords, "a list of [lon, lat] positions")
    if arr.ndim != 2 or arr.shape[1] < 2:
        raise InputError(source, field, "must be a list of [lon, lat] positions")
    return TrackFile(_from_lonlat(arr[:, 0], arr[:, 1], sc, source, field), sc, "geojson", stage,
                     carried)


def _read_kml(p: Path, source: str, scenario: Scenario | None) -> TrackFile:
    text = _read_text(p, source)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(source, "", f"is not valid XML ({exc})") from None
    ns = {"k": KML_NS}
    meta = None
    for data in root.iter(f"{{{KML_NS}}}Data"):
        if data.get("name") == META_KEY:
            value = data.find("k:value", ns)
            try:
                meta = json.loads(value.text if value is not None and value.text else "")
            except json.JSONDecodeError:
                raise InputError(source, f"ExtendedData {META_KEY}", "is not valid JSON") from None
    carried, stage = _carried(meta, source, f"ExtendedData {META_KEY}")
    sc = _need_scenario(source, carried, scenario)
    tracks = []
    for pm in root.iter(f"{{{KML_NS}}}Placemark"):
        coords = pm.find("k:LineString/k:coordinates", ns)
        if coords is not None:
            name = pm.find("k:name", ns)
            tracks.append((name is not None and name.text == "track", coords.text or ""))
    if not tracks:
        raise InputError(source, "LineString", "has no track (a Placemark with a LineString)")
    tracks.sort(key=lambda t: not t[0])
    try:
        arr = np.array([[float(v) for v in c.split(",")[:2]] for c in tracks[0][1].split()])
    except ValueError:
        raise InputError(source, "LineString/coordinates", "must be lon,lat[,alt] tuples") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InputError(source, "LineString/coordinates", "must be lon,lat[,alt] tuples")
    return TrackFile(_from_lonlat(arr[:, 0], arr[:, 1], sc, source, "LineString/coordinates"),
                     sc, "kml", stage, carried)


def _read_qgc(data: dict, source: str, scenario: Scenario | None) -> TrackFile:
    carried, stage = _carried(data.get(META_KEY), source, META_KEY)
    sc = _need_scenario(source, carried, scenario)
    mission = data.get("mission")
    if not isinstance(mission, dict):
        raise InputError(source, "mission", "is missing")
    home = mission.get("plannedHomePosition")
    if not (isinstance(home, list) and len(home) >= 2):
        raise InputError(source, "mission.plannedHomePosition", "is missing")
    lat, lon = [home[0]], [home[1]]
    items = mission.get("items")
    if not isinstance(items, list):
        raise InputError(source, "mission.items", "must be a list")
    for i, item in enumerate(items):
        if not isinstance(item, dict) or item.get("type") != "SimpleItem":
            raise InputError(source, f"mission.items[{i}]", "is not a SimpleItem (complex "
                             "items such as surveys cannot be audited as a track)")
        params = item.get("params")
        if item.get("command") in POSITION_COMMANDS:
            if not (isinstance(params, list) and len(params) >= 7):
                raise InputError(source, f"mission.items[{i}].params", "must have 7 values")
            lat.append(params[4])
            lon.append(params[5])
    la = _json_floats(source, "mission (latitudes)", lat, "a position")
    lo = _json_floats(source, "mission (longitudes)", lon, "a position")
    return TrackFile(_from_lonlat(lo, la, sc, source, "mission.items"), sc, "qgc", stage, carried)


def _read_wpl(p: Path, source: str, scenario: Scenario | None) -> TrackFile:
    sc = _need_scenario(source, None, scenario)
    lines = [ln for ln in _read_text(p, source).splitlines() if ln.strip()]
    if not lines or not lines[0].startswith("QGC WPL 110"):
        raise InputError(source, "line 1", "must be 'QGC WPL 110'")
    lat, lon = [], []
    for number, ln in enumerate(lines[1:], start=2):
        cols = ln.split("\t")
        if len(cols) != 12:
            raise InputError(source, f"line {number}", f"has {len(cols)} tab-separated fields, not 12")
        try:
            command = int(cols[3])
            la, lo = float(cols[8]), float(cols[9])
        except ValueError:
            raise InputError(source, f"line {number}", "has a field that is not a number") from None
        if command in POSITION_COMMANDS:
            lat.append(la)
            lon.append(lo)
    return TrackFile(_from_lonlat(np.array(lon), np.array(lat), sc, source, "waypoints"), sc, "wpl")
