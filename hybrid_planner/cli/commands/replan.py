"""`replan`: a new track from node K round pop-ups."""

from __future__ import annotations

import argparse
from pathlib import Path

from ...errors import InputError
from ...interop.geofiles import read_popups
from ...interop.trackio import read_result, scenario_from_result, stage_nodes, whole_flight
from ...io import check_output_dir
from ...planning.planner import Planner
from ...report.plan_report import write_replan_report


def run(args: argparse.Namespace) -> int:
    data = read_result(args.result)
    nodes = stage_nodes(data, args.result, args.stage)
    scenario = scenario_from_result(data, args.result)
    add = read_popups(args.add, scenario) if args.add else []
    check_output_dir(args.out)
    seed = data.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 63:
        raise InputError(args.result, "seed", f"must be a whole number >= 0, got {seed!r}")
    if args.at > len(nodes) - 2:
        raise InputError("--at", str(args.at), f"must be a node of the track, 1 to {len(nodes) - 2}")
    try:
        history = _history(data, args.result, nodes)
        new = Planner(scenario).replan_track(scenario, nodes, args.at, add, args.remove, seed,
                                             history)
    except InputError as exc:
        if exc.source in ("add", "remove"):  # name the option and the file as the user gave them
            where = args.add if exc.source == "add" else "--remove"
            raise InputError(where, exc.field, exc.reason) from None
        raise
    popups = [a.get("name") for a in add]
    write_replan_report(new, nodes, args.out, popups)
    final = new.final
    gap = f"{new.gap:.3%}" if new.gap is not None else "n/a"
    print(f"{scenario.name}: re-planned from node {args.at}: {final.status.value}, audit "
          f"{'passed' if final.audit.passed else 'FAILED'}, {final.audit.track_length:,.1f} km to "
          f"go, certified gap {gap} ({new.seconds * 1000:.0f} ms)")
    for note in new.notes[:1]:
        print(note)
    print(f"wrote {Path(args.out) / 'report.html'}, report.md, result.json")
    return 0 if final.audit.flyable else 1


def _history(data: dict, source: str, nodes):
    """The flight before a re-plan result's track (its `history`), or None."""
    return whole_flight(data, source, nodes)[1]
