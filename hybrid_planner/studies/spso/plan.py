"""`plan --objective spso`: a plan of the SPSO benchmark scored and finished on MyCost.

The plan runs as ever (its J decides the search, the convex stage and the NLP); then the NLP
on MyCost itself (spso/nlp.py) starts from its candidates and from the shortest path, and its
track is the final stage, `refined` (the plan's own refined track becomes `refined-j`). Every stage's `cost` is then its MyCost (length_cost 5 J1,
threat_cost J2), the bound is MyCost's certificate 5 L*, and every stage is judged against
MyCost's own no-go discs (nlp.judged_scenario: its danger band is priced, not a margin), the
scenario result.json carries, so that `audit result.json` judges what was planned.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ...checks.audit import audit_track
from ...earth.frame import Origin
from ...refine.bound import LowerBound, lower_bound
from ...status import Status, from_ipopt
from .cost import B1, B2, B3, B4, terms
from .frame import local_to_pixels
from .nlp import judged_scenario, mycost_lower_bound, refine_mycost, starts


def mycost_plan(result, model, seed: int):
    """The PlanResult of `result` on MyCost (module docstring)."""
    t0 = time.perf_counter()
    scenario = result.scenario
    judged = judged_scenario(scenario)
    origin = Origin(*scenario.geo.origin)

    def scored(stage, **changes):
        nodes = changes.get("nodes", stage.nodes)
        x, y = local_to_pixels(nodes, origin)
        z = np.asarray(nodes, float)[:, 2] - model.ground(x, y)
        j1, j2, j3, j4 = (float(v[0]) for v in
                          terms(model, x[None, 1:-1], y[None, 1:-1], z[None, 1:-1]))
        cost = B1 * j1 + B2 * j2 + B3 * j3 + B4 * j4  # MyCost, from the same terms
        return dataclasses.replace(stage, cost=cost, length_cost=B1 * j1, threat_cost=B2 * j2,
                                   audit=audit_track(judged, nodes), **changes)

    # The final track keeps the name `audit` and `export` take by default; the plan's own
    # refined (J) track before it is renamed.
    stages = [scored(st, name="refined-j" if st.name == "refined" else st.name)
              for st in result.stages]
    best = refine_mycost(model, scenario, starts(scenario, result, seed), seed=seed)
    seconds = time.perf_counter() - t0
    last = stages[-1]
    if best is not None and best.cost < last.cost:
        final = scored(last, name="refined", nodes=best.nodes, seconds=seconds,
                       status=from_status(best.status),
                       message=f"NLP on MyCost from the {best.start} ({best.rounds} "
                               f"trust-region steps; last solve {best.status or 'none'})",
                       iterations=best.rounds, evaluations=0)
        note = (f"--objective spso: the NLP on MyCost lowered it from {last.cost:,.2f} (the "
                f"{last.name} track) to {final.cost:,.2f}.")
    else:
        final = dataclasses.replace(last, name="refined", status=Status.FALLBACK,
                                    seconds=seconds,
                                    message=f"the NLP on MyCost found nothing below the "
                                            f"{last.name} track: carries it")
        note = "--objective spso: the NLP on MyCost did not improve on the plan's final track."
    stages.append(final)
    bound = mycost_lower_bound(model, scenario)
    shortest = lower_bound(dataclasses.replace(judged, terrain=None, altitude=None))
    notes = (*result.notes, note,
             "Every cost here is MyCost (SPSO's 5 J1 + J2 + 10 J3 + J4, pixels and metres); "
             "length part = 5 J1, threat part = J2. Stages are judged against MyCost's own "
             "no-go discs with no margin (its 10 px danger band is priced, not forbidden); the "
             "band 100-200 m above the terrain holds for every point of every segment. The "
             f"bound {bound:,.2f} = 5 x the shortest way round those discs: no path costs less.")
    return dataclasses.replace(result, scenario=judged, stages=tuple(stages),
                               lower_bound=LowerBound(length=shortest.length, cost=bound,
                                                      path=shortest.path),
                               seconds=result.seconds + seconds, notes=notes, objective="spso")


def from_status(ipopt_status: str):
    return from_ipopt(ipopt_status) if ipopt_status else Status.OPTIMAL
