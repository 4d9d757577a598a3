"""The 2-D convex stage's subproblem (refine/convex.py) laid out for Clarabel by hand.

The problem cvxpy stated before (its reference copy is in tests/test_socp.py), without
cvxpy: importing cvxpy cost most of the 2-D `plan` command's fixed time (about 0.8 s of
1.9 s on a 2-core AMD EPYC), and each solve its canonicalisation. In unit coordinates, S at
the origin, Z_0 = 0, Z_1..Z_{n-1} the free nodes, Z_n = T, U_i = Z_{i+1} - Z_i:

    min  n sum |U_i|^2 + PENALTY (sum of the slacks)
    s.t. a_is . Z_i >= b_is - s_is and a_is . Z_{i+1} >= b_is - s_is   (each slot's line)
         d_i . U_i >= l_min - s_i                                       (segment lengths)
         cos(theta/2) |U_j| <= r_i . U_j + s_i, j = i, i + 1            (turns, cones)
         sum t_i <= L_max + s, t_i >= |U_i|;  sum d_i . U_i >= L_min - s
         cos(limit) |U_0| <= h . U_0 + s                                (the heading)
         lo <= Z_j <= hi, |Z_j - centre_j| <= rho                       (box, trust region)
         every slack >= 0

Clarabel's form is min 1/2 x'Px + q'x, A x + s = b, s in the cones: a row "g(x) >= 0" with
g = G x + h is A = -G, b = h in the non-negative cone, and a cone (w, v) with w >= |v| is
three such rows in a second-order cone. Columns: the free nodes (2 each), the clearance,
length, turn, total and heading slacks, then t_i.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from ..status import Status

#: Exact-penalty weight on slacks (unit coordinates; the objective is O(1)).
PENALTY = 100.0
#: Clarabel's absolute and relative duality-gap tolerances.
GAP_TOL = 1e-10


@dataclass(frozen=True)
class Shared:
    """The subproblem's numbers (unit coordinates), from the current track."""

    normals: np.ndarray
    """(n k, 2) each slot's separating line's normal; the segment's ends on a . x >= offset."""
    offsets: np.ndarray
    dirs: np.ndarray
    """(n, 2) the current unit direction of each segment."""
    refs: np.ndarray
    """(n - 1, 2) each node's turn reference: the two segments' mean direction."""
    cos_half: float
    lmin: float
    lmax: float
    ltotal_min: float
    goal: np.ndarray
    heading: np.ndarray
    cos_heading: float
    lo: np.ndarray
    hi: np.ndarray
    center: np.ndarray
    """(n - 1, 2) the trust region's centre: the current free nodes."""
    rho: float


@dataclass(frozen=True)
class Answer:
    status: Status
    message: str
    inner: np.ndarray | None
    """(n - 1, 2) the free nodes, or None without a solution."""
    objective: float
    slack: float


class _Columns:
    """Where each variable sits among x's columns, for n segments and k slots a segment."""

    def __init__(self, n: int, k: int) -> None:
        self.clear = 2 * (n - 1)  # after the free nodes' 2 (n - 1) columns
        self.length = self.clear + n * k
        self.turn = self.length + n
        self.total = self.turn + (n - 1)
        self.head = self.total + 2
        self.t = self.head + 1
        self.count = self.t + n
        self.slacks = np.arange(self.clear, self.t)


def _node_maps(n: int, count: int, goal: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray,
                                                               sp.csr_matrix, np.ndarray]:
    """Z (2(n+1),) = Zm x + cz and U (2n,) = Um x + cu, entries (node, coordinate) row-major."""
    rows = 2 + np.arange(2 * (n - 1))  # Z_1..Z_{n-1}
    Zm = sp.csr_matrix((np.ones(2 * (n - 1)), (rows, np.arange(2 * (n - 1)))),
                       shape=(2 * (n + 1), count))
    cz = np.zeros(2 * (n + 1))
    cz[2 * n:] = goal
    diff = sp.diags([-np.ones(2 * n), np.ones(2 * n)], [0, 2], shape=(2 * n, 2 * (n + 1)),
                    format="csr")
    return Zm, cz, diff @ Zm, diff @ cz


def _picks(weights: np.ndarray, at: np.ndarray, width: int) -> sp.csr_matrix:
    """Rows r: weights[r] (2,) on entries 2 at[r] and 2 at[r] + 1 of a (width,) vector."""
    r = np.repeat(np.arange(len(at)), 2)
    c = (2 * np.repeat(at, 2) + np.tile([0, 1], len(at)))
    return sp.csr_matrix((weights.ravel(), (r, c)), shape=(len(at), width))


def _unit_rows(cols: np.ndarray, count: int, scale: float = 1.0) -> sp.csr_matrix:
    return sp.csr_matrix((np.full(len(cols), scale), (np.arange(len(cols)), cols)),
                         shape=(len(cols), count))


class _ConeRows:
    """Second-order cones (w, v) with w = r_j . U_j + x[extra] and v = scale_j U_j (or w =
    x[extra] alone where r_j = 0 and v = U_j), gathered as triplets of G x + h."""

    def __init__(self, n: int, count: int, cu: np.ndarray) -> None:
        self.n, self.columns, self.cu = n, count, cu.reshape(n, 2)
        self.rows, self.cols, self.vals, self.h = [], [], [], []
        self.count = 0

    def _terms(self, rows: np.ndarray, j: np.ndarray, coef: np.ndarray) -> None:
        """coef (m, 2) . U_j into rows (m,): +coef on node j + 1's columns (free ones), -coef
        on node j's."""
        for c in (0, 1):
            up = j <= self.n - 2
            self._put(rows[up], 2 * j[up] + c, coef[up, c])
            down = j >= 1
            self._put(rows[down], 2 * (j[down] - 1) + c, -coef[down, c])

    def copy(self) -> _ConeRows:
        """Another set of rows starting from these (their arrays are shared, never changed)."""
        out = _ConeRows.__new__(_ConeRows)
        out.n, out.columns, out.cu, out.count = self.n, self.columns, self.cu, self.count
        out.rows, out.cols, out.vals, out.h = [*self.rows], [*self.cols], [*self.vals], [*self.h]
        return out

    def _put(self, rows, cols, vals) -> None:
        self.rows.append(rows)
        self.cols.append(cols)
        self.vals.append(vals)

    def add(self, j: np.ndarray, refs: np.ndarray, extra: np.ndarray, scale: np.ndarray) -> None:
        m = len(j)
        base = 3 * (self.count + np.arange(m))
        self._terms(base, j, refs)
        self._put(base, extra, np.ones(m))
        cu = self.cu[j]
        h = np.empty((m, 3))
        h[:, 0] = np.sum(refs * cu, axis=1)
        for c in (0, 1):
            self._terms(base + 1 + c, j, np.column_stack([scale, scale]) * (np.arange(2) == c))
            h[:, 1 + c] = scale * cu[:, c]
        self.h.append(h.ravel())
        self.count += m

    def matrix(self) -> tuple[sp.csr_matrix, np.ndarray]:
        G = sp.csr_matrix((np.concatenate(self.vals), (np.concatenate(self.rows),
                                                       np.concatenate(self.cols))),
                          shape=(3 * self.count, self.columns))
        return G, np.concatenate(self.h)


@dataclass(frozen=True)
class _Fixed:
    """What a subproblem's layout takes from (n, k, T) alone, built once per shape."""

    col: _Columns
    Zm: sp.csr_matrix
    cz: np.ndarray
    Um: sp.csr_matrix
    cu: np.ndarray
    slot_rows: sp.csr_matrix
    length_rows: sp.csr_matrix
    total_row: sp.csr_matrix
    total_slack: sp.csr_matrix
    free: sp.csr_matrix
    slack_rows: sp.csr_matrix
    speed_cones: _ConeRows
    P: sp.csc_matrix
    P_upper: sp.csc_matrix
    q: np.ndarray
    constant: float


@lru_cache(maxsize=32)
def _fixed(n: int, k: int, goal: tuple[float, float]) -> _Fixed:
    col = _Columns(n, k)
    N = col.count
    Zm, cz, Um, cu = _node_maps(n, N, np.asarray(goal, float))
    seg = np.arange(n)
    speed = _ConeRows(n, N, cu)
    speed.add(seg, np.zeros((n, 2)), col.t + seg, np.ones(n))  # t_i >= |U_i|
    # n |Um x + cu|^2 = 1/2 x'(2n Um'Um)x + (2n Um'cu)'x + n cu'cu
    P = (2.0 * n * (Um.T @ Um)).tocsc()
    q = 2.0 * n * (Um.T @ cu)
    q[col.slacks] += PENALTY
    return _Fixed(
        col, Zm, cz, Um, cu, slot_rows=_unit_rows(col.clear + np.arange(n * k), N),
        length_rows=_unit_rows(col.length + seg, N),
        total_row=_unit_rows([col.total], N) - sp.csr_matrix(
            (np.ones(n), (np.zeros(n, int), col.t + seg)), shape=(1, N)),
        total_slack=_unit_rows([col.total + 1], N), free=_unit_rows(np.arange(2 * (n - 1)), N),
        slack_rows=_unit_rows(col.slacks, N), speed_cones=speed, P=P,
        P_upper=sp.triu(P).tocsc(), q=q, constant=n * float(cu @ cu))


def _layout(n: int, k: int, v: Shared):
    """(P, q, A, b, cones, constant of the objective, columns) of the subproblem, and P's
    upper triangle (what Clarabel takes)."""
    import clarabel

    f = _fixed(n, k, tuple(float(c) for c in np.asarray(v.goal, float)))
    col, Zm, cz, Um, cu = f.col, f.Zm, f.cz, f.Um, f.cu
    seg = np.arange(n)
    slot_seg = np.repeat(seg, k)
    G, h = [], []  # g = G x + h >= 0

    def nonneg(Gb, hb):
        G.append(sp.csr_matrix(Gb))
        h.append(np.asarray(hb, float).ravel())

    for end in (slot_seg, slot_seg + 1):  # both ends of each slotted segment
        pick = _picks(v.normals, end, 2 * (n + 1))
        nonneg(pick @ Zm + f.slot_rows, pick @ cz - v.offsets)
    dir_rows = _picks(v.dirs, seg, 2 * n)
    nonneg(dir_rows @ Um + f.length_rows, dir_rows @ cu - v.lmin)
    nonneg(f.total_row, [v.lmax])
    total_dir = sp.csr_matrix(dir_rows.sum(axis=0))
    nonneg(total_dir @ Um + f.total_slack, [float((total_dir @ cu)[0]) - v.ltotal_min])
    lo = np.tile(v.lo, n - 1)
    hi = np.tile(v.hi, n - 1)
    centre = np.asarray(v.center, float).ravel()
    nonneg(f.free, -lo)
    nonneg(-f.free, hi)
    nonneg(-f.free, centre + v.rho)
    nonneg(f.free, v.rho - centre)
    nonneg(f.slack_rows, np.zeros(len(col.slacks)))
    A_lin, b_lin = -sp.vstack(G), np.concatenate(h)

    # The cones, as triplets (a scipy matrix a cone cost 0.1 s a solve at 100 cones):
    # rows (w, v1, v2) of G x + h with w >= |v|, each term a multiple of some U_j.
    cones_at = f.speed_cones.copy()
    node = np.arange(n - 1)
    for j in (node, node + 1):  # both segments at node i + 1 within theta/2 of its reference
        cones_at.add(j, v.refs, col.turn + node, np.full(n - 1, v.cos_half))
    cones_at.add(np.array([0]), np.asarray(v.heading, float)[None, :], np.array([col.head]),
                 np.array([v.cos_heading]))
    G_soc, h_soc = cones_at.matrix()
    A = sp.vstack([A_lin, -G_soc]).tocsc()
    b = np.concatenate([b_lin, h_soc])
    cones = [clarabel.NonnegativeConeT(A_lin.shape[0])] + \
        [clarabel.SecondOrderConeT(3)] * cones_at.count
    return f.P, f.q, A, b, cones, f.constant, col, f.P_upper


def solve(n: int, k: int, values: Shared) -> Answer:
    """One solve of the subproblem: the free nodes, its objective and its slacks' sum."""
    import clarabel

    try:
        P, q, A, b, cones, constant, col, P_upper = _layout(n, k, values)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        # Tighter than Clarabel's default 1e-8 gaps: a passing start must not come back worse
        # by the solver's tolerance (measured: 3.5e-9 of J on a generated scenario).
        settings.tol_gap_abs = settings.tol_gap_rel = GAP_TOL
        sol = clarabel.DefaultSolver(P_upper, q, A, b, cones, settings).solve()
    except Exception as exc:  # noqa: BLE001 - a solver that raises is a failed subproblem
        return Answer(Status.FAILED, f"Clarabel: {exc}".splitlines()[0][:200], None,
                      float("nan"), float("inf"))
    status = from_clarabel(sol.status)
    if not status.has_solution:
        return Answer(status, "", None, float("nan"), float("inf"))
    x = np.array(sol.x, float)
    objective = 0.5 * float(x @ (P @ x)) + float(q @ x) + constant
    return Answer(status, "", x[:2 * (n - 1)].reshape(n - 1, 2), objective,
                  float(x[col.slacks].sum()))


def from_clarabel(status) -> Status:
    """Clarabel's solver status as the planner's (cvxpy's reading of it)."""
    import clarabel

    s = clarabel.SolverStatus
    if status == s.Solved:
        return Status.OPTIMAL
    if status == s.AlmostSolved:
        return Status.ACCEPTABLE
    if status in (s.PrimalInfeasible, s.AlmostPrimalInfeasible):
        return Status.INFEASIBLE
    return Status.FAILED
