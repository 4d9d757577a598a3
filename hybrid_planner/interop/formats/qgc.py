"""QGroundControl's `.plan` (and older `.mission`) files: airspace, the flown path, and exports.

Reading follows what QGroundControl and the autopilots do with a file, not only what our own
exports hold:

- `geoFence` version 2: `polygons[]` and `circles[]` with `inclusion` (a polygon without the
  key is an exclusion, QGroundControl's constructor default; noted). Version 1 (one `polygon`,
  an inclusion fence in the autopilots of that time) is read as that fence and noted, since
  QGroundControl itself now ignores it.
- The home position as `[lat, lon, alt]` or as an item with a `coordinate`; mission items with
  `params` or with the older `coordinate` / `param1..4` keys.
- The path flown: every item with a position in order, loiters with their radius, LAND ends
  it, RTL flies straight back to home (or to the nearest rally point), DO_JUMP repeats are
  unrolled, DO_SET_HOME moves the home RTL returns to. Items that do not move the vehicle
  (speed, camera, gimbal, servo, delays, ROI) are passed over; any other command, and complex
  items (surveys, corridor scans), are refused by name: a path that cannot be interpreted is
  never judged by a part of it.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np

from ...earth.frame import ground_radius_m, to_geodetic, to_local
from ...earth.terrain import terrain_of
from ...errors import InputError
from ...io import dumps_strict, parse_json_object
from ...space import nodes as layout
from .common import (META_KEY, GeoFile, Height, Shape, Waypoint, count, flag, latlon, name_text,
                     number, radius_m, rd, ring)

# MAV_CMD numbers (MAVLink common.xml).
WAYPOINT, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, RTL, LAND, TAKEOFF = 16, 17, 18, 19, 20, 21, 22
LOITER_TO_ALT, SPLINE_WAYPOINT, VTOL_TAKEOFF, VTOL_LAND, PAYLOAD_PLACE = 31, 82, 84, 85, 94
DO_JUMP, DO_SET_HOME, DO_LAND_START = 177, 179, 189
COMMAND_NAMES = {WAYPOINT: "WAYPOINT", LOITER_UNLIM: "LOITER_UNLIM", LOITER_TURNS: "LOITER_TURNS",
                 LOITER_TIME: "LOITER_TIME", RTL: "RETURN_TO_LAUNCH", LAND: "LAND",
                 TAKEOFF: "TAKEOFF", LOITER_TO_ALT: "LOITER_TO_ALT", VTOL_TAKEOFF: "VTOL_TAKEOFF",
                 VTOL_LAND: "VTOL_LAND", PAYLOAD_PLACE: "PAYLOAD_PLACE", DO_JUMP: "DO_JUMP",
                 DO_SET_HOME: "DO_SET_HOME", SPLINE_WAYPOINT: "SPLINE_WAYPOINT"}
#: Commands that fly to their position: the vehicle's path goes through it.
FLY_TO = frozenset({WAYPOINT, LOITER_UNLIM, LOITER_TURNS, LOITER_TIME, LAND, TAKEOFF,
                    LOITER_TO_ALT, VTOL_TAKEOFF, VTOL_LAND, PAYLOAD_PLACE})
#: After these the mission is over (landed, or circling for good).
ENDS = frozenset({LAND, VTOL_LAND, LOITER_UNLIM})
#: Which parameter holds the loiter radius (metres; the sign gives the direction).
LOITER_RADIUS_PARAM = {LOITER_UNLIM: 2, LOITER_TURNS: 2, LOITER_TIME: 2, LOITER_TO_ALT: 1}
#: Commands that do not move the vehicle over the ground: speed, camera, gimbal, servos,
#: relays, delays, regions of interest, VTOL transitions, the landing-sequence marker.
PASSIVE = {178: "DO_CHANGE_SPEED", 181: "DO_SET_RELAY", 182: "DO_REPEAT_RELAY",
           183: "DO_SET_SERVO", 184: "DO_REPEAT_SERVO", 189: "DO_LAND_START",
           195: "DO_SET_ROI_LOCATION", 197: "DO_SET_ROI_NONE", 201: "DO_SET_ROI",
           80: "NAV_ROI", 93: "NAV_DELAY", 112: "CONDITION_DELAY", 113: "CONDITION_CHANGE_ALT",
           114: "CONDITION_DISTANCE", 115: "CONDITION_YAW", 200: "DO_CONTROL_VIDEO",
           202: "DO_DIGICAM_CONFIGURE", 203: "DO_DIGICAM_CONTROL", 204: "DO_MOUNT_CONFIGURE",
           205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST", 211: "DO_GRIPPER",
           214: "DO_SET_CAM_TRIGG_INTERVAL", 530: "SET_CAMERA_MODE", 531: "SET_CAMERA_ZOOM",
           532: "SET_CAMERA_FOCUS", 1000: "DO_GIMBAL_MANAGER_PITCHYAW",
           1001: "DO_GIMBAL_MANAGER_CONFIGURE", 2000: "IMAGE_START_CAPTURE",
           2001: "IMAGE_STOP_CAPTURE", 2003: "DO_TRIGGER_CONTROL", 2500: "VIDEO_START_CAPTURE",
           2501: "VIDEO_STOP_CAPTURE", 3000: "DO_VTOL_TRANSITION"}
#: MAV_TYPEs that loiter on a circle: fixed wings and the VTOLs (in their plane mode).
FIXED_WING = frozenset({1, 19, 20, 21, 22, 23, 24, 25})
#: A DO_JUMP may not unroll the path beyond this many waypoints.
MAX_FLOWN = 20_000
FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT = 0, 3
#: QGC's AltitudeModes: relative to home (launch), AMSL, "calculated above terrain" (AMSL
#: altitudes computed from a terrain height) and the terrain frame (MAV_FRAME 10).
ALTITUDE_MODE_RELATIVE, ALTITUDE_MODE_ABSOLUTE = 1, 2
ALTITUDE_MODE_TERRAIN, ALTITUDE_MODE_TERRAIN_FRAME = 3, 4
#: MAV_FRAMEs whose altitude is above the terrain, held by the autopilot along the leg.
TERRAIN_FRAMES = frozenset({10, 11})
#: MAV_FRAMEs whose x, y are latitude and longitude: global (AMSL, relative to home, above
#: terrain) in their float and int forms. A local frame's x, y are metres, not degrees.
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


#: File name endings this format claims.
SUFFIXES = (".plan", ".mission")


def is_plan(data: dict) -> bool:
    return data.get("fileType") in ("Plan", "Mission")


def claims(text: str, data: dict | None, suffix: str) -> bool:
    """Whether a file is a .plan: by its fileType, else by its name."""
    return data is not None and (is_plan(data) or suffix in SUFFIXES)


def read(text: str, source: str) -> GeoFile:
    """The airspace, mission and track of a QGroundControl .plan (or older .mission)."""
    return read_data(parse_json_object(text, source), source)


def read_data(data: dict, source: str) -> GeoFile:
    """`read` of the parsed JSON (WPL rows become a plan's items and are read here too)."""
    out = GeoFile(source, "qgc")
    out.meta = data.get(META_KEY) if isinstance(data.get(META_KEY), dict) else None
    fence = data.get("geoFence", {})
    if fence is None:
        fence = {}
    if not isinstance(fence, dict):
        raise InputError(source, "geoFence", "must be an object")
    _read_fence(fence, source, out)
    if data.get("fileType") == "Mission":  # an older .mission file: the mission at the top
        mission = data
    else:
        mission = data.get("mission", {})
    if not isinstance(mission, dict):
        raise InputError(source, "mission", "must be an object")
    rally = _rally_points(data.get("rallyPoints"), source)
    home = _home(mission, source, out)
    if home is not None:
        out.start = home
    items = mission.get("items", [])
    if not isinstance(items, list):
        raise InputError(source, "mission.items", "must be a list")
    if home is not None:
        out.path = _flown(items, home, rally, source, out, mission.get("vehicleType"))
        out.goal = _goal(out.path)
    else:
        out.goal = _last_position(items, source)
    out.mission = {k: mission.get(k) for k in ("cruiseSpeed", "hoverSpeed", "firmwareType",
                                                "vehicleType", "globalPlanAltitudeMode")
                   if k in mission}
    out.mission["items"] = items
    if isinstance(mission.get("plannedHomePosition"), list):
        out.mission["plannedHomePosition"] = mission["plannedHomePosition"]
    if isinstance(data.get("rallyPoints"), dict):
        out.mission["rallyPoints"] = data["rallyPoints"]
    return out


def _read_fence(fence: dict, source: str, out: GeoFile) -> None:
    version = fence.get("version")
    polys = fence.get("polygons", [])
    circles = fence.get("circles", [])
    if "polygon" in fence:  # version 1: one polygon, an inclusion fence
        if not isinstance(fence["polygon"], list):
            raise InputError(source, "geoFence.polygon", "must be a list of [lat, lon] vertices")
        if fence["polygon"]:
            pts = [latlon(v, source, f"geoFence.polygon[{k}]") for k, v in enumerate(fence["polygon"])]
            out.shapes.append(Shape("Fence", "geoFence.polygon",
                                    polygon=ring(pts, source, "geoFence.polygon"),
                                    inclusion=True, kind="qgc-fence"))
            out.ignored.append("nothing of the version-1 geoFence: its polygon is read as an "
                               "inclusion fence (QGroundControl itself no longer loads "
                               "version-1 fences)")
    if not isinstance(polys, list) or not isinstance(circles, list):
        raise InputError(source, "geoFence", "polygons and circles must be lists")
    if version not in (None, 1, 2):
        out.ignored.append(f"the geoFence version {version!r} marker (read as version 2)")
    defaulted = 0
    for i, item in enumerate(polys):
        where = f"geoFence.polygons[{i}]"
        if not isinstance(item, dict) or not isinstance(item.get("polygon"), list):
            raise InputError(source, where, "must have a polygon of [lat, lon] vertices")
        pts = [latlon(v, source, f"{where}.polygon[{k}]") for k, v in enumerate(item["polygon"])]
        defaulted += "inclusion" not in item
        out.shapes.append(Shape(name_text(item.get("name"), f"Polygon {i + 1}", source, f"{where}.name"), where,
                                polygon=ring(pts, source, f"{where}.polygon"),
                                inclusion=flag(item.get("inclusion"), source, f"{where}.inclusion"),
                                kind="qgc-fence"))
    for i, item in enumerate(circles):
        where = f"geoFence.circles[{i}]"
        circle = item.get("circle") if isinstance(item, dict) else None
        if not isinstance(circle, dict):
            raise InputError(source, where, "must have a circle with center and radius")
        defaulted += "inclusion" not in item
        out.shapes.append(Shape(name_text(item.get("name"), f"Circle {i + 1}", source, f"{where}.name"), where,
                                center=latlon(circle.get("center"), source, f"{where}.circle.center"),
                                radius_m=radius_m(circle.get("radius"), source, f"{where}.circle.radius"),
                                inclusion=flag(item.get("inclusion"), source, f"{where}.inclusion"),
                                kind="qgc-fence"))
    if defaulted:
        out.ignored.append(f"nothing of {count(defaulted, 'fence')} without an inclusion key: "
                           "read as exclusion (QGroundControl's default)")
    if polys or circles:
        out.took.append(f"{count(len(polys), 'fence polygon')} and "
                        f"{count(len(circles), 'fence circle')}")
    if fence.get("breachReturn") is not None:
        out.ignored.append("geoFence.breachReturn (flown only after a breach)")


def _rally_points(rally: object, source: str) -> list[tuple[float, float]]:
    if rally is None:
        return []
    if not isinstance(rally, dict) or not isinstance(rally.get("points", []), list):
        raise InputError(source, "rallyPoints", "must be an object with a list of points")
    return [latlon(p, source, f"rallyPoints.points[{i}]") for i, p in enumerate(rally.get("points", []))]


def _home(mission: dict, source: str, out: GeoFile) -> tuple[float, float] | None:
    home = mission.get("plannedHomePosition")
    if home is None:
        return None
    where = "mission.plannedHomePosition"
    if isinstance(home, dict):  # older files: a whole item with a coordinate
        coord = home.get("coordinate")
        if coord is None and isinstance(home.get("params"), list) and len(home["params"]) >= 6:
            coord = home["params"][4:7]
        where += ".coordinate"
        home = coord
    position = latlon(home, source, where)
    if isinstance(home, list) and len(home) > 2 and isinstance(home[2], (int, float)) \
            and not isinstance(home[2], bool) and math.isfinite(home[2]):
        out.home_alt = float(home[2])
    return position


def _params(item: dict, source: str, where: str) -> list:
    params = item.get("params")
    if params is None:  # older items: param1..param4 and a coordinate
        params = [item.get(f"param{k}", 0) for k in range(1, 5)]
        coord = item.get("coordinate")
        params += list(coord[:3]) if isinstance(coord, list) else [None, None, None]
    if not isinstance(params, list) or len(params) < 7:
        raise InputError(source, f"{where}.params", "must be a list of 7 values")
    return params


#: Items that may leave their position out (0, 0 or null): they act where the vehicle is.
HERE_ALLOWED = frozenset({TAKEOFF, VTOL_TAKEOFF, LAND, VTOL_LAND, LOITER_UNLIM, LOITER_TURNS,
                          LOITER_TIME, LOITER_TO_ALT, DO_SET_HOME})


def _position(params: list, source: str, where: str, cmd: int = TAKEOFF
              ) -> tuple[float, float] | None:
    """The item's lat/lon, or None where QGC writes none (0, 0 or null: 'here') for an item
    that may act where the vehicle is; a waypoint must have one."""
    lat, lon = params[4], params[5]
    if cmd in HERE_ALLOWED and (lat is None or lon is None or (lat == 0 and lon == 0)):
        return None
    return latlon([lat, lon], source, f"{where}.params[4:6]")


def _altitude(item: dict, params: list, home_alt: float | None) -> tuple[float | None, float | None]:
    """(AMSL m, AGL m) of a position item by its frame: 0 gives AMSL, 3 and 6 the height
    above home, 10 and 11 the height above the terrain; None where the file does not say."""
    value = params[6] if len(params) > 6 else None
    if not number(value):
        return None, None
    frame = item.get("frame", FRAME_GLOBAL_RELATIVE_ALT)
    if frame in (FRAME_GLOBAL, 5):
        return float(value), None
    if frame in (FRAME_GLOBAL_RELATIVE_ALT, 6):
        return (None if home_alt is None else home_alt + float(value)), None
    return None, float(value)


def _shown(item: dict, home_alt: float | None):
    """What QGroundControl shows of an item's altitude and sends again from it: its editor's
    `Altitude` in its `AltitudeMode` (1 above home, 2 AMSL, 3 above the terrain converted to
    AMSL, 4 above the terrain in frame 10, held along the leg), whatever params[6] says. None
    where the item has no mode (QGC then reads params[6] and the frame, as flown)."""
    mode, value = item.get("AltitudeMode"), item.get("Altitude")
    if isinstance(mode, bool) or not isinstance(mode, (int, float)):
        return None
    if not number(value):
        # QGC reads a null Altitude as NaN and has nothing to show or send: said by name
        # over terrain (trackio), never judged by params[6] alone.
        return Height(math.nan, "missing") if mode in (1, 2, 3, 4) else None
    value = float(value)
    if mode == ALTITUDE_MODE_RELATIVE:
        return None if home_alt is None else Height(home_alt + value, "amsl")
    if mode == ALTITUDE_MODE_ABSOLUTE:
        return Height(value, "amsl")
    if mode == ALTITUDE_MODE_TERRAIN:
        return Height(value, "agl")
    if mode == ALTITUDE_MODE_TERRAIN_FRAME:
        return Height(value, "agl", follow=True)
    return None


def _global_frame(item: dict, source: str, where: str) -> None:
    frame = item.get("frame", FRAME_GLOBAL_RELATIVE_ALT)
    if frame not in GLOBAL_FRAMES:
        raise InputError(source, f"{where}.frame", f"MAV_FRAME {frame!r} does not give latitude "
                         "and longitude: only global frames (0, 3, 5, 6, 10, 11) are read")


def _command(item: dict, source: str, where: str) -> int:
    cmd = item.get("command")
    if isinstance(cmd, bool) or not isinstance(cmd, int):
        raise InputError(source, f"{where}.command", f"must be a MAV_CMD number, got {cmd!r}")
    return cmd


def _flown(items: list, home: tuple[float, float], rally: list, source: str,
           out: GeoFile, vehicle: object = None) -> list[Waypoint]:
    """The path the vehicle flies through the mission, home first."""
    path = [Waypoint(home[0], home[1], "home", alt=out.home_alt)]
    rtl_home = home
    by_jump_id = _jump_ids(items)
    jumps_left: dict[int, int] = {}
    passive: dict[str, int] = {}
    i = 0
    while i < len(items):
        item = items[i]
        where = f"mission.items[{i}]"
        _check_item(item, source, where)
        cmd = _command(item, source, where)
        params = _params(item, source, where)
        name = COMMAND_NAMES.get(cmd, PASSIVE.get(cmd, str(cmd)))
        label = f"{where} ({name})"
        if cmd in FLY_TO:
            pos = _position(params, source, where, cmd)
            _global_frame(item, source, where)
            loiter = _loiter_radius(cmd, params, vehicle, source, where)
            if pos is not None:
                amsl, agl = _altitude(item, params, out.home_alt)
                path.append(Waypoint(pos[0], pos[1], label, loiter, amsl, agl,
                                     follow=item.get("frame") in TERRAIN_FRAMES,
                                     shown=_shown(item, out.home_alt)))
            elif loiter and len(path):
                path[-1] = replace(path[-1], loiter_m=loiter)  # its altitudes kept
            if cmd in ENDS:
                if i + 1 < len(items):
                    out.ignored.append(f"mission.items[{i + 1}:] (never flown: {name} at {where} "
                                       "ends the mission)")
                break
        elif cmd == RTL:
            path.append(_rtl_leg(path[-1], rtl_home, rally, label, where, out))
            if i + 1 < len(items):
                out.ignored.append(f"mission.items[{i + 1}:] (never flown: RTL at {where} ends "
                                   "the mission)")
            break
        elif cmd == DO_JUMP:
            nxt, repeat, first = _jump(i, params, items, by_jump_id, jumps_left, source, where)
            if first and repeat != 0:
                out.took.append(f"DO_JUMP at {where}: back to item {int(params[0])}, "
                                f"{'for ever' if repeat < 0 else f'{repeat} more times'}")
            if first and repeat < 0 and out.endless is None:  # flown once, the mission marked
                out.endless = label
            if nxt != i + 1:
                i = nxt
                continue
        elif cmd == DO_SET_HOME:
            if params[0] == 1:  # "use current position"
                rtl_home = (path[-1].lat, path[-1].lon)
            else:
                pos = _position(params, source, where, cmd)
                if pos is not None:
                    rtl_home = pos
        elif cmd in PASSIVE:
            passive[PASSIVE[cmd]] = passive.get(PASSIVE[cmd], 0) + 1
        else:
            raise InputError(source, f"{where}.command", f"MAV_CMD {name} is not interpreted "
                             "(it may move the vehicle off the judged path): remove it or "
                             "replace it with waypoints")
        if len(path) > MAX_FLOWN:
            raise InputError(source, "mission.items", f"unrolls (DO_JUMP repeats) to more than "
                             f"{MAX_FLOWN:,} waypoints, the most that is judged")
        i += 1
    out.took.append(f"the mission's flown path ({count(len(path) - 1, 'waypoint')} after home)")
    if passive:
        out.took.append("in place, not moving the vehicle: " + ", ".join(
            f"{n}x {k}" for k, n in sorted(passive.items())))
    return path


def _check_item(item, source: str, where: str) -> None:
    """A simple mission item, or a refusal that says what it is."""
    if not isinstance(item, dict):
        raise InputError(source, where, "must be an object")
    if item.get("type") == "ComplexItem":
        kind = item.get("complexItemType", "complex item")
        raise InputError(source, where, f"is a {kind!r} complex item, which is not read: "
                         "its flown path is QGroundControl's to generate (convert it to "
                         "waypoints there, or plan without it)")
    if item.get("type") not in ("SimpleItem", "missionItem", None):
        raise InputError(source, f"{where}.type", f"{item.get('type')!r} is not a mission item")


def _loiter_radius(cmd: int, params: list, vehicle, source: str, where: str) -> float:
    """The radius (m) a loiter item flies round its position (0: none, or not a loiter)."""
    if cmd not in LOITER_RADIUS_PARAM:
        return 0.0
    k = LOITER_RADIUS_PARAM[cmd]
    r = params[k]
    if r is not None and not number(r):
        raise InputError(source, f"{where}.params[{k}]", "a loiter radius must be a "
                         f"number of metres, got {r!r}")
    loiter = abs(float(r)) if r is not None else 0.0
    if loiter == 0.0 and vehicle in FIXED_WING:
        raise InputError(source, f"{where}.params[{k}]", "a loiter of radius 0 on a "
                         "fixed-wing flies the autopilot's own radius, which the file "
                         "does not give: set the radius (m)")
    return loiter


def _rtl_leg(last: Waypoint, rtl_home, rally: list, label: str, where: str,
             out: GeoFile) -> Waypoint:
    """RETURN_TO_LAUNCH: the leg straight back to the nearest of home and the rally points;
    the legs to the others are kept in `out` to be judged as well."""
    here = (last.lat, last.lon)
    dest = min([rtl_home, *rally], key=lambda p: _flat_distance(here, p))
    back = 'home' if dest == rtl_home else 'the nearest rally point'
    others = [(f"rally point {k}", p) for k, p in enumerate(rally)]
    others = [(w, p) for w, p in [("home", rtl_home), *others] if p != dest]
    out.rtl_alternatives += [(f"{where} to {w}", here, p) for w, p in others]
    out.took.append(f"RETURN_TO_LAUNCH at {where}: a leg straight back to {back}"
                    + (f" (and the legs to the {count(len(others), 'other destination')}"
                       ", judged as well: which one is flown is an autopilot parameter)"
                       if others else ""))
    return Waypoint(dest[0], dest[1], f"{label} back to {back}",
                    alt=out.home_alt if dest == rtl_home else None)


def _jump_ids(items: list) -> dict[int, int]:
    """doJumpId -> index of the first item that carries it."""
    out: dict[int, int] = {}
    for i, item in enumerate(items):
        if isinstance(item, dict) and isinstance(item.get("doJumpId"), int):
            out.setdefault(item["doJumpId"], i)
    return out


def _jump_target(items: list, by_jump_id: dict[int, int], target: int) -> int | None:
    """The index of the item a DO_JUMP to `target` flies to: the item with that doJumpId, or,
    in files without them, that place in the mission sequence (home being 0)."""
    goto = by_jump_id.get(target)
    if goto is None and 1 <= target <= len(items):
        goto = target - 1
    return goto


def _jump(i: int, params: list, items: list, by_jump_id: dict[int, int], left: dict[int, int],
          source: str, where: str) -> tuple[int, int, bool]:
    """Follow the DO_JUMP at items[i], its repeats counted in `left`: (the index flown next,
    its repeat count, whether this is its first time). A jump for ever (repeat < 0) is
    followed once, then passed; a malformed one is refused by name."""
    target, repeat = params[0], params[1]
    if not (number(target) and number(repeat) and float(target).is_integer()
            and float(repeat).is_integer()):
        raise InputError(source, f"{where}.params", "DO_JUMP needs a whole item number and a "
                         "whole repeat count")
    goto = _jump_target(items, by_jump_id, int(target))
    if goto is None:
        raise InputError(source, f"{where}.params[0]", f"DO_JUMP to item {int(target)}, which "
                         "the mission does not have")
    first = i not in left
    n = left.setdefault(i, int(repeat))
    if n == 0:
        return i + 1, int(repeat), first
    left[i] = 0 if n < 0 else n - 1
    return goto, int(repeat), first


def _unrolled(items: list) -> list[dict] | None:
    """The items in the order they are flown (`_jump`, as `_flown` follows them), every
    DO_JUMP repeat written out and the DO_JUMP items themselves left out; None when a jump
    repeats for ever or cannot be followed (then no finite list flies the same)."""
    by_jump_id = _jump_ids(items)
    left: dict[int, int] = {}
    out, i = [], 0
    while i < len(items):
        item = items[i]
        if item.get("command") != DO_JUMP:
            out.append(dict(item))
            i += 1
        else:
            params = item.get("params")
            if not isinstance(params, list) or len(params) < 2:
                return None
            try:
                i, repeat, _ = _jump(i, params, items, by_jump_id, left, "", "")
            except InputError:
                return None
            if repeat < 0:
                return None
        if len(out) > MAX_FLOWN:
            return None
    return out


def _flat_distance(a: tuple[float, float], b: tuple[float, float]) -> float:
    """Nearest-point choice only (RTL destination): equirectangular distance, degrees."""
    return math.hypot(a[0] - b[0], (a[1] - b[1]) * math.cos(math.radians((a[0] + b[0]) / 2)))


def _goal(path: list[Waypoint]) -> tuple[float, float] | None:
    """T: the last waypoint the mission flies to that is not an RTL leg home."""
    for wp in reversed(path[1:]):
        if "RETURN_TO_LAUNCH" not in wp.label:
            return wp.lat, wp.lon
    return None


def _last_position(items: list, source: str) -> tuple[float, float] | None:
    goal = None
    for i, item in enumerate(items):
        if not isinstance(item, dict) or item.get("type") == "ComplexItem":
            continue
        cmd = item.get("command")
        if cmd in FLY_TO:
            pos = _position(_params(item, source, f"mission.items[{i}]"), source,
                            f"mission.items[{i}]", cmd)
            goal = pos or goal
    return goal


# --- writing -------------------------------------------------------------------------------------


#: The height frames a 3-D track is written in (`export --frame`): MAVLink frame and QGC
#: AltitudeMode of each.
HEIGHT_FRAMES = {"amsl": (FRAME_GLOBAL, ALTITUDE_MODE_TERRAIN), "relative": (FRAME_GLOBAL_RELATIVE_ALT, 1),
                 "terrain": (10, ALTITUDE_MODE_TERRAIN_FRAME)}


def _waypoint3d(lat: float, lon: float, amsl: float, agl: float, frame: str = "amsl",
                home_alt: float = 0.0) -> dict:
    """A NAV_WAYPOINT over terrain. amsl: as QGC writes its "calculated above terrain" mode
    (AltitudeMode 3): frame 0 with the AMSL altitude in params[6], the height above the
    terrain in Altitude and the AMSL altitude again in AMSLAltAboveTerrain. relative: frame 3
    and AltitudeMode 1, the height above home. terrain: MAVLink's terrain frame 10 and QGC's
    AltitudeMode 4, the height above the terrain, which the autopilot holds along the leg."""
    mav, mode = HEIGHT_FRAMES[frame]
    value = {"amsl": amsl, "relative": amsl - home_alt, "terrain": agl}[frame]
    return {"type": "SimpleItem", "autoContinue": True, "command": WAYPOINT, "doJumpId": 0,
            "frame": mav, "params": [0, 0, 0, None, rd(lat), rd(lon), round(value, 3)],
            "Altitude": round(agl if frame == "amsl" else value, 3), "AltitudeMode": mode,
            "AMSLAltAboveTerrain": round(amsl, 3) if frame == "amsl" else None}


def _waypoint(lat: float, lon: float, altitude: float, like: dict | None = None) -> dict:
    """A NAV_WAYPOINT item; `like` (the mission item the leg flies to) lends its frame and
    altitude mode."""
    item = {"type": "SimpleItem", "autoContinue": True, "command": WAYPOINT, "doJumpId": 0,
            "frame": FRAME_GLOBAL_RELATIVE_ALT, "params": [0, 0, 0, None, rd(lat), rd(lon), altitude],
            "Altitude": altitude, "AltitudeMode": 1, "AMSLAltAboveTerrain": None}
    if like is not None:
        for key in ("frame", "AltitudeMode", "AMSLAltAboveTerrain"):
            if key in like:
                item[key] = like[key]
    return item


def _mission_items(scenario, nodes: np.ndarray, origin, altitude: float | None,
                   source: dict) -> list[dict] | None:
    """The source mission's items with the planned legs in place: before each item that flies
    to a via point (or T), the track's nodes leading there; every other item (takeoff, speed,
    camera, RTL, land) where it was. None when the mission no longer fits the track."""
    items = source.get("items")
    if not isinstance(items, list) or not all(isinstance(it, dict) for it in items):
        return None
    if any(it.get("command") == DO_JUMP for it in items):
        # The track flies each pass of a loop its own way (the legs into a loop's first
        # waypoint differ on the first pass and on the repeats), which one copy of the loop's
        # items cannot say: the loops are written out, every item in its place on each pass.
        items = _unrolled(items)
        if items is None:
            return None
    lat, lon = to_geodetic(nodes, origin)
    # Every item that flies to a position is a fixed point of the track (its via points and
    # T, and, for a re-plan's whole flight, the ones already passed): found on the track in
    # order, the nodes between two of them are the leg's new waypoints.
    out, prev = [], 0
    for item in items:
        cmd, params = item.get("command"), item.get("params")
        if cmd in FLY_TO and isinstance(params, list) and len(params) >= 7 \
                and number(params[4]) and number(params[5]) and (params[4], params[5]) != (0, 0):
            pos = to_local([params[4]], [params[5]], origin)[0]
            d = np.linalg.norm(nodes[prev:] - pos, axis=1)
            hits = np.nonzero(d <= 1e-3)[0]
            if not len(hits):
                return None  # the track does not pass this item: the mission does not fit
            at = prev + int(hits[0])
            alt = params[6] if altitude is None and number(params[6]) else altitude
            for j in range(prev + 1, at):
                out.append(_waypoint(lat[j], lon[j], 100.0 if alt is None else alt, item))
            prev = at
        out.append(dict(item))
    if prev != len(nodes) - 1:
        return None  # the track goes on beyond the mission's last position
    # doJumpIds in sequence again, and every DO_JUMP to the same item as before.
    renumber = {}
    for n, item in enumerate(out, start=1):
        old = item.get("doJumpId")
        if isinstance(old, int) and old not in renumber and old > 0:
            renumber[old] = n
        item["doJumpId"] = n
    for item in out:
        if item.get("command") == DO_JUMP and isinstance(item.get("params"), list):
            p = list(item["params"])
            if isinstance(p[0], (int, float)) and int(p[0]) in renumber:
                p[0] = renumber[int(p[0])]
            item["params"] = p
    return out


def _mission_ends(source: dict, start: np.ndarray, origin):
    """(the items up to and including the source mission's take-off, the items after its
    last waypoint) when its take-off is its first item to fly anywhere and is at S (or says
    'here'), and nothing after its last waypoint flies to a position but an RTL; else None."""
    items = source.get("items")
    if not isinstance(items, list) or not all(isinstance(it, dict) for it in items):
        return None
    if any(it.get("command") == DO_JUMP for it in items):
        return None

    def position(it):
        p = it.get("params")
        if it.get("command") not in FLY_TO or not isinstance(p, list) or len(p) < 7:
            return None
        if not (number(p[4]) and number(p[5])) or (p[4], p[5]) == (0, 0):
            return "here"
        return to_local([p[4]], [p[5]], origin)[0]

    flying = [k for k, it in enumerate(items) if position(it) is not None]
    if len(flying) < 2 or items[flying[0]].get("command") not in (TAKEOFF, VTOL_TAKEOFF):
        return None
    where = position(items[flying[0]])
    if not isinstance(where, str) and np.linalg.norm(where - start) > 1e-3:
        return None  # a take-off elsewhere: the plan starts at S
    if not isinstance(items[flying[0]].get("params"), list):
        return None
    return items[:flying[0] + 1], items[flying[-1] + 1:]


def write(nodes: np.ndarray, context) -> str:
    """The text of a .plan of the track (`plan_of`)."""
    c = context
    return dumps_strict(plan_of(c.scenario, nodes, c.origin, c.meta, c.altitude, c.frame),
                        indent=2) + "\n"


def plan_of(scenario, nodes: np.ndarray, origin, meta: dict, altitude: float | None,
            frame: str = "amsl") -> dict:
    """A .plan of the track: waypoints, the fence (threats with their margin, zones as they
    are), and our metadata, which QGroundControl ignores. A scenario imported from a .plan
    gives its mission back: its items in place round the planned legs, its settings, home
    and rally points (SPEC §7); `altitude` (m), when given, sets the new waypoints'."""
    nodes, heights = layout.split(nodes)
    lat, lon = to_geodetic(nodes, origin)
    source = json.loads(scenario.mission) if scenario.mission else None
    meta = dict(meta)
    ends = None
    if heights is not None and source:
        # Over terrain every waypoint's altitude is the plan's: the waypoints are written anew,
        # but the source's take-off (at S, climbing to S's planned altitude) and what follows
        # its last waypoint (RTL, land) are kept, with its settings below.
        ends = _mission_ends(source, nodes[0], origin)
        meta["mission_note"] = ("over terrain the waypoints are written anew with the planned "
                                "altitudes; the source mission's take-off and closing items "
                                "are kept" if ends else "over terrain the mission is written "
                                "anew with the planned altitudes: the source mission's items "
                                "do not fit it")
        items = None
    else:
        items = _mission_items(scenario, nodes, origin, altitude, source) if source else None
    if source and items is None and heights is None:
        meta["mission_note"] = ("the scenario's source mission does not fit this track (its "
                                "waypoints are not the via points, or a DO_JUMP repeats for "
                                "ever): written without it")
    elif items is not None and source and any(it.get("command") == DO_JUMP
                                               for it in source.get("items", [])):
        meta["mission_note"] = ("the source mission's DO_JUMP loops are written out pass by "
                                "pass, each pass flying its own planned legs")
    home_alt = origin.alt
    if items is None and heights is not None:
        items, home_alt = _terrain_items(scenario, nodes, lat, lon, heights, ends, frame)
    if items is None:
        source = None
        alt = 100.0 if altitude is None else altitude
        items = [_waypoint(a, b, alt) for a, b in zip(lat[1:], lon[1:])]
        for n, item in enumerate(items, start=1):
            item["doJumpId"] = n
    circles, polygons = _geofence(scenario, origin)
    mission = {"version": 2, "firmwareType": 0, "vehicleType": 1,
               "hoverSpeed": 5,
               "globalPlanAltitudeMode": 1 if heights is None else HEIGHT_FRAMES[frame][1],
               "plannedHomePosition": [rd(lat[0]), rd(lon[0]), home_alt], "items": items}
    if scenario.vehicle.cruise_speed:  # none invented: QGC then uses its own setting
        mission["cruiseSpeed"] = scenario.vehicle.cruise_speed
    rally = _keep_source_settings(scenario, mission, source, heights, nodes, origin)
    return {"fileType": "Plan", "version": 1, "groundStation": "hybrid_planner",
            "mission": mission,
            "geoFence": {"version": 2, "circles": circles, "polygons": polygons},
            "rallyPoints": rally,
            META_KEY: meta}


def _terrain_items(scenario, nodes: np.ndarray, lat, lon, heights, ends, frame: str = "amsl"
                   ) -> tuple[list, float]:
    """Over terrain: the take-off at S to its altitude (the source's own take-off item where
    it has one), then every node in QGC's terrain altitude mode, then the source's closing
    items; and the home altitude (the terrain's at S)."""
    ground = terrain_of(scenario).height(nodes)
    home_alt = round(float(ground[0]), 3)
    # Take off at S to its altitude, then every node in QGC's terrain altitude mode.
    takeoff = _waypoint3d(lat[0], lon[0], heights[0], heights[0] - ground[0], frame, home_alt)
    takeoff["command"] = TAKEOFF
    before, after = ends if ends else ([], [])
    if before:  # the source's own take-off item, to S's planned altitude
        kept = dict(before[-1])
        kept.update({k: takeoff[k] for k in ("frame", "Altitude", "AltitudeMode",
                                             "AMSLAltAboveTerrain")})
        kept["params"] = list(kept["params"][:4]) + list(takeoff["params"][4:])
        takeoff = kept
    items = [dict(it) for it in before[:-1]] + [takeoff] + \
        [_waypoint3d(a, b, z, z - g, frame, home_alt) for a, b, z, g in
         zip(lat[1:], lon[1:], heights[1:], ground[1:])] + [dict(it) for it in after]
    for n, item in enumerate(items, start=1):
        item["doJumpId"] = n
    return items, home_alt


def _geofence(scenario, origin) -> tuple[list, list]:
    """(circles, polygons): each threat with its margin, a fence the track clears, and the
    zones as they are (the same fence as an imported plan)."""
    circles, polygons = [], []
    margin = scenario.constraints.clearance_margin

    def circle(center, radius_km: float, inclusion: bool) -> dict:
        clat, clon = to_geodetic(np.array([center]), origin)
        return {"circle": {"center": [rd(clat[0]), rd(clon[0])],
                           "radius": ground_radius_m(np.array(center), radius_km)},
                "inclusion": inclusion, "version": 1}

    # The threat with its margin: a fence the track clears. Not a line-of-sight radar's
    # range: a masked track flies inside it hidden, and a fence there would stop it.
    for t in scenario.disc_threats:
        circles.append(circle(t.center, t.radius + margin, False))
    for z in scenario.zones:  # zones as they are: the same fence as an imported plan
        if z.is_circle:
            circles.append(circle(z.center, z.radius, z.inclusion))
        else:
            plat, plon = to_geodetic(np.asarray(z.polygon, float), origin)
            polygons.append({"polygon": [[rd(a), rd(b)] for a, b in zip(plat, plon)],
                             "inclusion": z.inclusion, "version": 1})
    return circles, polygons


def _keep_source_settings(scenario, mission: dict, source, heights, nodes: np.ndarray,
                          origin) -> dict:
    """The source mission's settings, real home (in 2-D, where S is it) and rally points,
    kept in `mission`; the rally points returned."""
    rally = {"version": 2, "points": []}
    if source:
        keys = ("firmwareType", "vehicleType", "hoverSpeed") + \
            (("globalPlanAltitudeMode",) if heights is None else ())
        for key in keys:
            if key in source:
                mission[key] = source[key]
        if scenario.vehicle.cruise_speed is None and "cruiseSpeed" in source:
            mission["cruiseSpeed"] = source["cruiseSpeed"]
        home = source.get("plannedHomePosition")
        if isinstance(home, list) and len(home) >= 2 and number(home[0]) and number(home[1]):
            if heights is None and \
                    np.linalg.norm(to_local([home[0]], [home[1]], origin)[0] - nodes[0]) <= 1e-6:
                mission["plannedHomePosition"] = home  # the real home, as it was written
        if isinstance(source.get("rallyPoints"), dict):
            rally = source["rallyPoints"]
    return rally
