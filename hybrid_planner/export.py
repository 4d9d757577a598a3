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
import sys
from pathlib import Path

import numpy as np

from .audit import Audit
from .errors import InputError
from .frame import Origin, check_frame, parse_origin
from .registry import EXPORT_FORMATS
from .scenario import Scenario
from .tolerance import REPEATED_NODE_KM

FORMATS = tuple(EXPORT_FORMATS)

__all__ = ["FORMATS", "Origin", "export_track", "parse_origin", "run_export_cli", "verdict"]


def verdict(audit: Audit) -> dict:
    """The audit verdict an export carries: passed, and the first failing check if any."""
    first = next(iter(audit.failures()), None)
    return {"passed": audit.passed, "flyable": audit.flyable,
            "first_failure": None if first is None else _describe(first),
            "min_clearance_km": audit.min_clearance, "max_turn_angle_deg": audit.max_turn_angle_deg,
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
    from .via import fixed_nodes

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
    from dataclasses import replace

    from .audit import audit_track
    from .scenario import Geo

    if origin is None:
        if scenario.geo is None:
            raise InputError(scenario.source, "geo.origin", "is missing: exports need an origin")
        origin = Origin(*scenario.geo.origin)
    if audit is None:
        audit = audit_track(scenario, nodes)

    # The scenario travels with the origin actually used, so the file can be audited alone.
    carried = replace(scenario, geo=Geo(origin=(origin.lat, origin.lon, origin.alt)))
    meta = {"stage": stage, "audit": verdict(audit), "scenario": carried.to_dict()}
    from .formats import geojson, kml, qgc, wpl
    from .io import dumps_strict

    if frame not in qgc.HEIGHT_FRAMES:
        raise InputError("--frame", "", f"must be one of {', '.join(qgc.HEIGHT_FRAMES)}, got {frame!r}")
    if frame != "amsl" and (fmt not in ("qgc", "wpl") or np.asarray(nodes).shape[1] != 3):
        raise InputError("--frame", frame, "applies to a 3-D track in a .plan or WPL file "
                         "(GeoJSON and KML heights are AMSL; a 2-D track's are --altitude)")
    if fmt == "qgc":
        return dumps_strict(qgc.write(scenario, nodes, origin, meta, altitude, frame),
                            indent=2) + "\n"
    altitude = 100.0 if altitude is None else altitude
    if fmt == "geojson":
        return dumps_strict(geojson.write(scenario, nodes, origin, meta, altitude)) + "\n"
    if fmt == "kml":
        return kml.write(scenario, nodes, origin, meta, altitude)
    if fmt == "wpl":
        ground = None
        if np.asarray(nodes).shape[1] == 3:
            from .terrain import terrain_of

            ground = terrain_of(scenario).height(np.asarray(nodes)[:, :2])
        return wpl.write(nodes, origin, altitude, ground, frame)
    raise InputError("--format", "", f"unknown format {fmt!r}")


def run_export_cli(args) -> int:
    from .audit import audit_track
    from .io import check_not_input, check_output_file, write_text
    from .loading import load_scenario
    from .trackio import read_result, scenario_from_result, stage_nodes, whole_flight

    check_output_file(args.out, "--out")
    check_not_input(args.out, [args.result, args.scenario])
    if args.altitude is not None and not math.isfinite(args.altitude):
        raise InputError("--altitude", "", "must be finite")
    data = read_result(args.result)
    nodes = stage_nodes(data, args.result, args.stage)
    scenario = load_scenario(args.scenario) if args.scenario else scenario_from_result(data, args.result)
    _refuse_options(args, scenario, nodes)
    nodes, history = whole_flight(data, args.result, nodes)
    scenario = _flight_scenario(scenario, history)
    origin = _export_origin(args, scenario)
    (x0, y0), (x1, y1) = scenario.bounds
    corners = np.array([[x0, y0], [x0, y1], [x1, y0], [x1, y1]])
    check_frame(np.vstack([corners, nodes[:, :2]]), origin, scenario.source or args.result)
    nodes = merge_repeated(nodes)
    audit = audit_track(scenario, nodes)
    if args.simplify and audit.flyable:
        nodes, audit = _simplified(scenario, nodes, audit)
    ok = audit.flyable  # with a vehicle turn radius, the corner checks count too
    if not ok and not args.force:
        first = audit.failures()[0]
        print(f"hybrid-planner: export refused: stage {args.stage!r} of {args.result} fails the "
              f"audit ({_describe(first)}); --force writes it anyway, marked as failing",
              file=sys.stderr)
        return 1
    if args.fillet:
        from .corners import flown_path

        if scenario.vehicle.min_turn_radius <= 0:
            raise InputError(scenario.source or args.result, "vehicle.min_turn_radius",
                             "--fillet needs a vehicle turn radius > 0")
        # The verdict carried stays the nodes' audit, corners included (fillets are checked
        # there); the arcs' short chords are not judged against l_min.
        if scenario.three_d:
            flown = merge_repeated(_fillets3d(scenario, nodes, args.force))
            if flown is None:
                return 1
            nodes = flown
        else:
            nodes = merge_repeated(flown_path(nodes, scenario.vehicle.min_turn_radius))
    text = export_track(args.format, scenario, nodes, origin, args.stage, args.altitude, audit,
                        args.frame)
    if args.format == "qgc" and scenario.mission and not args.force \
            and not _mission_as_written_passes(text, args.out, scenario):
        return 1
    if args.frame != "amsl" and not args.force \
            and not _heights_as_written_pass(text, args.format, args.out, scenario, args.frame):
        return 1
    write_text(Path(args.out), text)
    state = "passes the audit" if ok else "FAILS the audit (forced)"
    print(f"wrote {args.out} ({args.format}, {len(nodes)} points, stage {args.stage}, {state})")
    return 0


def _fillets3d(scenario, nodes: np.ndarray, force: bool):
    """Over terrain the arcs fly other heights above other ground than the corners they cut:
    the filleted path is judged for the band and the climb limits exactly, as flown, and
    refused (None) where it breaks one, unless forced."""
    from .audit import ALTITUDE_CHECKS, audit_track
    from .corners import flown_path3d

    flown = flown_path3d(nodes, scenario.vehicle.min_turn_radius)
    failures = [c for c in audit_track(scenario, flown).failures() if c.constraint in ALTITUDE_CHECKS]
    if failures and not force:
        print(f"hybrid-planner: export refused: the filleted path breaks "
              f"{_describe(failures[0])} over the terrain (the arcs cut the corners at other "
              "heights); --force writes it anyway", file=sys.stderr)
        return None
    return flown


def _refuse_options(args, scenario, nodes: np.ndarray) -> None:
    """The options that do not apply to this track, each refused with its own reason, and an
    existing output file without --force."""
    if scenario.three_d != (nodes.shape[1] == 3):
        raise InputError(args.result, f"stage {args.stage}", "has 3-D nodes but the scenario has "
                         "no terrain" if nodes.shape[1] == 3 else "has no altitudes but the "
                         "scenario has terrain (plan it again)")
    if scenario.three_d and args.altitude is not None:
        raise InputError("--altitude", "", "does not apply to a 3-D track (it carries its own "
                         "altitudes)")
    if scenario.three_d and args.simplify:
        raise InputError("--simplify", "", "does not apply to a 3-D track (merging its "
                         "waypoints would change the heights flown over the terrain)")
    if Path(args.out).exists() and not args.force:
        raise InputError(args.out, "--out", "exists: --force overwrites it")


def _flight_scenario(scenario, history):
    """A re-plan goes out as the whole flight from the real home (the vehicle's RTL home),
    judged as one track: the length budget is the flight's again."""
    if history is None:
        return scenario
    from dataclasses import replace

    from .track import flown_km

    done = flown_km(history)
    c = scenario.constraints
    start = tuple(map(float, history[0, :2]))
    if scenario.three_d:  # from the real home's height above the terrain
        from .terrain import terrain_of

        alt = scenario.altitude
        agl = float(history[0, 2] - terrain_of(scenario).height(history[:1, :2])[0])
        scenario = replace(scenario, altitude=replace(
            alt, start_agl=min(max(agl, alt.min_agl), alt.max_agl)))
    return replace(scenario, start=start, heading=None,
                   constraints=replace(c, max_track_length=c.max_track_length + done,
                                       min_track_length=c.min_track_length + done))


def _export_origin(args, scenario) -> Origin:
    if args.origin:
        return parse_origin(args.origin)
    if scenario.geo is not None:
        return Origin(*scenario.geo.origin)
    raise InputError(scenario.source or args.result, "geo.origin",
                     "no origin: add a [geo] section to the scenario or pass --origin LAT,LON,ALT")


def _simplified(scenario, nodes: np.ndarray, audit):
    """The track with its straight-through waypoints merged, where the audit still passes."""
    from .audit import audit_track

    fewer = merge_collinear(scenario, nodes)
    checked = audit_track(scenario, fewer)
    if checked.flyable and len(fewer) < len(nodes):
        print(f"--simplify: {len(nodes) - len(fewer)} collinear waypoints merged; the audit "
              "still passes", file=sys.stderr)
        return fewer, checked
    return nodes, audit


def _heights_as_written_pass(text: str, fmt: str, out: str, scenario, frame: str) -> bool:
    """Heights above home or above the terrain are flown otherwise than the planned AMSL
    lines (a terrain-frame leg follows the terrain): the file is judged as `audit` will judge
    it, and refused where what it flies breaks a limit."""
    import json

    from .formats import qgc, wpl
    from .trackio import audit_file, track_of

    air = qgc.read(json.loads(text), out) if fmt == "qgc" else wpl.read(text, out)
    written = audit_file(track_of(air, scenario))
    if not written.flyable:
        first = written.failures()[0]
        print(f"hybrid-planner: export refused: in the {frame} frame the track flies otherwise "
              f"(the autopilot holds the height {'above the terrain along each leg' if frame == 'terrain' else 'above home'}) "
              f"and fails the audit ({_describe(first)}); --force writes it anyway", file=sys.stderr)
    return written.flyable


def _mission_as_written_passes(text: str, out: str, scenario) -> bool:
    """The mission written holds more than the track (its RTL, loiters, jumps): it is judged
    as `audit` will judge the file, before it is written."""
    import json

    from .formats import qgc
    from .trackio import audit_file, track_of

    written = audit_file(track_of(qgc.read(json.loads(text), out), scenario))
    if not written.flyable:
        first = written.failures()[0]
        print(f"hybrid-planner: export refused: the mission as it would be written fails "
              f"the audit ({_describe(first)}): its own items (an RTL, a loiter) fly where "
              "the track does not; --force writes it anyway", file=sys.stderr)
    return written.flyable
