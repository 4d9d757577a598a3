"""`hybrid-planner export`: a planned track written for mission software, judged before it
is written (the track, the whole flight of a re-plan, the mission as the file will hold it,
heights above home or the terrain as they will be flown), refused with one line where it
fails. The writing itself is export.py's."""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...checks.audit import ALTITUDE_CHECKS, audit_track
from ...earth.frame import Origin, check_frame, parse_origin
from ...errors import InputError
from ...geometry.corners import flown_path, flown_path3d
from ...interop.export import _describe, export_track, merge_collinear, merge_repeated
from ...interop.formats import format_module
from ...interop.loading import load_scenario
from ...interop.trackio import (audit_file, read_result, scenario_from_result, stage_nodes,
                                track_of, whole_flight)
from ...io import check_not_input, check_output_file, write_text
from ...space import nodes as layout
from ...space.altitude import start_agl_at
from ...space.nodes import track_km


def run_export_cli(args) -> int:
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
    check_frame(np.vstack([corners, layout.ground(nodes)]), origin, scenario.source or args.result)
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
    if scenario.three_d != layout.has_heights(nodes):
        raise InputError(args.result, f"stage {args.stage}", "has 3-D nodes but the scenario has "
                         "no terrain" if layout.has_heights(nodes) else "has no altitudes but the "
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

    done = track_km(history)
    c = scenario.constraints
    start = tuple(map(float, history[0, :2]))
    if scenario.three_d:  # from the real home's height above the terrain
        scenario = replace(scenario, altitude=replace(
            scenario.altitude, start_agl=start_agl_at(scenario, history[0])))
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
    fewer = merge_collinear(scenario, nodes)
    checked = audit_track(scenario, fewer)
    if checked.flyable and len(fewer) < len(nodes):
        print(f"--simplify: {len(nodes) - len(fewer)} collinear waypoints merged; the audit "
              "still passes", file=sys.stderr)
        return fewer, checked
    return nodes, audit


def _written_passes(text: str, fmt: str, out: str, scenario, why: str) -> bool:
    """The file as it would be written, judged as `audit` will judge it (read back through its
    format's reader); where it fails, one line says why it flies otherwise than the track."""
    air = format_module(fmt).read(text, out)
    written = audit_file(track_of(air, scenario))
    if not written.flyable:
        print(f"hybrid-planner: export refused: {why} and fails the audit "
              f"({_describe(written.failures()[0])}); --force writes it anyway", file=sys.stderr)
    return written.flyable


def _heights_as_written_pass(text: str, fmt: str, out: str, scenario, frame: str) -> bool:
    """Heights above home or above the terrain are flown otherwise than the planned AMSL
    lines (a terrain-frame leg follows the terrain)."""
    held = "above the terrain along each leg" if frame == "terrain" else "above home"
    return _written_passes(text, fmt, out, scenario, f"in the {frame} frame the track flies "
                           f"otherwise (the autopilot holds the height {held})")


def _mission_as_written_passes(text: str, out: str, scenario) -> bool:
    """The mission written holds more than the track (its RTL, loiters, jumps)."""
    return _written_passes(text, "qgc", out, scenario, "the mission as it would be written "
                           "holds its own items (an RTL, a loiter) that fly where the track "
                           "does not")


def run(args) -> int:
    """The command's entry (cli.main): `run_export_cli`."""
    return run_export_cli(args)
