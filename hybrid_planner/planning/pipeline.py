"""plan(): the one place that knows the stage order and the fallbacks.

coarse search -> k candidates of distinct homotopy classes -> convex stage -> NLP stage, each
candidate audited independently; the best candidate that passes wins. A stage that fails
carries the best earlier passing track, with status FALLBACK and the reason.
"""

from __future__ import annotations

import functools
import math
import numbers
import time
from dataclasses import replace
from importlib import import_module

import numpy as np

from .. import __version__
from ..checks.audit import ALTITUDE_CHECKS
from ..geometry import winding_numbers
from ..geometry.masking import as_discs, for_planning, seen_end
from ..geometry.simplify import simplified
from ..model.scenario import Scenario, zone_shapes
from ..objective.cost import CostModel
from ..refine.bound import lower_bound
from ..refine.common import RefineProblem, StageResult
from ..refine.gates import open_gates
from ..refine.links import chord_seed, chords_needed
from ..refine.terrain_seed import CELLS_ACROSS, LEVELS, terrain_seed
from ..refine.turn_seed import first_turn, turn_seed
from ..registry import REFINE_STAGES
from ..search import SearchResult, run_search, settings_for
from ..space import kernel, nodes as layout
from ..space.track import make_encoding, resample
from ..status import Status
from .results import Candidate, PlanResult, PlanSettings, Stage, judged_stage as _stage
from .via import plan_via

#: A candidate whose convex J exceeds the best refined J by more than this share skips the NLP.
NLP_SKIP_GAP = 0.01
#: Iterations the last stage may spend repairing a candidate no earlier stage made flyable,
#: once another candidate is polished and flyable (over terrain, for the whole stage).
#: Measured on the 40 generated scenarios, the paper's and Zurich (seeds 1, 2): such repairs
#: that succeeded took 11-19 iterations; every other one ran to the limit (300 a round) and
#: failed, up to 1 s each, and a coast with S in a bay spent 4.9 s of its 7 s there. Measured
#: again with 40 (2026-12-25) over the 40 scenarios, the 28 generated terrain and masking
#: scenarios and Jacksboro (seeds 1-2) and bench_shapes.py's zones (seeds 1-3): the 8
#: repairs that succeeded took 11-19 iterations, the 35 that failed 36-40.
REPAIR_ITERATIONS = 25
#: A 2-D candidate no earlier stage made flyable is not repaired at all, once another
#: candidate is polished and flyable, where its track misses its clearances by more than
#: this share of |T - S| (the audit's failed clearance margins summed, km). Measured
#: (2026-12-25, the 40 generated scenarios, seeds 1-2): the 8 repairs that succeeded started
#: at most 0.49% short, the 13 that failed 0.55-6.7%; in bench_shapes.py's bays (the spiral
#: and the fractals, seeds 1-3) the 18 that failed started 3.0-11.1% short.
REPAIR_REACH = 0.02


def pick_candidates(search: SearchResult, encoding, model: CostModel, k: int
                    ) -> list[tuple[tuple[int, ...], np.ndarray]]:
    """The best track of each of the k best homotopy classes in the search's final memory."""
    xs = np.vstack([search.x[None], search.population])
    fit = np.concatenate([[search.fitness], search.population_fitness])
    tracks = encoding.decode(xs)
    points = model.signature_points
    signatures = winding_numbers(np.ascontiguousarray(tracks[..., :2]), points) if len(points) \
        else np.zeros((len(xs), 0), int)
    out, seen = [], set()
    for i in np.argsort(fit, kind="stable"):
        sig = tuple(int(v) for v in signatures[i])
        if sig in seen:
            continue
        seen.add(sig)
        out.append((sig, tracks[i]))
        if len(out) == k:
            break
    return out


def whole(value, name: str, lo: int = 0) -> int:
    """An integer argument (numpy integers too), or a TypeError / ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    if int(value) < lo:
        raise ValueError(f"{name} must be >= {lo}, got {int(value)}")
    return int(value)


def checked_call(scenario, seed, settings) -> int:
    """The library's own arguments checked before any work: the seed as an int."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario must be a Scenario (hp.load_scenario), got "
                        f"{type(scenario).__name__}")
    if not isinstance(settings, PlanSettings):
        raise TypeError(f"settings must be a PlanSettings, got {type(settings).__name__}")
    zone_shapes(scenario)  # a Scenario built in code has met no reader's checks
    return whole(seed, "seed")


def plan(scenario: Scenario, seed: int = 1, settings: PlanSettings = PlanSettings(),
         initial_tracks=(), solvers=None) -> PlanResult:
    """Plan a track: coarse search, then convex and NLP refinement of several candidates.

    Parameters
    ----------
    scenario : Scenario
    seed : int
        Fixes every random draw: the same seed gives the same plan.
    settings : PlanSettings
        ``global_search="none"`` skips the swarm and refines ``initial_tracks`` and the
        bound's shortest path only.
    initial_tracks : sequence of (m+1, 2) arrays
        Warm starts from S to T, refined as candidates beside the search's (resampled to the
        scenario's segment count when they have another).
    solvers : hybrid_planner.refine.solvers.SolverCache, optional
        Where built solvers are kept (a Planner passes its own; default: shared by the process).

    Examples
    --------
    >>> import hybrid_planner as hp
    >>> res = hp.plan(hp.load_scenario(), seed=1)
    >>> res.final.audit.passed
    True
    """
    seed = checked_call(scenario, seed, settings)
    if scenario.planner.auto_segments and not scenario.via:
        return _auto_segments(scenario, seed, settings, initial_tracks, solvers)
    if scenario.via:  # one leg per pair of fixed points (via.py), each planned as below
        return plan_via(scenario, seed, settings,
                        lambda leg, s, st, warm: plan(leg, s, st, warm, solvers=solvers),
                        initial_tracks, solvers)
    t0 = time.perf_counter()
    # The stages plan round outer simplifications of large polygons; audits judge the
    # scenario as given, the bound an inner simplification (geometry/simplify.py).
    # Where max_seen_km lets the track be seen and the viewsheds close every hidden way, a
    # gate is cut along the least-exposed way, which is also one more start.
    work, exposed, gate_note = open_gates(scenario, for_planning(scenario))
    work = simplified(work, "plan")
    model = CostModel.from_scenario(work)
    settings = replace(settings, search=settings.search or settings_for(scenario),
                       candidates=settings.candidates or scenario.planner.candidates)
    n = scenario.planner.segments
    warm = [np.asarray(t, float) if len(t) == n + 1 else resample(np.asarray(t, float), n)
            for t in [*initial_tracks, *([exposed] if exposed is not None else [])]]
    search, coarse = run_coarse(scenario, work, model, settings, seed, warm)
    hopeless = seen_end(scenario)  # an end a line-of-sight radar sees: proven, no refinement
    if not settings.refine or hopeless:
        return PlanResult(scenario, seed, (coarse,), None, search, (), 0, settings,
                          time.perf_counter() - t0, (hopeless,) if hopeless else ())

    t_bound = time.perf_counter()
    bound = lower_bound(simplified(scenario, "bound"))
    bound_seconds = time.perf_counter() - t_bound
    problem = RefineProblem.from_scenario(work, solvers)
    seeds = gather_candidates(scenario, work, settings, search, model, problem, bound, warm)
    candidates, finer_note = _refine_all(scenario, model, problem, settings, seeds, bound)
    winner, stages, notes = choose_final(candidates, coarse)
    if finer_note and not stages[-1].audit.flyable:
        notes.append(finer_note)
    notes.append(f"Lower bound computed in {bound_seconds:.3f} s.")
    notes += _disc_reference(scenario, stages[-1])
    notes += _too_few_segments(scenario, stages[-1], bound)
    notes += _too_many_segments(scenario, stages[-1])
    if gate_note:
        notes.append(gate_note)
    return PlanResult(scenario, seed, stages, bound, search, tuple(candidates), winner, settings,
                      time.perf_counter() - t0, tuple(notes))


def _refine_all(scenario: Scenario, model: CostModel, problem, settings: PlanSettings, seeds,
                bound) -> tuple[list[Candidate], str]:
    """Every candidate through the refinement stages, with the rescues: before the last
    stage, when none is flyable yet, one more candidate (in 2-D the clear chords of the way
    round, whose polish then sets the bar and the repair budget for the rest; over terrain
    with line-of-sight radars the track laid on a finer (cell, altitude) graph, polished
    first for the same reason); after it, when none passes, the bound's shortest path where
    the swarm's class stood in for it, and over terrain the finer graph's track if it was not
    asked yet. Returns the candidates and what the finer graph found ("" when not asked)."""
    finer = _FinerGraph(scenario, settings, model, problem)

    def rescue():
        if not scenario.three_d:
            return _chord_rescue(scenario, settings, model, bound)
        # With line-of-sight radars the viewsheds cut the band finer than the seed's cells
        # see: a pop-up radar's re-plan over Jacksboro, where every other track failed, took
        # 4.5-5.4 s with the finer graph after the NLP and 2.5 s with it first. Discs keep it
        # for after the NLP: a pop-up disc's re-plan passes without it (1.9 s; 3.7 s first).
        return finer.seed() if scenario.sight_radars else None

    candidates = run_stages(scenario, model, problem, settings, seeds, rescue=rescue)
    extra = _graph_rescue(scenario, settings, model, bound, seeds, candidates)
    if extra is not None:
        candidates += run_stages(scenario, model, problem, settings, [extra])
    if not _finer_graph_wanted(scenario, settings, candidates):
        return candidates, ""
    if not finer.asked:
        laid = finer.seed()
        if laid is not None:
            candidates += run_stages(scenario, model, problem, settings, [laid])
    if finer.laid is None:
        # Not proof: Jacksboro with an 80-120 m band finds no way on it at 24 segments, and
        # passes at 96 ("auto").
        return candidates, (f"No track passes, and {finer.how} finds no way from S to T "
                            "either. Its states hold the band over a whole cell, so this is "
                            "evidence, not proof, that none exists: more segments ([planner] "
                            "segments, or \"auto\"), a wider band, a gentler climb limit or "
                            "more length (max_track_length) may let one through.")
    at = next(i for i, c in enumerate(candidates) if c.source == FINER_SOURCE)
    return candidates, (f"No track passes: {finer.how} finds a way from S to T (candidate "
                        f"{at}), but the refinement did not make it pass; more segments "
                        "([planner] segments) may.")


#: The finer graph's candidate, by its source.
FINER_SOURCE = "terrain, finer graph"


class _FinerGraph:
    """The terrain seed on a finer (cell, altitude) graph, laid at most once a plan."""

    def __init__(self, scenario: Scenario, settings: PlanSettings, model: CostModel, problem):
        self.scenario, self.settings, self.model, self.problem = scenario, settings, model, problem
        self.asked, self.laid = False, None
        self.cells, self.levels = round(CELLS_ACROSS * FINER), round(LEVELS * FINER)
        self.how = (f"a finer (cell, altitude) graph (up to {self.cells} cells along S-T, "
                    f"{self.levels} altitude levels across the band, straight legs between "
                    f"neighbouring cells within the climb limits)")

    def seed(self):
        """(source, class, nodes) of its track, None where it finds no way (or is not for
        this plan: 2-D, or the graph seeds are off)."""
        if self.asked or not (self.scenario.three_d and self.settings.graph_seed):
            return None
        self.asked = True
        p = self.problem
        nodes = terrain_seed(p.scenario, p.terrain, p.pieces, p.clearance,
                             cells_across=self.cells, levels=self.levels,
                             max_cells=FINER_MAX_CELLS)
        if nodes is not None:
            self.laid = (FINER_SOURCE, _signature(self.model, nodes), nodes)
        return self.laid


#: Over terrain, when no candidate passes, the terrain seed again on a graph this many times
#: finer in cells along S-T and in altitude levels, its cells over the bounds at most
#: FINER_MAX_CELLS: the graph grows with cells times levels (Jacksboro: 58,000 cells of 6
#: levels took 0.64 s and 199 MB at its peak, measured with tracemalloc; twice as fine each
#: way, 590 MB).
FINER = 1.5
FINER_MAX_CELLS = 60_000


def _finer_graph_wanted(scenario: Scenario, settings: PlanSettings, candidates) -> bool:
    return bool(scenario.three_d and settings.graph_seed
                and not any(st.audit.flyable for c in candidates for st in c.stages.values()))


#: `segments = "auto"`: each try has this many times the segments of the one before, up to
#: AUTO_CEILING; the first plan that passes the audit is kept.
AUTO_GROWTH = 1.5
AUTO_CEILING = 96


def _auto_segments(scenario: Scenario, seed: int, settings: PlanSettings, initial_tracks,
                   solvers) -> PlanResult:
    """The plan with the fewest segments (from the scenario's, or in 2-D the clear chords
    the way round takes if more, growing by AUTO_GROWTH up to AUTO_CEILING) that passes the
    audit; the last try where none does. A leg that cannot hold a narrow band over rough
    terrain with n straight segments may with more, and so may a winding way out."""
    n, tried, res = scenario.planner.segments, [], None
    t0 = time.perf_counter()
    if not scenario.three_d:  # no fewer than the way round takes in clear chords
        n = min(max(n, chords_needed(scenario) or 0), AUTO_CEILING)
    while True:
        fixed = replace(scenario, planner=replace(scenario.planner, segments=n,
                                                  auto_segments=False))
        res = plan(fixed, seed, settings, initial_tracks, solvers)
        tried.append(n)
        if res.final.audit.flyable or n >= AUTO_CEILING:
            break
        n = min(int(math.ceil(n * AUTO_GROWTH)), AUTO_CEILING)
    verdict = "passes" if res.final.audit.flyable else f"fails at the ceiling {AUTO_CEILING}"
    note = (f"Segments chosen by the planner (segments = \"auto\"): tried "
            f"{', '.join(map(str, tried))}; {n} {verdict}.")
    return replace(res, notes=(note, *res.notes), seconds=time.perf_counter() - t0)


def _graph_rescue(scenario: Scenario, settings: PlanSettings, model: CostModel, bound, seeds,
                  candidates):
    """The bound's shortest path as one more candidate when none passes and it was left out
    (its homotopy class was the swarm's): inside a U-shaped fence every track has the one
    class, and a swarm track that zigzags across the U's arms can leave the NLP at its
    iteration limit where the shortest path plans at once. None otherwise."""
    if scenario.three_d or not settings.graph_seed or not np.isfinite(bound.length):
        return None
    if any(s[0] == "graph" for s in seeds):
        return None
    if any(st.audit.flyable for c in candidates for st in c.stages.values()):
        return None
    nodes = resample(bound.path, scenario.planner.segments)
    return ("graph", _signature(model, nodes), nodes)


def _chord_rescue(scenario: Scenario, settings: PlanSettings, model: CostModel, bound):
    """In 2-D, a start that keeps the margin and the turn limit, walked by clear chords along
    the shortest way round (refine/links.py), asked for when no candidate is flyable before
    the last stage. Where the way out winds (S inside a spiral), the resampled shortest path
    and the swarm's tracks cut its corners and the solvers do not find their way back; this
    start is flyable as it is. None over terrain or where the walk needs more segments."""
    if scenario.three_d or not settings.graph_seed or not np.isfinite(bound.length):
        return None

    nodes = chord_seed(scenario, scenario.planner.segments)
    return None if nodes is None else ("chords", _signature(model, nodes), nodes)


def _too_many_segments(scenario: Scenario, final: Stage) -> list[str]:
    """Where a plan fails on segments shorter than min_segment_length and its segments at
    that length add up to more than the way S-T: what would let it fly."""
    short = [c for c in final.audit.failures() if c.constraint == "min_segment_length"]
    c, n = scenario.constraints, scenario.planner.segments
    direct = float(np.hypot(*np.subtract(scenario.goal, scenario.start)[:2]))
    if final.audit.flyable or not short or n * c.min_segment_length <= direct:
        return []
    most = int(direct // c.min_segment_length)
    fix = (f"fewer segments ([planner] segments = {most} or fewer lets a straight track hold "
           "it) or a shorter min_segment_length" if most >= 1 else
           "a min_segment_length below the straight way itself")
    return [f"{len(short)} segments are shorter than min_segment_length: {n} segments of at "
            f"least {c.min_segment_length:g} km add up to {n * c.min_segment_length:g} km, "
            f"{n * c.min_segment_length / direct:.1f}x the straight way S-T ({direct:.3g} "
            f"km), so the track must fold up to fit. {fix[0].upper() + fix[1:]} may let it "
            "fly."]


def _too_few_segments(scenario: Scenario, final: Stage, bound) -> list[str]:
    """Where a 2-D plan fails and the walk of clear, turn-limited chords along the shortest
    way round needs more segments than the plan has: what would let it fly."""
    if scenario.three_d or final.audit.flyable or not np.isfinite(bound.length):
        return []

    needed, n = chords_needed(scenario), scenario.planner.segments
    if needed is None or needed <= n:
        return []
    return [f"The way round keeping the clearance margin and the turn limit takes {needed} "
            f"straight segments (clear chords along the shortest way, refine/links.py); this "
            f"plan has {n}: give [planner] segments = {needed} or more."]


def run_coarse(scenario: Scenario, work: Scenario, model: CostModel, settings: PlanSettings,
               seed: int, warm: list[np.ndarray]) -> tuple[SearchResult, Stage]:
    """The coarse search (or, with global_search 'none', the best warm start) and its stage."""
    if settings.global_search == "none":
        search = _no_search(work, model, warm)
        status = Status.OPTIMAL if search.feasible else Status.INFEASIBLE
        coarse = _stage("coarse", scenario, model, search.nodes, 0.0, status,
                        "no search: the best initial track" if warm else
                        "no search: the straight line S-T")
    else:
        search = run_search(work, settings.algorithm, seed, settings.search)
        status = Status.OPTIMAL if search.feasible else Status.INFEASIBLE
        coarse = _stage("coarse", scenario, model, search.nodes, search.seconds, status,
                        f"{search.algorithm}: {search.generations} generations"
                        + ("" if search.feasible else "; no track meets the flight constraints"),
                        search.generations, search.evaluations)
    return search, coarse


def _signature(model: CostModel, nodes: np.ndarray) -> tuple[int, ...]:
    """The homotopy class of a track: its winding number round each threat and zone."""
    points = model.signature_points
    return tuple(int(v) for v in winding_numbers(layout.ground(nodes), points)) \
        if len(points) else ()


def gather_candidates(scenario: Scenario, work: Scenario, settings: PlanSettings,
                      search: SearchResult, model: CostModel, problem, bound, warm
                      ) -> list[tuple[str, tuple[int, ...], np.ndarray]]:
    """(source, homotopy class, track) of every candidate to refine: the search's best of each
    of its k best classes, the warm starts, and the graph seed (over terrain, the track laid
    through the terrain's flyable states instead)."""
    seeds = [] if settings.global_search == "none" else \
        [("swarm", sig, nodes)
         for sig, nodes in pick_candidates(search, make_encoding(work), model, settings.candidates)]
    for track in warm:  # warm starts: each of its own class, unless a seed already has it
        sig = _signature(model, track)
        if sig not in {s[1] for s in seeds}:
            seeds.append(("initial", sig, track))
    laid = None
    if scenario.three_d:
        laid = terrain_seed(work, problem.terrain, problem.pieces, problem.clearance)
        if laid is not None and (settings.graph_seed or not seeds):
            sig = _signature(model, laid)
            # In its own homotopy class the terrain seed, laid through flyable states, is the
            # start that passes; the swarm's track of that class ends failing the band after
            # the 3-D NLP (measured on Jacksboro, 10 of 10 seeds): refine only the seed.
            seeds = [s for s in seeds if not (s[0] == "swarm" and s[1] == sig)]
            seeds.append(("terrain", sig, laid))
        if settings.graph_seed or not seeds:
            seeds += _disc_seed(scenario, problem, model)
    if laid is None and (settings.graph_seed or not seeds) and np.isfinite(bound.length):
        nodes = resample(bound.path, scenario.planner.segments)
        sig = _signature(model, nodes)
        # Only the swarm's classes stand in for it: a warm start (an old remainder) may cross
        # a new obstacle's centre, where its winding number says nothing.
        if sig not in {s[1] for s in seeds if s[0] == "swarm"}:
            seeds.append(("graph", sig, nodes))
    if scenario.heading is not None and not scenario.three_d:
        limit = scenario.constraints.max_turn_angle
        if all(first_turn(nodes, scenario.heading) > limit for _, _, nodes in seeds):
            # Every start turns too sharply off the heading (T behind it): one that turns
            # first, within the limit (refine/turn_seed.py).
            c = scenario.constraints
            turned = turn_seed(scenario.start, scenario.goal, scenario.heading, limit,
                               scenario.planner.segments, c.min_segment_length)
            if turned is not None:
                seeds.append(("turn", _signature(model, turned), turned))
    if not seeds:  # nothing to refine (no way round the obstacles): the coarse track itself
        seeds.append(("initial", _signature(model, search.nodes), search.nodes))
    return seeds


def _disc_reference(scenario: Scenario, final: Stage) -> list[str]:
    """SPEC §8's reference comparison: the radars as discs (every antenna_agl removed), by
    their lower bound: whether they close every way, and if not how long the way round is."""
    if not scenario.sight_radars:
        return []

    discs = lower_bound(simplified(as_discs(scenario), "bound"))
    seen = [c.value for c in final.audit.checks
            if c.constraint == "line_of_sight" and c.item.startswith("track")]
    flown = f"{final.audit.track_length:.2f} km, " + (
        "proven hidden" if seen and seen[0] == 0.0 else
        f"seen over {seen[0]:.3f} km" if seen else "its sight not judged")
    if not np.isfinite(discs.length):
        return [f"Terrain masking: as discs (every antenna_agl removed) the radars close every "
                f"way from S to T (the lower bound finds no path round them); masked, the plan "
                f"flies {flown}."]
    return [f"Terrain masking: as discs the way round the radars is at least "
            f"{discs.length:.2f} km (lower bound); masked, the plan flies {flown}."]


def _disc_seed(scenario: Scenario, problem, model: CostModel) -> list:
    """With line-of-sight radars, the terrain seed laid round their discs as well (a track
    that clears a disc is hidden from its radar): where the masked seed's way through a
    radar's range cannot hold the band, the way round often can. Kept whatever its class
    (the viewsheds' winding numbers do not tell round a radar from through its range); []
    without LOS radars or where the discs close every way."""
    if not scenario.sight_radars:
        return []

    discs = RefineProblem.from_scenario(simplified(as_discs(scenario), "plan"), problem.solvers)
    laid = terrain_seed(discs.scenario, problem.terrain, discs.pieces, discs.clearance)
    if laid is None:
        return []
    return [("terrain round the discs", _signature(model, laid), laid)]


def run_stages(scenario: Scenario, model: CostModel, problem, settings: PlanSettings,
               seeds, rescue=None, upto: int | None = None) -> list[Candidate]:
    """Every refinement stage (registry.REFINE_STAGES, in order; the first `upto` of them
    when given) on every candidate, each from the candidate's latest flyable track; the last
    stage skips a candidate already clearly worse than the best one it polished. `rescue`:
    called before the last stage when no candidate is flyable yet, for one more seed (source,
    class, nodes) or None; the seed runs the earlier stages first."""
    names = list(REFINE_STAGES)[:upto]
    final_name = list(REFINE_STAGES)[-1]
    inputs = [(source, sig, _stage("coarse", scenario, model, nodes, 0.0, Status.OPTIMAL))
              for source, sig, nodes in seeds]
    done: list[dict[str, Stage]] = [{} for _ in inputs]
    rescued: set[int] = set()  # the rescue's candidates

    def latest(i: int, flyable: bool = False) -> Stage:
        chain = [inputs[i][2], *done[i].values()]
        if flyable:
            passing = [st for st in chain if st.audit.flyable]
            if passing:
                return passing[-1]
            if scenario.three_d:  # over terrain: the one closest to flyable (the 2-D convex
                return min(chain, key=_excess)  # stage may have straightened it over a ridge)
        return chain[-1]

    for pos, name in enumerate(names):
        spec = REFINE_STAGES[name]
        module = import_module(spec.module)
        run = functools.partial(module.run_stage, name)  # its solver that accepts the problem
        stage_settings = getattr(settings, spec.field) or getattr(module, spec.settings)()
        last = name == final_name
        if last and rescue is not None \
                and not any(latest(i, flyable=True).audit.flyable for i in range(len(inputs))):
            extra = rescue()
            if extra is not None:
                for c in run_stages(scenario, model, problem, settings, [extra], upto=pos):
                    rescued.add(len(inputs))
                    inputs.append((c.source, c.signature, c.coarse))
                    done.append(dict(c.stages))
        # The last stage polishes within a homotopy class (rarely by more than 0.1%): a
        # candidate already clearly worse than the best polished one is not worth the solve.
        # Best candidates first, so the bar is set early.
        # Over terrain, of the tracks not flyable yet the rescue's first (laid cell by cell
        # in the band, where every other track failed it: a pop-up line-of-sight radar's
        # re-plan spent 300 iterations on a swarm track before it), then the closest to
        # flyable: the cheapest is often the one through a ridge the band cannot hold.
        order = sorted(range(len(inputs)), key=lambda i: (
            not latest(i).audit.flyable,
            not (scenario.three_d and i in rescued),
            _excess(latest(i)) if scenario.three_d and not latest(i).audit.flyable else (0.0, 0.0),
            latest(i).cost))
        best = np.inf
        for i in order:
            prev = latest(i)
            why = _not_worth_it(scenario, prev, best, problem.scale) if last and pos > 0 else ""
            if why:
                done[i][name] = replace(prev, name=name, status=Status.SKIPPED, seconds=0.0,
                                      message=f"{spec.label} skipped: {why}")
                continue
            budget = stage_settings
            if last and best < np.inf and not prev.audit.flyable \
                    and getattr(stage_settings, "max_iter", 0) > REPAIR_ITERATIONS:
                budget = replace(stage_settings, max_iter=REPAIR_ITERATIONS)
            if inputs[i][0] == "chords" and hasattr(budget, "hold_start"):
                budget = replace(budget, hold_start=True)  # refine/nlp.py: NlpSettings
            out = _guarded(run, problem, latest(i, flyable=True).nodes, budget)
            st = _stage(name, scenario, model, out.nodes, out.seconds, out.status, out.message,
                        out.iterations)
            done[i][name] = st
            if st.audit.flyable and out.status.has_solution:
                best = min(best, st.cost)
    return [Candidate(sig, source, c_stage, stages)
            for (source, sig, c_stage), stages in zip(inputs, done)]


def choose_final(candidates: list[Candidate], coarse: Stage
                 ) -> tuple[int, tuple[Stage, ...], list[str]]:
    """The winning candidate, the plan's stages (coarse, then each refinement stage of the
    winner, seconds summed over all candidates) and the notes. The final stage falls back to
    the best earlier passing track when its own does not pass, and keeps its start when the
    solver converged to a worse local optimum."""
    names = list(REFINE_STAGES)
    final_name = names[-1]

    def rank(st: Stage | None) -> tuple[int, float]:
        if st is None:
            return (2, np.inf)
        # flyable = passed, plus the corner checks when the vehicle has a turn radius; the
        # final stage's answer counts only when its solver reports a solution.
        ok = st.audit.flyable and (st.name != final_name or st.status.has_solution)
        return (0 if ok else 1, st.cost)

    winner = min(range(len(candidates)),
                 key=lambda i: min(rank(st) for st in candidates[i].stages.values()))
    win = candidates[winner]
    notes = []
    # The winning candidate need not be the search's best track: say which one it is.
    origin = f"candidate {winner} ({win.source})"
    chosen = [replace(win.stages[n], seconds=sum(c.stages[n].seconds for c in candidates),
                    message=f"{origin}: {win.stages[n].message}") for n in names]
    final, label = chosen[-1], REFINE_STAGES[final_name].label
    earlier = chosen[:-1]
    if earlier and rank(final)[0] == 0 and rank(earlier[-1])[0] == 0 and earlier[-1].cost < final.cost:
        # The solver converged to a worse local optimum than its start: keep the start.
        final = replace(earlier[-1], name=final_name, status=final.status, seconds=final.seconds,
                      message=f"{label} did not improve on the {earlier[-1].name} track: kept it")
    if rank(final)[0] != 0:
        best_earlier = min((*earlier, coarse), key=rank)
        reason = (f"{label} stage {final.status.value}"
                  + ("" if final.status.has_solution else f" ({final.message})")
                  + ("; its track fails the audit" if not final.audit.flyable else ""))
        if rank(best_earlier)[0] == 0:
            final = replace(best_earlier, name=final_name, status=Status.FALLBACK,
                          message=f"{reason}: carries the {best_earlier.name} track",
                          seconds=final.seconds)
            notes.append(f"Refinement fell back to the {best_earlier.name} stage: {reason}.")
        elif final.audit.flyable:
            # The notes describe the final track: it passes, though the solver did not converge.
            notes.append(f"The final track is the {label} stage's last iterate: {reason}. It "
                         "passes the audit, but its solver did not certify it as a local optimum.")
        else:
            notes.append(f"No stage passes the audit: {reason}.")
    return winner, (coarse, *earlier, final), notes


def _not_worth_it(scenario: Scenario, prev: Stage, best: float, scale: float) -> str:
    """Why the last stage skips a candidate whose latest track is `prev`, with `best` the
    best J polished flyable so far ("" where it does not)."""
    # Over terrain the same holds for a track that does not pass yet, already at a J above
    # the best: the 3-D NLP adds what the 2-D stages left out (the band's pull on the
    # horizontal track), so J rises from the lifted track it starts from (measured on
    # Jacksboro: 42.0 -> 42.3, failing, against the best 39.05).
    gap = 0.0 if scenario.three_d and not prev.audit.flyable else NLP_SKIP_GAP
    if (prev.audit.flyable or scenario.three_d) and prev.cost > best * (1 + gap):
        return f"{prev.name} J is {prev.cost / best - 1:.2%} above the best candidate"
    missing = _clearance_short(prev) / scale
    if best < np.inf and not scenario.three_d and not prev.audit.flyable \
            and missing > REPAIR_REACH:
        return (f"the {prev.name} track's clearances are {missing:.1%} of |T - S| short, "
                "beyond what a repair has been seen to recover")
    return ""


def _clearance_short(stage: Stage) -> float:
    """km by which a stage's track misses its clearances, summed over the failed checks."""
    return -sum(c.margin for c in stage.audit.failures() if c.constraint == "clearance")


def _excess(stage: Stage) -> tuple[float, float]:
    """How far a stage's track is from passing, to choose which of a candidate's tracks the
    next stage starts from: first what is not the altitude (a crossed threat, a broken turn:
    km and degrees summed), then the altitude checks' excess (m)."""
    fails = stage.audit.failures()
    return (-sum(c.margin for c in fails if c.constraint not in ALTITUDE_CHECKS),
            -sum(c.margin for c in fails if c.constraint in ALTITUDE_CHECKS))


def _no_search(scenario: Scenario, model: CostModel, tracks: list[np.ndarray]) -> SearchResult:
    """The stand-in for a search that did not run: the best of the given tracks (or the
    straight line), with no generations."""
    if not tracks:
        n = scenario.planner.segments
        tracks = [np.linspace(scenario.start, scenario.goal, n + 1)]
    ev = model.evaluate(np.stack(tracks))
    best = int(np.argmin(ev.fitness))
    f = float(ev.fitness[best])
    return SearchResult(algorithm="none", x=np.zeros(0), nodes=tracks[best], fitness=f,
                        cost=float(ev.cost[best]), feasible=bool(ev.feasible[best]),
                        history=np.array([f]), mean_history=np.array([f]), evaluations=len(tracks),
                        generations=0, seconds=0.0, population=np.zeros((0, 0)),
                        population_fitness=np.zeros(0))


def _guarded(stage, problem, nodes: np.ndarray, settings):
    """Run a refinement stage; a solver that raises becomes a FAILED stage carrying its input,
    so the plan degrades to the best earlier stage instead of stopping."""
    t0 = time.perf_counter()
    try:
        return stage(problem, nodes, settings)
    except Exception as exc:  # noqa: BLE001 - any solver error is a failed stage, reported
        return StageResult(nodes=np.asarray(nodes, float), status=Status.FAILED, iterations=0,
                           seconds=time.perf_counter() - t0,
                           message=f"{type(exc).__name__}: {exc}".splitlines()[0][:200])


def result_json(result: PlanResult) -> dict:
    """The result.json document (SPEC §3, plus extra keys)."""
    lb = result.lower_bound
    s = result.search
    return {
        "scenario": result.scenario.name, "seed": result.seed,
        **({"objective": result.objective} if result.objective != "j" else {}),
        "stages": [st.to_json() for st in result.stages],
        "lower_bound": lb.cost if lb is not None else None,
        "lower_bound_length": lb.track_length if lb is not None else None,
        "gap": result.gap,
        "status": result.final.status.value, "passed": result.final.audit.passed,
        "seconds": result.seconds,
        "search": {"algorithm": s.algorithm, "kernel": kernel.NAME, "evaluations": s.evaluations,
                   "generations": s.generations,
                   "convergence_generation": s.convergence_generation,
                   "history": s.history.tolist()},
        "candidates": [{"signature": list(c.signature), "source": c.source,
                        "coarse_cost": c.coarse.cost,
                        "convex_cost": c.convex.cost if c.convex else None,
                        "refined_cost": c.refined.cost if c.refined else None,
                        "refined_status": c.refined.status.value if c.refined else None,
                        "passed": c.refined.audit.passed if c.refined else None}
                       for c in result.candidates],
        "winner": result.winner,
        "notes": list(result.notes),
        "flown": None if result.flown is None else result.flown.tolist(),
        "history": None if result.history is None else result.history.tolist(),
        "scenario_hash": result.scenario.content_hash(),
        "scenario_definition": result.scenario.to_dict(),
        "version": __version__,
    }
