"""Command line: parse, call the API, print. Bad input is one line on stderr and exit 2."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..errors import InputError


def _int_at_least(lo: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < lo:
            raise argparse.ArgumentTypeError(f"must be >= {lo}, got {value}")
        return value

    return parse


_positive_int = _int_at_least(1)
_seed = _int_at_least(0)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the sub-command's --help has the rest)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


DESCRIPTION = """Plan a flyable UAV track from a start to a target past radar and artillery
threats, no-fly zones and geofences: a global search (Gradient PSO), then two refinement
stages, an independent check of every flight constraint, a certified bound on how far the
track can be from the best one, and a report. Tracks export to QGroundControl, Mission
Planner (WPL), GeoJSON and KML."""

EPILOG = """exit status: 0 done; 1 planned but no track passes the audit, an audit failed, an
export was refused or a batch run failed; 2 bad input or unusable environment; 3 internal
error; 130 interrupted. Distances are km unless an option says otherwise."""


class _Help(argparse.RawDescriptionHelpFormatter):
    """Every option's help ends with its default (unless it says one already)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS) \
                or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def _plan_args(command) -> None:
    """The `plan` command's arguments."""
    from ..registry import ALGORITHMS

    plan = command("plan", "plan a track and write result.json, report.html and report.md")
    plan.add_argument("scenario", nargs="?", help="scenario TOML, or a .plan / GeoJSON / KML "
                      "airspace file (default: the paper scenario)")
    plan.add_argument("--out", default="out/plan", help="output folder")
    plan.add_argument("--seed", type=_seed, default=1, help="random seed; the same seed gives "
                      "the same plan")
    plan.add_argument("--objective", choices=("j", "spso"), default="j",
                      help="j: the paper's J (default); spso: finish on the SPSO benchmark's "
                           "MyCost, every stage's cost its MyCost (its scenario only)")
    plan.add_argument("--algorithm", choices=tuple(ALGORITHMS), default=None,
                      help="global search (default: the scenario's, gpso)")
    plan.add_argument("--update", choices=("printed", "standard"), default=None,
                      help="Gradient PSO's position update: eq. 7 as printed, or x + v "
                           "(default: printed)")
    plan.add_argument("--candidates", type=_positive_int, default=None,
                      help="search candidates refined (default: the scenario's, 2)")
    plan.add_argument("--no-graph-seed", action="store_true",
                      help="refine the search's candidates only, not the bound's shortest path")
    plan.add_argument("--convex-terrain", action="store_true",
                      help="over terrain, the convex stage with the terrain linearised (a "
                           "lower J where the terrain shapes the track, about twice the time)")


def _compare_args(command) -> None:
    """The `compare` command's arguments."""
    from ..registry import ALGORITHMS

    compare = command("compare", "Gradient PSO against PSO and GA: the paper's Table 2 and Fig. 4")
    compare.add_argument("scenario", nargs="?", help="scenario (default: the paper scenario)")
    compare.add_argument("--runs", type=_positive_int, default=50, help="runs per algorithm")
    compare.add_argument("--seed", type=_seed, default=1, help="seed of the first run")
    compare.add_argument("--out", default="out/compare", help="output folder")
    compare.add_argument("--algorithms", default="gpso,pso,ga",
                         help="comma list of " + ", ".join(ALGORITHMS))
    compare.add_argument("--update", choices=("printed", "standard"), default=None,
                         help="Gradient PSO's position update (default: printed)")
    compare.add_argument("--jobs", type=_positive_int, default=1, help="worker processes")
    compare.add_argument("--objective", choices=("j", "spso"), default="j",
                         help="j: the paper's J (default); spso: the SPSO benchmark's MyCost "
                              "(algorithms spso, gpso, pso, ga, hybrid; its scenario only)")


def _batch_args(command) -> None:
    """The `batch` command's arguments."""
    from ..registry import ALGORITHMS

    batch = command("batch", "many scenarios x algorithms x seeds, resumable, with summaries")
    batch.add_argument("scenarios", nargs="+", help="scenario files")
    batch.add_argument("--runs", type=_positive_int, default=10, help="seeds per scenario and algorithm")
    batch.add_argument("--seed", type=_seed, default=1, help="base seed")
    batch.add_argument("--algorithms", default="gpso,pso,ga",
                       help="comma list of " + ", ".join(ALGORITHMS))
    batch.add_argument("--jobs", type=_positive_int, default=None,
                       help="worker processes (default: the number of cores)")
    batch.add_argument("--scheduler", default=None,
                       help="Dask scheduler address, or 'local' for a Dask LocalCluster "
                            "(default: local processes)")
    batch.add_argument("--timeout", type=float, default=300.0,
                       help="seconds per run; an overrunning run's process is ended (0: none)")
    batch.add_argument("--out", default="out/batch", help="output folder (store, summaries)")
    batch.add_argument("--reports", action="store_true", help="write a report per run")
    batch.add_argument("--retry-failed", action="store_true",
                       help="run failed and timed-out runs of the store again")
    batch.add_argument("--whole-store", action="store_true",
                       help="summarise every run in the store, not only this command's")


def _audit_args(command) -> None:
    """The `audit` command's arguments."""
    audit = command("audit", "check a track against a scenario's constraints (exit 1 on failure)")
    audit.add_argument("track", help="result.json, a CSV (x,y km, or lon,lat / lat,lon with a "
                       "header), or an export: .geojson, .kml, .plan, .waypoints")
    audit.add_argument("--scenario", default=None,
                       help="scenario TOML (default: the one the file carries: result.json and "
                            "the GeoJSON, KML and .plan exports do; CSV and WPL need it)")
    audit.add_argument("--stage", default="refined", help="stage of a result.json")
    audit.add_argument("--out", default=None, help="write audit.json and audit.md to this folder "
                       "(default: print only)")
    audit.add_argument("--quiet", action="store_true", help="print the verdict line only")
    audit.add_argument("--turn-radius", type=float, default=None,
                       help="also check the corners for this vehicle turn radius, km "
                            "(default: the scenario's)")


def _export_args(command) -> None:
    """The `export` command's arguments."""
    from ..registry import EXPORT_FORMATS

    export = command("export", "write a planned track for mission software")
    export.add_argument("result", help="result.json")
    export.add_argument("--format", required=True, choices=tuple(EXPORT_FORMATS),
                        help="; ".join(f"{k}: {v}" for k, v in EXPORT_FORMATS.items()))
    export.add_argument("--out", required=True, help="output file")
    export.add_argument("--stage", default="refined", help="stage of the result to export")
    export.add_argument("--scenario", default=None,
                        help="scenario TOML (default: the one result.json was planned on)")
    export.add_argument("--force", action="store_true",
                        help="write a track that fails the audit (marked as failing), or over an "
                             "existing file")
    export.add_argument("--origin", default=None,
                        help="LAT,LON,ALT (deg, deg, m) of the local (0, 0) (default: the "
                             "scenario's [geo] origin)")
    export.add_argument("--altitude", type=float, default=None,
                        help="flight altitude, m above home (default: 100; for a scenario "
                             "imported from a .plan, the altitude of the mission's own items)")
    export.add_argument("--simplify", action="store_true",
                        help="merge straight-through waypoints (turn below 1e-4 rad), keeping S, T "
                             "and via points, when the audit still passes")
    export.add_argument("--fillet", action="store_true",
                        help="add the turn-radius fillets as intermediate points")
    export.add_argument("--frame", choices=("amsl", "relative", "terrain"), default="amsl",
                        help="a 3-D track's heights in a .plan or WPL file: amsl (QGC's "
                             "calculated above terrain), relative (above home: frame 3) or "
                             "terrain (above the terrain: MAVLink frame 10, QGC AltitudeMode 4; "
                             "refused where the terrain-following legs break a limit)")


def _import_args(command) -> None:
    """The `import` command's arguments."""
    imp = command("import", "turn a QGroundControl .plan, GeoJSON or KML airspace file into a scenario")
    imp.add_argument("file", help="QGroundControl .plan, .geojson or .kml")
    imp.add_argument("--out", required=True, help="scenario TOML to write")
    imp.add_argument("--start", default=None,
                     help="LAT,LON (deg) of S (default: the file's home or start point)")
    imp.add_argument("--goal", default=None,
                     help="LAT,LON (deg) of T (default: the file's last waypoint or goal point)")
    imp.add_argument("--margin", type=float, default=None, help="clearance margin, km (default: 0.1)")
    imp.add_argument("--segments", type=_int_at_least(2), default=None,
                     help="track segments (default: 20; with --dem, \"auto\": the planner "
                          "adds segments until the band holds)")
    imp.add_argument("--name", default=None, help="scenario name (default: the file name)")
    imp.add_argument("--dem", default=None, metavar="FILE",
                     help="plan in 3-D over this DEM (GeoTIFF, SRTM .hgt, .npz, a folder of "
                          "tiles, or 'auto': the SRTM tiles under the airspace from the folder "
                          "$HYBRID_PLANNER_DEM_DIR): adds [terrain] and [altitude]; the "
                          "mission's waypoints stay via points, each at the band's middle")
    imp.add_argument("--band", default="30-150", metavar="MIN-MAX",
                     help="with --dem: heights above the terrain, m (default 30-150)")
    imp.add_argument("--climb", type=float, default=None, metavar="DEG",
                     help="with --dem: climb and descent limit, degrees (default: none)")
    imp.add_argument("--no-via", action="store_true",
                     help="a .plan's intermediate waypoints are not via points: only the last "
                          "one is taken, as the goal (default: the track passes through them)")


def _replan_args(command) -> None:
    """The `replan` command's arguments."""
    rep = command("replan", "a new track from node K of a planned one, round pop-up threats or zones")
    rep.add_argument("result", help="result.json of the plan being flown")
    rep.add_argument("--at", type=_positive_int, required=True,
                     help="node the UAV is at (flying in from node K-1)")
    rep.add_argument("--add", default=None, help="TOML fragment with [[threats]] and/or [[zones]] "
                     "to add (default: none)")
    rep.add_argument("--remove", action="append", default=[], metavar="NAME",
                     help="name of a threat or zone to remove (repeatable; default: none)")
    rep.add_argument("--stage", default="refined", help="stage of the result being flown")
    rep.add_argument("--out", default="out/replan", help="output folder")


def _generate_args(command) -> None:
    """The `generate` command's arguments."""
    gen = command("generate", "write a seeded suite of random scenarios that have a flyable track")
    gen.add_argument("--count", type=_positive_int, default=20, help="scenarios")
    gen.add_argument("--seed", type=_seed, default=1, help="seed of the suite")
    gen.add_argument("--out", default="scenarios/generated", help="output folder")
    gen.add_argument("--zones", default=None, metavar="MIN-MAX",
                     help="also draw MIN to MAX polygon and circle zones per scenario, with "
                          "2-5 threats (default: threats only)")
    gen.add_argument("--terrain", action="store_true",
                     help="3-D scenarios over generated hills (a GeoTIFF beside each), 30-150 m "
                          "band, 12 deg climb limits")
    gen.add_argument("--radars", action="store_true",
                     help="with --terrain: line-of-sight radars whose discs close every way "
                          "while a certified track flies hidden from them (SPEC §8)")


def _keys_args(command) -> None:
    """The `keys` command's arguments."""
    keys = command("keys", "list the scenario file's keys: type, default, range and meaning")
    keys.add_argument("table", nargs="?", default=None,
                      help="one table (threats, zones, constraints, cost, planner, geo, "
                           "vehicle, terrain, altitude); default: all")


#: Each command's arguments, in the order `--help` lists the commands.
COMMAND_ARGS = (_plan_args, _compare_args, _batch_args, _audit_args, _export_args, _import_args,
                _replan_args, _generate_args, _keys_args)


def _parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = _Parser(prog="hybrid-planner", description=DESCRIPTION, epilog=EPILOG,
                formatter_class=_Help)
    p.add_argument("--version", action="version", version=f"hybrid-planner {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text, epilog=EPILOG,
                              formatter_class=_Help)

    for add in COMMAND_ARGS:
        add(command)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except InputError as exc:
        print(f"hybrid-planner: error: {exc.line()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hybrid-planner: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the environment, not the input: a full disk, a vanished folder
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"hybrid-planner: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug: one line, and the traceback on request
        if os.environ.get("HYBRID_PLANNER_DEBUG"):
            raise
        first = (str(exc).splitlines() or [""])[0][:300]
        print(f"hybrid-planner: internal error: {type(exc).__name__}: {first} (a bug; "
              "HYBRID_PLANNER_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 3


#: Commands whose process may end without the interpreter's teardown (no threads, child
#: processes or clusters of their own left to wind down: `plan`'s figure workers have ended
#: before it returns).
QUICK_EXIT = frozenset({"plan", "audit", "export", "import", "replan", "generate", "compare"})


class _ReaderMayLeave:
    """stdout for a reader that may leave early (`plan ... | head`): once the pipe is closed,
    further output is dropped, so the command finishes its work and keeps its own exit
    status instead of failing on a message nobody reads."""

    def __init__(self, stream) -> None:
        self._stream = stream
        self._gone = False

    def write(self, text: str) -> int:
        if not self._gone:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._gone = True
                self._silence()
        return len(text)

    def flush(self) -> None:
        if not self._gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone = True
                self._silence()

    def _silence(self) -> None:
        # Python flushes the original stream again at exit: point it at /dev/null.
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def run() -> None:
    """The console script: `main`, then, for most commands, a quick exit.

    Tearing down an interpreter that has cvxpy, CasADi and matplotlib loaded takes 0.2 s, a
    seventh of the `plan` command; by the time a command returns every file it wrote is closed
    and renamed into place, so only the standard streams need flushing.
    """
    argv = sys.argv[1:]
    sys.stdout = _ReaderMayLeave(sys.stdout)
    code = main(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    if command not in QUICK_EXIT:
        raise SystemExit(code)
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (BrokenPipeError, ValueError):  # a reader that left (`| head`), a closed stream
        pass  # the work is done and written; the exit status stays the command's
    os._exit(code)


def _cmd_plan(args: argparse.Namespace) -> int:
    from ..planning.pipeline import PlanSettings, plan
    from ..report.sidework import SideWork
    from ..report.plan_report import write_plan_report
    from ..report.waypoints import flight_time
    from ..interop.loading import load_scenario
    from ..io import check_output_dir
    from ..search import settings_for

    scenario = load_scenario(args.scenario)
    if not scenario.three_d and any(t.line_of_sight for t in scenario.threats):
        print("hybrid-planner: warning: antenna_agl is ignored without [terrain]: the radars "
              "are discs", file=sys.stderr)
    model = None
    if args.objective == "spso":  # another scenario is refused before anything is planned
        from ..studies.spso.compare import model_of

        model = model_of(scenario)
    check_output_dir(args.out)
    overrides = {"update": args.update} if args.update else {}
    convex = None
    if args.convex_terrain:
        from ..refine.convex import ConvexSettings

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
            from ..studies.spso.plan import mycost_plan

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


def _cmd_audit(args: argparse.Namespace) -> int:
    import dataclasses
    import math

    from ..io import check_output_dir, check_not_input, write_json, write_text
    from ..interop.loading import load_scenario
    from ..interop.trackio import audit_file, read_track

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


def _cmd_compare(args: argparse.Namespace) -> int:
    from ..studies.compare import run_compare

    return run_compare(args)


def _cmd_batch(args: argparse.Namespace) -> int:
    from ..studies.batch import run_batch_cli

    return run_batch_cli(args)


def _cmd_export(args: argparse.Namespace) -> int:
    from .commands.export import run_export_cli

    return run_export_cli(args)


def _cmd_keys(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..model.schema import describe
    from ..model.scenario import TABLES, Scenario

    if args.table is not None and args.table not in TABLES:
        raise InputError("keys", "table", f"unknown table {args.table!r} (one of "
                                          f"{', '.join(TABLES)})")
    if args.table is None:
        print("top level")
        for line in describe(Scenario, skip_kinds=("table", "tables")):
            print("  " + line)
    for name, cls in TABLES.items():
        if args.table in (None, name):
            print(f"[[{name}]]" if name in ("threats", "zones") else f"[{name}]")
            for line in describe(cls):
                print("  " + line)
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from ..studies.generate import MAX_COUNT, MAX_ZONES, write_suite
    from ..io import check_output_dir

    check_output_dir(args.out)
    zones = (0, 0)
    if args.zones:
        try:
            lo, hi = (int(v) for v in args.zones.split("-"))
        except ValueError:
            raise InputError("--zones", "", f"must be MIN-MAX, e.g. 10-30, got {args.zones!r}") from None
        if not 0 < lo <= hi:
            raise InputError("--zones", "", f"needs 0 < MIN <= MAX, got {args.zones!r}")
        if hi > MAX_ZONES:
            raise InputError("--zones", "", f"at most {MAX_ZONES} zones per scenario, got {hi}")
        zones = (lo, hi)
    if args.count > MAX_COUNT:
        raise InputError("--count", "", f"at most {MAX_COUNT:,} scenarios, got {args.count:,}")
    if args.terrain:
        if args.zones:
            raise InputError("--terrain", "", "cannot be combined with --zones yet")
        from ..studies.generate_terrain import write_terrain_suite

        paths = write_terrain_suite(args.out, args.count, args.seed, radars=args.radars)
        print(f"wrote {len(paths)} terrain scenarios (each with its DEM) to {args.out}")
        return 0
    if args.radars:
        raise InputError("--radars", "", "needs --terrain (line of sight is over a DEM)")
    paths = write_suite(args.out, args.count, args.seed, zones)
    print(f"wrote {len(paths)} scenarios to {args.out}")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from ..interop.geofiles import parse_latlon, read_airspace
    from ..io import check_not_input, check_output_file, write_text
    from ..model.scenario import scenario_to_toml

    check_output_file(args.out)
    start = parse_latlon(args.start, "--start") if args.start else None
    goal = parse_latlon(args.goal, "--goal") if args.goal else None
    check_not_input(args.out, [args.file])
    scenario = read_airspace(args.file, start, goal, args.margin, args.segments, args.name,
                             report=print, via=not args.no_via)
    text = scenario_to_toml(scenario)
    if args.dem:
        text = _with_terrain(scenario, args, text)
    write_text(args.out, text)
    fences = len(scenario.fences)
    print(f"wrote {args.out}: {len(scenario.zones) - fences} no-fly zones, {fences} geofences, "
          f"{len(scenario.threats)} threats; origin {scenario.geo.origin[0]:.6f}, "
          f"{scenario.geo.origin[1]:.6f}")
    return 0


#: A mission's home altitude further than this (m) from the DEM's height under it is named.
HOME_ALTITUDE_WARN_M = 10.0


def _with_terrain(scenario, args: argparse.Namespace, text: str) -> str:
    """The imported scenario over the DEM of --dem, checked (the DEM read) before it is
    written; the TOML names the DEM relative to the scenario file."""
    import math
    import os
    from dataclasses import replace
    from pathlib import Path

    from ..model.scenario import Altitude, TerrainSpec, check_geometry, scenario_to_toml
    from ..earth.terrain import terrain_of

    try:
        lo, hi = (float(v) for v in args.band.split("-"))
    except ValueError:
        raise InputError("--band", "", f"must be MIN-MAX metres, e.g. 30-150, got {args.band!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi <= 20000):
        raise InputError("--band", "", f"needs 0 <= MIN < MAX <= 20000, got {args.band!r}")
    climb = 90.0 if args.climb is None else args.climb
    if not 0 < climb <= 90:
        raise InputError("--climb", "", f"must be in (0, 90] degrees, got {args.climb!r}")
    if args.dem == "auto":  # the tiles under the airspace, from the local tile cache
        from ..earth.frame import Origin
        from ..earth.terrain.files import auto_dem

        dem = tuple(str(p) for p in auto_dem(args.file, Origin(*scenario.geo.origin),
                                             scenario.bounds, "--dem"))
    else:
        dem = Path(args.dem).resolve()
        if not (dem.is_file() or dem.is_dir()):
            raise InputError(args.dem, "--dem", "no such DEM file or folder of tiles")
        dem = str(dem)
    # The mission's waypoints stay via points; the planner chooses the segments (each leg's
    # count grows until it holds the band) unless --segments gives them.
    planner = scenario.planner if args.segments is not None else \
        replace(scenario.planner, auto_segments=True)
    s = replace(scenario, terrain=TerrainSpec(dem=dem), planner=planner,
                altitude=Altitude(min_agl=lo, max_agl=hi, max_climb_deg=climb,
                                  max_descent_deg=climb))
    check_geometry(s)
    terrain = terrain_of(s)  # a DEM that does not cover the airspace is refused here
    import numpy as np

    home_alt = scenario.geo.origin[2] if scenario.geo is not None else None
    if home_alt and scenario.mission:
        ground = float(terrain.height(np.array([scenario.start], float))[0])
        if abs(home_alt - ground) > HOME_ALTITUDE_WARN_M:
            print(f"--dem: the mission's home altitude {home_alt:,.1f} m AMSL is "
                  f"{abs(home_alt - ground):,.1f} m from the DEM's {ground:,.1f} m under it: "
                  "S is placed over the DEM's (start_agl above it)", file=sys.stderr)
    here = Path(args.out).resolve().parent
    # Relative to the scenario written; 'auto' as the tiles it found (they plan without the cache).
    rel = os.path.relpath(dem, here) if isinstance(dem, str) else \
        tuple(os.path.relpath(p, here) for p in dem)
    return scenario_to_toml(replace(s, terrain=TerrainSpec(dem=rel)))


def _history(data: dict, source: str, nodes):
    """The flight before a re-plan result's track (its `history`), or None."""
    from ..interop.trackio import whole_flight

    return whole_flight(data, source, nodes)[1]


def _cmd_replan(args: argparse.Namespace) -> int:
    from ..interop.geofiles import read_popups
    from ..io import check_output_dir
    from ..planning.planner import Planner
    from ..report.plan_report import write_replan_report
    from ..interop.trackio import read_result, scenario_from_result, stage_nodes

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


_COMMANDS = {"import": _cmd_import, "replan": _cmd_replan, "plan": _cmd_plan, "audit": _cmd_audit, "compare": _cmd_compare,
             "batch": _cmd_batch, "export": _cmd_export, "generate": _cmd_generate,
             "keys": _cmd_keys}
