"""QGC WPL 110 (Mission Planner / QGroundControl waypoint text files): the path, and exports.

Row 0 is home; each later row is a mission item with the MAV_CMD in field 4 and lat/lon in
fields 9 and 10. The rows are read through the same mission interpreter as a .plan (RTL,
DO_JUMP, LAND, loiters; other commands refused by name), so the audit judges what is flown.
"""

from __future__ import annotations

import numpy as np

from ...earth.frame import to_geodetic
from ...earth.terrain import terrain_of
from ...errors import InputError
from ...space import nodes as layout
from . import qgc
from .common import DECIMALS, GeoFile

HEADER = "QGC WPL 110"


#: File name endings this format claims.
SUFFIXES = (".waypoints", ".wpl")


def claims(text: str, data: dict | None, suffix: str) -> bool:
    """Whether a file is WPL 110: by its name or its first line."""
    return suffix in SUFFIXES or text.startswith("QGC WPL")


def read(text: str, source: str) -> GeoFile:
    lines = [(n, ln) for n, ln in enumerate(text.splitlines(), start=1) if ln.strip()]
    if not lines or not lines[0][1].startswith(HEADER):
        raise InputError(source, "line 1", f"must be {HEADER!r}")
    rows = []
    for number, ln in lines[1:]:
        cols = ln.rstrip("\r").split("\t")
        if len(cols) != 12:
            raise InputError(source, f"line {number}", f"has {len(cols)} tab-separated fields, not 12")
        try:
            values = [float(c) for c in cols]
        except ValueError:
            raise InputError(source, f"line {number}", "has a field that is not a number") from None
        if not all(np.isfinite(values)) or not values[3].is_integer():
            raise InputError(source, f"line {number}", "needs finite numbers and a whole command")
        rows.append((number, values))
    if not rows:
        raise InputError(source, "line 2", "is missing: no home row")
    _, home = rows[0]
    items = [{"type": "SimpleItem", "command": int(v[3]), "doJumpId": int(v[0]), "frame": int(v[2]),
              "params": [v[4], v[5], v[6], v[7], v[8], v[9], v[10]]} for _, v in rows[1:]]
    as_plan = {"fileType": "Plan",
               "mission": {"plannedHomePosition": [home[8], home[9], home[10]], "items": items}}
    try:
        out = qgc.read_data(as_plan, source)
    except InputError as exc:  # name the line, not the stand-in item
        field = exc.field
        if field.startswith("mission.items["):
            k = int(field[len("mission.items["):].split("]")[0])
            field = f"line {rows[k + 1][0]}" + field.split("]", 1)[1]
        raise InputError(source, field, exc.reason) from None
    out.kind = "wpl"
    out.mission = None
    return out


def write(nodes: np.ndarray, context) -> str:
    """The WPL 110 text of the track (`rows_of`), over terrain with the ground under it."""
    nodes = np.asarray(nodes, float)
    ground = None
    if layout.has_heights(nodes):
        ground = terrain_of(context.scenario).height(layout.ground(nodes))
    altitude = 100.0 if context.altitude is None else context.altitude
    return rows_of(nodes, context.origin, altitude, ground, context.frame)


def rows_of(nodes: np.ndarray, origin, altitude: float, ground=None, frame: str = "amsl") -> str:
    """Home as row 0 (absolute frame), then waypoints relative to home. Its readers
    (QGroundControl's among them) take nothing but 12-field rows, so the verdict goes to the
    command line and the export is refused when the audit fails (unless forced)."""
    nodes = np.asarray(nodes, float)
    lat, lon = to_geodetic(layout.ground(nodes), origin)
    heights = layout.heights(nodes)
    rows = [HEADER]
    if heights is not None:  # over terrain: home on the ground at S, then S and every node
        # `ground` holds the terrain under every node (its first: home's altitude); the heights
        # are written AMSL, above home or above the terrain (`frame`, qgc.HEIGHT_FRAMES).
        ground = np.asarray(ground, float).reshape(-1)
        mav = qgc.HEIGHT_FRAMES[frame][0]
        value = {"amsl": heights, "relative": heights - ground[0],
                 "terrain": heights - ground}[frame]
        rows.append("\t".join(["0", "1", str(qgc.FRAME_GLOBAL), str(qgc.WAYPOINT), "0", "0",
                               "0", "0", f"{lat[0]:.{DECIMALS}f}", f"{lon[0]:.{DECIMALS}f}",
                               f"{float(ground[0]):.3f}", "1"]))
        for i, (a, b, z) in enumerate(zip(lat, lon, value), start=1):
            rows.append("\t".join([str(i), "0", str(mav), str(qgc.WAYPOINT), "0",
                                   "0", "0", "0", f"{a:.{DECIMALS}f}", f"{b:.{DECIMALS}f}",
                                   f"{z:.3f}", "1"]))
        return "\n".join(rows) + "\n"
    rows.append("\t".join(["0", "1", str(qgc.FRAME_GLOBAL), str(qgc.WAYPOINT), "0", "0",
                           "0", "0", f"{lat[0]:.{DECIMALS}f}", f"{lon[0]:.{DECIMALS}f}",
                           f"{origin.alt:.3f}", "1"]))
    for i, (a, b) in enumerate(zip(lat[1:], lon[1:]), start=1):
        rows.append("\t".join([str(i), "0", str(qgc.FRAME_GLOBAL_RELATIVE_ALT),
                               str(qgc.WAYPOINT), "0", "0", "0", "0", f"{a:.{DECIMALS}f}",
                               f"{b:.{DECIMALS}f}", f"{altitude:.3f}", "1"]))
    return "\n".join(rows) + "\n"
