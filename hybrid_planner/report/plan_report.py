"""The plan report: headline, map, stage comparison, audit per stage, figures, settings."""

from __future__ import annotations

import json
import math
import platform
from dataclasses import asdict
from importlib import metadata
from pathlib import Path

import numpy as np

from ..checks.audit import audit_track
from ..io import write_json, write_text
from ..planning.pipeline import result_json
from ..space import kernel
from ..status import Status
from .document import Details, Document, Figure, Heading, Para, Table
from .sidework import draw as draw_here
from .waypoints import clock, csv_text, flight_time, table_rows, turn_text, waypoints

PACKAGES = ("hybrid_planner", "numpy", "scipy", "shapely", "cvxpy", "clarabel", "casadi",
            "matplotlib")


def versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "fitness kernel": kernel.NAME}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _f(x: float | None, digits: int = 1) -> str:
    if x is None:
        return "–"
    return f"{x:,.{digits}f}"


def _altitude_table(sc, stage) -> Table:
    """Per segment: exact lowest and highest height above the terrain and where, the climb,
    and what QGroundControl's 30 m sampling sees (it can miss a ridge between samples)."""
    alt = sc.altitude
    rows, bad = [], set()
    for i, r in enumerate(stage.audit.altitudes):
        ok = alt.min_agl - 1e-3 <= r.lowest_agl and r.highest_agl <= alt.max_agl + 1e-3 and \
            -alt.descent_limit_deg - 1e-4 <= r.climb_deg <= alt.climb_limit_deg + 1e-4
        speed = sc.vehicle.cruise_speed  # the vertical speed, where the speed is known
        rate = [f"{speed * math.sin(math.radians(r.climb_deg)):+.2f}"] if speed else []
        rows.append([str(r.segment), f"{r.lowest_agl:.2f}", f"{r.lowest_at_km:.3f}",
                     f"{r.highest_agl:.2f}", f"{r.highest_at_km:.3f}", f"{r.climb_deg:+.2f}",
                     *rate,
                     f"{r.qgc_lowest_agl:.2f}", "yes" if r.qgc_lowest_agl >= 0 else "**collision**",
                     "yes" if ok else "**no**"])
        if not ok:
            bad.add(i)
    return Table(["segment", "lowest AGL m (exact)", "at km", "highest AGL m", "at km",
                  "climb °", *(["climb m/s"] if sc.vehicle.cruise_speed else []),
                  "QGC 30 m lowest AGL m", "QGC check", "band and climb held"], rows, bad)


def build(result, draw=draw_here) -> Document:
    """The report of a plan; `draw(name, *args)` draws the figure `report.figures.name`
    (here by default, or in SideWork's workers while the tables are built)."""
    doc = Document(f"hybrid_planner report: {result.scenario.name} (seed {result.seed})")
    _summary(doc, result)
    wps = waypoints(result.scenario, result.final.nodes, _first(result))
    _map_and_profile(doc, result, draw, wps)
    _waypoint_table(doc, result.scenario, wps)
    _stage_comparison(doc, result)
    _candidates(doc, result)
    _constraint_audit(doc, result)
    _figures(doc, result, draw)
    _settings(doc, result)
    return doc


def _objective(result) -> str:
    """What the report calls the plan's cost."""
    return "MyCost" if result.objective == "spso" else "J"


def _summary(doc: Document, result) -> None:
    """The verdict, the corners, the headline table and the plan's notes."""
    sc = result.scenario
    final = result.final
    best = min((s for s in result.stages if s.audit.passed and s.status is not Status.SKIPPED),
               key=lambda s: s.cost, default=None)
    gap = result.gap
    verdict = ("**Flyable**: the final track passes every constraint of the audit."
               if final.audit.passed else
               "**Not flyable**: the final track fails the audit (see the failures below).")
    doc.add(Para(verdict, "ok" if final.audit.passed else "bad"))
    r = sc.vehicle.min_turn_radius
    if r > 0:
        doc.add(Para(f"Corners at the vehicle's turn radius {r:g} km: " + (
            "every fillet fits its segments and clears every threat, zone and fence by the margin."
            if final.audit.flyable else
            "**not all flyable** (see corner_fit / fillet_clearance below)."),
            "ok" if final.audit.flyable else "bad"))
    lb = result.lower_bound
    fly = flight_time(sc, final.audit.track_length)
    speed = sc.vehicle.cruise_speed
    # Who flies it reads length and time first; J and the bound are the planner's measures.
    J = _objective(result)
    doc.add(Table(["track length", "flight time", "refined J" if J == "J" else "final MyCost",
                   "lower bound", "certified gap",
                   "final status", "best passing stage", "scenario", "seed", "planning time"],
                  [[f"{final.audit.track_length:,.1f} km",
                    f"{fly} at {speed:g} m/s ({speed_source(sc)})" if fly
                    else "– (no cruise speed: [vehicle] cruise_speed, or QGC cruiseSpeed)",
                    _f(final.cost), _f(lb.cost) if lb else "–",
                    f"{gap:.3%}" if gap is not None else "–", final.status.value,
                    f"{best.name} ({J} {best.cost:,.1f})" if best else "none",
                    sc.name, str(result.seed), f"{result.seconds:.2f} s"]]))
    for note in result.notes:
        doc.add(Para(note))


def _map_and_profile(doc: Document, result, draw, wps) -> None:
    """The map (with the waypoints' hover text) and, over terrain, the elevation profile."""
    sc = result.scenario
    final = result.final
    lb = result.lower_bound
    tips = [f"{w.name}" + (f"  {w.lat:.6f}°, {w.lon:.6f}°" if w.lat is not None else "")
            + f"  x {w.x:.2f} km, y {w.y:.2f} km" + (f"  leg {w.leg:.2f} km" if w.leg else "")
            + ("" if w.bearing is None else f"  bearing {w.bearing:05.1f}°")
            + f"  turn {turn_text(w.turn)}°  to go {w.to_go:.1f} km"
            + (f"  {w.amsl:.1f} m AMSL, {w.agl:.1f} m AGL" if sc.three_d else "")
            + ("" if not sc.three_d or w.climb is None else f", climb {w.climb:+.2f}°")
            + (f"  ETA {clock(w.eta)}" if w.eta is not None else "") for w in wps]
    doc.add(Figure("map", draw("track_map", sc, result.stages,
                               lb.path if lb is not None else None, tips),
                   "Threat discs and zones (dotted: clearance margin), the track of each stage, "
                   "closest approaches of the final track (grey lines) and the bound's shortest "
                   "path; with a geographic origin, meridians and parallels in degrees.",
                   interactive=True))
    if sc.three_d:
        doc.add(Heading("Elevation profile of the final track"))
        heights = [f"{w.name}  {w.amsl:.1f} m AMSL, {w.agl:.1f} m above the terrain"
                   + ("" if w.climb is None else f", climb {w.climb:+.2f}°")
                   + f", to go {w.to_go:.2f} km" for w in wps]
        doc.add(Figure("profile", draw("elevation_profile", sc, final, heights),
                       "Terrain under the final track (the DEM's bilinear surface), the track and "
                       "the altitude band above the terrain; the lowest height above the terrain "
                       "is marked. Heights are exact for every point of every segment.",
                       interactive=True))
        doc.add(_altitude_table(sc, final))
        doc.add(Para(f"Judged {final.audit.terrain}."))


def _waypoint_table(doc: Document, sc, wps) -> None:
    """The final track's waypoints."""
    speed = sc.vehicle.cruise_speed
    doc.add(Heading("Waypoints of the final track"))
    geo = "true bearing (WGS84)" if sc.geo is not None else "grid bearing"
    doc.add(Table(["WP", "lat °", "lon °", "x km", "y km", "leg km", f"{geo} °", "turn °",
                   "to go km", "ETA h:mm:ss"]
                  + (["AMSL m", "AGL m", "climb °"] if sc.three_d else [])
                  + (["hidden margin m"] if wps and wps[0].hidden is not None else []),
                  table_rows(wps)))
    doc.add(Para("Also in `waypoints.csv` beside this report. Bearings are those of the leg that "
                 "leaves the waypoint; turns are L(eft) or R(ight); ETA from S at the cruise "
                 "speed" + (f" ({speed:g} m/s)." if speed else " (set `[vehicle] cruise_speed`, "
                                                           "m/s, to get one).")
                 + ("" if sc.geo is not None else " No `[geo] origin`: no latitudes or longitudes.")))


def _stage_comparison(doc: Document, result) -> None:
    """Every stage's costs, checks and time side by side."""
    J = _objective(result)
    doc.add(Heading("Stage comparison"))
    rows, bad = [], set()
    for i, s in enumerate(result.stages):
        a = s.audit
        rows.append([s.name, _f(s.cost), _f(s.length_cost), _f(s.threat_cost), _f(s.exposure),
                     _f(a.track_length), _f(a.min_segment_length), _f(a.max_turn_angle_deg, 2),
                     _f(a.min_clearance, 4), "yes" if s.feasible else "no",
                     "yes" if a.passed else "**no**", f"{s.seconds:.3f}",
                     str(s.evaluations or s.iterations), s.status.value])
        if not a.passed:
            bad.add(i)
    doc.add(Table(["stage", J, "length part", "threat part (eq. 4)" if J == "J" else "threat part (J2)",
                   "exact exposure",
                   "track length", "min segment", "max turn °", "min clearance", "g(γ)=0",
                   "audit passed", "seconds", "evals / iters", "status"], rows, bad))
    doc.add(Para("Refined from: " + "; ".join(f"{s.name} — {s.message}" for s in result.stages[1:])
                 + ". Seconds of the convex and refined stages add up all candidates."))
    doc.add(Para(("MyCost is the SPSO benchmark's cost (5 J1 + J2 + 10 J3 + J4); its length "
                  "part is 5 J1, its threat part J2. " if J != "J" else "")
                 + "J is the paper's cost (eqs 2–4); the threat part samples each segment at "
                 "three points, the exact exposure integrates K/d⁴ along it. `g(γ)=0` is the "
                 "paper's flight-constraint test; 'audit passed' adds the clearance margin, "
                 "everything checked to 1e-6 from the nodes alone."))


def _candidates(doc: Document, result) -> None:
    """The candidates refined and how each ended."""
    if result.candidates:
        doc.add(Heading("Candidates refined"))
        doc.add(Table(["#", "source", "homotopy class", "coarse J", "convex J", "refined J",
                       "refined status", "passed"],
                      [[str(i) + (" (winner)" if i == result.winner else ""), c.source,
                        " ".join(str(v) for v in c.signature), _f(c.coarse.cost),
                        _f(c.convex.cost) if c.convex else "–",
                        _f(c.refined.cost) if c.refined else "–",
                        c.refined.status.value if c.refined else "–",
                        "yes" if c.refined and c.refined.audit.passed else "no"]
                       for i, c in enumerate(result.candidates)]))


def _constraint_audit(doc: Document, result) -> None:
    """Each stage's failures, tightest passing checks and all its checks."""
    doc.add(Heading("Constraint audit"))
    for s in result.stages:
        a = s.audit
        fails = a.failures()
        doc.add(Heading(f"{s.name}: {'passed' if a.passed else f'{len(fails)} failure(s)'}", 3))
        if a.blind_crossings:
            doc.add(Para("Crossings the paper's 3-point rule does not see: "
                         + ", ".join(a.blind_crossings) + ".", "bad"))
        header = ["constraint", "instance", "value", "limit", "margin", "pass"]

        def rows(checks):
            return [[c.constraint, c.item, f"{c.value:.6g}", f"{c.limit:.6g}", f"{c.margin:.6g}",
                     "yes" if c.passed else "**no**"] for c in checks]

        if fails:
            doc.add(Table(header, rows(fails), set(range(len(fails)))))
        passing = [c for c in a.checks if c.passed]
        tightest = {}
        for c in passing:
            tightest.setdefault(c.constraint, c)
        doc.add(Para("Tightest passing instance of each constraint: " + "; ".join(
            f"{k} {c.item} (margin {c.margin:.4g})" for k, c in tightest.items()) + "."))
        doc.add(Details(f"All {len(passing)} passing checks of the {s.name} stage",
                        Table(header, rows(passing))))


def _figures(doc: Document, result, draw) -> None:
    """The per-stage figures."""
    sc = result.scenario
    doc.add(Heading("Figures"))
    doc.add(Figure("turns", draw("turn_angles", sc, result.stages),
                   "Turn angle per node against the limit."),
            Figure("segments", draw("segment_lengths", sc, result.stages),
                   "Segment lengths against l_min."),
            Figure("clearance", draw("clearance", sc, result.stages),
                   "Smallest clearance to each threat and zone per stage, linear up to a few "
                   "margins (violations labelled with their value), logarithmic above."),
            Figure("convergence", draw("convergence", result.search.history,
                                       result.search.convergence_generation,
                                       f"{result.search.algorithm} best so far"),
                   "Coarse search convergence: best fitness F so far, relative to the final best "
                   "(floored at 1e-7)."))


def _settings(doc: Document, result) -> None:
    """How to rerun the plan: search, settings, versions, the scenario."""
    sc = result.scenario
    doc.add(Heading("Settings and versions"))
    s = result.search
    settings = result.settings
    terrain_convex = sc.three_d and settings.convex is not None and settings.convex.terrain
    doc.add(Para(f"Search: {s.algorithm}, {s.evaluations} evaluations, {s.generations} "
                 f"generations, converged (within 0.1% of its final best) at generation "
                 f"{s.convergence_generation}; rerun with `hybrid-planner plan "
                 f"{'' if sc.source in ('', 'paper.toml') else sc.source + ' '}--seed {result.seed}"
                 f"{' --convex-terrain' if terrain_convex else ''}`."))
    doc.add(Table(["setting", "value"],
                  [[k, str(v)] for k, v in (asdict(settings.search) if settings.search
                                            else {}).items()]
                  + [["candidates", str(settings.candidates or sc.planner.candidates)],
                     ["graph seed", str(settings.graph_seed)]]
                  + ([["convex stage", "terrain linearised (refine/convex3d.py)" if terrain_convex
                       else "2-D, its track lifted by the exact profile"]] if sc.three_d else [])))
    doc.add(Table(["package", "version"], [[k, v] for k, v in versions().items()]))
    doc.add(Para("Scenario echo: `" + json.dumps(sc.to_dict(), default=list) + "`"))


def speed_source(sc) -> str:
    """Where the cruise speed comes from: the mission file's cruiseSpeed, or [vehicle]."""
    if sc.mission:
        given = json.loads(sc.mission).get("cruiseSpeed")
        if isinstance(given, (int, float)) and float(given) == sc.vehicle.cruise_speed:
            return "the mission's cruiseSpeed"
    return "[vehicle] cruise_speed"


def _first(result) -> int:
    """The number of the first waypoint: a re-plan goes on from the node the UAV is at."""
    return len(result.flown) - 1 if result.flown is not None else 0


def write_replan_report(result, old_nodes, out_dir: str | Path, popups=(),
                        draw=draw_here) -> list[Path]:
    """The report of a re-plan: the plan report of the new track, opened by a comparison
    of the previous and new tracks (map with both, the flown part marked)."""
    out = Path(out_dir)
    doc = build(result, draw)
    old = np.asarray(old_nodes, float)
    k = len(result.flown) - 1 if result.flown is not None else 0
    old_rest = float(np.linalg.norm(np.diff(old[k:], axis=0), axis=1).sum())
    new_len = result.final.audit.track_length

    # The rest of the previous track, judged against the new airspace from the UAV's position.
    before = audit_track(result.scenario, old[k:])
    first = next(iter(before.failures()), None)
    verdict = "yes" if before.passed else f"**no** ({first.constraint} at {first.item})"
    head = [Heading("Re-plan: previous and new track"),
            Table(["", "from the UAV's position to T", "passes the audit now"],
                  [["previous track", f"{old_rest:,.1f} km", verdict],
                   ["new track", f"{new_len:,.1f} km ({new_len / old_rest - 1:+.1%})",
                    "yes" if result.final.audit.passed else "**no**"]]),
            Figure("replan", draw("replan_map", result.scenario, old, result.flown,
                                  result.final.nodes, popups),
                   "The previous track (grey), the part flown (black), the new track (red) from "
                   "the UAV's position; new obstacles in deeper pink.")]
    doc.blocks[3:3] = head  # after the headline, before the map
    data = result_json(result)
    data["previous_nodes"] = old.tolist()
    return _write(doc, result, out, data)


def write_plan_report(result, out_dir: str | Path, draw=draw_here) -> list[Path]:
    """Write result.json, report.md, report.html, waypoints.csv and the figures into out_dir
    (`draw`: see `build`)."""
    return _write(build(result, draw), result, Path(out_dir), result_json(result))


def _write(doc: Document, result, out: Path, data: dict) -> list[Path]:
    doc.settle()
    paths = []
    for fig in doc.figures():
        write_text(out / f"{fig.name}.svg", fig.svg)
        paths.append(out / f"{fig.name}.svg")
    write_text(out / "report.md", doc.markdown())
    write_text(out / "report.html", doc.html())
    write_text(out / "waypoints.csv",
               csv_text(waypoints(result.scenario, result.final.nodes, _first(result))))
    write_json(out / "result.json", data)
    return paths + [out / "report.md", out / "report.html", out / "waypoints.csv",
                    out / "result.json"]
