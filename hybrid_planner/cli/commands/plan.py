"""`plan`: a track, its audit, bound and report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ...errors import InputError
from ...interop.loading import load_scenario
from ...io import check_output_dir
from ...planning.pipeline import PlanSettings, plan
from ...report.plan_report import write_plan_report
from ...report.sidework import SideWork
from ...report.waypoints import flight_time
from ...search import settings_for
from ...studies.spso.compare import model_of
from ...studies.spso.plan import mycost_plan


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    if not scenario.three_d and any(t.line_of_sight for t in scenario.threats):
        print("hybrid-planner: warning: antenna_agl is ignored without [terrain]: the radars "
              "are discs", file=sys.stderr)
    model = None
    if args.objective == "spso":  # another scenario is refused before anything is planned
        model = model_of(scenario)
    check_output_dir(args.out)
    overrides = {"update": args.update} if args.update else {}
    convex = None
    if args.convex_terrain:
        from ...refine.convex import ConvexSettings

        if not scenario.three_d:
            raise InputError("--convex-terrain", "", f"{scenario.source or scenario.name} has no "
                             "[terrain]: the terrain-linearised convex stage needs a DEM")

        convex = ConvexSettings(terrain=True)
    settings = PlanSettings(algorithm=args.algorithm,
                            search=settings_for(scenario, **overrides),
                            candidates=args.candidates, graph_seed=not args.no_graph_seed,
                            convex=convex)
    # Workers import matplotlib while the plan runs, then draw the figures (sidework.py).
    with SideWork() as beside:
        result = plan(scenario, args.seed, settings)
        if model is not None:
            # Tens of seconds more without a word otherwise: say what is running.
            print(f"{scenario.name}: planned in {result.seconds:.1f} s; now the NLP on MyCost "
                  "itself (many starts, hops and structural moves: this takes longer)",
                  file=sys.stderr, flush=True)
            result = mycost_plan(result, model, args.seed)
        write_plan_report(result, args.out, beside.draw)
    final = result.final
    gap = f"{result.gap:.3%}" if result.gap is not None else "n/a"
    speed = scenario.vehicle.cruise_speed
    length = final.audit.track_length
    # The report's format (h:mm:ss), so the two never disagree on how long it flies.
    flight = (f"{flight_time(scenario, length)} at {speed:g} m/s" if speed
              else "flight time n/a (no cruise speed)")
    label = "MyCost" if result.objective == "spso" else "J"
    print(f"{scenario.name}: {length:,.1f} km, {flight}, {label} = {final.cost:,.1f}  status "
          f"{final.status.value}  audit {'passed' if final.audit.passed else 'FAILED'}  "
          f"certified gap {gap}  ({result.seconds:.2f} s)")
    print(f"wrote {Path(args.out) / 'report.html'}, report.md, result.json")
    # Scripts can tell: 1 when no stage gives a track that passes the audit (report written).
    return 0 if final.audit.flyable else 1
