"""What a plan is made of, as data: its settings, each stage's judged track (`Stage`, built
by `judged_stage`), the candidates and the result. The pipeline (pipeline.py) and the via
planner (via.py) both build them; neither needs the other to.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ..checks.audit import Audit, audit_track
from ..earth.terrain import terrain_of
from ..model.scenario import Scenario
from ..objective.cost import CostModel
from ..refine.profile import lift
from ..search import SearchResult, SearchSettings
from ..space import nodes as layout
from ..space.altitude import cost_terms, los_exposure
from ..status import Status

if TYPE_CHECKING:  # the refinement backends load only when a plan refines
    from ..refine.bound import LowerBound
    from ..refine.convex import ConvexSettings
    from ..refine.nlp import NlpSettings


@dataclass(frozen=True)
class PlanSettings:
    algorithm: str | None = None
    """Coarse search (default: the scenario's planner.algorithm)."""
    search: SearchSettings | None = None
    """Search settings (default: from the scenario's [planner])."""
    candidates: int | None = None
    """Coarse candidates of distinct homotopy classes to refine (default: the scenario's)."""
    convex: ConvexSettings | None = None
    """Convex stage settings (None: defaults)."""
    nlp: NlpSettings | None = None
    """NLP stage settings (None: defaults)."""
    refine: bool = True
    """False: stop after the coarse stage (batch studies of the search alone)."""
    graph_seed: bool = True
    """Also refine the lower bound's shortest path (resampled to n segments) when its
    homotopy class is not among the swarm's candidates (beyond the paper)."""
    global_search: str = "swarm"
    """'swarm': the coarse search runs; 'none': plan from the initial tracks and the graph
    seed only (for the track rather than a study of the search; re-planning)."""

    def __post_init__(self) -> None:
        if self.global_search not in ("swarm", "none"):
            raise ValueError(f"global_search must be 'swarm' or 'none', got {self.global_search!r}")


@dataclass(frozen=True, eq=False)
class Stage:
    name: str
    nodes: np.ndarray
    cost: float
    """The paper's J of the nodes."""
    length_cost: float
    threat_cost: float
    exposure: float
    """Exact exposure integral (beyond the paper)."""
    feasible: bool
    """g(gamma) = 0: every flight constraint holds (clearance aside)."""
    seconds: float
    status: Status
    message: str
    iterations: int
    """Solver iterations (SCP iterations, Ipopt iterations) or search generations."""
    evaluations: int
    audit: Audit

    def __repr__(self) -> str:
        return (f"Stage({self.name}, J={self.cost:,.1f}, status={self.status.value}, "
                f"passed={self.audit.passed}, {len(self.nodes)} nodes, {self.seconds:.3f} s)")

    @property
    def success(self) -> bool:
        """The stage's track passes the audit (what a caller can fly)."""
        return self.audit.passed

    def to_dict(self) -> dict:
        """The stage as result.json holds it (the same vocabulary as SearchResult.to_dict)."""
        return self.to_json()

    def to_json(self) -> dict:
        return {"name": self.name, "nodes": self.nodes.tolist(), "cost": self.cost,
                "length_cost": self.length_cost, "threat_cost": self.threat_cost,
                "exposure": self.exposure, "feasible": self.feasible, "seconds": self.seconds,
                "status": self.status.value, "message": self.message, "success": self.success,
                "iterations": self.iterations, "evaluations": self.evaluations,
                "audit": {**self.audit.summary(), "flight_ok": self.audit.flight_ok,
                          "blind_crossings": list(self.audit.blind_crossings),
                          "failures": [c.__dict__ for c in self.audit.failures()]}}


@dataclass(frozen=True, eq=False)
class Candidate:
    signature: tuple[int, ...]
    """Winding number of the track around each threat and zone: its homotopy class."""
    source: str
    """'swarm' (the search's final memory), 'initial' (a warm start), 'graph' (the lower
    bound's shortest path) or 'chords' (clear chords along the shortest way round: a rescue
    when nothing else passes, refine/links.py)."""
    coarse: Stage
    stages: dict = field(default_factory=dict)
    """Refinement stage name (registry.REFINE_STAGES) -> its Stage."""

    @property
    def convex(self) -> Stage | None:
        return self.stages.get("convex")

    @property
    def refined(self) -> Stage | None:
        return self.stages.get("refined")


@dataclass(frozen=True, eq=False)
class PlanResult:
    scenario: Scenario
    seed: int
    stages: tuple[Stage, ...]
    lower_bound: LowerBound | None
    """None when refinement is off."""
    search: SearchResult
    candidates: tuple[Candidate, ...]
    winner: int
    settings: PlanSettings
    seconds: float
    notes: tuple[str, ...] = field(default=())

    flown: np.ndarray | None = None
    """A re-plan: the nodes already flown (the old track's S up to the UAV's position)."""
    history: np.ndarray | None = None
    """A re-plan: the whole flight so far, from the first plan's S (every re-plan's flown
    part in turn) to the UAV's position."""
    objective: str = "j"
    """What every stage's cost is: 'j', the paper's J; 'spso', the SPSO benchmark's MyCost
    (`plan --objective spso`, spso/plan.py)."""

    def __repr__(self) -> str:
        gap = "–" if self.gap is None else f"{self.gap:.3%}"
        return (f"PlanResult(scenario={self.scenario.name!r}, seed={self.seed}, "
                f"status={self.final.status.value}, J={self.final.cost:,.1f}, "
                f"passed={self.final.audit.passed}, gap={gap}, stages="
                f"{[st.name for st in self.stages]}, {self.seconds:.3f} s)")

    def stage(self, name: str) -> Stage:
        return next(s for s in self.stages if s.name == name)

    @property
    def final(self) -> Stage:
        return self.stages[-1]

    @property
    def gap(self) -> float | None:
        """Certified relative optimality gap of the final track: (J - LB) / LB."""
        if self.lower_bound is None or not self.final.audit.passed:
            return None
        return (self.final.cost - self.lower_bound.cost) / self.lower_bound.cost


def judged_stage(name: str, scenario: Scenario, model: CostModel, nodes: np.ndarray, seconds: float,
           status: Status, message: str = "", iterations: int = 0, evaluations: int = 0) -> Stage:
    """A stage's track judged: J, its terms, the audit. Over terrain a horizontal track is
    first given its best altitude profile (refine/profile.py), so every stage is 3-D."""
    nodes = np.asarray(nodes, float)
    if scenario.three_d and not layout.has_heights(nodes):
        profile = lift(scenario, terrain_of(scenario), nodes)
        nodes, seconds = profile.nodes, seconds + profile.seconds
        message = "; ".join(m for m in (message, profile.message) if m)
    flat = layout.ground(nodes)
    ev = model.evaluate(flat)
    extra = seen = 0.0
    audit = audit_track(scenario, nodes)
    if scenario.three_d:
        extra = sum(cost_terms(scenario, nodes))
        if _seen_km(audit) > 0:  # a line-of-sight radar adds to J where it sees the track
            seen = scenario.cost.w_threat * los_exposure(scenario, terrain_of(scenario), nodes)
    return Stage(name=name, nodes=nodes, cost=float(ev.cost[0]) + extra + seen,
                 length_cost=float(ev.length_cost[0]) + extra,
                 threat_cost=float(ev.threat_cost[0]) + seen,
                 exposure=float(model.exact_exposure(flat)),
                 feasible=audit.flight_ok if scenario.three_d else bool(ev.feasible[0]),
                 seconds=seconds, status=status, message=message, iterations=iterations,
                 evaluations=evaluations, audit=audit)


def _seen_km(audit) -> float:
    """The track's proven seen length (km) by line-of-sight radars, from its audit (0 when it
    has none)."""
    return max((c.value for c in audit.checks if c.constraint == "line_of_sight"
                and c.item.startswith("track /")), default=0.0)
