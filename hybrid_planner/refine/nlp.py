"""NLP stage: the exact nonconvex refinement problem in CasADi, solved by Ipopt (SPEC §2).

Variables: the interior nodes and, per (segment, piece slot), a separating line: a normal a
with |a|^2 <= 1 and an offset b, the piece's vertices on one side (by its radius plus the
clearance), both segment ends on the other. A segment clears a convex piece iff such a line
exists, so clearance is exact for every point of every segment, for discs and polygons alike. Turn limit in the smooth form
u.v >= cos(theta_max)|u||v|, l_i^2 >= l_min^2, sum l_i <= L_max, box bounds. All scenario data
are parameters, so one solver serves every problem of the same shape (segments, slots).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from ..space import nodes as layout
from ..status import Status, from_ipopt
from .common import INFLATE_KM, RefineProblem, StageResult, slot_count
from .solvers import budget_status, interrupts_kept, iteration_budget


@dataclass(frozen=True)
class NlpSettings:
    max_iter: int = 300
    """Ipopt iteration cap."""
    tol: float = 1e-9
    """Ipopt's overall tolerance (unit coordinates)."""
    constr_viol_tol: float = 1e-10
    reach: float = 0.05
    """Pairs within this fraction of |T - S| of the warm start get a slot (the warm start is
    close to the optimum; a pair it misses and the solution crosses gets a slot and a re-solve)."""
    rounds: int = 4
    """Re-solves with more slots when an unmodelled pair ends up violated (or a slotted piece
    through a vertex left out, LAZY_VERTICES)."""
    hold_start: bool = False
    """Hold every node within reach / sqrt 2 of a clear start from the first round, not only
    after an answer crossed a piece it had no slot for: for the chord rescue's start, which
    winds past walls beyond the reach (S inside a spiral), whose first free round was always
    thrown away (measured: 77 iterations, 1.15 s)."""


class _Solver:
    """nlpsol for n segments, k slots per segment and K vertices per piece, with its bounds.

    Per slot s: a normal a_s (|a_s| <= 1) and an offset b_s with b_s >= a_s.v + rho_s for
    every vertex v of the slot's piece (rho_s: its radius plus the clearance; vertices masked
    out are void) and a_s.P >= b_s at both ends of the segment. Since |a_s| <= 1, every point
    within rho_s of the piece has a_s.x <= b_s: the whole segment clears it, for discs (one
    vertex) and polygons alike."""

    def __init__(self, n: int, k: int, K: int, settings: NlpSettings, corners: bool) -> None:
        self.n, self.k, self.K = n, k, K
        self.max_iter = settings.max_iter
        nk = n * k
        nz = 2 * (n - 1) + 3 * nk
        x = ca.SX.sym("x", nz)
        # parameters: goal(2), vertices(nk*K*2), mask(nk*K), rho(nk), cos theta, lmin^2, lmax,
        # ltot_min, turn radius, heading (2), cos of the heading's turn limit (-1: none)
        npar = 2 + 3 * nk * K + nk + 8
        p = ca.SX.sym("p", npar)
        goal = p[0:2]
        o = 2
        verts = ca.reshape(p[o:o + 2 * nk * K], 2, nk * K)
        o += 2 * nk * K
        mask = p[o:o + nk * K]
        o += nk * K
        rho = p[o:o + nk]
        o += nk
        cos_t, lmin2, lmax, ltot_min, radius, hx, hy, cos_h = (p[o + i] for i in range(8))
        inner = ca.reshape(x[:2 * (n - 1)], 2, n - 1)
        normals = ca.reshape(x[2 * (n - 1):2 * (n - 1) + 2 * nk], 2, nk)
        offs = x[2 * (n - 1) + 2 * nk:]
        Z = ca.horzcat(ca.DM.zeros(2, 1), inner, goal)
        U = Z[:, 1:] - Z[:, :-1]
        l2 = ca.sum1(U * U)
        length = ca.sqrt(l2)
        # Objective scaled to O(1): n sum |u|^2 in unit coordinates.
        f = n * ca.sum2(l2)
        g_end0, g_end1, g_vert, g_norm = separation(Z, normals, offs, verts, mask, rho, n, k, K)
        dots = ca.sum1(U[:, :-1] * U[:, 1:])
        g_turn = dots - cos_t * length[:-1] * length[1:]
        total = ca.sum2(length)
        g_head = hx * U[0, 0] + hy * U[1, 0] - cos_h * length[0]  # first turn from the heading
        g = ca.vertcat(g_end0, g_end1, g_vert, g_norm,
                       g_turn.T, (l2 - lmin2).T, total - lmax, total - ltot_min, g_head)
        n_corner = 0
        if corners:
            # Fillet cuts r tan(theta/2) = r |u x v| / (|u||v| + u.v) at both ends fit in l_i.
            # |u x v| is smoothed as if every turn were at least 1e-3 rad: conservative, and
            # Ipopt keeps a bounded curvature at straight-through nodes.
            cross = U[0, :-1] * U[1, 1:] - U[1, :-1] * U[0, 1:]
            floor = 1e-3 * length[:-1] * length[1:]
            half_tan = ca.sqrt(cross * cross + floor * floor) / (length[:-1] * length[1:] + dots)
            cut = ca.horzcat(0, radius * half_tan, 0)
            g = ca.vertcat(g, (length - cut[:-1] - cut[1:]).T)
            # The fillet at node v lies in the triangle (entry_v, P_v, exit_v). Putting exit_v
            # on the free side of segment v-1's separating lines and entry_v on the free side
            # of segment v's makes that triangle, hence the arc, clear every slotted piece.
            unit = U / ca.repmat(length, 2, 1)
            entry = Z[:, 1:-1] - unit[:, :-1] * ca.repmat(cut[1:-1], 2, 1)
            exit_ = Z[:, 1:-1] + unit[:, 1:] * ca.repmat(cut[1:-1], 2, 1)
            # Slots of segment i (columns i*k..i*k+k-1): exit of node i+1, entry of node i.
            seg = np.repeat(np.arange(n), k)
            cols_end = np.nonzero(seg < n - 1)[0]
            cols_start = np.nonzero(seg > 0)[0]
            g_exit = ca.sum1(normals[:, list(cols_end)] * exit_[:, list(seg[cols_end])]) \
                - offs[list(cols_end)].T
            g_entry = ca.sum1(normals[:, list(cols_start)] * entry[:, list(seg[cols_start] - 1)]) \
                - offs[list(cols_start)].T
            g = ca.vertcat(g, g_exit.T, g_entry.T)
            n_corner = n + len(cols_end) + len(cols_start)
        self.nz, self.npar = nz, npar
        inf = ca.inf
        self.lbg = np.concatenate([np.zeros(2 * nk + nk * K), np.full(nk, -inf), np.zeros(n - 1),
                                   np.zeros(n), [-inf], [0.0], [0.0], np.zeros(n_corner)])
        self.ubg = np.concatenate([np.full(2 * nk + nk * K, inf), np.ones(nk), np.full(n - 1, inf),
                                   np.full(n, inf), [0.0], [inf], [inf], np.full(n_corner, inf)])
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                "ipopt.max_iter": settings.max_iter, "ipopt.tol": settings.tol,
                "ipopt.constr_viol_tol": settings.constr_viol_tol,
                "ipopt.mu_strategy": "adaptive", "error_on_fail": False,
                # NaN warnings (a narrow gap, a degenerate segment) would go to the user's
                # terminal; Ipopt's return status carries them into the stage message instead.
                "show_eval_warnings": False}
        self.budget = iteration_budget(nz, int(g.shape[0]))
        opts["iteration_callback"] = self.budget
        self.solver = ca.nlpsol("refine", "ipopt", {"x": x, "p": p, "f": f, "g": g}, opts)
        self._expressions = (x, p, f, g)

    @functools.cached_property
    def functions(self) -> dict:
        """The same problem as plain functions, for peers (benchmarks run SLSQP on it); built
        on demand, since the Jacobian's function costs a third of the solver's build."""
        x, p, f, g = self._expressions
        return {"f": ca.Function("f", [x, p], [f]),
                "grad_f": ca.Function("grad_f", [x, p], [ca.gradient(f, x)]),
                "g": ca.Function("g", [x, p], [g]),
                "jac_g": ca.Function("jac_g", [x, p], [ca.jacobian(g, x)])}


def separation(Z, normals, offs, verts, mask, rho, n: int, k: int, K: int) -> tuple:
    """The separating-line constraints of every (segment, slot) for nodes Z (2 x n+1): both
    segment ends on the free side (>= 0), every unmasked vertex of the slot's piece at least
    its radius plus the clearance on the other (>= 0), |a|^2 (<= 1)."""
    # Slot s of segment i is column i*k + s: its segment's start node is column i of Z.
    start_col = np.repeat(np.arange(n), k)
    Z0, Z1 = Z[:, list(start_col)], Z[:, list(start_col + 1)]
    g_end0 = (ca.sum1(normals * Z0) - offs.T).T
    g_end1 = (ca.sum1(normals * Z1) - offs.T).T
    slot_of_vertex = list(np.repeat(np.arange(n * k), K))
    g_vert = offs[slot_of_vertex] - ca.sum1(normals[:, slot_of_vertex] * verts).T \
        - rho[slot_of_vertex] + (1 - mask) * _VOID
    return g_end0, g_end1, g_vert, ca.sum1(normals * normals).T


#: A slotted piece closer than its clearance by more than this (km) was crossed through a
#: vertex the solve left out: more than the inflation the stages add to the margin, which
#: covers the solver's own tolerance (1e-10 in unit coordinates, 1e-7 km on the paper's scale).
LAZY_TOLERANCE = INFLATE_KM
#: Added to a masked-out vertex constraint (unit coordinates): far beyond any track.
_VOID = 10.0


#: Vertices of a piece a slot constrains at most: the ones nearest its separating line. A
#: piece crossed through a vertex left out is caught by the exact check after the solve and
#: solved again with the vertices chosen round the new line (a lazy constraint); the solver's
#: size then no longer grows with the polygons' vertex counts.
LAZY_VERTICES = 4


def _vertex_slots(problem: RefineProblem) -> int:
    return min(problem.pieces.vertices.shape[1], LAZY_VERTICES)


def nearest_vertices(problem: RefineProblem, slots: list[list[int]], normals: np.ndarray,
                     all_verts: np.ndarray, K: int) -> tuple[np.ndarray, np.ndarray]:
    """Per slot the K vertices of its piece nearest its separating line (largest a.v), and
    their mask (n, k, K): 1 for a vertex constrained, 0 for a void one. Padding repeats a real
    vertex, which constrains nothing new; an unused slot keeps one (void) vertex."""
    n, k = normals.shape[:2]
    near = np.argsort(-np.einsum("nkvd,nkd->nkv", all_verts, normals), axis=-1, kind="stable")
    verts = np.take_along_axis(all_verts, near[..., :K, None], axis=2)
    return verts, slot_mask(problem, slots, n, k, K)


def slot_mask(problem: RefineProblem, slots: list[list[int]], n: int, k: int, K: int
              ) -> np.ndarray:
    """(n, k, K) 1 for each slot's vertex that is constrained (the first K of its piece's),
    0 for a void one; an unused slot keeps one (void) vertex."""
    mask = np.zeros((n, k, K))
    mask[..., 0] = 1.0
    for i, pieces in enumerate(slots):
        for s_idx, j in enumerate(pieces):
            mask[i, s_idx, :min(problem.pieces.count[j], K)] = 1.0
    return mask


def solver_for(problem: RefineProblem, n: int, k: int, settings: NlpSettings) -> _Solver:
    """The built Ipopt solver for n segments and k slots per segment, from the problem's cache."""
    K = _vertex_slots(problem)
    corners = problem.turn_radius > 0
    settings = replace(settings, hold_start=False)  # the same built solver either way
    full = replace(settings, max_iter=NlpSettings.max_iter)
    if settings.max_iter < full.max_iter:
        # A smaller budget (the pipeline's repair budget) runs on the full one's solver,
        # stopped by its iteration callback, where that solver is built already.
        built = problem.solvers.peek(("nlp", n, k, K, full, corners))
        if built is not None:
            return built
    return problem.solvers.get(("nlp", n, k, K, settings, corners),
                               lambda: _Solver(n, k, K, settings, corners))


def instance(problem: RefineProblem, track: np.ndarray, slots: list[list[int]],
             settings: NlpSettings, fixed: tuple[int, ...] = ()) -> tuple[_Solver, dict]:
    """The cached solver for this shape and its numeric data (x0, p, lbx, ubx); the interior
    nodes in `fixed` (via points) are held where the track has them by equal bounds, which
    Ipopt treats as parameters, so the same built solver serves tracks with and without them."""
    n = len(track) - 1
    scale = problem.scale
    k = slot_count(slots)
    K = _vertex_slots(problem)
    sol = solver_for(problem, n, k, settings)
    normals, offsets, all_verts, grown = problem.separating_lines(track, slots, k)
    a = normals.reshape(-1, 2)
    verts, mask = nearest_vertices(problem, slots, normals, all_verts, K)
    par = np.concatenate([
        problem.to_unit(problem.goal),
        problem.to_unit(verts.reshape(-1, 2)).ravel(),  # column-major 2 x nk*K
        mask.ravel(),
        grown.ravel() / scale,
        [math.cos(problem.max_turn), (problem.min_segment / scale) ** 2,
         problem.max_length / scale,
         problem.min_length / scale if problem.min_length > 0 else -1.0,
         problem.turn_radius / scale,
         *(problem.heading if problem.heading is not None else (0.0, 0.0)),
         math.cos(problem.max_turn) if problem.heading is not None else -1.0],
    ])
    z = problem.to_unit(track)
    b0 = (offsets.ravel() - a @ problem.start) / scale
    x0 = np.concatenate([z[1:-1].ravel(), a.ravel(), b0])
    lo_u, hi_u = problem.to_unit(problem.lower), problem.to_unit(problem.upper)
    nk = n * k
    lbx = np.concatenate([np.tile(lo_u, n - 1), np.full(2 * nk, -1.0), np.full(nk, -ca.inf)])
    ubx = np.concatenate([np.tile(hi_u, n - 1), np.full(2 * nk, 1.0), np.full(nk, ca.inf)])
    for i in fixed:
        lbx[2 * (i - 1):2 * i] = ubx[2 * (i - 1):2 * i] = z[i]
    return sol, {"x0": x0, "p": par, "lbx": lbx, "ubx": ubx}


def _hold_within(data: dict, z: np.ndarray, box: float) -> None:
    """Narrows the interior nodes' bounds in `data` to within `box` (unit) of z's."""
    inner = z[1:-1].ravel()
    m = len(inner)
    data["lbx"][:m] = np.maximum(data["lbx"][:m], inner - box)
    data["ubx"][:m] = np.minimum(data["ubx"][:m], inner + box)
    data["x0"][:m] = np.clip(data["x0"][:m], data["lbx"][:m], data["ubx"][:m])


def _on_edge(z_new: np.ndarray, z_old: np.ndarray, box: float) -> bool:
    """Whether a node of z_new stopped at the trust region round z_old (within 1%)."""
    return bool((np.abs(z_new[1:-1] - z_old[1:-1]) > 0.99 * box).any())


def refine_nlp(problem: RefineProblem, nodes: np.ndarray,
               settings: NlpSettings = NlpSettings(), fixed: tuple[int, ...] = ()) -> StageResult:
    """The NLP from `nodes`; the interior nodes in `fixed` stay where they are (via points)."""
    if fixed and not all(0 < i < len(nodes) - 1 for i in fixed):
        raise ValueError(f"fixed nodes {fixed} must be interior nodes of a {len(nodes) - 1}-segment track")
    if problem.terrain is not None:
        raise ValueError("refine_nlp is the 2-D NLP: over terrain the stage is "
                         "refine.nlp3d.refine_nlp3d (refine.stages.TerrainNlp accepts it)")
    t0 = time.perf_counter()
    nodes = layout.ground(nodes)
    n = len(nodes) - 1
    scale = problem.scale
    track = np.asarray(nodes, float)
    slots = problem.near_pairs(track, settings.reach * scale)
    status, message, iterations = Status.FAILED, "", 0
    result = track
    box = None  # the trust region, once a solve has crossed a pair it had no slot for
    if settings.hold_start and (problem.clearances(track) >= -LAZY_TOLERANCE).all():
        box = settings.reach * (1 - 1e-9) / math.sqrt(2)
    for round_ in range(settings.rounds):
        sol, data = instance(problem, track, slots, settings, fixed)
        if box is not None:
            _hold_within(data, problem.to_unit(track), box)
        z = problem.to_unit(track)
        sol.budget.limit(settings.max_iter if settings.max_iter < sol.max_iter else None)
        with interrupts_kept():
            out = sol.solver(**data, lbg=sol.lbg, ubg=sol.ubg)
        stats = sol.solver.stats()
        message = budget_status(stats, sol.budget)
        status = from_ipopt(message)
        iterations += int(stats.get("iter_count", 0))
        inner = np.array(out["x"]).ravel()[:2 * (n - 1)].reshape(n - 1, 2)
        result = problem.track_from_unit(np.vstack([z[:1], inner, z[-1:]]))
        result[list(fixed)] = track[list(fixed)]  # exactly, not through the unit round trip
        if not status.has_solution:
            break
        # A pair without a slot may have been crossed: give it one and solve again; a slotted
        # piece crossed through a vertex it left out: solve again with the vertices chosen
        # round the new separating line.
        clear = problem.clearances(result)
        missing = [[j for j in np.nonzero(row < 0)[0] if j not in slots[i]]
                   for i, row in enumerate(clear)]
        lazy = any((clear[i, s] < -LAZY_TOLERANCE).any() for i, s in enumerate(slots) if s)
        at_edge = box is not None and _on_edge(problem.to_unit(result), z, box)
        if not any(missing) and not lazy and not at_edge:
            break
        if any(missing) and box is None and (problem.clearances(track) >= -LAZY_TOLERANCE).all():
            # It crossed what it did not see (a wall beyond the reach: a winding way, a
            # spiral's next turn): from the clear start again, each node held within reach /
            # sqrt 2 of it, so no point of a segment moves by more than the reach and every
            # piece it could touch has a slot. Where the box stops it, the next round goes
            # on from there with the slots round it.
            box = settings.reach * (1 - 1e-9) / math.sqrt(2)
            slots = [sorted(set(s) | set(m)) for s, m in zip(slots, missing)]
            continue
        if box is not None:
            track = result
            slots = problem.near_pairs(track, settings.reach * scale)
        else:
            slots = [sorted(set(s) | set(m)) for s, m in zip(slots, missing)]
            track = result
        if round_ == settings.rounds - 1:
            status, message = (
                (Status.ACCEPTABLE, "trust region still active at the last round")
                if at_edge and not any(missing) and not lazy
                else (Status.FAILED, "unmodelled threat pairs still crossed"))
    return StageResult(nodes=result, status=status, iterations=iterations,
                       seconds=time.perf_counter() - t0, message=message)
