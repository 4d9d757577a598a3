"""Exports for mission software: GeoJSON (RFC 7946), KML, QGroundControl .plan, WPL 110.

Local coordinates go to WGS84 through the scenario's origin (`frame`). Positions are written
with 9 decimals (0.1 mm), so that a track that passes the audit still passes when its export is
read back and audited. Every export carries the audit verdict of what it holds, and all but
WPL (whose readers accept nothing but 12-field rows) carry the scenario, so that
`hybrid-planner audit FILE` can judge the file's own geometry. Altitudes are relative to home
(S) unless said otherwise.
"""

from __future__ import annotations

import math
from dataclasses import replace
from importlib import import_module

import numpy as np

from ..checks.audit import Audit, audit_track
from ..earth.frame import Origin, parse_origin
from ..errors import InputError
from ..model.scenario import Geo, Scenario
from ..planning.via import fixed_nodes
from ..registry import EXPORT_FORMATS
from ..space import nodes as layout
from ..tolerance import REPEATED_NODE_KM
from .formats import format_module
from .formats.common import ExportContext
from .formats.qgc import HEIGHT_FRAMES

FORMATS = tuple(EXPORT_FORMATS)

__all__ = ["FORMATS", "Origin", "export_track", "parse_origin", "verdict"]


def verdict(audit: Audit) -> dict:
    """The audit verdict an export carries: passed, and the first failing check if any."""
    first = next(iter(audit.failures()), None)
    return {"passed": audit.passed, "flyable": audit.flyable,
            "first_failure": None if first is None else _describe(first),
            # None: nothing to clear (line-of-sight radars only, judged by what they see)
            "min_clearance_km": audit.min_clearance if math.isfinite(audit.min_clearance) else None,
            "max_turn_angle_deg": audit.max_turn_angle_deg,
            "track_length_km": audit.track_length}


def _describe(check) -> str:
    return (f"{check.constraint} at {check.item}: {check.value:.6g} against the limit "
            f"{check.limit:.6g}")


def merge_repeated(nodes: np.ndarray) -> np.ndarray:
    """Drop a waypoint that repeats the one before it: autopilots gain nothing from it and some
    stall on a zero-length leg. S and T stay exactly as they are."""
    nodes = np.asarray(nodes, float)
    out = [nodes[0]]
    for p in nodes[1:]:
        if np.linalg.norm(p[:2] - out[-1][:2]) > REPEATED_NODE_KM:
            out.append(p)
    if len(out) == 1:
        out.append(nodes[-1])
    out[-1] = nodes[-1]  # a T merged into the node before it replaces that node
    return np.array(out)


#: Waypoints whose turn is below this (radians) are straight-through: merging them moves the
#: track by at most this times the shorter neighbouring leg / 4 (checked by the audit anyway).
COLLINEAR_RAD = 1e-4


def merge_collinear(scenario: Scenario, nodes: np.ndarray) -> np.ndarray:
    """The track without its straight-through waypoints (turn below COLLINEAR_RAD), keeping S,
    T and every via point: fewer items for the ground station, the same path."""
    nodes = np.asarray(nodes, float)
    keep = set(fixed_nodes(scenario, nodes) or range(len(nodes))) | {0, len(nodes) - 1}
    out = [nodes[0]]
    for i in range(1, len(nodes) - 1):
        u, v = nodes[i] - out[-1], nodes[i + 1] - nodes[i]
        turn = math.atan2(abs(u[0] * v[1] - u[1] * v[0]), float(u @ v))
        if i in keep or turn > COLLINEAR_RAD:
            out.append(nodes[i])
    out.append(nodes[-1])
    return np.array(out)


def export_track(fmt: str, scenario: Scenario, nodes: np.ndarray, origin: Origin | None = None,
                 stage: str = "refined", altitude: float | None = None,
                 audit: Audit | None = None, frame: str = "amsl") -> str:
    """The text of one export of a track.

    Parameters
    ----------
    fmt : str
        One of ``hybrid_planner.registry.EXPORT_FORMATS``: geojson, kml, qgc, wpl.
    scenario : Scenario
    nodes : (n+1, 2) array
        The track in local km.
    origin : Origin, optional
        Where local (0, 0) lies (default: the scenario's ``[geo] origin``).
    stage, altitude : str, float
        The stage named in the file; flight altitude, m above home (default: 100, or for a
        scenario imported from a .plan, the altitude of each leg's mission item).
    audit : Audit, optional
        The verdict the file carries (default: audited here).
    frame : str
        A 3-D track's heights in a .plan or WPL file: "amsl" (QGC's calculated-above-terrain
        mode, frame 0), "relative" (above home, frame 3) or "terrain" (above the terrain,
        MAVLink's frame 10, held by the autopilot along each leg).

    Examples
    --------
    >>> import json, hybrid_planner as hp
    >>> sc = hp.load_scenario()
    >>> nodes = hp.plan(sc, seed=1).final.nodes
    >>> plan = json.loads(hp.export_track("qgc", sc, nodes))
    >>> plan["fileType"], plan["hybrid_planner"]["audit"]["passed"]
    ('Plan', True)
    """
    if origin is None:
        if scenario.geo is None:
            raise InputError(scenario.source, "geo.origin", "is missing: exports need an origin")
        origin = Origin(*scenario.geo.origin)
    if audit is None:
        audit = audit_track(scenario, nodes)

    # The scenario travels with the origin actually used, so the file can be audited alone.
    carried = replace(scenario, geo=Geo(origin=(origin.lat, origin.lon, origin.alt)))
    meta = {"stage": stage, "audit": verdict(audit), "scenario": carried.to_dict()}

    if fmt not in EXPORT_FORMATS:
        raise InputError("--format", "", f"unknown format {fmt!r}")
    if frame not in HEIGHT_FRAMES:
        raise InputError("--frame", "", f"must be one of {', '.join(HEIGHT_FRAMES)}, got {frame!r}")
    if frame != "amsl" and (fmt not in ("qgc", "wpl") or not layout.has_heights(nodes)):
        raise InputError("--frame", frame, "applies to a 3-D track in a .plan or WPL file "
                         "(GeoJSON and KML heights are AMSL; a 2-D track's are --altitude)")
    context = ExportContext(scenario, origin, meta, altitude, frame)
    return format_module(fmt).write(nodes, context)


#: Names that moved out of this module (the command line's export is commands/export.py):
#: the old import path keeps working.
_MOVED = {"run_export_cli": "hybrid_planner.cli.commands.export"}


def __getattr__(name: str):
    if name in _MOVED:
        return getattr(import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
