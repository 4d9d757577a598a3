"""GeoJSON (RFC 7946, [lon, lat]): airspace features, a track, and exports.

Polygon / MultiPolygon features are zones (a threat with a `strength`, a fence with
`inclusion`); a Point with a `radius` (m) is a circular zone, one with `role` = start / goal is
S or T. A LineString is the track; our exports also show every waypoint as a Point (`kind` =
waypoint, `index`), and when a file shows both, they must agree: a Point moved in QGIS is a
disagreement the audit fails on, naming the waypoint.
"""

from __future__ import annotations

import math

import numpy as np

from ...earth.frame import ground_radius_m, to_geodetic
from ...errors import InputError
from ...geometry.masking import viewshed_rings
from ...io import dumps_strict, parse_json_object
from ...space import nodes as layout
from .common import (META_KEY, GeoFile, Shape, Waypoint, agree_altitude, carried_los_radar, count,
                     flag, lonlat, name_text, number, radius_m, rd, ring, strength)

#: File name endings this format claims.
SUFFIXES = (".geojson",)


def is_geojson(data: dict) -> bool:
    return data.get("type") in ("FeatureCollection", "Feature")


def claims(text: str, data: dict | None, suffix: str) -> bool:
    """Whether a file is GeoJSON: a FeatureCollection or Feature, else by its name."""
    return data is not None and (is_geojson(data) or suffix in SUFFIXES)


def read(text: str, source: str) -> GeoFile:
    """The airspace and track of a GeoJSON file (RFC 7946)."""
    return read_data(parse_json_object(text, source), source)


def read_data(data: dict, source: str) -> GeoFile:
    out = GeoFile(source, "geojson")
    out.meta = data.get(META_KEY) if isinstance(data.get(META_KEY), dict) else None
    if data.get("type") == "FeatureCollection":
        feats = data.get("features")
        if not isinstance(feats, list):
            raise InputError(source, "features", "must be a list")
    elif data.get("type") == "Feature":
        feats = [data]
    else:
        raise InputError(source, "type", f"must be FeatureCollection or Feature, got {data.get('type')!r}")
    lines, points, ignored = [], [], {}
    for i, f in enumerate(feats):
        where = f"features[{i}]"
        if not isinstance(f, dict) or not isinstance(f.get("geometry"), dict):
            raise InputError(source, where, "must be a Feature with a geometry")
        props = f.get("properties") or {}
        if not isinstance(props, dict):
            raise InputError(source, f"{where}.properties", "must be an object")
        geom = f["geometry"]
        kind = geom.get("type")
        name = name_text(props.get("name"), f"Zone {i + 1}", source, f"{where}.properties.name")
        if kind == "LineString":
            lines.append((props.get("kind") == "track", i, geom.get("coordinates")))
            if props.get("kind") != "track":
                out.not_airspace.append((f"{where}.geometry.type", kind))
        elif kind == "Point":
            _point(out, points, geom, props, name, source, where)
        elif kind in ("Polygon", "MultiPolygon") and props.get("kind") == "viewshed" \
                and carried_los_radar(out.meta, props.get("radar")):
            ignored["viewshed"] = ignored.get("viewshed", 0) + 1  # derived from the radars
        elif kind in ("Polygon", "MultiPolygon"):
            _polygons(out, geom, props, name, source, where)
        else:
            ignored[kind] = ignored.get(kind, 0) + 1
            out.not_airspace.append((f"{where}.geometry.type", str(kind)))
    for kind, n in ignored.items():
        out.ignored.append(f"{count(n, 'viewshed Polygon')} (derived from the radars, not "
                           f"airspace)" if kind == "viewshed" else
                           f"{count(n, repr(kind) + ' feature')} (not airspace or a track)")
    zones = sum(1 for s in out.shapes if not s.is_threat)
    threats = len(out.shapes) - zones
    if out.shapes:
        out.took.append(f"{count(zones, 'zone')} and {count(threats, 'threat')}")
    if lines:
        _track(out, lines, points, source)
    elif points:
        out.ignored.append(f"{count(len(points), 'waypoint Point')} (no LineString track)")
    return out


def _polygons(out: GeoFile, geom: dict, props: dict, name: str, source: str, where: str) -> None:
    kind = geom["type"]
    polys = [geom.get("coordinates")] if kind == "Polygon" else geom.get("coordinates")
    if not isinstance(polys, list):
        raise InputError(source, f"{where}.geometry.coordinates", "must be a list")
    for k, rings in enumerate(polys):
        at = f"{where}.geometry.coordinates" + (f"[{k}]" if kind == "MultiPolygon" else "")
        if not isinstance(rings, list) or not rings:
            raise InputError(source, at, "must be a list of rings")
        if len(rings) > 1:
            raise InputError(source, at, "has holes, which zones do not support: split it")
        if not isinstance(rings[0], list):
            raise InputError(source, f"{at}[0]", "must be a list of [lon, lat] positions")
        pts = [lonlat(v, source, f"{at}[0][{j}]") for j, v in enumerate(rings[0])]
        zname = name if len(polys) == 1 else f"{name} #{k + 1}"
        _add(out, Shape(zname, at, polygon=ring(pts, source, f"{at}[0]")), props, source, where)


def _point(out: GeoFile, points: list, geom: dict, props: dict, name: str, source: str,
           where: str) -> None:
    coords = geom.get("coordinates")
    pos = lonlat(coords, source, f"{where}.geometry.coordinates")
    role = props.get("role")
    if role is None and props.get("kind") == "waypoint":  # our exports: S, T and the waypoints
        points.append((where, props, pos, _altitude_of(coords)))
        role = {"S": "start", "T": "goal"}.get(props.get("name"))
        if role is None:
            return
    if role in ("start", "goal"):
        setattr(out, role, pos)
        return
    if role is not None:
        raise InputError(source, f"{where}.properties.role", f"must be start or goal, got {role!r}")
    if "radius" not in props:
        raise InputError(source, f"{where}.properties", "a Point needs a radius (metres) to be a "
                         "zone, or role = start / goal")
    _add(out, Shape(name, where, center=pos,
                    radius_m=radius_m(props["radius"], source, f"{where}.properties.radius")),
         props, source, where)


def _add(out: GeoFile, shape: Shape, props: dict, source: str, where: str) -> None:
    shape.inclusion = flag(props.get("inclusion"), source, f"{where}.properties.inclusion")
    shape.kind = props.get("kind") if isinstance(props.get("kind"), str) else "geojson"
    if "strength" in props:
        shape.strength = strength(props["strength"], source, f"{where}.properties.strength")
    out.shapes.append(shape)


def _track(out: GeoFile, lines: list, points: list, source: str) -> None:
    lines.sort(key=lambda t: not t[0])  # the feature marked kind = track first
    _, i, coords = lines[0]
    field = f"features[{i}].geometry.coordinates"
    if not isinstance(coords, list) or len(coords) < 2:
        raise InputError(source, field, "must be a list of at least two [lon, lat] positions")
    out.path = []
    for j, c in enumerate(coords):
        lat, lon = lonlat(c, source, f"{field}[{j}]")
        out.path.append(Waypoint(lat, lon, f"LineString vertex {j}", alt=_altitude_of(c)))
    out.took.append(f"the track LineString ({count(len(coords), 'position')})")
    if len(lines) > 1:
        out.ignored.append(f"{count(len(lines) - 1, 'other LineString')} (one track is judged)")
    if points:
        _agree(out, points, source)


def _altitude_of(position: list) -> float | None:
    """A position's third coordinate (m), where it has a finite one."""
    return float(position[2]) if len(position) > 2 and number(position[2]) \
        and math.isfinite(position[2]) else None


def _agree(out: GeoFile, points: list, source: str) -> None:
    """Waypoint Points against the LineString: the same positions (and altitudes, where
    either has one), one per vertex."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    seen = set()
    for where, props, (lat, lon), alt in points:
        index = props.get("index")
        label = f"{where} ({name_text(props.get('name'), 'waypoint', source, where)})"
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(out.path):
            out.disagreements.append((f"{label}: index {index!r} is no vertex of the track",
                                      math.inf))
            continue
        seen.add(index)
        wp = out.path[index]
        d = geod.inv(lon, lat, wp.lon, wp.lat)[2]
        if d > 0:
            out.disagreements.append((f"{label} lies {d:.3f} m from the track's vertex {index}", d))
        agree_altitude(out, label, alt, wp.alt, index)
    missing = [k for k in range(len(out.path)) if k not in seen]
    if missing:
        out.disagreements.append((f"track vertices {missing[:5]} have no waypoint Point", math.inf))
    out.took.append(f"{count(len(points), 'waypoint Point')}, checked against the track")


# --- writing -------------------------------------------------------------------------------------


def circle_ring(center, radius_km: float, k: int = 72) -> np.ndarray:
    """Counter-clockwise ring, closed (RFC 7946's right-hand rule for exterior rings)."""
    a = np.linspace(0, 2 * np.pi, k + 1)
    out = np.array(center) + radius_km * np.column_stack([np.cos(a), np.sin(a)])
    out[-1] = out[0]
    return out


def closed_ccw(polygon) -> np.ndarray:
    """A closed counter-clockwise ring (RFC 7946's right-hand rule for exterior rings)."""
    out = np.asarray(polygon, float)
    x, y = out[:, 0], out[:, 1]
    if (x * np.roll(y, -1) - np.roll(x, -1) * y).sum() < 0:
        out = out[::-1]
    return np.vstack([out, out[:1]])


#: simplestyle-spec 1.1.0 properties (geojson.io, GitHub, Mapbox and QGIS plug-ins draw them),
#: the colours of the KML export's styles.
STYLE = {"track": {"stroke": "#ffff00", "stroke-width": 3, "stroke-opacity": 1.0},
         "waypoint": {"marker-color": "#ffff00", "marker-size": "small"},
         "threat": {"stroke": "#ff0000", "stroke-width": 2, "fill": "#ff0000", "fill-opacity": 0.25},
         "nofly": {"stroke": "#ff8000", "stroke-width": 2, "fill": "#ff8000", "fill-opacity": 0.25},
         "fence": {"stroke": "#00c000", "stroke-width": 2, "fill-opacity": 0.0},
         "viewshed": {"stroke": "#c00060", "stroke-width": 1, "fill": "#c00060",
                      "fill-opacity": 0.2}}


def write(nodes: np.ndarray, context) -> str:
    """The GeoJSON text of the track and its airspace (`collection_of`)."""
    c = context
    altitude = 100.0 if c.altitude is None else c.altitude
    return dumps_strict(collection_of(c.scenario, nodes, c.origin, c.meta, altitude)) + "\n"


def collection_of(scenario, nodes: np.ndarray, origin, meta: dict, altitude: float) -> dict:
    nodes = np.asarray(nodes, float)
    heights = layout.heights(nodes)
    lat, lon = to_geodetic(layout.ground(nodes), origin)
    margin = scenario.constraints.clearance_margin
    stage, ok = meta["stage"], meta["audit"]["passed"]

    def position(i: int) -> list:  # 3-D: [lon, lat, m AMSL] (RFC 7946's optional altitude)
        p = [rd(lon[i]), rd(lat[i])]
        return p if heights is None else p + [round(float(heights[i]), 3)]

    def positions(ring_km) -> list:
        rlat, rlon = to_geodetic(ring_km, origin)
        return [[rd(a), rd(b)] for a, b in zip(rlon, rlat)]

    feats = [{"type": "Feature",
              "geometry": {"type": "LineString",
                           "coordinates": [position(i) for i in range(len(lat))]},
              "properties": {"name": f"{scenario.name} track", "kind": "track", "stage": stage,
                             "altitude_m": altitude if heights is None else "AMSL, per position",
                             "audit_passed": ok,
                             "audit_first_failure": meta["audit"]["first_failure"],
                             **STYLE["track"]}}]
    for i, (a, b) in enumerate(zip(lon, lat)):
        feats.append({"type": "Feature",
                      "geometry": {"type": "Point", "coordinates": position(i)},
                      "properties": {"name": "S" if i == 0 else "T" if i == len(lat) - 1 else f"WP{i}",
                                     "kind": "waypoint", "index": i, "stage": stage,
                                     "altitude_m": altitude if heights is None
                                     else round(float(heights[i]), 3), **STYLE["waypoint"]}})
    for t in scenario.threats:
        feats.append({"type": "Feature",
                      "geometry": {"type": "Polygon",
                                   "coordinates": [positions(circle_ring(t.center, t.radius))]},
                      "properties": {"name": t.name, "kind": t.kind, "radius_km": t.radius,
                                     "margin_km": margin, "strength": t.strength, "stage": stage,
                                     **STYLE["threat"]}})
    for z in scenario.zones:
        shape = circle_ring(z.center, z.radius) if z.is_circle else closed_ccw(z.polygon)
        props = {"name": z.name, "kind": z.kind, "inclusion": z.inclusion, "zone": True,
                 "margin_km": margin, "stage": stage, **STYLE["fence" if z.inclusion else "nofly"]}
        if z.is_circle:  # a circle travels as its centre and ground radius too
            clat, clon = to_geodetic(np.array([z.center]), origin)
            props.update(center_lat=rd(clat[0]), center_lon=rd(clon[0]),
                         radius_m=ground_radius_m(np.array(z.center), z.radius))
        feats.append({"type": "Feature", "geometry": {"type": "Polygon",
                                                      "coordinates": [positions(shape)]},
                      "properties": props})

    for radar, agl, outline in viewshed_rings(scenario):  # derived: read back as nothing
        feats.append({"type": "Feature", "geometry": {"type": "Polygon",
                                                      "coordinates": [positions(outline)]},
                      "properties": {"name": f"{radar} viewshed at {agl:g} m AGL",
                                     "kind": "viewshed", "radar": radar, "agl_m": agl,
                                     "stage": stage, **STYLE["viewshed"]}})
    # RFC 7946 §6.1 allows foreign members: readers ignore it, `audit` takes the scenario.
    return {"type": "FeatureCollection", "features": feats, META_KEY: meta}
