"""`audit`: a track file judged against its scenario."""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

from ...errors import InputError
from ...interop.loading import load_scenario
from ...interop.trackio import audit_file, read_track
from ...io import check_not_input, check_output_dir, write_json, write_text


def run(args: argparse.Namespace) -> int:
    given = load_scenario(args.scenario) if args.scenario else None
    if args.out:
        check_output_dir(args.out)
        check_not_input(Path(args.out) / "audit.json", [args.track, args.scenario])
    track = read_track(args.track, args.stage, given)
    scenario = track.scenario
    if not args.quiet:
        for note in track.notes:
            print(f"note: {note}", file=sys.stderr)
    # A verdict is only as good as the scenario behind it, and one carried in a file can be
    # edited with it: say which one this is, and when --scenario overrides another, say so.
    judged = (f"against scenario {scenario.name!r} (hash {scenario.content_hash()[:8]}, "
              f"{len(scenario.threats)} threats, {len(scenario.zones)} zones, "
              f"{'from --scenario' if given is not None else 'carried by the file'})")
    if track.judged and len(track.judged) > 1 or track.differences:
        judged += " and the airspace the file shows"
    if given is not None and track.carried is not None \
            and track.carried.content_hash() != given.content_hash():
        print(f"note: {args.track} carries another scenario, {track.carried.name!r} (hash "
              f"{track.carried.content_hash()[:8]}); judged against --scenario", file=sys.stderr)
    if args.turn_radius is not None:
        if not (math.isfinite(args.turn_radius) and args.turn_radius >= 0):
            raise InputError("--turn-radius", "", f"must be a finite number >= 0, got {args.turn_radius}")
        scenario = dataclasses.replace(scenario, vehicle=dataclasses.replace(
            scenario.vehicle, min_turn_radius=args.turn_radius))
    audit = audit_file(track, scenario)
    lines = [f"{'constraint':<20} {'instance':<28} {'value':>12} {'limit':>10} {'margin':>12}  pass"]
    for c in audit.checks:
        lines.append(f"{c.constraint:<20} {c.item:<28} {c.value:>12.6g} {c.limit:>10.6g} "
                     f"{c.margin:>12.6g}  {'yes' if c.passed else 'NO'}")
    ok = audit.flyable  # with a vehicle turn radius, the corner checks count too
    verdict = "PASSED" if ok else f"FAILED ({len(audit.failures())} failures)"
    if scenario.vehicle.min_turn_radius > 0:
        lines.append(f"corners at turn radius {scenario.vehicle.min_turn_radius:g} km: "
                     f"{'flyable' if audit.flyable else 'NOT flyable'}")
    for d in track.differences:
        lines.append(f"difference: {d}")
    first = audit.failures()[0] if not ok else None
    lines.append(f"audit {verdict} {judged}: min segment {audit.min_segment_length:.3f} km, "
                 f"max turn {audit.max_turn_angle_deg:.3f} deg, length {audit.track_length:.3f} "
                 + (f"km, min clearance {audit.min_clearance:.4f} km" if math.isfinite(audit.min_clearance)
                    else "km, no disc or zone to clear")
                 + (f"; first failure: {first.constraint} at {first.item}" if first else "")
                 + (f"; {len(track.differences)} differences between what the file shows and "
                    "carries" if track.differences else ""))
    print(lines[-1] if args.quiet else "\n".join(lines))
    if args.out:
        write_json(Path(args.out) / "audit.json",
                   {**audit.to_dict(), "scenario": scenario.name,
                    "scenario_hash": scenario.content_hash(),
                    "scenario_from": "--scenario" if given is not None else "the file",
                    "differences": list(track.differences), "notes": list(track.notes)})
        md = ["| constraint | instance | value | limit | margin | pass |", "|---|---|---|---|---|---|"]
        md += [f"| {c.constraint} | {c.item} | {c.value:.6g} | {c.limit:.6g} | {c.margin:.6g} | "
               f"{'yes' if c.passed else '**no**'} |" for c in audit.checks]
        diffs = "".join(f"- {d}\n" for d in track.differences)
        write_text(Path(args.out) / "audit.md", f"# Audit: {verdict}\n\nJudged {judged}.\n\n"
                   + (f"Differences between what the file shows and what it carries:\n\n{diffs}\n"
                      if diffs else "") + "\n".join(md) + "\n")
    return 0 if ok else 1
