"""NLP stage over terrain: x, y and z of every node at once, CasADi + Ipopt (SPEC §6).

The horizontal problem is the 2-D NLP's (separating lines for every slotted obstacle piece,
turn limit, segment lengths), with 3-D lengths in J and L_max, climb and descent limits, and
the band [min_agl, max_agl] at m sample points a segment. The terrain enters as its tangent
plane at each sample, re-taken round the last iterate within a trust region (sequential
linearisation: the solver is built once per shape and every terrain is a parameter; CasADi's
B-spline interpolant takes minutes to build on a 1,000 x 1,000 DEM).

What the solver answers is never trusted as a pass: its horizontal track gets the exact
altitude profile (refine/profile.py), which holds the band at every point of every segment
or says that it cannot; the audit then judges the result.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..space import nodes as layout
from ..space.altitude import where_the_band_fails
from ..status import Status, from_ipopt
from .common import RefineProblem, StageResult, slot_count
from .nlp import LAZY_VERTICES, NlpSettings, nearest_vertices, separation, slot_mask
from .profile import lift, with_heights
from .solvers import budget_status, interrupts_kept, iteration_budget

#: Price of a unit of band slack (unit heights) against J's O(1) scaled length term.
SLACK_WEIGHT = 1e4
#: The band at the samples is tightened by this (m): the terrain between samples and the
#: tangent planes' error are the exact profile's to settle.
MARGIN_M = 3.0


@dataclass(frozen=True)
class Terrain3dSettings:
    samples: int = 12
    """Band sample points per segment (doubled while the exact profile still fails)."""
    rounds: int = 6
    """Re-linearisations of the terrain."""
    trust: float = 4.0
    """Trust region: horizontal moves of at most this many DEM cells a round."""


class _Solver3d:
    def __init__(self, n: int, k: int, K: int, m: int, settings: NlpSettings,
                 heading: bool = False) -> None:
        nk, ns = n * k, n * m
        nz = 2 * (n - 1) + (n - 1) + 3 * nk + 2 * ns
        x = ca.SX.sym("x", nz)
        # goal(2), z ends(2), vertices, mask, rho, cos theta, lmin^2, lmax, L_min, then per sample
        # h0, gx, gy, px, py (terrain plane, unit coordinates), then band lo, hi, tan climb,
        # tan descent; with a heading (mid-flight, a via leg), its direction (2) and the cosine
        # of the turn limit (only then: the solvers without one stay as they were).
        npar = 2 + 2 + 3 * nk * K + nk + 4 + 5 * ns + 5 + (3 if heading else 0)
        p = ca.SX.sym("p", npar)
        goal, zends = p[0:2], p[2:4]
        o = 4
        verts = ca.reshape(p[o:o + 2 * nk * K], 2, nk * K)
        o += 2 * nk * K
        mask = p[o:o + nk * K]
        o += nk * K
        rho = p[o:o + nk]
        o += nk
        cos_t, lmin2, lmax, ltotal_min = p[o], p[o + 1], p[o + 2], p[o + 3]
        o += 4
        plane = ca.reshape(p[o:o + 5 * ns], 5, ns)
        o += 5 * ns
        lo, hi, tan_c, tan_d, weight = p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4]
        o += 5
        inner = ca.reshape(x[:2 * (n - 1)], 2, n - 1)
        heights = x[2 * (n - 1):3 * (n - 1)]
        normals = ca.reshape(x[3 * (n - 1):3 * (n - 1) + 2 * nk], 2, nk)
        offs = x[3 * (n - 1) + 2 * nk:3 * (n - 1) + 3 * nk]
        # Elastic band: a warm start far below a ridge is infeasible for the linearised
        # problem within its trust region; the slack, paid at `weight`, pulls it out round by round.
        s_lo = x[3 * (n - 1) + 3 * nk:3 * (n - 1) + 3 * nk + ns]
        s_hi = x[3 * (n - 1) + 3 * nk + ns:]
        Z = ca.horzcat(ca.DM.zeros(2, 1), inner, goal)
        W = ca.vertcat(zends[0], heights, zends[1]).T  # 1 x (n+1), unit coordinates
        U = Z[:, 1:] - Z[:, :-1]
        dW = W[:, 1:] - W[:, :-1]
        l2 = ca.sum1(U * U)
        length = ca.sqrt(l2)
        f = n * (ca.sum2(l2) + ca.sum2(dW * dW)) + weight * (ca.sum1(s_lo) + ca.sum1(s_hi))
        g_end0, g_end1, g_vert, g_norm = separation(Z, normals, offs, verts, mask, rho, n, k, K)
        dots = ca.sum1(U[:, :-1] * U[:, 1:])
        g_turn = dots - cos_t * length[:-1] * length[1:]
        total = ca.sum2(ca.sqrt(l2 + dW * dW))
        # L_min on the horizontal length (the 3-D one is at least that), so that the exact
        # profile the solution gets after cannot undo it.
        horizontal = ca.sum2(length)
        # Band at samples t = s/m of each segment: z(t) - plane(xy(t)) in [lo, hi].
        seg = np.repeat(np.arange(n), m)
        t = np.tile(np.arange(m) / m, n)
        P = Z[:, list(seg)] + ca.repmat(ca.DM(t).T, 2, 1) * U[:, list(seg)]
        zs = W[:, list(seg)] + ca.DM(t).T * dW[:, list(seg)]
        ground = plane[0, :] + plane[1, :] * (P[0, :] - plane[3, :]) \
            + plane[2, :] * (P[1, :] - plane[4, :])
        agl = zs - ground
        g_climb_up = tan_c * length - dW
        g_climb_dn = tan_d * length + dW
        g = ca.vertcat(g_end0, g_end1, g_vert, g_norm, g_turn.T, (l2 - lmin2).T, total - lmax,
                       horizontal - ltotal_min, agl.T + s_lo - lo, agl.T - s_hi - hi, g_climb_up.T, g_climb_dn.T)
        if heading:  # the first segment within the turn limit of the heading flown into S
            g = ca.vertcat(g, p[o] * U[0, 0] + p[o + 1] * U[1, 0] - p[o + 2] * length[0])
        inf = ca.inf
        self.nz, self.npar, self.n, self.k, self.K, self.m = nz, npar, n, k, K, m
        self.heading = heading
        self.lbg = np.concatenate([np.zeros(2 * nk + nk * K), np.full(nk, -inf), np.zeros(n - 1),
                                   np.zeros(n), [-inf], [0.0], np.zeros(ns), np.full(ns, -inf),
                                   np.zeros(2 * n), np.zeros(1 if heading else 0)])
        self.ubg = np.concatenate([np.full(2 * nk + nk * K, inf), np.ones(nk), np.full(n - 1, inf),
                                   np.full(n, inf), [0.0], [inf], np.full(ns, inf), np.zeros(ns),
                                   np.full(2 * n, inf), np.full(1 if heading else 0, inf)])
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": settings.max_iter, "ipopt.tol": 1e-8,
                "ipopt.constr_viol_tol": settings.constr_viol_tol,
                "ipopt.mu_strategy": "adaptive", "error_on_fail": False,
                "show_eval_warnings": False}
        self.max_iter = settings.max_iter
        self.budget = iteration_budget(nz, int(g.shape[0]))
        opts["iteration_callback"] = self.budget
        self.solver = ca.nlpsol("refine3d", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)


def _solver3d(problem: RefineProblem, n: int, k: int, K: int, m: int, settings: NlpSettings,
              heading: bool) -> _Solver3d:
    """The built 3-D solver of this shape; a smaller iteration budget (the pipeline's repair
    budget) runs on the full budget's solver where it is built (refine.solvers.iteration_budget)."""
    extra = ("heading",) if heading else ()
    if settings.max_iter < NlpSettings.max_iter:
        full = replace(settings, max_iter=NlpSettings.max_iter)
        built = problem.solvers.peek(("nlp3d", n, k, K, m, full) + extra)
        if built is not None:
            return built
    return problem.solvers.get(("nlp3d", n, k, K, m, settings) + extra,
                               lambda: _Solver3d(n, k, K, m, settings, heading))


def _no_iterate_holds(scenario, terrain, track: np.ndarray, status: Status, message: str,
                      iterations: int, seconds: float) -> StageResult:
    """The stage's result when no iterate's exact profile holds the band: the last track,
    and where the band fails along it."""
    alt = scenario.altitude
    lifted = lift(scenario, terrain, layout.ground(track)).nodes
    where = where_the_band_fails(scenario, terrain, lifted)
    return StageResult(nodes=track, status=Status.FAILED if status.has_solution else status,
                       iterations=iterations, seconds=seconds,
                       message=f"3-D NLP ({message}): no iterate whose exact profile holds "
                               f"the band [{alt.min_agl:g}, {alt.max_agl:g}] m{where}")


def refine_nlp3d(problem: RefineProblem, nodes: np.ndarray, settings: NlpSettings = NlpSettings(),
                 terrain_settings: Terrain3dSettings = Terrain3dSettings()) -> StageResult:
    t0 = time.perf_counter()
    scenario, terrain = problem.scenario, problem.terrain
    alt = scenario.altitude
    track = with_heights(scenario, terrain, nodes)
    L0 = problem.scale
    cell = terrain.cell_km
    m = terrain_settings.samples
    status, message, iterations = Status.FAILED, "", 0
    best, best_cost = None, math.inf
    # A start that crosses an obstacle gets one round without a trust region (the separating
    # lines must be free to move it out), then the region applies.
    clear = problem.clearances(layout.ground(track))
    radius = BOUNDLESS if (clear < 0).any() else terrain_settings.trust * cell
    current = (_violation(terrain, alt, track), _cost(track))
    if current[0] == 0.0 and not (clear < -1e-9).any():
        best, best_cost = track, current[1]  # a start that already holds: kept unless bettered
    rounds = 0
    # A budget below the full one (the pipeline's repair budget) holds for the whole stage,
    # every linearisation together: per solve, six of them took up to 6x the budget.
    repair = settings.max_iter < NlpSettings.max_iter
    for rounds in range(1, terrain_settings.rounds + 1):
        if repair and iterations >= settings.max_iter:
            break
        slots = problem.near_pairs(layout.ground(track), settings.reach * L0)
        every = problem.pieces.vertices.shape[1]
        # The vertices nearest each separating line first (LAZY_VERTICES, as in 2-D); an
        # answer crossed through one left out is solved again with all of them.
        for K in dict.fromkeys((min(every, LAZY_VERTICES), every)):
            if repair and iterations >= settings.max_iter:
                break
            out, stats, budget = _solved(problem, track, slots, radius, K, m, settings,
                                         settings.max_iter - iterations if repair else None)
            message = budget_status(stats, budget)
            status = from_ipopt(message)
            iterations += int(stats.get("iter_count", 0))
            if not status.has_solution:
                break
            trial = _answer(problem, np.array(out["x"]).ravel(), track)
            xy = layout.ground(trial)
            clear = not (problem.clearances(xy) < -1e-9).any()
            if clear:
                break
        if not status.has_solution:
            # A start that crosses an obstacle cannot leave it within a trust region: give
            # up on it at once rather than shrink the region further.
            if radius >= BOUNDLESS or (problem.clearances(layout.ground(track)) < 0).any():
                break
            radius /= 2
            if radius < cell / 8:
                break
            continue
        trial, score, better, lifted = _judged(scenario, terrain, trial, current, clear,
                                               radius >= BOUNDLESS)
        if not (better and clear):
            radius /= 2
            if radius < cell / 8:
                break
            continue
        moved = float(np.abs(xy - layout.ground(track)).max())
        track, current = trial, score
        radius = min(radius, terrain_settings.trust * cell)
        if score[0] <= MARGIN_M:  # close to the band: the exact profile decides
            lifted = lifted or lift(scenario, terrain, xy)
            if lifted.status is Status.OPTIMAL:
                cost = _cost(lifted.nodes)
                if cost < best_cost:
                    best, best_cost = lifted.nodes, cost
        if best is not None and moved < 1e-2 * cell:
            break
    if best is None:
        return _no_iterate_holds(scenario, terrain, track, status, message, iterations,
                                 time.perf_counter() - t0)
    return StageResult(nodes=best, status=Status.OPTIMAL, iterations=iterations,
                       seconds=time.perf_counter() - t0,
                       message=f"3-D NLP, {rounds} linearisations ({message}); exact profile")


def _solved(problem: RefineProblem, track: np.ndarray, slots, radius: float, K: int, m: int,
            settings: NlpSettings, budget: int | None):
    """One solve of the linearised problem round `track`, K vertices a slot: (Ipopt's answer,
    its stats, the iteration budget it ran under)."""
    sol = _solver3d(problem, len(track) - 1, slot_count(slots), K, m, settings,
                    problem.heading is not None)
    sol.budget.limit(budget)
    with interrupts_kept():
        out = sol.solver(**_instance(problem, sol, track, slots, radius))
    return out, sol.solver.stats(), sol.budget


def _answer(problem: RefineProblem, xs: np.ndarray, track: np.ndarray) -> np.ndarray:
    """The solver's variables as a track (x, y km; z m AMSL), its ends as they were."""
    n, L0, zs = len(track) - 1, problem.scale, track[0, 2]
    inner = xs[:2 * (n - 1)].reshape(n - 1, 2)
    xy = problem.track_from_unit(np.vstack([problem.to_unit(track[:1, :2]), inner,
                                            problem.to_unit(track[-1:, :2])]))
    zz = np.concatenate([[zs], xs[2 * (n - 1):3 * (n - 1)] * L0 * 1000 + zs, [track[-1, 2]]])
    return np.column_stack([xy, zz])


def _judged(scenario, terrain, trial: np.ndarray, current: tuple[float, float], clear: bool,
            boundless: bool):
    """(track, (band violation, J), whether the step is kept, its exact profile if taken).
    Trust region on the true terrain: a step is kept when it lowers the exact band violation
    (or keeps it nil and lowers J); otherwise the linearisation was too far out."""
    alt = scenario.altitude
    score = (_violation(terrain, alt, trial), _cost(trial))
    better = score[0] < current[0] - 1e-3 or (score[0] <= 1e-3 and score[1] < current[1])
    if boundless and clear:
        better = True  # the first step out of an obstacle is kept whatever the band says
    lifted = None
    if clear and not better and score[0] <= RESCUE_M:
        # The solver's heights miss the band a little between its samples, but the
        # horizontal step may still be good: the exact profile re-chooses the heights.
        lifted = lift(scenario, terrain, layout.ground(trial))
        if lifted.status is Status.OPTIMAL:
            lifted_score = (_violation(terrain, alt, lifted.nodes), _cost(lifted.nodes))
            if lifted_score[0] <= 1e-3 and lifted_score[1] < current[1]:
                trial, score, better = lifted.nodes, lifted_score, True
    return trial, score, better, lifted


#: A step whose heights miss the exact band by at most this much in all (m) is judged by its
#: exact profile instead (on a DEM's own surface the solver's samples rarely hold it exactly).
RESCUE_M = 30.0
#: A trust radius (km) that bounds nothing.
BOUNDLESS = 1e9


def _violation(terrain, alt, track: np.ndarray) -> float:
    """Exact band excess summed over segments (m)."""
    return float(sum(max(alt.min_agl - b.lowest, 0.0) + max(b.highest - alt.max_agl, 0.0)
                     for b in terrain.bands(track)))


def _cost(nodes: np.ndarray) -> float:
    d = np.diff(nodes, axis=0)
    return float(np.sum(d[:, 0] ** 2 + d[:, 1] ** 2 + (d[:, 2] / 1000) ** 2))


def _instance(problem: RefineProblem, sol: _Solver3d, track: np.ndarray, slots, radius: float):
    n, k, K, m = sol.n, sol.k, sol.K, sol.m
    L0 = problem.scale
    scenario, terrain = problem.scenario, problem.terrain
    alt = scenario.altitude
    xy = layout.ground(track)
    zs = track[0, 2]
    normals, offsets, verts, grown = problem.separating_lines(xy, slots, k)
    a = normals.reshape(-1, 2)
    if K < verts.shape[2]:
        verts, mask = nearest_vertices(problem, slots, normals, verts, K)
    else:
        mask = slot_mask(problem, slots, n, k, K)
    t = np.arange(m) / m
    pts = xy[:-1, None, :] + t[None, :, None] * (xy[1:] - xy[:-1])[:, None, :]
    pts = pts.reshape(-1, 2)
    h0 = terrain.height(pts)
    grad = terrain.gradient(pts)  # m per km
    # In unit coordinates: heights (m) as (z - zs) / 1000 / L0, positions as (x - S) / L0.
    unit_pts = problem.to_unit(pts)
    plane = np.column_stack([(h0 - zs) / 1000 / L0, grad[:, 0] / 1000, grad[:, 1] / 1000,
                             unit_pts[:, 0], unit_pts[:, 1]])
    par = np.concatenate([
        problem.to_unit(problem.goal),
        [0.0, (track[-1, 2] - zs) / 1000 / L0],
        problem.to_unit(verts.reshape(-1, 2)).ravel(), mask.ravel(), grown.ravel() / L0,
        [math.cos(problem.max_turn), (problem.min_segment / L0) ** 2, problem.max_length / L0,
         problem.min_length / L0],
        plane.ravel(),
        # The band (unit heights), tightened by MARGIN_M.
        [(alt.min_agl + MARGIN_M) / 1000 / L0, (alt.max_agl - MARGIN_M) / 1000 / L0,
         math.tan(math.radians(min(alt.climb_limit_deg, 89.999))),
         math.tan(math.radians(min(alt.descent_limit_deg, 89.999))), SLACK_WEIGHT],
        [*problem.heading, math.cos(problem.max_turn)] if sol.heading else [],
    ])
    z_unit = problem.to_unit(xy)
    b0 = (offsets.ravel() - a @ problem.start) / L0
    w0 = (track[1:-1, 2] - zs) / 1000 / L0
    ns = n * m
    x0 = np.concatenate([z_unit[1:-1].ravel(), w0, a.ravel(), b0, np.zeros(2 * ns)])
    lo_u, hi_u = problem.to_unit(problem.lower), problem.to_unit(problem.upper)
    r = radius / L0
    lo_xy = np.maximum(z_unit[1:-1] - r, lo_u).ravel()
    hi_xy = np.minimum(z_unit[1:-1] + r, hi_u).ravel()
    nk = n * k
    lbx = np.concatenate([lo_xy, np.full(n - 1, -ca.inf), np.full(2 * nk, -1.0),
                          np.full(nk, -ca.inf), np.zeros(2 * ns)])
    ubx = np.concatenate([hi_xy, np.full(n - 1, ca.inf), np.full(2 * nk, 1.0),
                          np.full(nk, ca.inf), np.full(2 * ns, ca.inf)])
    return {"x0": x0, "p": par, "lbx": lbx, "ubx": ubx, "lbg": sol.lbg, "ubg": sol.ubg}
