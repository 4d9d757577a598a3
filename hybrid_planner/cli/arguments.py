"""Every command's options, in the order `--help` lists the commands: light (argparse only),
since the parser is built at every start-up; each command's work is in commands/."""

from __future__ import annotations

from ..registry import ALGORITHMS, EXPORT_FORMATS
from .options import int_at_least, non_negative_int, positive_int


def plan(command) -> None:
    """The `plan` command's arguments."""
    plan = command("plan", "plan a track and write result.json, report.html and report.md")
    plan.add_argument("scenario", nargs="?", help="scenario TOML, or a .plan / GeoJSON / KML "
                      "airspace file (default: the paper scenario)")
    plan.add_argument("--out", default="out/plan", help="output folder")
    plan.add_argument("--seed", type=non_negative_int, default=1,
                      help="random seed; the same seed gives the same plan")
    plan.add_argument("--objective", choices=("j", "spso"), default="j",
                      help="j: the paper's J (default); spso: finish on the SPSO benchmark's "
                           "MyCost, every stage's cost its MyCost (its scenario only)")
    plan.add_argument("--algorithm", choices=tuple(ALGORITHMS), default=None,
                      help="global search (default: the scenario's, gpso)")
    plan.add_argument("--update", choices=("printed", "standard"), default=None,
                      help="Gradient PSO's position update: eq. 7 as printed, or x + v "
                           "(default: printed)")
    plan.add_argument("--candidates", type=positive_int, default=None,
                      help="search candidates refined (default: the scenario's, 2)")
    plan.add_argument("--no-graph-seed", action="store_true",
                      help="refine the search's candidates only, not the bound's shortest path")
    plan.add_argument("--convex-terrain", action="store_true",
                      help="over terrain, the convex stage with the terrain linearised (a "
                           "lower J where the terrain shapes the track, about twice the time)")


def compare(command) -> None:
    """The `compare` command's arguments."""
    compare = command("compare", "Gradient PSO against PSO and GA: the paper's Table 2 and Fig. 4")
    compare.add_argument("scenario", nargs="?", help="scenario (default: the paper scenario)")
    compare.add_argument("--runs", type=positive_int, default=50, help="runs per algorithm")
    compare.add_argument("--seed", type=non_negative_int, default=1, help="seed of the first run")
    compare.add_argument("--out", default="out/compare", help="output folder")
    compare.add_argument("--algorithms", default="gpso,pso,ga",
                         help="comma list of " + ", ".join(ALGORITHMS))
    compare.add_argument("--update", choices=("printed", "standard"), default=None,
                         help="Gradient PSO's position update (default: printed)")
    compare.add_argument("--jobs", type=positive_int, default=1, help="worker processes")
    compare.add_argument("--objective", choices=("j", "spso"), default="j",
                         help="j: the paper's J (default); spso: the SPSO benchmark's MyCost "
                              "(algorithms spso, gpso, pso, ga, hybrid; its scenario only)")


def batch(command) -> None:
    """The `batch` command's arguments."""
    batch = command("batch", "many scenarios x algorithms x seeds, resumable, with summaries")
    batch.add_argument("scenarios", nargs="+", help="scenario files")
    batch.add_argument("--runs", type=positive_int, default=10, help="seeds per scenario and algorithm")
    batch.add_argument("--seed", type=non_negative_int, default=1, help="base seed")
    batch.add_argument("--algorithms", default="gpso,pso,ga",
                       help="comma list of " + ", ".join(ALGORITHMS))
    batch.add_argument("--jobs", type=positive_int, default=None,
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


def audit(command) -> None:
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


def export(command) -> None:
    """The `export` command's arguments."""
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


def import_(command) -> None:
    """The `import` command's arguments."""
    imp = command("import", "turn a QGroundControl .plan, GeoJSON or KML airspace file into a scenario")
    imp.add_argument("file", help="QGroundControl .plan, .geojson or .kml")
    imp.add_argument("--out", required=True, help="scenario TOML to write")
    imp.add_argument("--start", default=None,
                     help="LAT,LON (deg) of S (default: the file's home or start point)")
    imp.add_argument("--goal", default=None,
                     help="LAT,LON (deg) of T (default: the file's last waypoint or goal point)")
    imp.add_argument("--margin", type=float, default=None, help="clearance margin, km (default: 0.1)")
    imp.add_argument("--segments", type=int_at_least(2), default=None,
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


def replan(command) -> None:
    """The `replan` command's arguments."""
    rep = command("replan", "a new track from node K of a planned one, round pop-up threats or zones")
    rep.add_argument("result", help="result.json of the plan being flown")
    rep.add_argument("--at", type=positive_int, required=True,
                     help="node the UAV is at (flying in from node K-1)")
    rep.add_argument("--add", default=None, help="TOML fragment with [[threats]] and/or [[zones]] "
                     "to add (default: none)")
    rep.add_argument("--remove", action="append", default=[], metavar="NAME",
                     help="name of a threat or zone to remove (repeatable; default: none)")
    rep.add_argument("--stage", default="refined", help="stage of the result being flown")
    rep.add_argument("--out", default="out/replan", help="output folder")


def generate(command) -> None:
    """The `generate` command's arguments."""
    gen = command("generate", "write a seeded suite of random scenarios that have a flyable track")
    gen.add_argument("--count", type=positive_int, default=20, help="scenarios")
    gen.add_argument("--seed", type=non_negative_int, default=1, help="seed of the suite")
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


def keys(command) -> None:
    """The `keys` command's arguments."""
    keys = command("keys", "list the scenario file's keys: type, default, range and meaning")
    keys.add_argument("table", nargs="?", default=None,
                      help="one table (threats, zones, constraints, cost, planner, geo, "
                           "vehicle, terrain, altitude); default: all")


#: Command name -> the function that adds its options (`import` is a keyword of Python).
ARGUMENTS = {"plan": plan, "compare": compare, "batch": batch, "audit": audit, "export": export,
             "import": import_, "replan": replan, "generate": generate, "keys": keys}
