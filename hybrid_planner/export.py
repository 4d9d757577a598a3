"""Exports for mission software: GeoJSON (RFC 7946), KML, QGroundControl .plan, WPL 110.

Local coordinates (x east, y north, km, from the scenario's [geo] origin) are points of the
origin's ENU tangent plane; each goes to WGS84 as the latitude/longitude of that ENU point
(pymap3d), i.e. its nadir, flown at the export altitude. Far from the origin the tangent plane
rises above the ellipsoid (78 km at 1000 km), so lengths there differ from ground distances by
a fraction of a percent; within a few tens of km the difference is negligible. Altitudes are
relative to home (S) unless said otherwise.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .scenario import Scenario

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
FORMATS = ("geojson", "kml", "qgc", "wpl")


@dataclass(frozen=True)
class Origin:
    lat: float
    lon: float
    alt: float
    """Altitude of the local origin (and of home, S), metres above the ellipsoid."""


def to_geodetic(xy_km: np.ndarray, origin: Origin) -> tuple[np.ndarray, np.ndarray]:
    import pymap3d

    xy = np.asarray(xy_km, float) * 1000.0
    lat, lon, _ = pymap3d.enu2geodetic(xy[:, 0], xy[:, 1], np.zeros(len(xy)), origin.lat,
                                       origin.lon, origin.alt)
    return np.asarray(lat), np.asarray(lon)


def to_local(lat: np.ndarray, lon: np.ndarray, origin: Origin) -> np.ndarray:
    """Inverse of to_geodetic (km): the point of the tangent plane (up = 0) above lat/lon."""
    import pymap3d

    lat, lon = np.asarray(lat, float), np.asarray(lon, float)
    h = np.full(len(lat), origin.alt)
    for _ in range(6):  # up is almost linear in h (du/dh = cos of the angle from the origin)
        e, n, u = pymap3d.geodetic2enu(lat, lon, h, origin.lat, origin.lon, origin.alt)
        h = h - np.asarray(u)
    return np.column_stack([e, n]) / 1000.0


def parse_origin(text: str) -> Origin:
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise InputError("--origin", "", f"must be LAT,LON,ALT, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180) or not math.isfinite(alt):
        raise InputError("--origin", "", f"latitude/longitude out of range in {text!r}")
    return Origin(lat, lon, alt)


def _circle(center, radius_km: float, k: int = 72) -> np.ndarray:
    """Counter-clockwise ring, closed (RFC 7946's right-hand rule for exterior rings)."""
    a = np.linspace(0, 2 * np.pi, k + 1)
    ring = np.array(center) + radius_km * np.column_stack([np.cos(a), np.sin(a)])
    ring[-1] = ring[0]
    return ring


def _r7(x: float) -> float:
    return round(float(x), 7)


def geojson(scenario: Scenario, nodes: np.ndarray, origin: Origin, stage: str,
            altitude: float) -> dict:
    lat, lon = to_geodetic(nodes, origin)
    margin = scenario.constraints.clearance_margin
    feats = [{"type": "Feature",
              "geometry": {"type": "LineString",
                           "coordinates": [[_r7(a), _r7(b)] for a, b in zip(lon, lat)]},
              "properties": {"name": f"{scenario.name} track", "kind": "track", "stage": stage,
                             "altitude_m": altitude, "local_km": np.asarray(nodes).tolist()}}]
    for i, (a, b) in enumerate(zip(lon, lat)):
        feats.append({"type": "Feature",
                      "geometry": {"type": "Point", "coordinates": [_r7(a), _r7(b)]},
                      "properties": {"name": "S" if i == 0 else "T" if i == len(lat) - 1 else f"WP{i}",
                                     "kind": "waypoint", "index": i, "stage": stage,
                                     "altitude_m": altitude}})
    for t in scenario.threats:
        ring = _circle(t.center, t.radius)
        rlat, rlon = to_geodetic(ring, origin)
        feats.append({"type": "Feature",
                      "geometry": {"type": "Polygon",
                                   "coordinates": [[[_r7(a), _r7(b)] for a, b in zip(rlon, rlat)]]},
                      "properties": {"name": t.name, "kind": t.kind, "radius_km": t.radius,
                                     "margin_km": margin, "strength": t.strength, "stage": stage}})
    return {"type": "FeatureCollection", "features": feats}


def kml(scenario: Scenario, nodes: np.ndarray, origin: Origin, stage: str, altitude: float) -> str:
    ns = "http://www.opengis.net/kml/2.2"
    ET.register_namespace("", ns)
    root = ET.Element(f"{{{ns}}}kml")
    doc = ET.SubElement(root, f"{{{ns}}}Document")
    ET.SubElement(doc, f"{{{ns}}}name").text = f"{scenario.name} ({stage})"
    lat, lon = to_geodetic(nodes, origin)

    def placemark(name: str) -> ET.Element:
        pm = ET.SubElement(doc, f"{{{ns}}}Placemark")
        ET.SubElement(pm, f"{{{ns}}}name").text = name
        return pm

    def coords(parent: ET.Element, la, lo, alt: float) -> None:
        ET.SubElement(parent, f"{{{ns}}}altitudeMode").text = "relativeToGround"
        ET.SubElement(parent, f"{{{ns}}}coordinates").text = " ".join(
            f"{_r7(b)},{_r7(a)},{alt:g}" for a, b in zip(la, lo))

    line = ET.SubElement(placemark("track"), f"{{{ns}}}LineString")
    coords(line, lat, lon, altitude)
    for i, (a, b) in enumerate(zip(lat, lon)):
        name = "S" if i == 0 else "T" if i == len(lat) - 1 else f"WP{i}"
        coords(ET.SubElement(placemark(name), f"{{{ns}}}Point"), [a], [b], altitude)
    for t in scenario.threats:
        pm = placemark(t.name)
        ET.SubElement(pm, f"{{{ns}}}description").text = (
            f"{t.kind}, radius {t.radius:g} km, margin {scenario.constraints.clearance_margin:g} km")
        poly = ET.SubElement(pm, f"{{{ns}}}Polygon")
        ring = ET.SubElement(ET.SubElement(poly, f"{{{ns}}}outerBoundaryIs"), f"{{{ns}}}LinearRing")
        rlat, rlon = to_geodetic(_circle(t.center, t.radius), origin)
        coords(ring, rlat, rlon, 0.0)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def qgc_plan(scenario: Scenario, nodes: np.ndarray, origin: Origin, altitude: float) -> dict:
    lat, lon = to_geodetic(nodes, origin)
    items = []
    for i, (a, b) in enumerate(zip(lat[1:], lon[1:]), start=1):
        items.append({"type": "SimpleItem", "autoContinue": True, "command": MAV_CMD_NAV_WAYPOINT,
                      "doJumpId": i, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
                      "params": [0, 0, 0, None, float(a), float(b), altitude],
                      "Altitude": altitude, "AltitudeMode": 1, "AMSLAltAboveTerrain": None})
    circles = []
    for t in scenario.threats:
        clat, clon = to_geodetic(np.array([t.center]), origin)
        circles.append({"circle": {"center": [float(clat[0]), float(clon[0])],
                                   "radius": (t.radius + scenario.constraints.clearance_margin) * 1000.0},
                        "inclusion": False, "version": 1})
    return {"fileType": "Plan", "version": 1, "groundStation": "hybrid_planner",
            "mission": {"version": 2, "firmwareType": 0, "vehicleType": 1, "cruiseSpeed": 15,
                        "hoverSpeed": 5, "globalPlanAltitudeMode": 1,
                        "plannedHomePosition": [float(lat[0]), float(lon[0]), origin.alt],
                        "items": items},
            "geoFence": {"version": 2, "circles": circles, "polygons": []},
            "rallyPoints": {"version": 2, "points": []}}


def wpl(nodes: np.ndarray, origin: Origin, altitude: float) -> str:
    """QGC WPL 110: home as row 0 (absolute frame), then waypoints relative to home."""
    lat, lon = to_geodetic(nodes, origin)
    rows = ["QGC WPL 110"]
    rows.append("\t".join(["0", "1", str(MAV_FRAME_GLOBAL), str(MAV_CMD_NAV_WAYPOINT), "0", "0",
                           "0", "0", f"{lat[0]:.8f}", f"{lon[0]:.8f}", f"{origin.alt:.3f}", "1"]))
    for i, (a, b) in enumerate(zip(lat[1:], lon[1:]), start=1):
        rows.append("\t".join([str(i), "0", str(MAV_FRAME_GLOBAL_RELATIVE_ALT),
                               str(MAV_CMD_NAV_WAYPOINT), "0", "0", "0", "0", f"{a:.8f}",
                               f"{b:.8f}", f"{altitude:.3f}", "1"]))
    return "\n".join(rows) + "\n"


def export_track(fmt: str, scenario: Scenario, nodes: np.ndarray, origin: Origin, stage: str,
                 altitude: float) -> str:
    if fmt == "geojson":
        return json.dumps(geojson(scenario, nodes, origin, stage, altitude), indent=1) + "\n"
    if fmt == "kml":
        return kml(scenario, nodes, origin, stage, altitude)
    if fmt == "qgc":
        return json.dumps(qgc_plan(scenario, nodes, origin, altitude), indent=2) + "\n"
    if fmt == "wpl":
        return wpl(nodes, origin, altitude)
    raise InputError("--format", "", f"unknown format {fmt!r}")


def run_export_cli(args) -> int:
    from .io import write_text
    from .scenario import load_scenario, scenario_from_result
    from .trackio import read_result, stage_nodes

    data = read_result(args.result)
    nodes = stage_nodes(data, args.result, args.stage)
    scenario = load_scenario(args.scenario) if args.scenario else scenario_from_result(data, args.result)
    if args.origin:
        origin = parse_origin(args.origin)
    elif scenario.geo is not None:
        origin = Origin(*scenario.geo.origin)
    else:
        raise InputError(scenario.source or args.result, "geo.origin",
                         "no origin: add a [geo] section to the scenario or pass --origin LAT,LON,ALT")
    if not math.isfinite(args.altitude):
        raise InputError("--altitude", "", "must be finite")
    if args.fillet:
        from .corners import flown_path

        if scenario.vehicle.min_turn_radius <= 0:
            raise InputError(scenario.source or args.result, "vehicle.min_turn_radius",
                             "--fillet needs a vehicle turn radius > 0")
        nodes = flown_path(nodes, scenario.vehicle.min_turn_radius)
    text = export_track(args.format, scenario, nodes, origin, args.stage, args.altitude)
    write_text(Path(args.out), text)
    print(f"wrote {args.out} ({args.format}, {len(nodes)} points, stage {args.stage})")
    return 0
