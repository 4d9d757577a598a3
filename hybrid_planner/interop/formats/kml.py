"""KML: airspace Polygons, the track LineString, waypoint Points, and exports.

KML has been written in several namespaces (OGC 2.2, Google's earth.google.com 2.0-2.2, and
none at all by hand-made files); elements are matched by their local name, whatever the
namespace. Names may span lines (whitespace runs become one space). A NetworkLink's content is
elsewhere and not fetched: a file with one is refused, since what it links to could hold the
airspace that matters.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import numpy as np

from ...earth.frame import to_geodetic
from ...earth.terrain import terrain_of
from ...errors import InputError
from ...geometry.masking import viewshed_rings
from ...space import nodes as layout
from .common import (META_KEY, GeoFile, Shape, Waypoint, agree_altitude, carried_los_radar,
                     check_latlon, count, name_text, rd, ring)
from .geojson import circle_ring, closed_ccw

NS = "http://www.opengis.net/kml/2.2"
#: Elements read as airspace or track; everything else shown is named as ignored.
_SHAPES = ("Polygon", "Point", "LineString")


def _local(tag: object) -> str:
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _children(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el if _local(c.tag) == name]


def _child(el: ET.Element, name: str) -> ET.Element | None:
    return next(iter(_children(el, name)), None)


def _descendants(el: ET.Element, name: str) -> list[ET.Element]:
    return [c for c in el.iter() if _local(c.tag) == name]


def parse(text: str, source: str) -> ET.Element:
    if "<!DOCTYPE" in text or "<!ENTITY" in text:  # entity expansion: refused, never expanded
        raise InputError(source, "", "has a DOCTYPE or ENTITY declaration, which is not read")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(source, "", f"is not valid XML ({exc})") from None
    except RecursionError:
        raise InputError(source, "", "is nested too deeply to be read") from None
    if _local(root.tag) != "kml":
        raise InputError(source, "", f"is not KML (its root element is <{_local(root.tag)}>)")
    return root


def coordinates(text: str | None, source: str, where: str, altitudes: list | None = None
                ) -> list[tuple[float, float]]:
    """KML coordinate tuples 'lon,lat[,alt]' separated by whitespace, as (lat, lon); each
    altitude (or None) is appended to `altitudes` when given."""
    if text is None or not text.strip():
        raise InputError(source, where, "has no coordinates")
    out = []
    for j, tup in enumerate(text.split()):
        parts = tup.split(",")
        try:
            if len(parts) not in (2, 3):
                raise ValueError
            lon, lat = float(parts[0]), float(parts[1])
            alt = float(parts[2]) if len(parts) == 3 else None
            if alt is not None and not math.isfinite(alt):
                raise ValueError
        except ValueError:
            raise InputError(source, f"{where}[{j}]", f"must be lon,lat[,alt], got {tup[:40]!r}") from None
        out.append(check_latlon(lat, lon, source, f"{where}[{j}] (lon,lat)"))
        if altitudes is not None:
            altitudes.append(alt)
    return out


def _refuse_links(root, source: str) -> None:
    for link in _descendants(root, "NetworkLink"):
        href = next((h.text for h in _descendants(link, "href") if h.text), "?")
        raise InputError(source, "NetworkLink", f"links to {href.strip()[:80]!r}, which is not "
                         "fetched: download it and pass that file (or merge it into this one)")


def _meta(root, source: str, meta):
    """Our exports' metadata (ExtendedData hybrid_planner), or `meta` where there is none."""
    for data in _descendants(root, "Data"):
        if data.get("name") == META_KEY:
            value = _child(data, "value")
            try:
                found = json.loads(value.text if value is not None and value.text else "",
                                   parse_constant=_no_constant)
            except (json.JSONDecodeError, ValueError, RecursionError):
                raise InputError(source, f"ExtendedData {META_KEY}", "is not valid JSON") from None
            meta = found if isinstance(found, dict) else None
    return meta


def _polygons(polys, where: str, name: str, inclusion: bool, source: str) -> list:
    """A placemark's Polygons as zones (one per Polygon, numbered where there are several)."""
    out = []
    for k, poly in enumerate(polys):
        at = f"{where} ({name}) Polygon[{k}]"
        if _descendants(poly, "innerBoundaryIs"):
            raise InputError(source, at, "has holes, which zones do not support: split it")
        outer = _child(poly, "outerBoundaryIs")
        lr = _child(outer, "LinearRing") if outer is not None else None
        coords = _child(lr, "coordinates") if lr is not None else None
        if coords is None:
            raise InputError(source, at, "has no outerBoundaryIs LinearRing coordinates")
        pts = coordinates(coords.text, source, f"{at} coordinates")
        out.append(Shape(name if len(polys) == 1 else f"{name} #{k + 1}", at,
                         polygon=ring(pts, source, f"{at} coordinates"),
                         inclusion=inclusion, kind="kml"))
    return out


#: File name endings this format claims.
SUFFIXES = (".kml",)


def claims(text: str, data: dict | None, suffix: str) -> bool:
    """Whether a file is KML: by its name."""
    return suffix in SUFFIXES


def read(text: str, source: str) -> GeoFile:
    root = parse(text, source)
    out = GeoFile(source, "kml")
    _refuse_links(root, source)
    out.meta = _meta(root, source, out.meta)
    tracks, points, ignored = [], [], {}
    track_modes: dict[str, str] = {}
    for i, pm in enumerate(_descendants(root, "Placemark")):
        where = f"Placemark[{i}]"
        name = name_text(_text(_child(pm, "name")), f"Zone {i + 1}")
        data = {d.get("name"): (_text(_child(d, "value")) or "").strip()
                for d in _descendants(pm, "Data")}
        if data.get("role") == "viewshed" and carried_los_radar(out.meta, data.get("radar")):
            # derived from the radars: not airspace
            ignored["viewshed Placemark"] = ignored.get("viewshed Placemark", 0) + 1
            continue
        inclusion = data.get("inclusion", "false").lower()
        if inclusion not in ("true", "false", "1", "0"):
            raise InputError(source, f"{where} ExtendedData inclusion",
                             f"must be true or false, got {inclusion!r}")
        polys = _descendants(pm, "Polygon")
        out.shapes += _polygons(polys, where, name, inclusion in ("true", "1"), source)
        for line in _descendants(pm, "LineString"):
            coords = _child(line, "coordinates")
            tracks.append((name == "track", where, coords.text if coords is not None else None))
            mode = _child(line, "altitudeMode")
            track_modes[where] = (_text(mode) or "").strip() if mode is not None else ""
        if not polys:
            for point in _descendants(pm, "Point"):
                alts: list = []
                pos = coordinates(_text(_child(point, "coordinates")), source, f"{where} Point",
                                  alts)
                mode = _child(point, "altitudeMode")
                absolute = mode is not None and (_text(mode) or "").strip() == "absolute"
                if len(pos) != 1:
                    raise InputError(source, f"{where} Point", "must have one position")
                role = data.get("role") or {"S": "start", "T": "goal"}.get(name)
                if role in ("start", "goal"):
                    setattr(out, role, pos[0])
                if role in ("start", "goal") or name.startswith("WP"):
                    points.append((where, name, pos[0], alts[0] if absolute else None))
                else:
                    ignored["Point without a role"] = ignored.get("Point without a role", 0) + 1
        for el in pm.iter():
            tag = _local(el.tag)
            if tag in ("Model", "Track", "MultiTrack"):
                ignored[tag] = ignored.get(tag, 0) + 1
    for el in root.iter():
        if _local(el.tag) in ("GroundOverlay", "ScreenOverlay", "PhotoOverlay"):
            ignored[_local(el.tag)] = ignored.get(_local(el.tag), 0) + 1
    if out.shapes:
        out.took.append(count(len(out.shapes), "Polygon zone"))
    for tag, n in ignored.items():
        out.ignored.append(count(n, tag))
    if tracks:
        tracks.sort(key=lambda t: not t[0])
        _, where, text = tracks[0]
        alts: list = []
        pos = coordinates(text, source, f"{where} LineString coordinates", alts)
        if len(pos) < 2:
            raise InputError(source, f"{where} LineString", "needs at least two positions")
        # altitudeMode absolute: m above sea level; relativeToGround: above the terrain at each
        # vertex, straight lines between (as Google Earth draws them); gx:altitudeMode
        # relativeToSeaFloor: above the sea floor, which over land Google Earth takes as the
        # ground; clampToGround (KML's default) and clampToSeaFloor give no altitude at all.
        mode = track_modes.get(where) or "clampToGround"
        absolute = mode == "absolute"
        relative = mode in ("relativeToGround", "relativeToSeaFloor")
        label = "LineString vertex {}" + ("" if absolute or relative else
                                          f" (altitudeMode {mode}: no altitude)")
        out.path = [Waypoint(a, b, label.format(j), alt=alts[j] if absolute else None,
                             agl=alts[j] if relative and alts[j] is not None else None,
                             over_land=mode == "relativeToSeaFloor")
                    for j, (a, b) in enumerate(pos)]
        out.took.append(f"the track LineString ({count(len(pos), 'position')})")
        if len(tracks) > 1:
            out.ignored.append(f"{count(len(tracks) - 1, 'other LineString')} (one track is judged)")
        _agree(out, points)
    return out


def _no_constant(name: str):
    raise ValueError(name)


def _text(el: ET.Element | None) -> str | None:
    return el.text if el is not None else None


def _agree(out: GeoFile, points: list) -> None:
    """Waypoint Placemarks (S, WPk, T) against the track's vertices."""
    from pyproj import Geod

    if not points:
        return
    geod = Geod(ellps="WGS84")
    n = len(out.path)
    seen = set()
    for where, name, (lat, lon), alt in points:
        index = 0 if name == "S" else n - 1 if name == "T" else None
        if index is None:
            try:
                index = int(name[2:])
            except ValueError:
                continue
        if not 0 <= index < n:
            out.disagreements.append((f"{where} ({name}) is no vertex of the track", math.inf))
            continue
        seen.add(index)
        d = geod.inv(lon, lat, out.path[index].lon, out.path[index].lat)[2]
        if d > 0:
            out.disagreements.append((f"{where} ({name}) lies {d:.3f} m from the track's vertex "
                                      f"{index}", d))
        agree_altitude(out, f"{where} ({name})", alt, out.path[index].alt, index)
    if len(points) >= n:
        missing = [k for k in range(n) if k not in seen]
        if missing:
            out.disagreements.append((f"track vertices {missing[:5]} have no waypoint Placemark",
                                      math.inf))
    out.took.append(f"{count(len(points), 'waypoint Placemark')}, checked against the track")


# --- writing -------------------------------------------------------------------------------------


#: Line and fill colours (KML's aabbggrr) and widths of what an export draws, so that Google
#: Earth and QGIS show the track, threats, no-fly zones and fences apart.
STYLES = {"track": ("ff00ffff", 3, "4000ffff"), "threat": ("ff0000ff", 2, "400000ff"),
          "nofly": ("ff0080ff", 2, "400080ff"), "fence": ("ff00c000", 2, None),
          "waypoint": ("ff00ffff", 1, None), "viewshed": ("ff6000c0", 1, "336000c0")}


def _styles(doc: ET.Element, ns: str) -> None:
    for name, (line, width, fill) in STYLES.items():
        style = ET.SubElement(doc, f"{{{ns}}}Style", id=name)
        if name == "waypoint":
            icon = ET.SubElement(style, f"{{{ns}}}IconStyle")
            ET.SubElement(icon, f"{{{ns}}}color").text = line
            ET.SubElement(icon, f"{{{ns}}}scale").text = "0.8"
            continue
        ls = ET.SubElement(style, f"{{{ns}}}LineStyle")
        ET.SubElement(ls, f"{{{ns}}}color").text = line
        ET.SubElement(ls, f"{{{ns}}}width").text = str(width)
        ps = ET.SubElement(style, f"{{{ns}}}PolyStyle")
        if fill is None:
            ET.SubElement(ps, f"{{{ns}}}fill").text = "0"
        else:
            ET.SubElement(ps, f"{{{ns}}}color").text = fill


def volume_height_m(scenario, altitude: float) -> float:
    """How high (m above the ground) threats and zones are drawn: the band's top over
    terrain, else twice the flight altitude (a wall the track flies inside)."""
    return float(scenario.altitude.max_agl) if scenario.altitude is not None else 2.0 * altitude


def _airspace(scenario, ns: str, placemark, polygon, top: float, flat) -> None:
    """The threats and zones as placemarks, each a volume `top` m high, in its style; the
    line-of-sight radars' viewsheds `flat` on the ground."""
    margin = scenario.constraints.clearance_margin
    drawn = f"; drawn to {top:g} m above the ground"
    for t in scenario.threats:
        pm = placemark(t.name, "threat", f"{t.kind}, radius {t.radius:g} km, margin {margin:g} km"
                       + drawn)
        polygon(pm, circle_ring(t.center, t.radius))

    for radar, agl, outline in viewshed_rings(scenario):
        pm = placemark(f"{radar} viewshed at {agl:g} m AGL", "viewshed",
                       f"the ground over which {radar} sees a vehicle {agl:g} m above it "
                       f"(line of sight over the DEM)")
        ext = ET.SubElement(pm, f"{{{ns}}}ExtendedData")
        for key, value in (("role", "viewshed"), ("radar", radar)):
            data = ET.SubElement(ext, f"{{{ns}}}Data", name=key)
            ET.SubElement(data, f"{{{ns}}}value").text = value
        flat(pm, outline)
    for z in scenario.zones:
        pm = placemark(z.name, "fence" if z.inclusion else "nofly",
                       f"{'geofence (inclusion)' if z.inclusion else 'no-fly zone'}, "
                       f"margin {margin:g} km" + drawn)
        ext = ET.SubElement(pm, f"{{{ns}}}ExtendedData")
        data = ET.SubElement(ext, f"{{{ns}}}Data", name="inclusion")
        ET.SubElement(data, f"{{{ns}}}value").text = "true" if z.inclusion else "false"
        polygon(pm, circle_ring(z.center, z.radius) if z.is_circle else closed_ccw(z.polygon))


def write(nodes: np.ndarray, context) -> str:
    """The KML text of the track and its airspace (`document_of`)."""
    c = context
    altitude = 100.0 if c.altitude is None else c.altitude
    return document_of(c.scenario, nodes, c.origin, c.meta, altitude)


def document_of(scenario, nodes: np.ndarray, origin, meta: dict, altitude: float) -> str:
    ns = NS
    ET.register_namespace("", ns)
    root = ET.Element(f"{{{ns}}}kml")
    doc = ET.SubElement(root, f"{{{ns}}}Document")
    ok = meta["audit"]["passed"]
    ET.SubElement(doc, f"{{{ns}}}name").text = (
        f"{scenario.name} ({meta['stage']}, audit {'passed' if ok else 'FAILED'})")
    _styles(doc, ns)
    extended = ET.SubElement(doc, f"{{{ns}}}ExtendedData")
    for key, value in (("audit_passed", "true" if ok else "false"),
                       ("audit_first_failure", meta["audit"]["first_failure"] or ""),
                       (META_KEY, json.dumps(meta, allow_nan=False))):
        data = ET.SubElement(extended, f"{{{ns}}}Data", name=key)
        ET.SubElement(data, f"{{{ns}}}value").text = value
    nodes = np.asarray(nodes, float)
    heights = layout.heights(nodes)
    lat, lon = to_geodetic(layout.ground(nodes), origin)

    def placemark(name: str, style: str, description: str = "") -> ET.Element:
        pm = ET.SubElement(doc, f"{{{ns}}}Placemark")
        ET.SubElement(pm, f"{{{ns}}}name").text = name
        if description:
            ET.SubElement(pm, f"{{{ns}}}description").text = description
        ET.SubElement(pm, f"{{{ns}}}styleUrl").text = f"#{style}"
        return pm

    def coords(parent: ET.Element, la, lo, alt, extrude: bool = False) -> None:
        if extrude:  # drawn down to the ground: a curtain under the track, a threat's volume
            ET.SubElement(parent, f"{{{ns}}}extrude").text = "1"
        if np.ndim(alt):  # 3-D: absolute altitudes, m AMSL, per position
            ET.SubElement(parent, f"{{{ns}}}altitudeMode").text = "absolute"
            ET.SubElement(parent, f"{{{ns}}}coordinates").text = " ".join(
                f"{rd(b)},{rd(a)},{float(z):.3f}" for a, b, z in zip(la, lo, alt))
            return
        ET.SubElement(parent, f"{{{ns}}}altitudeMode").text = "relativeToGround"
        ET.SubElement(parent, f"{{{ns}}}coordinates").text = " ".join(
            f"{rd(b)},{rd(a)},{alt:g}" for a, b in zip(la, lo))

    top = volume_height_m(scenario, altitude)

    def polygon(pm: ET.Element, shape_km: np.ndarray) -> None:
        # A volume from the ground to `top` above it (relativeToGround follows the terrain).
        poly = ET.SubElement(pm, f"{{{ns}}}Polygon")
        ET.SubElement(poly, f"{{{ns}}}extrude").text = "1"
        ET.SubElement(poly, f"{{{ns}}}altitudeMode").text = "relativeToGround"
        lr = ET.SubElement(ET.SubElement(poly, f"{{{ns}}}outerBoundaryIs"), f"{{{ns}}}LinearRing")
        rlat, rlon = to_geodetic(shape_km, origin)
        ET.SubElement(lr, f"{{{ns}}}coordinates").text = " ".join(
            f"{rd(b)},{rd(a)},{top:g}" for a, b in zip(rlat, rlon))

    def flat(pm: ET.Element, shape_km: np.ndarray) -> None:  # on the ground (clampToGround)
        poly = ET.SubElement(pm, f"{{{ns}}}Polygon")
        ET.SubElement(poly, f"{{{ns}}}altitudeMode").text = "clampToGround"
        lr = ET.SubElement(ET.SubElement(poly, f"{{{ns}}}outerBoundaryIs"), f"{{{ns}}}LinearRing")
        rlat, rlon = to_geodetic(shape_km, origin)
        ET.SubElement(lr, f"{{{ns}}}coordinates").text = " ".join(
            f"{rd(b)},{rd(a)}" for a, b in zip(rlat, rlon))

    line = ET.SubElement(placemark("track", "track"), f"{{{ns}}}LineString")
    coords(line, lat, lon, altitude if heights is None else heights, extrude=True)
    ground = None
    if heights is not None:
        ground = terrain_of(scenario).height(layout.ground(nodes))
    for i, (a, b) in enumerate(zip(lat, lon)):
        name = "S" if i == 0 else "T" if i == len(lat) - 1 else f"WP{i}"
        text = (f"{heights[i]:.1f} m AMSL, {heights[i] - ground[i]:.1f} m above the terrain"
                if heights is not None else f"{altitude:g} m above home")
        coords(ET.SubElement(placemark(name, "waypoint", text), f"{{{ns}}}Point"), [a], [b],
               altitude if heights is None else heights[i:i + 1])
    _airspace(scenario, ns, placemark, polygon, top, flat)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
