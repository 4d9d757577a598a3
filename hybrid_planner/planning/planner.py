"""A Planner holds a scenario's built problem and plans, and re-plans mid-flight (SPEC §5).

Re-planning at node K of a result: the UAV is at P_K flying in from P_{K-1}. The new problem
starts there with that heading (its first segment turns at most theta_max from it), keeps the
goal, has the length budget left after the flown part, the old obstacles less `remove` plus
`add`, and n - K segments, but at least MIN_SEGMENTS (a polygon of few corners round a 20-50 km
pop-up is more than 1% longer than the way round it) and at most L* / l_min (more would force
a longer track than the obstacles do). Strategy:

1. the old remainder, as it is, still passes the audit of the new problem (the pop-up is off
   the track): it is returned at once, audited, with the new bound;
2. otherwise the NLP is warm-started from the bound's shortest path round the new obstacles
   and, unless that answer is certified within 1% of the bound, from the remainder (its
   homotopy class may survive); the best passing track wins;
3. if neither passes, the same with twice the segments (turning round within the turn limit
   may need more corners), then the whole candidate pipeline (convex then NLP) without, and at
   last with, the swarm;
4. a pop-up that swallows the UAV's position or the goal, a budget that cannot reach the goal,
   or no way round at all is a result with status `infeasible` and a message, not an exception.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import replace
from typing import Iterable

import numpy as np

from ..errors import InputError
from ..model.scenario import MAX_POPUPS, Scenario, parse_scenario
from ..objective.cost import CostModel
from ..refine.bound import bound_cost, lower_bound
from ..refine.common import RefineProblem
from ..refine.solvers import SolverCache
from ..search import SearchResult
from ..space import nodes as layout
from ..space.altitude import start_agl_at
from ..space.nodes import track_km
from ..space.track import resample
from ..status import Status
from .pipeline import PlanResult, PlanSettings, Stage, _stage, checked_call, plan, whole
from .via import fixed_nodes

#: A re-plan keeps at least this many segments (or the plan's, if fewer).
MIN_SEGMENTS = 12
#: Slots per segment the solvers are built for (slot_count rounds up to a power of two).
SLOT_COUNTS = (1, 2, 4, 8)
#: A quick re-plan certified this close to the bound (relative J) needs no second start.
QUICK_GAP = 0.01


def _replan_nlp():
    from ..refine.nlp import NlpSettings

    # Optimality to 1e-7 rather than 1e-9 (the constraints stay as tight: the audit decides),
    # and fewer iterations: a start that needs more falls back to the convex stage anyway;
    # measured in benchmarks/bench_replan.py.
    return NlpSettings(tol=1e-7, max_iter=40)


class Planner:
    """Plans for one scenario; build once, plan and re-plan many times.

    The planner owns its built solvers (`solvers`: CasADi/Ipopt solvers by shape, and the
    terrain-linearised convex stage's cvxpy subproblems), so the second plan or re-plan of a
    shape costs only the solves;
    `prepare()` builds ahead every shape a plan and its re-plans can need.

    Examples
    --------
    >>> import hybrid_planner as hp
    >>> planner = hp.Planner(hp.load_scenario())
    >>> res = planner.plan(seed=1)
    >>> new = planner.replan(res, at=5, add=[{"name": "pop-up", "center": [600.0, 600.0],
    ...                                       "radius": 40.0, "strength": 1e9}])
    >>> bool(new.final.audit.passed), new.final.nodes[0].tolist() == res.final.nodes[5].tolist()
    (True, True)
    """

    def __init__(self, scenario: Scenario, settings: PlanSettings = PlanSettings()) -> None:
        checked_call(scenario, 0, settings)
        self.scenario = scenario
        self.settings = settings
        self.solvers = SolverCache(maxsize=256)  # one scenario's shapes: at most a few hundred

    def prepare(self, replan: bool = True) -> Planner:
        """Build ahead the NLP solvers of every shape a plan (and, with ``replan``, a re-plan
        at any node) can need, after which no first try of a re-plan waits for a build (the
        rarer retries with more segments still may; the convex stage builds nothing: its
        subproblems go to Clarabel as they are). Returns the planner."""
        from ..refine.nlp import NlpSettings, solver_for

        problem = RefineProblem.from_scenario(self.scenario, self.solvers)
        n = self.scenario.planner.segments
        for k in SLOT_COUNTS:
            solver_for(problem, n, k, self.settings.nlp or NlpSettings())
        if replan:
            quick = self.settings.nlp or _replan_nlp()
            # From n - 1 down to 2: fewer where l_min does not fit them along the shortest way.
            top = max(replan_segments(self.scenario, at) for at in range(1, n))
            for m in range(2, top + 1):
                for k in SLOT_COUNTS:
                    solver_for(problem, m, k, quick)
        return self

    def __repr__(self) -> str:
        return (f"Planner({self.scenario.name!r}: {len(self.scenario.threats)} threats, "
                f"{len(self.scenario.zones)} zones, {self.scenario.planner.segments} segments)")

    def plan(self, seed: int = 1, *, initial_tracks: Iterable = (), search: str = "swarm"
             ) -> PlanResult:
        """Plan a track. ``search="none"`` refines ``initial_tracks`` and the bound's shortest
        path only (no swarm): the track rather than a study of the search."""
        settings = replace(self.settings, global_search=search)
        return plan(self.scenario, seed, settings, tuple(initial_tracks), self.solvers)

    def replan(self, result: PlanResult, at: int, add: Iterable[dict] = (),
               remove: Iterable[str] = ()) -> PlanResult:
        """A new track from node ``at`` of ``result.final`` to the same goal (SPEC §5).

        ``add`` entries use the scenario file's ``[[threats]]`` / ``[[zones]]`` keys (a
        ``polygon`` or ``inclusion`` key makes a zone); ``remove`` takes names. Bad entries
        raise InputError; a pop-up that leaves no flyable answer is a result whose final
        status is ``infeasible``.
        """
        if not isinstance(result, PlanResult):
            raise TypeError(f"result must be a PlanResult (from plan), got {type(result).__name__}")
        if isinstance(add, dict) or isinstance(remove, str):
            raise TypeError("add takes a list of entries and remove a list of names, not one "
                            "entry or one name")

        return self.replan_track(result.scenario, result.final.nodes, whole(at, "at"),
                                 list(add), list(remove), result.seed, result.history)

    def replan_track(self, scenario: Scenario, nodes, at: int, add: Iterable[dict] = (),
                     remove: Iterable[str] = (), seed: int = 1, history=None) -> PlanResult:
        """`replan` for a track given as nodes (a result.json read back, say); `history`, the
        flight before `nodes[0]` from the real start (an earlier re-plan's), is carried on so
        that the result knows the whole flight (its `history`: exports keep the real home)."""
        add = list(add)
        if len(add) > MAX_POPUPS:  # the limit the command line keeps (1,000 took gigabytes)
            raise InputError("add", "", f"{len(add):,} pop-ups: at most {MAX_POPUPS} per re-plan")
        res = self._replan_track(scenario, nodes, at, add, remove, seed)
        if history is None or res.flown is None:
            return replace(res, history=res.flown)
        before = np.asarray(history, float)
        if before.ndim != 2 or before.shape[1] != np.asarray(nodes).shape[1] or \
                np.linalg.norm(before[-1] - np.asarray(nodes, float)[0]) > 1e-9:
            raise ValueError("history must end where the re-planned track starts")
        return replace(res, history=np.vstack([before[:-1], res.flown]))

    def _replan_over_terrain(self, scenario: Scenario, flown: np.ndarray, seed: int,
                             t0: float) -> PlanResult:
        """Over terrain the remainder is planned as a scenario of its own: from the UAV's
        position and height (start_agl), leaving along its heading (the 3-D NLP holds the
        turn from it), the segments the planner's to add where the band needs them."""
        settings = replace(self.settings, global_search="swarm", graph_seed=True)
        scenario = replace(scenario, planner=replace(scenario.planner, auto_segments=True))
        res = plan(scenario, seed, settings, (), self.solvers)
        if res.lower_bound is not None and not math.isfinite(res.lower_bound.length):
            return _infeasible(scenario, flown[-1:], flown, "no way round the obstacles to "
                               "the goal from the UAV's position", seed, time.perf_counter() - t0)
        return replace(res, flown=flown, seconds=time.perf_counter() - t0)

    def _replan_track(self, scenario: Scenario, nodes, at: int, add: Iterable[dict] = (),
                      remove: Iterable[str] = (), seed: int = 1) -> PlanResult:
        t0 = time.perf_counter()
        old = np.asarray(nodes, float)
        if scenario.three_d and (old.ndim != 2 or not layout.has_heights(old)):
            raise InputError(scenario.source or scenario.name, "nodes",
                             "the scenario has terrain: the track needs altitudes (x, y km, z m)")
        if not (isinstance(at, (int, np.integer)) and 1 <= at <= len(old) - 2):
            raise InputError("at", str(at), f"must be a node index from 1 to {len(old) - 2}")
        flown = old[:at + 1]

        flown_length = track_km(flown)
        base = scenario
        add, remove = list(add), list(remove)
        try:
            scenario = _next_scenario(base, old, at, flown_length, add, remove)
        except _NoAnswer as exc:
            judged = _next_scenario(base, old, at, flown_length, add, remove, check=False)
            return _infeasible(judged, old[at:], flown, str(exc), seed, time.perf_counter() - t0)

        # The remainder as it is, first: a pop-up that does not reach it leaves it unchanged.
        remainder = old[at:]
        as_is = _with_segments(scenario, len(remainder) - 1)
        model = CostModel.from_scenario(scenario)
        kept = _stage("refined", as_is, model, remainder, 0.0, Status.OPTIMAL,
                      "the pop-up does not reach the remaining track: unchanged")
        bound = lower_bound(as_is)  # L* and its path do not depend on the segment count
        if kept.audit.flyable:
            coarse = replace(kept, name="coarse", message="the remaining track")
            return PlanResult(as_is, seed, (coarse, replace(kept, name="convex"), kept), bound,
                              _searchless(kept), (), 0, self.settings, time.perf_counter() - t0,
                              ("The remaining track clears every obstacle old and new: flown "
                               "as it is.",), flown)
        if not math.isfinite(bound.length):
            return _infeasible(scenario, remainder, flown, "no way round the obstacles to the "
                               "goal from the UAV's position", seed, time.perf_counter() - t0)
        # No more segments than l_min allows along the shortest way: more would force a
        # longer track than the obstacles do.
        scenario = _with_segments(scenario, _fit_segments(scenario, bound.length))
        bound = replace(bound, cost=bound_cost(scenario, bound.length))
        if len(remainder) != scenario.planner.segments + 1:
            remainder = resample(remainder, scenario.planner.segments)
        if scenario.three_d:  # over terrain: the whole pipeline from the UAV's position
            return self._replan_over_terrain(scenario, flown, seed, t0)
        res = _fast_replan(scenario, model, remainder, seed, self.settings, self.solvers, bound)
        wider = _more_segments(scenario) if res is None else None
        if wider is not None:
            # Too few corners to turn round the new obstacles within the turn limit (a re-plan
            # of a re-plan near the goal, say): twice the segments, as far as l_min allows.
            few = scenario.planner.segments
            scenario, remainder = wider, resample(remainder, wider.planner.segments)
            bound = replace(bound, cost=bound_cost(scenario, bound.length))
            res = _fast_replan(scenario, model, remainder, seed, self.settings, self.solvers,
                               bound)
            if res is not None:
                res = replace(res, notes=res.notes + (
                    f"{scenario.planner.segments} segments: {few} found no flyable way round.",))
        if res is None:  # the quick path found no passing track: the full candidate pipeline
            settings = replace(self.settings, global_search="none", graph_seed=True, candidates=2)
            res = plan(scenario, seed, settings, (remainder,), self.solvers)
            if not res.final.audit.flyable and res.lower_bound is not None \
                    and math.isfinite(res.lower_bound.length):
                # Last resort, slower: the swarm too (its penalty knows the heading).
                settings = replace(self.settings, global_search="swarm", graph_seed=True)
                res = plan(scenario, seed, settings, (remainder,), self.solvers)
        if res.lower_bound is not None and not math.isfinite(res.lower_bound.length):
            return _infeasible(scenario, remainder, flown, "no way round the obstacles to the "
                               "goal from the UAV's position", seed, time.perf_counter() - t0)
        return replace(res, flown=flown, seconds=time.perf_counter() - t0)


def _fast_replan(scenario: Scenario, model, remainder: np.ndarray, seed: int,
                 settings: PlanSettings, solvers, bound) -> PlanResult | None:
    """NLP straight from the bound's shortest path round the new obstacles and from the old
    remainder (no convex stage, no swarm); the best that passes the audit, or None."""
    from ..refine.stages import run_stage

    t0 = time.perf_counter()
    problem = RefineProblem.from_scenario(scenario, solvers)
    nlp = settings.nlp or _replan_nlp()
    # The bound's shortest path round the new obstacles first: near the optimum and nearly
    # clear, Ipopt settles it in a few iterations, where the remainder crosses the pop-up.
    starts = [("graph", resample(bound.path, scenario.planner.segments)), ("remainder", remainder)]
    best = None
    for source, start in starts:
        out = run_stage("refined", problem, start, nlp)
        if not out.status.has_solution:
            continue
        stage = _stage("refined", scenario, model, out.nodes, out.seconds, out.status,
                       f"NLP from the {source}: {out.message}", out.iterations)
        if not stage.audit.flyable:
            continue
        if best is None or stage.cost < best[0].cost:
            best = (stage, source)
        if stage.cost <= bound.cost * (1 + QUICK_GAP):
            break  # certified within QUICK_GAP of the optimum: no other start can gain more
    if best is None:
        return None
    refined, source = best
    coarse = _stage("coarse", scenario, model, remainder, 0.0, Status.OPTIMAL, "the remaining track")
    convex = replace(refined, name="convex", status=Status.SKIPPED, seconds=0.0,
                     message="not needed: the NLP's answer passes the audit")
    return PlanResult(scenario, seed, (coarse, convex, refined), bound, _searchless(coarse), (),
                      0, replace(settings, global_search="none"), time.perf_counter() - t0,
                      (f"Re-planned by the NLP from the {source}.",))


class _NoAnswer(Exception):
    """The new problem has no answer at all (the UAV is inside an obstacle, ...)."""


def _plain(value):
    """A pop-up entry with numpy arrays and scalars as the lists and numbers they hold (a
    library caller's np.array centre), everything else as it is (the scenario reader judges
    it)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def _heading_into(nodes: np.ndarray, at: int) -> np.ndarray:
    """The direction flown into node `at`: from the nearest earlier node elsewhere (a track
    may repeat a node, where a loiter or a via point sits)."""
    for k in range(at - 1, -1, -1):
        d = nodes[at] - nodes[k]
        if np.hypot(*d) > 0:
            return d
    return nodes[at] - nodes[at - 1]  # the whole track so far is one point: refused by name


def _next_scenario(base: Scenario, old: np.ndarray, at: int, flown_length: float,
                   add: list[dict], remove: list[str], check: bool = True) -> Scenario:
    data = json.loads(json.dumps(base.to_dict()))
    known = {t["name"] for t in data["threats"]} | {z["name"] for z in data.get("zones", [])}
    for name in remove:
        if name not in known:
            raise InputError("remove", name, f"no threat or zone of that name (have: "
                             f"{', '.join(sorted(known))})")
    data["threats"] = [t for t in data["threats"] if t["name"] not in remove]
    data["zones"] = [z for z in data.get("zones", []) if z["name"] not in remove]
    kept = {"threats": len(data["threats"]), "zones": len(data["zones"])}
    for i, entry in enumerate(add):
        if not isinstance(entry, dict):
            raise InputError("add", f"[{i}]", "must be a table of threat or zone keys")
        is_zone = "polygon" in entry or "inclusion" in entry
        (data["zones"] if is_zone else data["threats"]).append(_plain(entry))
    c = base.constraints
    budget = c.max_track_length - flown_length
    flat = layout.ground(old)
    data.update(start=[float(v) for v in flat[at]], heading=[float(v) for v in _heading_into(flat, at)],
                name=f"{base.name.split(' (re-plan at node')[0]} (re-plan at node {at})")
    if base.three_d:  # from the UAV's height: its height above the terrain there
        data["altitude"]["start_agl"] = start_agl_at(base, old[at])
    data["constraints"]["max_track_length"] = budget
    data["constraints"]["min_track_length"] = max(0.0, c.min_track_length - flown_length)
    data["planner"]["segments"] = replan_segments(base, at, budget)
    if base.via:  # the via points still ahead of the UAV (those it passed are behind it)
        reached = (fixed_nodes(base, flat) or [])[:len(base.via)]
        ahead = [list(v) for k, v in enumerate(base.via) if k >= len(reached) or reached[k] > at]
        data["via"] = ahead
        data.pop("via_nodes", None)  # the segments left are shared out afresh
        if not ahead:
            data.pop("via")
    if not data["zones"]:
        data.pop("zones")
    direct = math.dist(flat[at], base.goal)
    if not check:
        data["constraints"]["max_track_length"] = max(budget, direct, 1e-9)
        data["constraints"]["min_segment_length"] = 0.0 if budget < direct else \
            data["constraints"]["min_segment_length"]
        return parse_scenario(data, f"re-plan of {base.name}", check=False)
    if budget < direct:
        raise _NoAnswer(f"the length budget left ({budget:.1f} km) is below the straight line "
                        f"to the goal ({direct:.1f} km)")
    try:
        return parse_scenario(data, f"re-plan of {base.name}")
    except InputError as exc:
        if exc.field == "start":  # the UAV's own position: not bad input, a fact
            raise _NoAnswer(f"the UAV's position {exc.reason}") from None
        if exc.field == "goal":  # a pop-up over the goal: no way to it
            raise _NoAnswer(f"the goal {exc.reason}") from None
        if exc.field == "constraints.min_segment_length":
            raise _NoAnswer(f"too little track left: {exc.reason}") from None
        raise _blame_addition(exc, kept) from None


def _with_segments(scenario: Scenario, segments: int) -> Scenario:
    if segments == scenario.planner.segments:
        return scenario
    return replace(scenario, planner=replace(scenario.planner, segments=segments))


def _fit_segments(scenario: Scenario, shortest: float) -> int:
    """The scenario's segment count, at most shortest / l_min (at least 2)."""
    m, lmin = scenario.planner.segments, scenario.constraints.min_segment_length
    if lmin > 0:
        m = min(m, max(2, int(shortest / lmin)))
    return m


def _more_segments(scenario: Scenario) -> Scenario | None:
    """The scenario with twice the segments, fewer where l_min does not fit them in the length
    budget; None when that adds none."""
    c, m = scenario.constraints, scenario.planner.segments
    more = 2 * m
    while more > m and more * c.min_segment_length > c.max_track_length:
        more -= 1
    return _with_segments(scenario, more) if more > m else None


def replan_segments(base: Scenario, at: int, budget: float = math.inf) -> int:
    """Segments of a re-plan at node `at`: the n - K left, but never fewer than MIN_SEGMENTS
    (re-plans of re-plans would otherwise leave too few corners to get round anything), nor
    more than l_min allows in the length budget left."""
    n = base.planner.segments
    segments = max(n - at, min(n, MIN_SEGMENTS))
    while segments > 2 and segments * base.constraints.min_segment_length > budget:
        segments -= 1
    return segments


def _blame_addition(exc: InputError, kept: dict[str, int]) -> InputError:
    """An error in an added entry names the entry as given (`add[i]`), not its place in the
    merged scenario."""
    m = re.match(r"(threats|zones)\[(\d+)\](.*)", exc.field)
    if m and int(m.group(2)) >= kept[m.group(1)]:
        return InputError("add", f"{m.group(1)}[{int(m.group(2)) - kept[m.group(1)]}]{m.group(3)}",
                          exc.reason)
    return exc


def _searchless(stage: Stage):
    return SearchResult(algorithm="none", x=np.zeros(0), nodes=stage.nodes, fitness=stage.cost,
                        cost=stage.cost, feasible=stage.feasible, history=np.array([stage.cost]),
                        mean_history=np.array([stage.cost]), evaluations=0, generations=0,
                        seconds=0.0, population=np.zeros((0, 0)), population_fitness=np.zeros(0))


def _infeasible(scenario: Scenario, remainder: np.ndarray, flown: np.ndarray, why: str, seed: int,
                seconds: float) -> PlanResult:
    """A result that says there is no flyable answer, carrying the old remainder as its track."""
    model = CostModel.from_scenario(scenario)
    st = _stage("refined", scenario, model, remainder, 0.0, Status.INFEASIBLE, why)
    return PlanResult(scenario, seed, (replace(st, name="coarse"), replace(st, name="convex"), st),
                      None, _searchless(st), (), 0, PlanSettings(global_search="none"), seconds,
                      (f"No flyable re-plan: {why}.",), flown)
