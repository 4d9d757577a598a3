"""Tracks through via points (SPEC §7): one leg per pair of fixed points, planned in order.

Each leg is a scenario of its own (same airspace and weights) from one fixed point to the
next, and every stage of it (search, convex, NLP) keeps both ends fixed. Its first segment
turns at most the turn limit from the heading the leg before it ends with (the re-planning
mechanism), so the limit holds at every via point. The segments and the length budget are
shared out in proportion to the legs' shortest paths. The whole track is then audited against
the whole scenario, and its bound is the sum of the legs' shortest paths: a track through the
via points in order is at least that long.

Legs are planned one after another, each given the heading its predecessor chose, so a leg
whose best start turns too sharply from that heading is planned within the limit rather than
the two being chosen together. The joined track then starts one NLP over the whole track with
the via nodes held fixed (`joint`): the headings at the via points, the share of the length
budget and the turns there are chosen together, so the result is a local optimum of the
whole problem, not of each leg given the one before. It replaces the joined legs only when
it passes the audit and costs less.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..geometry.simplify import simplified
from ..model.scenario import Scenario
from ..objective.cost import CostModel
from ..refine.bound import LowerBound, bound_cost, lower_bound
from ..refine.common import RefineProblem
from ..status import Status
from ..tolerance import REPEATED_NODE_KM
from .results import PlanResult, judged_stage as _stage


def fixed_nodes(scenario: Scenario, nodes: np.ndarray, tol: float = 1e-6) -> list[int] | None:
    """The node index of every via point and of T, in order, as the audit finds them (the
    first node within tol at or after the one before); None when one is missing."""
    out, after = [], 0
    for p in [*scenario.via, scenario.goal]:
        d = np.linalg.norm(np.asarray(nodes, float)[after:] - np.asarray(p), axis=1)
        hits = np.nonzero(d <= tol)[0]
        if not len(hits):
            return None
        after += int(hits[0])
        out.append(after)
    return out


def via_agl(scenario: Scenario) -> float:
    """Over terrain, the height above the terrain at every via point (m): the band's middle,
    where both legs that meet there have the most room to climb or descend."""
    alt = scenario.altitude
    return (alt.min_agl + alt.max_agl) / 2


def legs(scenario: Scenario) -> list[Scenario]:
    """The leg scenarios, without segments, budgets and headings shared out yet; over
    terrain each leg ends at a via point at via_agl, so that the legs meet in height too."""
    points = [p for _, p in scenario.fixed_points()]
    out = []
    for i, (a, b) in enumerate(zip(points, points[1:])):
        leg = dataclasses.replace(scenario, name=f"{scenario.name} leg {i + 1}", start=a, goal=b,
                                  via=())
        if scenario.three_d:
            alt = scenario.altitude
            mid = via_agl(scenario)
            leg = dataclasses.replace(leg, altitude=dataclasses.replace(
                alt, start_agl=alt.start_agl if i == 0 else mid,
                goal_agl=alt.goal_agl if i == len(points) - 2 else mid))
        out.append(leg)
    return out


def share(total: int, weights: list[float], least=2) -> list[int]:
    """Whole shares of `total`, each at least `least` (a number, or one per share), the rest
    in proportion to the weights (largest remainders take what is left)."""
    k = len(weights)
    floor = np.broadcast_to(np.asarray(least, int), (k,))
    total = max(total, int(floor.sum()))
    w = np.asarray(weights, float)
    w = np.ones(k) if not np.isfinite(w).all() or w.sum() <= 0 else w
    spare = total - int(floor.sum())
    raw = spare * w / w.sum()
    out = floor + np.floor(raw).astype(int)
    for i in np.argsort(-(raw - np.floor(raw)), kind="stable")[: total - int(out.sum())]:
        out[i] += 1
    return out.tolist()


def turning_needs(scenario: Scenario) -> list[int]:
    """Per leg, the fewest segments it is given: 2, or, when its chord turns more than the
    limit from the way it is entered (the chord of the leg before it, or the scenario's
    heading), one per limit's worth of that turn and one more. A leg that must reverse (a loop
    flown out and back) otherwise gets a length share too short to turn round in."""
    points = [np.asarray(p, float) for _, p in scenario.fixed_points()]
    limit = max(scenario.constraints.max_turn_angle, 1e-6)
    out = []
    for i in range(len(points) - 1):
        chord = points[i + 1] - points[i]
        into = (points[i] - points[i - 1] if i else
                None if scenario.heading is None else np.asarray(scenario.heading, float))
        turn = 0.0 if into is None or not np.linalg.norm(into) or not np.linalg.norm(chord) \
            else math.atan2(abs(into[0] * chord[1] - into[1] * chord[0]), float(into @ chord))
        out.append(2 if turn <= limit else int(math.ceil(turn / limit)) + 1)
    return out


def _exit_heading(nodes: np.ndarray) -> tuple[float, float] | None:
    d = np.diff(nodes, axis=0)
    moving = np.nonzero(np.linalg.norm(d, axis=1) > REPEATED_NODE_KM)[0]
    return None if not len(moving) else (float(d[moving[-1], 0]), float(d[moving[-1], 1]))


def plan_via(scenario: Scenario, seed: int, settings, plan_leg, initial_tracks=(),
             solvers=None):
    """The PlanResult of a scenario with via points; `plan_leg(leg, seed, settings, warm)`
    plans one leg (pipeline.plan), `warm` its pieces of the initial tracks that pass through
    every via point (the others cannot be split into legs and are left out); the joint NLP
    keeps its built solver in `solvers` (a Planner's own; default: the shared cache)."""
    t0 = time.perf_counter()
    parts = legs(scenario)
    shortest = [lower_bound(simplified(leg, "bound")).length for leg in parts]
    finite = all(math.isfinite(x) for x in shortest)
    if scenario.via_nodes:  # the user's node indices settle each leg's segments
        segments = np.diff([0, *scenario.via_nodes, scenario.planner.segments]).tolist()
    else:
        segments = share(scenario.planner.segments, shortest if finite else [1.0] * len(parts),
                         least=turning_needs(scenario))
    c = scenario.constraints
    total = sum(shortest) if finite else math.inf
    warm: list[list[np.ndarray]] = [[] for _ in parts]
    for track in initial_tracks:
        track = np.asarray(track, float)
        cut = fixed_nodes(scenario, track)
        if cut is None or np.linalg.norm(track[0] - np.asarray(scenario.start)) > 1e-6:
            continue
        for i, (a, b) in enumerate(zip([0, *cut[:-1]], cut)):
            if b - a >= 1:
                warm[i].append(track[a:b + 1])
    results = []
    heading = scenario.heading
    for i, (leg, n) in enumerate(zip(parts, segments)):
        part = (shortest[i] / total) if finite and total > 0 else 1.0 / len(parts)
        budget = max(c.max_track_length * part, shortest[i] * (1 + 1e-9) if finite else 0.0)
        leg = dataclasses.replace(
            leg, heading=heading,
            planner=dataclasses.replace(leg.planner, segments=n),
            constraints=dataclasses.replace(c, max_track_length=budget,
                                            min_track_length=c.min_track_length * part))
        res = plan_leg(leg, seed + 7919 * i, settings, tuple(warm[i]))
        results.append(res)
        heading = _exit_heading(res.final.nodes) or heading
    # Legs with segments = "auto" may have grown: the whole track has what they planned.
    planned = [len(r.final.nodes) - 1 for r in results]
    whole = dataclasses.replace(scenario, planner=dataclasses.replace(
        scenario.planner, segments=sum(planned), auto_segments=False))
    segments = planned
    model = CostModel.from_scenario(simplified(whole, "plan"))
    stages = []
    for j, first in enumerate(results[0].stages):
        pieces = [r.stages[j] for r in results]
        nodes = np.vstack([pieces[0].nodes] + [p.nodes[1:] for p in pieces[1:]])
        worst = next((p.status for p in pieces if p.status is not Status.OPTIMAL), first.status)
        message = "; ".join(f"leg {i + 1}: {p.message}" for i, p in enumerate(pieces) if p.message)
        stages.append(_stage(first.name, whole, model, nodes, sum(p.seconds for p in pieces),
                             worst, message, sum(p.iterations for p in pieces),
                             sum(p.evaluations for p in pieces)))
    joint, note = _joint(whole, model, stages[-1], settings, solvers)
    if joint is not None:
        stages[-1] = joint
    bounds = [r.lower_bound for r in results]
    bound = None
    if all(b is not None for b in bounds):
        length = sum(b.length for b in bounds)
        path = np.vstack([bounds[0].path] + [b.path[1:] for b in bounds[1:]])
        bound = LowerBound(length=length, cost=bound_cost(whole, length), path=path)
    search = dataclasses.replace(results[0].search,
                                 evaluations=sum(r.search.evaluations for r in results))
    notes = (f"Planned as {len(parts)} legs through {len(scenario.via)} via points "
             f"(segments {', '.join(map(str, segments))}); each leg's search, convex and NLP "
             "stages keep its ends fixed; the bound is the sum of the legs' shortest paths.",
             *([note] if note else []),
             *(f"Leg {i + 1}: {note}" for i, r in enumerate(results) for note in r.notes))
    return PlanResult(whole, seed, tuple(stages), bound, search, (), 0, settings,
                      time.perf_counter() - t0, notes)


def _joint(whole: Scenario, model, final, settings, solvers=None):
    """The NLP over the whole joined track with its via nodes fixed, as the final stage when it
    passes the audit and the joined legs do not, or costs less (and the note that says which)."""
    from ..refine.stages import run_stage

    if whole.three_d:
        return None, ""
    cut = fixed_nodes(whole, final.nodes)
    if cut is None:
        return None, ""
    problem = RefineProblem.from_scenario(simplified(whole, "plan"), solvers)
    res = run_stage("refined", problem, final.nodes, settings.nlp, fixed=tuple(cut[:-1]))
    stage = _stage(final.name, whole, model, res.nodes, final.seconds + res.seconds, res.status,
                   f"joint NLP over all legs from the joined legs ({res.message})",
                   final.iterations + res.iterations, final.evaluations)
    if res.success and stage.audit.flyable and not final.audit.flyable:
        # A leg that cannot turn from the heading its predecessor left it: together they can.
        return stage, ("The joined legs fail the audit; an NLP over the whole track with the "
                       "via nodes fixed passes (the legs chosen together).")
    if res.success and stage.audit.flyable and stage.cost < final.cost:
        return stage, (f"An NLP over the whole track with the via nodes fixed lowered J from "
                       f"{final.cost:.6g} to {stage.cost:.6g} (the legs chosen together).")
    return None, (f"An NLP over the whole track with the via nodes fixed did not improve on "
                  f"the joined legs ({res.status.value}"
                  + ("" if stage.audit.flyable else ", fails the audit") + "): kept them.")
