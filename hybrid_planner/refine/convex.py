"""Convex stage: sequential convex programming, each subproblem solved by Clarabel (SPEC §2).

Each subproblem is an inner (conservative) convex approximation of the flight and clearance
constraints around the current track, so an iterate that needs no slack satisfies the real
constraints:
- clearance: one separating line per nearby (segment, piece) pair with both segment ends on
  its free side (exact for the whole segment, linear; discs and polygons alike);
- l_min: d_i . u_i >= l_min with d_i the current unit direction (|u| >= d.u);
- turn limit: both segments at node i within theta_max/2 of a reference direction r_i (a
  second-order cone each), so their angle is at most theta_max;
- sum |u_i| <= L_max as second-order cones; a box trust region; elastic slacks with an exact
  penalty so that an infeasible coarse track still gives a solvable subproblem.
The objective w1 sum l_i^2 is exact (a clear track has no threat cost). Each subproblem goes
to Clarabel as its conic form, laid out by hand (refine/socp.py; cvxpy's statement of the same
problem is the reference it is tested against).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..space import nodes as layout
from ..status import Status
from . import socp
from .common import RefineProblem, StageResult, slot_count
from .socp import PENALTY, Shared

__all__ = ["ConvexSettings", "MAX_SLOTS", "PENALTY", "refine_convex", "shared_values"]
#: A subproblem whose slacks sum to more than FAR_SLACK (unit: |T - S|) and fell by less than
#: STALL_SHARE over STALL_ITERATIONS iterations ends the stage: the penalty has settled where
#: the track stays that far from its clearances, farther than the pipeline repairs
#: (pipeline.REPAIR_REACH, measured in the same unit). Not below it: a re-plan round a pop-up
#: disc over Jacksboro had a candidate at 0.00037 whose J still fell 2% after its slack
#: settled, and its NLP passed only from the longer run.
FAR_SLACK = 0.02
STALL_ITERATIONS = 3
STALL_SHARE = 0.01
#: At most this many threat slots per segment (the trust region shrinks to keep it so).
MAX_SLOTS = 8


@dataclass(frozen=True)
class ConvexSettings:
    max_iterations: int = 15
    """SCP iterations at most."""
    trust_radius: float = 0.05
    """Initial trust region half-width, in units of |T - S|."""
    max_trust_radius: float = 0.4
    min_trust_radius: float = 1e-6
    tolerance: float = 1e-5
    """Stop when the relative decrease of the objective falls below this."""
    terrain: bool = False
    """Over terrain, the terrain-linearised 3-D subproblem instead (refine/convex3d.py): a
    lower J on Jacksboro (37.1 against 39.05) at about twice the plan's time, so not the
    default (reports/benchmarks.md)."""


def shared_values(problem: RefineProblem, xy: np.ndarray, z: np.ndarray, slots, geometry,
                  rho: float, k: int) -> Shared:
    """The numbers both convex subproblems share, from the current horizontal track, `xy`
    in km and `z` in unit coordinates: the slots' separating lines, directions and turn
    references, segment and track lengths, the incoming heading, the box and the trust
    region."""
    n, scale = len(xy) - 1, problem.scale
    normals, offsets, _, _ = problem.separating_lines(xy, slots, k, geometry)
    a = normals.reshape(-1, 2)
    dirs = _unit(np.diff(z, axis=0))
    heading = problem.heading is not None
    return Shared(
        normals=a,
        # a.x >= offset in km is a.z >= (offset - a.S) / scale in unit coordinates.
        offsets=(offsets.ravel() - a @ problem.start) / scale,
        dirs=dirs, refs=_unit(dirs[:-1] + dirs[1:]),
        cos_half=math.cos(problem.max_turn / 2),
        lmin=problem.min_segment / scale, lmax=problem.max_length / scale,
        ltotal_min=problem.min_length / scale if problem.min_length > 0 else -10.0 * n,
        goal=problem.to_unit(problem.goal),
        # Without a heading the cone is void: 0 <= 0.
        heading=np.asarray(problem.heading, float) if heading else np.zeros(2),
        cos_heading=max(math.cos(problem.max_turn), 0.0) if heading else 0.0,
        lo=problem.to_unit(problem.lower), hi=problem.to_unit(problem.upper),
        center=z[1:-1], rho=rho)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def refine_convex(problem: RefineProblem, nodes: np.ndarray,
                  settings: ConvexSettings = ConvexSettings()) -> StageResult:
    t0 = time.perf_counter()
    nodes = layout.ground(nodes)  # horizontal (3-D tracks get their profile after)
    n = len(nodes) - 1
    scale = problem.scale
    z = problem.to_unit(nodes)
    rho = settings.trust_radius
    status, message, it = Status.ACCEPTABLE, "iteration cap", 0
    best_obj = math.inf
    slack = math.inf
    k = 1
    slacks = []
    for it in range(1, settings.max_iterations + 1):
        track = problem.from_unit(z)
        # Nodes move at most rho (inf-norm), segment points at most rho sqrt 2: every pair
        # closer than that gets a slot. Past MAX_SLOTS per segment the trust region shrinks
        # instead, so that the pairs left out stay out of reach (and the shapes stay small).
        reach = rho * math.sqrt(2) * scale * 1.01
        geometry = problem.geometry(track, reach)  # once per iteration: pairs, lines share it
        if len(problem.pieces) > MAX_SLOTS:
            clear = np.sort(geometry[0], axis=1)[:, MAX_SLOTS]
            limit = float(clear.min())
            # (A segment inside more than MAX_SLOTS discs keeps its reach and gets more slots.)
            if 0 < limit < reach:
                reach = limit * 0.999
                rho = reach / (math.sqrt(2) * scale * 1.01)
        slots = problem.near_pairs(track, reach, geometry)
        # Slots only grow within a run: a void slot constrains nothing, and the stage keeps
        # the subproblem shapes it was measured with.
        k = max(k, slot_count(slots))
        answer = socp.solve(n, k, shared_values(problem, track, z, slots, geometry, rho, k))
        st = answer.status
        message = answer.message or message
        if not st.has_solution:
            rho /= 4
            if rho < settings.min_trust_radius:
                status, message = st, f"subproblem {st.value} at iteration {it}"
                break
            continue
        new_inner = answer.inner
        obj = answer.objective
        step = np.abs(new_inner - z[1:-1]).max()
        z = np.vstack([z[:1], new_inner, z[-1:]])
        improved = best_obj - obj
        best_obj = min(best_obj, obj)
        slack = answer.slack
        if step >= 0.9 * rho:
            rho = min(2 * rho, settings.max_trust_radius)
        if slack < 1e-9 and 0 <= improved < settings.tolerance * abs(obj):
            status, message = Status.OPTIMAL, f"converged in {it} iterations"
            break
        slacks.append(slack)
        if slack > FAR_SLACK and len(slacks) > STALL_ITERATIONS \
                and slack > (1 - STALL_SHARE) * slacks[-1 - STALL_ITERATIONS]:
            status, message = Status.ITERATION_LIMIT, f"slack {slack:.3g} stalled at iteration {it}"
            break
    else:
        if slack > 1e-9:  # the cap came with constraints still relaxed: not a usable answer
            status, message = Status.ITERATION_LIMIT, f"slack {slack:.3g} left after {it} iterations"
    return StageResult(nodes=problem.track_from_unit(z), status=status, iterations=it,
                       seconds=time.perf_counter() - t0, message=message)
