"""Convex stage: sequential convex programming with cvxpy + Clarabel (SPEC §2).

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
The objective w1 sum l_i^2 is exact (a clear track has no threat cost). The problem is built
once per shape (segments, slots) with cvxpy Parameters (DPP) and re-solved.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np

from ..space import nodes as layout
from ..status import Status, from_cvxpy
from .common import RefineProblem, StageResult, slot_count
from .cvxpy_import import load_cvxpy

cp = load_cvxpy()

#: Exact-penalty weight on slacks (unit coordinates; the objective is O(1)).
PENALTY = 100.0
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


class _Subproblem:
    """The parametrised convex subproblem for n segments and k threat slots per segment."""

    def __init__(self, n: int, k: int) -> None:
        self.n, self.k = n, k
        P = cp.Variable((n - 1, 2), name="nodes")
        self.goal = cp.Parameter(2)
        self.lo, self.hi = cp.Parameter(2), cp.Parameter(2)
        self.center = cp.Parameter((n - 1, 2))
        self.rho = cp.Parameter(nonneg=True)
        self.normals = cp.Parameter((n * k, 2))
        self.offsets = cp.Parameter(n * k)
        self.dirs = cp.Parameter((n, 2))
        self.lmin = cp.Parameter()
        self.refs = cp.Parameter((n - 1, 2))
        self.cos_half = cp.Parameter(nonneg=True)
        self.lmax = cp.Parameter(nonneg=True)
        self.ltotal_min = cp.Parameter()
        self.heading = cp.Parameter(2)
        self.cos_heading = cp.Parameter(nonneg=True)
        # T enters as a variable pinned by an equality: keeping Z parameter-free keeps the
        # products parameter x Z below DPP, so re-solves skip canonicalisation.
        G = cp.Variable((1, 2), name="goal")
        Z = cp.vstack([np.zeros((1, 2)), P, G])
        U = Z[1:] - Z[:-1]
        s_clear = cp.Variable(n * k, nonneg=True)
        s_len = cp.Variable(n, nonneg=True)
        s_turn = cp.Variable(n - 1, nonneg=True)
        s_total = cp.Variable(2, nonneg=True)
        s_head = cp.Variable(nonneg=True)
        norms = cp.norm(U, 2, axis=1)
        clear, turn = clear_and_turn(self, Z, U, s_clear, s_turn)
        cons = [
            G == cp.reshape(self.goal, (1, 2), order="C"),
            *clear,
            cp.sum(cp.multiply(self.dirs, U), axis=1) >= self.lmin - s_len,
            *turn,
            cp.sum(norms) <= self.lmax + s_total[0],
            cp.sum(cp.multiply(self.dirs, U)) >= self.ltotal_min - s_total[1],
            # The first segment within the turn limit of the heading flown into S (a cone:
            # convex for limits up to 90 deg, which is used as the cone beyond).
            self.cos_heading * cp.norm(U[0], 2) <= self.heading @ U[0] + s_head,
            P >= np.ones((n - 1, 1)) @ cp.reshape(self.lo, (1, 2), order="C"),
            P <= np.ones((n - 1, 1)) @ cp.reshape(self.hi, (1, 2), order="C"),
            cp.abs(P - self.center) <= self.rho,
        ]
        slack = cp.sum(s_clear) + cp.sum(s_len) + cp.sum(s_turn) + cp.sum(s_total) + s_head
        self.objective = n * cp.sum_squares(U)
        self.problem = cp.Problem(cp.Minimize(self.objective + PENALTY * slack), cons)
        self.P, self.slack = P, slack
        # Canonicalise now (any parameter values will do; each solve sets its own), so that
        # building is the whole cost of a new shape and its first solve is as fast as the rest.
        for parameter in self.problem.parameters():
            parameter.value = np.full(parameter.shape, 0.5)
        self.problem.get_problem_data(cp.CLARABEL)


def clear_and_turn(sub, Z, U, s_clear, s_turn) -> tuple[list, list]:
    """The clearance and turn-limit constraints both convex subproblems share: both ends of
    each segment on the free side of each slot's separating line, and both segments at a node
    within half the turn limit of its reference direction (`sub` holds the parameters)."""
    n, k = sub.n, sub.k
    # Rows of the pair constraints: segment i's start and end node, repeated per slot.
    pick0 = np.zeros((n * k, n + 1))
    pick1 = np.zeros((n * k, n + 1))
    for i in range(n):
        pick0[i * k:(i + 1) * k, i] = 1.0
        pick1[i * k:(i + 1) * k, i + 1] = 1.0
    return [
        cp.sum(cp.multiply(sub.normals, pick0 @ Z), axis=1) >= sub.offsets - s_clear,
        cp.sum(cp.multiply(sub.normals, pick1 @ Z), axis=1) >= sub.offsets - s_clear,
    ], [
        sub.cos_half * cp.norm(U[:-1], 2, axis=1)
        <= cp.sum(cp.multiply(sub.refs, U[:-1]), axis=1) + s_turn,
        sub.cos_half * cp.norm(U[1:], 2, axis=1)
        <= cp.sum(cp.multiply(sub.refs, U[1:]), axis=1) + s_turn,
    ]


def set_shared(sub, problem: RefineProblem, xy: np.ndarray, z: np.ndarray, slots, geometry,
               rho: float) -> np.ndarray:
    """The parameters both convex subproblems share, from the current horizontal track, `xy`
    in km and `z` in unit coordinates: the slots' separating lines, directions and turn
    references, segment and track lengths, the incoming heading, the box and the trust
    region. The unit directions."""
    n, scale = len(xy) - 1, problem.scale
    normals, offsets, _, _ = problem.separating_lines(xy, slots, sub.k, geometry)
    a = normals.reshape(-1, 2)
    sub.normals.value = a
    # a.x >= offset in km is a.z >= (offset - a.S) / scale in unit coordinates.
    sub.offsets.value = (offsets.ravel() - a @ problem.start) / scale
    dirs = _unit(np.diff(z, axis=0))
    sub.dirs.value = dirs
    sub.refs.value = _unit(dirs[:-1] + dirs[1:])
    sub.cos_half.value = math.cos(problem.max_turn / 2)
    sub.lmin.value = problem.min_segment / scale
    sub.lmax.value = problem.max_length / scale
    sub.ltotal_min.value = problem.min_length / scale if problem.min_length > 0 else -10.0 * n
    sub.goal.value = problem.to_unit(problem.goal)
    if problem.heading is not None:
        sub.heading.value = problem.heading
        sub.cos_heading.value = max(math.cos(problem.max_turn), 0.0)
    else:  # void: 0 <= 0
        sub.heading.value = np.zeros(2)
        sub.cos_heading.value = 0.0
    sub.lo.value = problem.to_unit(problem.lower)
    sub.hi.value = problem.to_unit(problem.upper)
    sub.center.value = z[1:-1]
    sub.rho.value = rho
    return dirs


def subproblem_for(problem: RefineProblem, n: int, k: int) -> _Subproblem:
    """The built cvxpy subproblem for n segments and k slots per segment, from the problem's
    cache."""
    return problem.solvers.get(("convex", n, k), lambda: _Subproblem(n, k))


def solve(subproblem) -> tuple[Status, str]:
    """Solve a built subproblem with Clarabel: its status, and why when the solver raised."""
    try:
        with warnings.catch_warnings():
            # cvxpy warns on stderr about inaccurate solutions; the status says it here.
            warnings.simplefilter("ignore")
            # A fresh Clarabel solver each time: cvxpy's warm start updates the one it kept
            # from the subproblem's last solve, and the answer then depends on what that was
            # (7e-9 km on the paper's convex stage): the same seed gave another track after
            # other plans in the same process (a Planner, a batch worker). About 4% slower.
            subproblem.solve(solver=cp.CLARABEL, warm_start=False)
        return from_cvxpy(subproblem.status), ""
    except cp.error.SolverError as exc:
        return Status.FAILED, f"Clarabel: {exc}"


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
    for it in range(1, settings.max_iterations + 1):
        track = problem.from_unit(z)
        # Nodes move at most rho (inf-norm), segment points at most rho sqrt 2: every pair
        # closer than that gets a slot. Past MAX_SLOTS per segment the trust region shrinks
        # instead, so that the pairs left out stay out of reach (and the shapes stay small).
        reach = rho * math.sqrt(2) * scale * 1.01
        geometry = problem.geometry(track)  # once per iteration: pairs and lines share it
        if len(problem.pieces) > MAX_SLOTS:
            clear = np.sort(geometry[0], axis=1)[:, MAX_SLOTS]
            limit = float(clear.min())
            # (A segment inside more than MAX_SLOTS discs keeps its reach and gets more slots.)
            if 0 < limit < reach:
                reach = limit * 0.999
                rho = reach / (math.sqrt(2) * scale * 1.01)
        slots = problem.near_pairs(track, reach, geometry)
        # Slots only grow within a run: each new shape costs a cvxpy canonicalisation.
        k = max(k, slot_count(slots))
        sub = subproblem_for(problem, n, k)
        set_shared(sub, problem, track, z, slots, geometry, rho)
        st, why = solve(sub.problem)
        message = why or message
        if not st.has_solution:
            rho /= 4
            if rho < settings.min_trust_radius:
                status, message = st, f"subproblem {st.value} at iteration {it}"
                break
            continue
        new_inner = sub.P.value
        obj = float(sub.problem.value)
        step = np.abs(new_inner - z[1:-1]).max()
        z = np.vstack([z[:1], new_inner, z[-1:]])
        improved = best_obj - obj
        best_obj = min(best_obj, obj)
        slack = float(sub.slack.value)
        if step >= 0.9 * rho:
            rho = min(2 * rho, settings.max_trust_radius)
        if slack < 1e-9 and 0 <= improved < settings.tolerance * abs(obj):
            status, message = Status.OPTIMAL, f"converged in {it} iterations"
            break
    else:
        if slack > 1e-9:  # the cap came with constraints still relaxed: not a usable answer
            status, message = Status.ITERATION_LIMIT, f"slack {slack:.3g} left after {it} iterations"
    return StageResult(nodes=problem.track_from_unit(z), status=status, iterations=it,
                       seconds=time.perf_counter() - t0, message=message)
