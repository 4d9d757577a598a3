"""The NLP on MyCost itself (SPEC §6, `--objective spso`): the hybrid's last stage.

Variables (pixels and metres, as MyCost counts them): the free nodes' x, y and altitude z;
per (segment, threat) a separating line (normal a, |a| <= 1, distance delta with
a.(P - c) >= delta at both ends, so the segment stays delta from the centre c) and a slack
s >= 0, s >= R + 11 - delta, which at the optimum is MyCost's danger cost of the pair (0 beyond
its band), with delta >= R + 1 + INFLATE_PX keeping MyCost finite; per free node a slack for
|z - H - 150| (J3). Turns and changes of MyCost's own climb angle (metres over pixels) are held
at 45 deg, so J4 = 0 at the solution. The terrain H under each node is its plane at the
current node (`terrain_plane`), valid inside a trust region of a few pixels: MyCost reads H at
the rounded pixel, whose gradient is zero, and an exact bilinear surface leaves Ipopt with a
kink at every pixel line (measured: it stops at its iteration limit).

Every solve is judged apart from it: its horizontal track gets the exact profile
(`spso/refine.mycost_profile`: the altitudes minimising MyCost's altitude terms with the band
held for every point of every segment) and is scored by MyCost itself (J4 included, whatever
the profile made of it), against the exact audit; a step is taken only when that MyCost falls,
and the trust region is halved when it does not. `refine_mycost` screens many starts, polishes
the best, hops, and then makes structural moves that no continuous step makes (MyCost charges
its danger band per segment, so the node count near each threat decides the basin:
`structural_moves`); `mycost_lower_bound` is the certificate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from itertools import combinations_with_replacement

import numpy as np

from ...checks.audit import audit_track
from ...earth.frame import Origin
from ...earth.terrain import terrain_of
from ...refine.bound import lower_bound
from ...refine.solvers import SHARED, interrupts_kept
from ...space.track import resample
from .cost import B1, B2, B3, CLIMB_MAX, DANGER, DRONE_SIZE, TURN_MAX, _point_segment, my_cost
from .frame import local_to_pixels, pixels_to_local
from .refine import mycost_profile

#: The threats' no-go radius R + 1 px is kept by this much more (px): the scenario's circles
#: are the same discs carried into the local frame, whose scale differs from the DEM's grid by
#: a few parts in 10^4 (0.03 px at these radii).
INFLATE_PX = 0.1
#: Turns are held this far (deg) inside MyCost's 45 so that the audit's tolerance is not needed.
TURN_MARGIN_DEG = 1e-4


#: The terrain's slope under a node is taken over this many pixels each way.
SLOPE_REACH_PX = 3.0


@dataclass(frozen=True)
class MyCostSettings:
    rounds: int = 12
    """Subproblems at most per start, each judged by the exact profile and MyCost."""
    trust: float = 16.0
    """First trust region (px each way): halved when a step does not lower MyCost."""
    min_trust: float = 0.25
    """Stop when the trust region is this small (px)."""
    max_iter: int = 300
    polish: int = 2
    """Screened tracks polished by trust-region rounds (the best few by MyCost)."""
    hops: int = 10
    """Times the best track's nodes are slid along it and polished again."""
    jitter: float = 0.3
    """How far a hop slides them: each segment's share scaled by 1 +- jitter."""
    moves: int = 8
    """Rounds of structural moves (`structural_moves`) from the best track and from each other
    polished one, while they lower MyCost."""
    move_screen: int = 12
    """Moved tracks per round given the exact profile (the best by MyCost at mid-band)."""
    move_polish: int = 2
    """... of which the best few by their exact MyCost are polished."""
    move_gain: float = 0.002
    """The moves stop after a round that lowers MyCost by less than this (4e-7 of the
    benchmark's optimum; 0.05 cost one seed of 30 its place within the 0.05% the benchmark
    judges by, measured)."""
    moves_from_others: bool = False
    """Make the structural moves from the other polished tracks too, not only from the best.
    Measured over seeds 1-30 (reports/benchmarks.md, 2026-12-25): they won on 9 seeds, but
    never lifted the worst run (4,661.83 either way, within 0.05% of the best known
    4,659.90); the mean is 4,660.40 with them and 4,660.49 without, and they cost 28% of a
    run (median 17.0 s against 12.3 s)."""


#: The screening solve's trust region (px): the whole map.
WIDE_OPEN_PX = 2000.0


def _initial_lines(P: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per (segment, threat) the unit normal from the centre to the segment's closest point
    and that distance: a feasible separating line when the segment clears the centre."""
    a0, a1 = P[:-1, None, :], P[1:, None, :]
    d = a1 - a0
    t = np.clip(((centres[None] - a0) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-12), 0, 1)
    closest = a0 + t[..., None] * d
    off = closest - centres[None]
    dist = np.linalg.norm(off, axis=-1)
    normal = np.where(dist[..., None] > 1e-9, off / np.maximum(dist, 1e-9)[..., None],
                      np.array([1.0, 0.0]))
    return normal, dist


def terrain_plane(model, P: np.ndarray, reach: float = SLOPE_REACH_PX) -> tuple[np.ndarray, np.ndarray]:
    """MyCost's terrain at each node (H at the rounded pixel, as it reads it) and its slope
    (m/px) there, by central differences of the bilinear surface over +-reach px: the trend
    a node can follow, not the step between two pixels."""
    from scipy.interpolate import RegularGridInterpolator

    rows, cols = model.heights.shape
    surf = RegularGridInterpolator((np.arange(1.0, rows + 1), np.arange(1.0, cols + 1)),
                                   model.heights, bounds_error=False, fill_value=None)
    x, y = P[:, 0], P[:, 1]
    gx = (surf(np.column_stack([y, x + reach])) - surf(np.column_stack([y, x - reach]))) / (2 * reach)
    gy = (surf(np.column_stack([y + reach, x])) - surf(np.column_stack([y - reach, x]))) / (2 * reach)
    return model.ground(x, y), np.column_stack([gx, gy])


def solve(model, P0: np.ndarray, z0: np.ndarray, trust: float,
          settings: MyCostSettings = MyCostSettings(), min_segment_px: float = 0.0
          ) -> tuple[np.ndarray, np.ndarray, str]:
    """One subproblem: the free nodes' x, y (px) within `trust` px of P0's, and altitudes z
    (m AMSL), minimising 5 J1 + J2 + 10 J3 with the terrain under each node taken as its
    plane at P0 (terrain_plane), MyCost's J4 held at 0 (turns and changes of its climb angle
    at most 45 deg), its band at the nodes and every segment clear of R + 1 px. Smooth, so
    Ipopt converges; the caller judges the answer by the exact profile and MyCost itself.
    The solver is built once per shape (`_Subproblem`); the start, its terrain planes and
    the trust region are its parameters and bounds. Returns (P, z, Ipopt's return status)."""
    n_seg = len(P0) - 1
    m = n_seg - 1
    centres = np.ascontiguousarray(model.threats[:, :2], float)
    radii = np.ascontiguousarray(model.threats[:, 3], float)
    key = ("mycost", n_seg, centres.tobytes(), radii.tobytes(), float(model.zmin),
           float(model.zmax), settings.max_iter, min_segment_px > 0)
    sub = SHARED.get(key, lambda: _Subproblem(n_seg, centres, radii, float(model.zmin),
                                              float(model.zmax), settings.max_iter,
                                              min_segment_px > 0))
    h0, slope = terrain_plane(model, P0[1:-1])
    lbg, ubg = sub.lbg.copy(), sub.ubg.copy()
    lbg[-2 * m:] = np.maximum(P0[1:-1] - trust, 1.0).ravel()
    ubg[-2 * m:] = np.minimum(P0[1:-1] + trust, [float(model.xmax), float(model.ymax)]).ravel()
    par = np.concatenate([P0[0], P0[-1], [z0[0], z0[-1]], h0, slope.ravel(), P0[1:-1].ravel(),
                          [min_segment_px ** 2]])
    normal, dist = _initial_lines(P0, centres)
    mid = (model.zmin + model.zmax) / 2
    x0 = np.concatenate([P0[1:-1].ravel(), np.asarray(z0[1:-1], float),
                         normal.reshape(-1, 2).ravel(), dist.reshape(-1),
                         np.maximum(0.0, (radii + DRONE_SIZE + DANGER)[None] - dist).reshape(-1),
                         np.abs(z0[1:-1] - h0 - mid)])
    with interrupts_kept():  # where Ipopt stops short its last iterate is judged by the caller
        out = sub.solver(x0=x0, p=par, lbg=lbg, ubg=ubg)
    xs = np.array(out["x"]).ravel()
    P_out, z_out = np.array(P0, float), np.array(z0, float)
    P_out[1:-1] = xs[:2 * m].reshape(m, 2)
    z_out[1:-1] = xs[2 * m:3 * m]
    return P_out, z_out, sub.solver.stats().get("return_status", "failed")


class _Subproblem:
    """`solve`'s NLP for one shape (segments, the threats, the band), built once: variables
    the free nodes (x, y px; z m), per (segment, threat) a separating line (a, delta) and a
    slack s, per free node the |z - H - mid| slack; parameters the ends, the terrain planes
    and the minimum segment; the trust region as the last 2 (n - 1) rows' bounds. The
    constraints are those of the Opti statement this replaced (the same optima to 1e-5 px,
    in 40% of the time: the statement and its derivatives are not built again each solve)."""

    def __init__(self, n_seg: int, centres: np.ndarray, radii: np.ndarray, zmin: float,
                 zmax: float, max_iter: int, with_min: bool) -> None:
        import casadi as ca

        m, T = n_seg - 1, len(radii)
        nT = n_seg * T
        x = ca.SX.sym("x", 3 * m + 4 * nT + m)
        inner = ca.reshape(x[:2 * m], 2, m)
        zi = x[2 * m:3 * m].T
        a = ca.reshape(x[3 * m:3 * m + 2 * nT], 2, nT)
        delta = x[3 * m + 2 * nT:3 * m + 3 * nT].T
        s = x[3 * m + 3 * nT:3 * m + 4 * nT].T
        above = x[3 * m + 4 * nT:].T
        p = ca.SX.sym("p", 6 + 5 * m + 1)
        h0 = p[6:6 + m].T
        slope = ca.reshape(p[6 + m:6 + 3 * m], 2, m)
        ref = ca.reshape(p[6 + 3 * m:6 + 5 * m], 2, m)
        P = ca.horzcat(p[0:2], inner, p[2:4])
        Z = ca.horzcat(p[4], zi, p[5])
        U = P[:, 1:] - P[:, :-1]
        dz = Z[1:] - Z[:-1]
        lu = ca.sqrt(ca.sum1(U * U))
        seg = np.repeat(np.arange(n_seg), T)
        thr = np.tile(np.arange(T), n_seg)
        C = ca.DM(centres[thr].T)
        rows: list = []

        def add(expr, lo, hi) -> None:
            expr = ca.vec(expr)
            rows.append((expr, np.broadcast_to(np.asarray(lo, float), (expr.shape[0],)),
                         np.broadcast_to(np.asarray(hi, float), (expr.shape[0],))))

        inf = np.inf
        add(ca.sum1(a * (P[:, list(seg)] - C)) - delta, 0.0, inf)
        add(ca.sum1(a * (P[:, list(seg + 1)] - C)) - delta, 0.0, inf)
        add(ca.sum1(a * a), -inf, 1.0)
        add(delta, radii[thr] + DRONE_SIZE + INFLATE_PX, inf)
        add(s, 0.0, inf)
        add(s + delta, radii[thr] + DRONE_SIZE + DANGER, inf)
        mid = (zmin + zmax) / 2
        agl = zi - (h0 + ca.sum1(slope * (inner - ref)))
        add(above - (agl - mid), 0.0, inf)
        add(above - (mid - agl), 0.0, inf)
        add(agl, zmin, zmax)
        cos_t = math.cos(math.radians(TURN_MAX - TURN_MARGIN_DEG))
        add(ca.sum1(U[:, :-1] * U[:, 1:]) - cos_t * lu[:-1] * lu[1:], 0.0, inf)
        climb = ca.atan2(dz, lu)  # MyCost's climb angle: metres over pixels, as it mixes them
        change = math.radians(CLIMB_MAX - TURN_MARGIN_DEG)
        add(climb[1:] - climb[:-1], -change, change)
        if with_min:
            add(ca.sum1(U * U) - p[6 + 5 * m], 0.0, inf)
        add(inner, -inf, inf)  # the trust region: these rows' bounds are set each solve
        f = B1 * ca.sum2(ca.sqrt(ca.sum1(U * U) + dz * dz)) + B2 * ca.sum2(s) + B3 * ca.sum2(above)
        g = ca.vertcat(*[r[0] for r in rows])
        self.lbg = np.concatenate([r[1] for r in rows])
        self.ubg = np.concatenate([r[2] for r in rows])
        self.solver = ca.nlpsol("mycost", "ipopt", {"x": x, "p": p, "f": f, "g": g},
                                {"print_time": False, "ipopt.sb": "yes", "ipopt.print_level": 0,
                                 "ipopt.max_iter": max_iter, "ipopt.tol": 1e-8,
                                 "error_on_fail": False})


@dataclass(frozen=True, eq=False)
class MyCostResult:
    nodes: np.ndarray
    """(n+2, 3) the best track: x, y km, z m AMSL, its altitudes the exact profile's."""
    cost: float
    """Its MyCost."""
    start: str
    """Which start it came from."""
    rounds: int
    status: str
    """Ipopt's return status of the solve that gave it ('' for a start kept as it was)."""


def judged_scenario(scenario):
    """The scenario a MyCost track is judged against: the benchmark's threat discs (MyCost's
    R + 1 px, where it is infinite) with no margin, since MyCost prices its 10 px danger band
    instead of forbidding it; the band for every point of every segment, turns and climbs
    as they are."""
    return replace(scenario, constraints=replace(scenario.constraints, clearance_margin=0.0))


def _respaced(nodes: np.ndarray, rng: np.random.Generator, jitter: float) -> np.ndarray:
    """The same polyline with its inner nodes slid along it: each segment's share of the
    length scaled by a factor drawn from 1 +- jitter."""
    lengths = np.linalg.norm(np.diff(np.asarray(nodes, float)[:, :2], axis=0), axis=1)
    return resample(nodes, len(lengths), lengths * rng.uniform(1 - jitter, 1 + jitter,
                                                               len(lengths)))


#: A node freed by a move is parked this far (px) along the segment leaving another node: a
#: spare node beside a corner costs MyCost almost nothing (the best tracks park theirs so).
PARK_PX = 2.5
#: A node whose turn is below this (deg) lies on a straight run: a move may free it.
STRAIGHT_DEG = 10.0


def _parked(P: np.ndarray, beside: list[int]) -> np.ndarray:
    """P (pixels) with one node more for each entry of `beside`: the k-th parked beside node j
    lies k PARK_PX along the segment leaving it."""
    out = list(P)
    for j in sorted(set(beside), reverse=True):
        u = P[j + 1] - P[j]
        u = u / max(float(np.linalg.norm(u)), 1e-9)
        for k in range(beside.count(j), 0, -1):
            out.insert(j + 1, P[j] + k * PARK_PX * u)
    return np.array(out)


def structural_moves(model, P: np.ndarray) -> list[np.ndarray]:
    """Tracks (pixels, the same node count) one move away from P that no continuous step
    reaches. MyCost charges its danger band per segment, so a track that skirts a threat with
    several segments pays for cutting in once per segment and stays out, where one long
    segment would cut in for less; and a node on a straight run is wasted. The moves:
    - straighten each run of segments in one threat's band (its inner nodes dropped);
    - drop a node that turns less than STRAIGHT_DEG;
    each freed node parked beside another node (every choice of them)."""
    moved = []
    for tx, ty, _, radius in model.threats:
        d = _point_segment(np.array([tx, ty]), P[:-1], P[1:])
        near = np.nonzero(d < radius + DRONE_SIZE + DANGER)[0]
        if len(near) < 2:
            continue
        kept = np.delete(P, np.arange(near[0] + 1, near[-1] + 1), axis=0)
        freed = len(P) - len(kept)
        spots = combinations_with_replacement(range(1, len(kept) - 1), freed)
        moved += [_parked(kept, list(beside)) for beside in spots]
    u, v = P[1:-1] - P[:-2], P[2:] - P[1:-1]
    turn = np.degrees(np.abs(np.arctan2(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0], (u * v).sum(1))))
    for i in np.nonzero(turn < STRAIGHT_DEG)[0] + 1:
        kept = np.delete(P, i, axis=0)
        moved += [_parked(kept, [j]) for j in range(1, len(kept) - 1)]
    return moved


class _Trials:
    """What every stage of `refine_mycost` asks: a horizontal track's exact profile and its
    MyCost (inf unless the exact audit passes), one trust-region step, a polish."""

    def __init__(self, model, scenario, settings: MyCostSettings) -> None:
        self.model, self.scenario, self.settings = model, scenario, settings
        self.origin = Origin(*scenario.geo.origin)
        self.terrain = terrain_of(scenario)
        self.judge = judged_scenario(scenario)
        self.min_px = scenario.constraints.min_segment_length * PX_PER_KM_AT_LEAST

    def profiled(self, xy: np.ndarray) -> tuple[np.ndarray, float]:
        prof, cost = mycost_profile(self.model, self.scenario, self.terrain, xy, self.origin)
        ok = np.isfinite(cost) and audit_track(self.judge, prof.nodes).passed
        return prof.nodes, (cost if ok else math.inf)

    def from_pixels(self, P: np.ndarray) -> tuple[np.ndarray, float]:
        """`profiled` of a track given in pixels (its ends put back on S and T exactly)."""
        xy = pixels_to_local(P[:, 0], P[:, 1], self.origin)
        xy[0], xy[-1] = self.scenario.start, self.scenario.goal
        return self.profiled(xy)

    def pixels(self, nodes: np.ndarray) -> np.ndarray:
        return np.column_stack(local_to_pixels(nodes, self.origin))

    def step(self, cur: np.ndarray, trust: float) -> tuple[np.ndarray, float, str]:
        P, _, status = solve(self.model, self.pixels(cur), cur[:, 2], trust, self.settings,
                             self.min_px)
        return (*self.from_pixels(P), status)

    def polished(self, here: MyCostResult) -> MyCostResult:
        trust = self.settings.trust
        for _ in range(self.settings.rounds):
            if trust < self.settings.min_trust:
                break
            nxt, c, status = self.step(here.nodes, trust)
            if c < here.cost - 1e-9:  # a step is taken only when MyCost itself falls
                here = MyCostResult(nxt, c, here.start, here.rounds + 1, status)
            else:
                trust /= 2
        return here

    def moved(self, here: MyCostResult) -> MyCostResult:
        """Rounds of `structural_moves` from `here`, while one lowers MyCost."""
        model, settings = self.model, self.settings
        mid = (model.zmax + model.zmin) / 2
        for move in range(settings.moves):
            tracks = structural_moves(model, self.pixels(here.nodes))
            if not tracks:
                break
            Q = np.stack(tracks)
            rough = my_cost(model, Q[:, 1:-1, 0], Q[:, 1:-1, 1], np.full(Q[:, 1:-1, 0].shape, mid))
            exact = []
            for k in np.argsort(rough, kind="stable")[:settings.move_screen]:
                cur, cost = self.from_pixels(Q[k])
                if np.isfinite(cost):
                    exact.append(MyCostResult(cur, cost, f"{here.start}, move {move + 1}",
                                              here.rounds, ""))
            exact.sort(key=lambda r: r.cost)
            better = min((self.polished(r) for r in exact[:settings.move_polish]),
                         key=lambda r: r.cost, default=None)
            if better is None or better.cost >= here.cost - 1e-9:
                break
            gain, here = here.cost - better.cost, better
            if gain < settings.move_gain:
                break
        return here


def refine_mycost(model, scenario, starts, settings: MyCostSettings = MyCostSettings(),
                  seed: int = 0) -> MyCostResult | None:
    """The lowest-MyCost track that passes the exact audit, from (label, nodes) starts.

    Screening: from each start one solve with the trust region wide open (the terrain's
    planes then hold only near the start, but the way round the threats and the nodes'
    places along it are settled), judged by the exact profile and MyCost. Polishing: from the
    `settings.polish` best screened tracks, trust-region rounds (`solve`, then the exact
    profile), a step taken only when MyCost itself falls, the region halved when it does
    not. Hopping: the best track's nodes slid along it (`_respaced`, drawn from `seed`) and
    polished again, `settings.hops` times, kept when MyCost falls (where a node sits on the way
    round decides the segments MyCost charges). Moving: from the hopped best (and with
    `settings.moves_from_others` from each other polished track), rounds of
    `structural_moves`, screened by MyCost at mid-band, the best few profiled exactly and
    polished, while MyCost falls. None when no start gives a passing track."""
    trials = _Trials(model, scenario, settings)
    screened = []
    for label, nodes in starts:
        cur, cost = trials.profiled(np.asarray(nodes, float)[:, :2])
        nxt, c, status = trials.step(cur, WIDE_OPEN_PX)
        screened.append(MyCostResult(nxt, c, label, 1, status) if c < cost
                        else MyCostResult(cur, cost, label, 0, ""))
    screened = sorted((r for r in screened if np.isfinite(r.cost)), key=lambda r: r.cost)
    basins = [trials.polished(r) for r in screened[:settings.polish]]
    if not basins:
        return None
    first = min(range(len(basins)), key=lambda i: basins[i].cost)
    best = basins[first]
    rng = np.random.default_rng(seed)
    for hop in range(settings.hops):
        cur, cost = trials.profiled(_respaced(best.nodes, rng, settings.jitter))
        if not np.isfinite(cost):
            continue
        here = trials.polished(MyCostResult(cur, cost, f"{best.start}, hop {hop + 1}",
                                            best.rounds, ""))
        if here.cost < best.cost - 1e-9:
            best = here
    # The moves start from the hopped best, and with `moves_from_others` from every other
    # polished start too (a basin the best's moves cannot leave may be one move from
    # another's).
    others = [b for i, b in enumerate(basins) if i != first] if settings.moves_from_others \
        else []
    return min((trials.moved(b) for b in [best, *others]), key=lambda r: r.cost)


#: Starts along the shortest path besides the evenly spaced one: MyCost charges its danger
#: band per segment, so where the nodes fall on the way round the threats decides which local
#: optimum the NLP reaches (measured: 4,661-4,672 from 12 spacings polished alike).
SPACINGS = 20


def starts(scenario, result, seed: int, spacings: int = SPACINGS) -> list[tuple[str, np.ndarray]]:
    """(label, track) starts for refine_mycost: the shortest path round MyCost's no-go discs
    with its nodes evenly spaced and at `spacings` random spacings drawn from `seed`, then the
    plan's candidates (each homotopy class the plan refined)."""
    path = lower_bound(judged_scenario(scenario)).path
    n = scenario.planner.segments
    rng = np.random.default_rng(seed)
    out = []
    for k in range(spacings + 1):
        nodes = resample(path, n, None if k == 0 else rng.uniform(0.6, 1.4, n))
        nodes[0], nodes[-1] = scenario.start, scenario.goal
        out.append(("shortest path" + (f", spacing {k}" if k else ""), nodes))
    out += [(f"candidate {i} ({c.source})", c.stages[list(c.stages)[-1]].nodes)
            for i, c in enumerate(result.candidates)]
    return out


#: Pixels per local km, at least, anywhere on the benchmark's map (measured over 2,000 random
#: pairs through frame.py's transforms: 199.931-199.933; the last digits given away).
PX_PER_KM_AT_LEAST = 199.9


def mycost_lower_bound(model, scenario) -> float:
    """A certificate: no path has a lower MyCost. A finite MyCost keeps every segment R + 1 px
    from each threat's centre, and its J1 is at least the horizontal length, its J2, J3 and J4
    at least 0; so MyCost >= 5 L*, L* the shortest way from start to end round those discs
    anywhere on the map (the scenario's discs are MyCost's, carried into the local frame, and
    its box is widened to hold the whole map, which can only shorten L*)."""
    corners = pixels_to_local(np.array([0.5, model.xmax + 0.5] * 2),
                              np.array([0.5, 0.5, model.ymax + 0.5, model.ymax + 0.5]),
                              Origin(*scenario.geo.origin))
    box = (tuple(corners.min(axis=0) - 1e-3), tuple(corners.max(axis=0) + 1e-3))
    wide = replace(judged_scenario(scenario), bounds=box, terrain=None, altitude=None)
    return B1 * lower_bound(wide).length * PX_PER_KM_AT_LEAST
