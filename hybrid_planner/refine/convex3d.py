"""A convex stage over terrain: the 2-D convex stage's subproblem with node heights and the
terrain linearised at sample points (issue 18 §4: "if it earns its place (measure it)").

Each subproblem (cvxpy + Clarabel, DPP, built once per shape) keeps the 2-D stage's inner
approximations of clearance, l_min, the turn limit and L_max (with 3-D lengths), and adds:
- the band [min_agl, max_agl] at m samples a segment, the terrain there replaced by its
  tangent plane at the current iterate (re-taken every iteration; the box trust region keeps
  the nodes within `trust` DEM cells, where the planes are close);
- climb and descent limits, conservative: dz <= tan(limit) d.u with d the current horizontal
  direction (d.u <= |u|).
Its horizontal track then gets the exact altitude profile (refine/profile.py), which holds the
band at every point or says that it cannot; the audit judges the result.

Measured against the 2-D convex stage in the same chain (`python benchmarks/bench_terrain.py
--convex-ablation`, reports/benchmarks.md): a lower J where the terrain shapes the track
(Jacksboro 37.1 against 39.05), at about twice the plan's time; so it runs in the convex
stage's place only when asked (`ConvexSettings(terrain=True)`, `plan --convex-terrain`).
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
from .convex import MAX_SLOTS, PENALTY, _unit, shared_values
from .cvxpy_import import load_cvxpy
from .profile import lift, with_heights
from .socp import Shared

cp = load_cvxpy()


def clear_and_turn(sub, Z, U, s_clear, s_turn) -> tuple[list, list]:
    """The clearance and turn-limit constraints of the 2-D stage's subproblem
    (refine/socp.py), in cvxpy: both ends of each segment on the free side of each slot's
    separating line, and both segments at a node within half the turn limit of its
    reference direction (`sub` holds the parameters)."""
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


def set_shared(sub, values: Shared) -> None:
    """The cvxpy subproblem's parameters from the numbers the convex stages share."""
    for name in ("normals", "offsets", "dirs", "refs", "cos_half", "lmin", "lmax",
                 "ltotal_min", "goal", "heading", "cos_heading", "lo", "hi", "center", "rho"):
        getattr(sub, name).value = getattr(values, name)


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


@dataclass(frozen=True)
class Convex3dSettings:
    max_iterations: int = 30
    samples_per_cell: float = 1.0
    """Band samples a segment (t = (j + 0.5) / m): this many per DEM cell of its longest
    segment, at least 8 (the exact check between samples is the profile's)."""
    margin_m: float = 3.0
    """The band at the samples is tightened by this (m), as in the 3-D NLP."""
    trust: float = 4.0
    """Trust region: at most this many DEM cells a move (a wider one was measured: the steps
    never reached its edge)."""
    tolerance: float = 1e-5


class _Subproblem3d:
    def __init__(self, n: int, k: int, m: int) -> None:
        self.n, self.k, self.m = n, k, m
        ns = n * m
        P = cp.Variable((n - 1, 2), name="nodes")
        H = cp.Variable(n - 1, name="heights")
        G = cp.Variable((1, 2), name="goal")
        ends = cp.Variable(2, name="end_heights")
        self.goal, self.end_heights = cp.Parameter(2), cp.Parameter(2)
        self.lo, self.hi = cp.Parameter(2), cp.Parameter(2)
        self.center, self.rho = cp.Parameter((n - 1, 2)), cp.Parameter(nonneg=True)
        self.normals, self.offsets = cp.Parameter((n * k, 2)), cp.Parameter(n * k)
        self.dirs3 = cp.Parameter((n, 3))
        self.refs = cp.Parameter((n - 1, 2))
        self.cos_half = cp.Parameter(nonneg=True)
        self.lmin, self.lmax = cp.Parameter(), cp.Parameter(nonneg=True)
        self.ltotal_min, self.dirs = cp.Parameter(), cp.Parameter((n, 2))
        self.heading, self.cos_heading = cp.Parameter(2), cp.Parameter(nonneg=True)
        self.up, self.down = cp.Parameter((n, 2)), cp.Parameter((n, 2))
        # ground(sample) = c + g . xy(sample), every term in unit coordinates
        self.c, self.g = cp.Parameter(ns), cp.Parameter((ns, 2))
        self.band_lo, self.band_hi = cp.Parameter(), cp.Parameter()
        Z = cp.vstack([np.zeros((1, 2)), P, G])
        W = cp.hstack([ends[0:1], H, ends[1:2]])
        U = Z[1:] - Z[:-1]
        dW = W[1:] - W[:-1]
        U3 = cp.hstack([U, cp.reshape(dW, (n, 1), order="C")])
        t = (np.arange(m) + 0.5) / m
        at = np.zeros((ns, n + 1))  # sample j of segment i: (1 - t) node i + t node i+1
        for i in range(n):
            at[i * m:(i + 1) * m, i] = 1 - t
            at[i * m:(i + 1) * m, i + 1] = t
        XY, Ws = at @ Z, at @ W
        agl = Ws - self.c - cp.sum(cp.multiply(self.g, XY), axis=1)
        s_clear = cp.Variable(n * k, nonneg=True)
        s_len = cp.Variable(n, nonneg=True)
        s_turn = cp.Variable(n - 1, nonneg=True)
        s_total = cp.Variable(2, nonneg=True)
        s_head = cp.Variable(nonneg=True)
        s_band = cp.Variable(ns, nonneg=True)
        s_climb = cp.Variable(n, nonneg=True)
        clear, turn = clear_and_turn(self, Z, U, s_clear, s_turn)
        cons = [
            G == cp.reshape(self.goal, (1, 2), order="C"), ends == self.end_heights,
            *clear,
            cp.sum(cp.multiply(self.dirs3, U3), axis=1) >= self.lmin - s_len,
            *turn,
            cp.sum(cp.norm(U3, 2, axis=1)) <= self.lmax + s_total[0],
            # L_min on the horizontal length (the 3-D one is at least that), so that the
            # exact profile the track gets after cannot undo it.
            cp.sum(cp.multiply(self.dirs, U)) >= self.ltotal_min - s_total[1],
            self.cos_heading * cp.norm(U[0], 2) <= self.heading @ U[0] + s_head,
            agl >= self.band_lo - s_band, agl <= self.band_hi + s_band,
            dW <= cp.sum(cp.multiply(self.up, U), axis=1) + s_climb,
            -dW <= cp.sum(cp.multiply(self.down, U), axis=1) + s_climb,
            P >= np.ones((n - 1, 1)) @ cp.reshape(self.lo, (1, 2), order="C"),
            P <= np.ones((n - 1, 1)) @ cp.reshape(self.hi, (1, 2), order="C"),
            cp.abs(P - self.center) <= self.rho,
        ]
        slack = (cp.sum(s_clear) + cp.sum(s_len) + cp.sum(s_turn) + cp.sum(s_total) + s_head
                 + cp.sum(s_band) + cp.sum(s_climb))
        self.problem = cp.Problem(cp.Minimize(n * (cp.sum_squares(U) + cp.sum_squares(dW))
                                              + PENALTY * slack), cons)
        self.P, self.H, self.slack = P, H, slack
        for parameter in self.problem.parameters():
            parameter.value = np.full(parameter.shape, 0.5)
        self.problem.get_problem_data(cp.CLARABEL)


def refine_convex3d(problem: RefineProblem, nodes: np.ndarray,
                    settings: Convex3dSettings = Convex3dSettings()) -> StageResult:
    t0 = time.perf_counter()
    scenario, terrain = problem.scenario, problem.terrain
    alt = scenario.altitude
    track = with_heights(scenario, terrain, nodes)
    n, L0 = len(track) - 1, problem.scale
    cell = terrain.cell_km
    longest = float(np.hypot(*np.diff(layout.ground(track), axis=0).T).max())
    m = int(min(64, max(8, math.ceil(settings.samples_per_cell * longest / cell))))
    rho = settings.trust * cell / L0
    zs = track[0, 2]

    def unit_z(z):  # heights (m AMSL) in unit coordinates, from S's
        return (np.asarray(z, float) - zs) / 1000 / L0

    k, slack, best_obj = 1, math.inf, math.inf
    status, message, it = Status.ACCEPTABLE, "iteration cap", 0
    t = (np.arange(m) + 0.5) / m
    for it in range(1, settings.max_iterations + 1):
        xy = layout.ground(track)
        reach = rho * math.sqrt(2) * L0 * 1.01
        geometry = problem.geometry(xy, reach)
        if len(problem.pieces) > MAX_SLOTS:
            limit = float(np.sort(geometry[0], axis=1)[:, MAX_SLOTS].min())
            if 0 < limit < reach:
                reach = limit * 0.999
                rho = reach / (math.sqrt(2) * L0 * 1.01)
        slots = problem.near_pairs(xy, reach, geometry)
        k = max(k, slot_count(slots))
        sub = problem.solvers.get(("convex3d", n, k, m), lambda: _Subproblem3d(n, k, m))
        z = problem.to_unit(xy)
        shared = shared_values(problem, xy, z, slots, geometry, rho, k)
        set_shared(sub, shared)
        dirs = shared.dirs
        dz = np.diff(unit_z(layout.heights(track)))
        sub.dirs3.value = _unit(np.column_stack([np.diff(z, axis=0), dz]))
        sub.up.value = math.tan(math.radians(min(alt.climb_limit_deg, 89.999))) * dirs
        sub.down.value = math.tan(math.radians(min(alt.descent_limit_deg, 89.999))) * dirs
        pts = (xy[:-1, None, :] + t[None, :, None] * (xy[1:] - xy[:-1])[:, None, :]).reshape(-1, 2)
        grad = terrain.gradient(pts) / 1000  # m per km -> unit heights per unit length
        sub.g.value = grad
        sub.c.value = unit_z(terrain.height(pts)) - np.sum(grad * problem.to_unit(pts), axis=1)
        sub.band_lo.value = (alt.min_agl + settings.margin_m) / 1000 / L0
        sub.band_hi.value = (alt.max_agl - settings.margin_m) / 1000 / L0
        sub.end_heights.value = unit_z([track[0, 2], track[-1, 2]])
        st, why = solve(sub.problem)
        message = why or message
        if not st.has_solution:
            rho /= 4
            if rho * L0 < cell / 64:
                status, message = st, f"subproblem {st.value} at iteration {it}"
                break
            continue
        inner = problem.track_from_unit(np.vstack([z[:1], sub.P.value, z[-1:]]))
        heights = np.concatenate([[zs], sub.H.value * 1000 * L0 + zs, [track[-1, 2]]])
        track = np.column_stack([inner, heights])
        obj = float(sub.problem.value)
        improved, best_obj = best_obj - obj, min(best_obj, obj)
        slack = float(sub.slack.value)
        if slack < 1e-9 and 0 <= improved < settings.tolerance * abs(obj):
            status, message = Status.OPTIMAL, f"converged in {it} iterations"
            break
    lifted = lift(scenario, terrain, layout.ground(track))
    if lifted.status is not Status.OPTIMAL:
        return StageResult(nodes=track, status=Status.FAILED, iterations=it,
                           seconds=time.perf_counter() - t0,
                           message=f"3-D convex ({message}): its track's exact profile "
                                   "cannot hold the band")
    return StageResult(nodes=lifted.nodes, status=status, iterations=it,
                       seconds=time.perf_counter() - t0,
                       message=f"3-D convex, terrain linearised ({message}); exact profile")
