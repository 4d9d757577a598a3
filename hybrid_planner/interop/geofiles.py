"""Airspace from mission software into a scenario: QGroundControl .plan, GeoJSON, KML (SPEC §4).

Zones come in lat/lon (circles with a ground radius in metres) and go to the local frame of an
origin at the centre of their bounding box, where the azimuthal-equidistant frame is nearly
exact; a circle is grown by the frame's scale there so that the ground circle stays inside the
zone the planner avoids (`frame.ground_radius_km`). Defaults for what the files do not say:

- clearance margin 0.1 km, 20 segments, turn limit 60 deg, no minimum segment length;
- maximum track length 5 x |ST| (room to leave a pocket), bounds the box of every position
  grown by 10% (at least 1 km and twice the margin);
- S: the .plan's planned home, or a Point marked role = start (name "S" in our own exports);
  T: the last mission item with a position, or a Point marked role = goal ("T"). The
  --start / --goal flags override both.

Every field that cannot be read is one InputError naming the file and the field.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..earth.frame import Origin, ground_radius_km, to_local
from ..errors import InputError
from ..io import parse_toml, read_text_file
from ..model.scenario import MAX_POPUPS, parse_scenario
from .formats import geojson, read_geofile
from .formats.common import META_KEY, latlon, project, radius_m
from .shown import with_shown
from .trackio import embedded_scenario

SUFFIXES = (".plan", ".geojson", ".kml")
DEFAULT_MARGIN_KM = 0.1
DEFAULT_SEGMENTS = 20
LENGTH_FACTOR = 5.0


def is_airspace_file(path: str | Path) -> bool:
    return Path(path).suffix.lower() in SUFFIXES


def parse_latlon(text: str, option: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        lat, lon = (float(p) for p in parts)
    except ValueError:
        raise InputError(option, "", f"must be LAT,LON in degrees, got {text!r}") from None
    if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
        raise InputError(option, "", f"latitude/longitude out of range in {text!r}")
    return lat, lon


def read_airspace(path: str | Path, start: tuple[float, float] | None = None,
                  goal: tuple[float, float] | None = None, margin: float | None = None,
                  segments: int | None = None, name: str | None = None, report=None,
                  via: bool = True):
    """A Scenario from a .plan, GeoJSON or KML file (see the module's defaults).

    A file that one of our exports wrote carries its scenario: that is the one returned (its
    margin, constraints and frame), with any shape the file shows beyond it added as a zone,
    so that nothing shown is lost. `report`, if given, is called with one line of what was
    taken and ignored."""
    p = Path(path)
    air = read_geofile(p)
    carried = _carried_scenario(air)
    if carried is not None and start is None and goal is None and margin is None \
            and segments is None:
        scenario, differences = with_shown(carried, air)
        air.took.append(f"the scenario it carries ({scenario.name!r})")
        if differences:
            air.took.append("beyond it, shown: " + "; ".join(differences))
        if report:
            report(air.summary())
        return scenario
    if carried is not None:
        air.ignored.append("the scenario it carries (options given: planned from what it shows)")
    for where, kind in air.not_airspace:
        raise InputError(air.source, where, f"{kind!r} is not airspace: use Polygon, "
                         "MultiPolygon, or a Point with a radius (m) or a role")
    if start is not None:
        air.start = start
    if goal is not None:
        air.goal = goal
    source = air.source
    if air.start is None:
        raise InputError(source, "start", "is not in the file (no home position or start "
                         "point): pass --start LAT,LON")
    if air.goal is None:
        raise InputError(source, "goal", "is not in the file (no mission item with a position "
                         "or goal point): pass --goal LAT,LON")
    if air.path is not None and len(air.path) > 2 and air.kind != "qgc":
        air.ignored.append(f"the track's {len(air.path) - 2} intermediate positions (a track, "
                           "not airspace)")
    scenario = _scenario(air, margin, segments, name or p.stem,
                         _via_points(air) if via and start is None and goal is None else [])
    if report:
        report(air.summary())
    return scenario


def _via_points(air) -> list[tuple[float, float]]:
    """A mission's intermediate positions (lat, lon), in order: the waypoints between home
    and the goal, which its track must pass through (SPEC §7)."""
    if air.kind != "qgc" or not air.path:
        return []
    inner = [(w.lat, w.lon) for w in air.path[1:] if "RETURN_TO_LAUNCH" not in w.label]
    while inner and inner[-1] == air.goal:
        inner.pop()
    out = []
    for p in inner:
        if p != (out[-1] if out else air.start):  # a takeoff at home, a repeated item: no leg
            out.append(p)
    if out:
        air.took.append(f"{len(out)} intermediate waypoints as via points (--no-via: only the "
                        "last one, as T)")
    return out


def _carried_scenario(air):
    meta = air.meta
    if not isinstance(meta, dict) or meta.get("scenario") is None:
        return None
    return embedded_scenario(meta["scenario"], air.source, f"{META_KEY}.scenario")


# --- into the local frame ------------------------------------------------------------------------


def _scenario(air, margin: float | None, segments: int | None, name: str, via=()):
    margin = DEFAULT_MARGIN_KM if margin is None else margin
    if not (math.isfinite(margin) and margin >= 0):
        raise InputError("--margin", "", f"must be a finite number of km >= 0, got {margin}")
    points = [air.start, air.goal, *via]
    for z in air.shapes:  # each shape counts once, however many vertices it has
        points.append(_centre(z.polygon) if z.polygon else z.center)
    origin = Origin(*_centre(points), air.home_alt)
    zones, threats = project(air.shapes, origin)
    for z in zones + threats:  # the file's field is for messages, not the scenario
        z.pop("where")
    start, goal = ([round(float(v), 9) for v in to_local([p[0]], [p[1]], origin)[0]]
                   for p in (air.start, air.goal))
    via_xy = [[round(float(v), 9) for v in to_local([p[0]], [p[1]], origin)[0]] for p in via]
    xy = np.array([start, goal, *via_xy] + [v for z in zones for v in z.get("polygon", [])]
                  + [z["center"] for z in zones + threats if "center" in z])
    reach = np.array([0.0] * (2 + len(via_xy)) + [0.0] * sum(len(z.get("polygon", [])) for z in zones)
                     + [z["radius"] for z in zones + threats if "center" in z])
    lo = (xy - reach[:, None]).min(axis=0)
    hi = (xy + reach[:, None]).max(axis=0)
    pad = max(0.1 * float((hi - lo).max()), 2 * margin, 1.0)
    chain = [start, *via_xy, goal]
    direct = sum(math.dist(a, b) for a, b in zip(chain, chain[1:]))
    data = {"name": name, "description": f"imported from {Path(air.source).name}",
            "start": start, "goal": goal, **({"via": via_xy} if via_xy else {}),
            "bounds": [[float(lo[0] - pad), float(lo[1] - pad)], [float(hi[0] + pad), float(hi[1] + pad)]],
            "threats": threats, "zones": zones,
            "constraints": {"min_segment_length": 0.0, "max_turn_angle_deg": 60.0,
                            "max_track_length": max(LENGTH_FACTOR * direct, 1e-3),
                            "clearance_margin": margin},
            "planner": {"segments": DEFAULT_SEGMENTS if segments is None else segments},
            "geo": {"origin": [origin.lat, origin.lon, origin.alt]}}
    if air.mission is not None:  # kept whole, so that an export gives the mission back
        data["mission"] = json.dumps(air.mission, allow_nan=False)
    cruise = (air.mission or {}).get("cruiseSpeed")
    if isinstance(cruise, (int, float)) and not isinstance(cruise, bool) and math.isfinite(cruise) \
            and cruise > 0:  # the plan's own cruise speed, for flight times and the export
        data["vehicle"] = {"cruise_speed": float(cruise)}
        air.took.append(f"cruiseSpeed {cruise:g} m/s")
    return parse_scenario(data, air.source)


def _centre(points) -> tuple[float, float]:
    """The frame's origin for lat/lon positions: the mean direction of their unit vectors on
    the sphere, which sits on the airspace across the antimeridian and over a pole alike."""
    lat = np.radians([p[0] for p in points])
    lon = np.radians([p[1] for p in points])
    v = np.column_stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)]).mean(axis=0)
    if np.linalg.norm(v) < 1e-9:  # positions all round the globe: no centre to speak of
        raise InputError("", "", "the airspace spans the globe: no local frame holds it")
    return (float(np.degrees(math.atan2(v[2], math.hypot(v[0], v[1])))),
            float(np.degrees(math.atan2(v[1], v[0]))))


#: Keys of a TOML pop-up given in degrees, beside the scenario file's km keys.
LATLON_KEYS = {"center_latlon": "center", "polygon_latlon": "polygon", "radius_m": "radius"}


def read_popups(path: str, scenario) -> list[dict]:
    """Pop-up threats and zones for a re-plan, as scenario entries in local km: a TOML fragment
    ([[threats]] / [[zones]], in km or with center_latlon = [lat, lon], polygon_latlon and
    radius_m), or a GeoJSON file of zones and threats ([lon, lat]), taken to the scenario's
    frame as an import would."""
    def origin() -> Origin:
        if scenario.geo is None:
            raise InputError(path, "", "gives lat/lon positions, but the plan's scenario has no "
                             "[geo] origin to place them")
        return Origin(*scenario.geo.origin)

    if Path(path).suffix.lower() in (".geojson", ".json"):
        air = geojson.read(read_text_file(path), path)
        if len(air.shapes) > MAX_POPUPS:
            raise InputError(path, "features", f"has {len(air.shapes):,} shapes; a re-plan takes "
                             f"at most {MAX_POPUPS} pop-ups")
        zones, threats = project(air.shapes, origin())
        return [{k: v for k, v in z.items() if k != "where"} for z in threats + zones]

    frag = parse_toml(read_text_file(path), path)
    out = []
    for key in frag:
        if key not in ("threats", "zones"):
            raise InputError(path, key, "unknown key (a fragment has [[threats]] and [[zones]])")
    for kind in ("threats", "zones"):
        items = frag.get(kind, [])
        if not isinstance(items, list) or not all(isinstance(i, dict) for i in items):
            raise InputError(path, kind, f"must be an array of tables ([[{kind}]])")
        if len(items) > MAX_POPUPS:
            raise InputError(path, kind, f"has {len(items):,} entries; a re-plan takes at most "
                             f"{MAX_POPUPS} pop-ups")
        for i, item in enumerate(items):
            where = f"{kind}[{i}]"
            item = dict(item)
            if "center_latlon" in item:
                lat, lon = latlon(item.pop("center_latlon"), path, f"{where}.center_latlon")
                c = to_local([lat], [lon], origin())[0]
                item["center"] = [float(c[0]), float(c[1])]
                if "radius_m" in item:
                    r = radius_m(item.pop("radius_m"), path, f"{where}.radius_m")
                    item["radius"] = ground_radius_km(c, r)
            if "polygon_latlon" in item:
                pts = item.pop("polygon_latlon")
                if not isinstance(pts, list):
                    raise InputError(path, f"{where}.polygon_latlon", "must be a list of [lat, lon]")
                ll = [latlon(v, path, f"{where}.polygon_latlon[{k}]") for k, v in enumerate(pts)]
                xy = to_local([p[0] for p in ll], [p[1] for p in ll], origin()) if ll else []
                item["polygon"] = [[float(x), float(y)] for x, y in xy]
            if "radius_m" in item:
                raise InputError(path, f"{where}.radius_m", "goes with center_latlon (in km "
                                 "positions, give radius in km)")
            # A [[zones]] entry stays a zone even as a circle: mark it by its inclusion key.
            out.append({**item, "inclusion": item.get("inclusion", False)} if kind == "zones"
                       else item)
    return out
