"""Certified lower bound (SPEC §2, §4): the shortest S -> T path around the grown obstacles.

Any track that clears every threat and zone by its margin has length >= L*, the length of the
shortest path around the obstacles grown by the margin, and then by Cauchy-Schwarz
J = w1 sum l_i^2 >= w1 (sum l_i)^2 / n >= w1 L*^2 / n. L* comes from the tangent visibility
graph: tangent segments between S, T and the circles (discs, and circles of radius margin round
every polygon vertex: the exact rounded offset), arcs along the circles, Dijkstra. The bounds
box is kept as an obstacle ring round it; turn limits are dropped, which keeps the bound valid
(a relaxation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from ..earth.terrain import end_heights, terrain_of
from ..geometry.shapes import Pieces, obstacle_pieces
from ..tolerance import TOLERANCE


@dataclass(frozen=True)
class LowerBound:
    length: float
    """L*, km."""
    cost: float
    """w1 max(L*, L_min, n l_min)^2 / n: no clearance-safe track costs less (inf when no
    clearance-safe path exists at all)."""
    path: np.ndarray
    """The shortest path as a polyline (arcs sampled), for figures."""
    climb: float = 0.0
    """3-D: |z_T - z_S|, km (0 on a flat scenario)."""

    @property
    def track_length(self) -> float:
        """No track is shorter: sqrt(L*^2 + dz^2) (SPEC §6), L* on a flat scenario."""
        return math.hypot(self.length, self.climb)

    def __repr__(self) -> str:
        return f"LowerBound(length={self.length:.6g}, cost={self.cost:.6g}, {len(self.path)} path points)"


def _tangent_nodes(start: np.ndarray, goal: np.ndarray, centers: np.ndarray, radii: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Candidate tangent segments, vectorised: returns for every segment its two ends as
    (circle index or -1 for S/T, angle on that circle or S=0/T=1 marker)."""
    two_pi = 2 * math.pi
    ca, aa, cb, ab = [], [], [], []
    for which, p in ((0, start), (1, goal)):
        dv = p - centers
        dist = np.hypot(dv[:, 0], dv[:, 1])
        ok = np.nonzero(dist > radii)[0]
        base = np.arctan2(dv[ok, 1], dv[ok, 0])
        off = np.arccos(radii[ok] / dist[ok])
        for sign in (1, -1):
            ca.append(np.full(len(ok), -1))
            aa.append(np.full(len(ok), float(which)))
            cb.append(ok)
            ab.append((base + sign * off) % two_pi)
    I, J = np.triu_indices(len(radii), 1)
    dv = centers[J] - centers[I]
    d = np.hypot(dv[:, 0], dv[:, 1])
    phi = np.arctan2(dv[:, 1], dv[:, 0])
    ri, rj = radii[I], radii[J]
    ext = d > np.abs(ri - rj)
    t = np.arccos(np.clip((ri - rj)[ext] / d[ext], -1, 1))
    inn = d > ri + rj
    t2 = np.arccos(np.clip((ri + rj)[inn] / d[inn], -1, 1))
    for sign in (1, -1):
        ca.append(I[ext]); aa.append((phi[ext] + sign * t) % two_pi)
        cb.append(J[ext]); ab.append((phi[ext] + sign * t) % two_pi)
        ca.append(I[inn]); aa.append((phi[inn] + sign * t2) % two_pi)
        cb.append(J[inn]); ab.append((phi[inn] + sign * t2 + math.pi) % two_pi)
    return (np.concatenate(ca), np.concatenate(aa), np.concatenate(cb), np.concatenate(ab))


def shortest_path(start, goal, centers: np.ndarray, radii: np.ndarray,
                  arc_step: float = 0.05) -> tuple[float, np.ndarray]:
    """Length and polyline of the shortest path from start to goal avoiding open discs."""
    centers = np.asarray(centers, float).reshape(-1, 2)
    radii = np.asarray(radii, float)
    pieces = Pieces.build([(c[None], r, i) for i, (c, r) in enumerate(zip(centers, radii))],
                          tuple(str(i) for i in range(len(radii))))
    return pieces_shortest_path(start, goal, pieces, 0.0, arc_step)


def pieces_shortest_path(start, goal, pieces: Pieces, grow: float, arc_step: float = 0.05,
                         box: tuple[float, float, float, float] | None = None
                         ) -> tuple[float, np.ndarray]:
    """Length and polyline of the shortest path from start to goal around convex pieces, each
    grown by `grow` (its open dilation is the obstacle), and inside `box` (x0, y0, x1, y1) if
    given.

    The free space's boundary is made of arcs of the circles of radius r + grow around every
    vertex of every piece (a disc is one such circle) and of straight offset edges, which are
    tangents between two of those circles: so the tangent graph over all those circles holds
    the shortest path. Any error in the visibility tests below lets a blocked edge through,
    never blocks a free one: the length can only come out shorter, and stays a lower bound.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    start, goal = np.asarray(start, float), np.asarray(goal, float)
    pieces = _outermost(pieces, grow)
    centers, radii, cone_lo, cone_width = _circles(pieces, grow)
    free = _Free(pieces, grow, max(1.0, float(np.abs(np.vstack([centers, [start, goal]])).max())),
                 box)
    pts, node_circle, node_angle, rows, cols, weights = _tangent_edges(
        start, goal, centers, radii, cone_lo, cone_width, free)
    arcs = _arc_edges(centers, radii, node_circle, node_angle, free, rows, cols, weights)
    # Zero-length edges are dropped by sparse matrices: nudge them so they stay edges.
    weights = np.maximum(np.concatenate(weights), 1e-12)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    n_pts = len(pts)
    # A circle with two tangent points has two arcs between them; a sparse matrix would add
    # their weights (the whole circumference, and a bound too high): keep the lighter.
    by_weight = np.argsort(weights, kind="stable")
    _, first = np.unique(rows[by_weight] * n_pts + cols[by_weight], return_index=True)
    pick = by_weight[first]
    graph = coo_matrix((weights[pick], (rows[pick], cols[pick])), shape=(n_pts, n_pts)).tocsr()
    dist_all, pred = dijkstra(graph, indices=0, return_predecessors=True, min_only=False)
    length = float(dist_all[1])
    if not math.isfinite(length):
        return math.inf, np.array([start, goal])
    order = [1]
    while order[-1] != 0:
        order.append(int(pred[order[-1]]))
    order.reverse()
    return length, _walk(order, pts, arcs, centers, radii, node_angle, arc_step)


def _circles(pieces: Pieces, grow: float):
    """The circles of radius r + grow round every vertex of every piece (shared vertices
    once; reflex corners no shortest path touches left out), each with the cone of angles
    (start, width) where its arc lies on the grown piece's boundary."""
    cc, cr, cone_lo, cone_width = [], [], [], []
    seen = set()
    for p in range(len(pieces)):
        rho = max(pieces.radius[p] + grow, 0.0)
        count = pieces.count[p]
        ring = pieces.vertices[p, :count]
        for k, v in enumerate(ring):
            key = (float(v[0]), float(v[1]), rho)
            # A vertex shared by two convex parts (or zones) is one circle, with the first
            # one's cone: every free arc there lies outside every part's dilation, so inside
            # each part's cone. A reflex corner whose edges are longer than the growth lies
            # inside the grown polygon all round (its circle is within rho of those edges): no
            # shortest path touches it (`inner` marks only that polygon's own corners).
            if key in seen or (pieces.inner is not None and pieces.inner[p, k] > rho):
                continue
            seen.add(key)
            cc.append(v)
            cr.append(rho)
            if count < 3:
                cone_lo.append(0.0)
                cone_width.append(2 * math.pi)
                continue
            # Only the arc between the outward normals of the two edges at v is on the grown
            # polygon's boundary; the rest of the circle is inside it (within rho of an edge).
            e_in, e_out = v - ring[k - 1], ring[(k + 1) % count] - v
            lo = math.atan2(-e_in[0], e_in[1])
            hi = math.atan2(-e_out[0], e_out[1])
            cone_lo.append(lo)
            cone_width.append((hi - lo) % (2 * math.pi))
    return (np.array(cc, float).reshape(-1, 2), np.array(cr, float), np.array(cone_lo),
            np.array(cone_width))


def _tangent_edges(start, goal, centers, radii, lo, width, free):
    """The graph's nodes (0 = S, 1 = T, then both ends of every tangent segment that touches
    a circle on its boundary arc) and its free straight edges: (points, each node's circle
    (-1: S or T) and angle, and the edge lists rows, cols, weights to extend)."""
    m = len(radii)
    ca, aa, cb, ab = _tangent_nodes(start, goal, centers, radii) if m else (np.zeros(0, int),) * 4
    if m:  # tangent points off their circle's boundary arc are inside its own grown piece
        def on_arc(circle, angle):
            # Within 1e-9 rad at both ends: the tangent along an edge touches its two circles
            # exactly at a cone's end, where rounding may land it a hair before `lo` (and the
            # wrap would put it a whole turn away, blocking the edge and raising the bound).
            c = np.maximum(circle, 0)
            rel = (angle - lo[c]) % (2 * math.pi)
            return (circle < 0) | (rel <= width[c] + 1e-9) | (rel >= 2 * math.pi - 1e-9)

        keep = on_arc(ca, aa) & on_arc(cb, ab)
        ca, aa, cb, ab = ca[keep], aa[keep], cb[keep], ab[keep]
    e = len(ca)
    node_circle = np.concatenate([[-1, -1], ca, cb])
    node_angle = np.concatenate([[0.0, 0.0], aa, ab])
    on = node_circle >= 0
    pts = np.zeros((len(node_circle), 2))
    pts[0], pts[1] = start, goal
    c_idx = node_circle[on]
    pts[on] = centers[c_idx] + radii[c_idx, None] * np.column_stack(
        [np.cos(node_angle[on]), np.sin(node_angle[on])])
    a_node = np.where(ca < 0, aa.astype(int) if e else ca, 2 + np.arange(e))
    b_node = 2 + e + np.arange(e)
    seg_a = np.concatenate([[0], a_node]).astype(int)
    seg_b = np.concatenate([[1], b_node]).astype(int)
    ok = free.segments(pts[seg_a], pts[seg_b])
    d = pts[seg_b] - pts[seg_a]
    w = np.hypot(d[ok, 0], d[ok, 1])
    return pts, node_circle, node_angle, [seg_a[ok], seg_b[ok]], [seg_b[ok], seg_a[ok]], [w, w]


def _arc_edges(centers, radii, node_circle, node_angle, free, rows, cols, weights):
    """Adds the free arcs joining consecutive tangent points round each circle to the edge
    lists; returns them as (circle, end node, other end node, from angle, to angle), or None.
    All their midpoints are tested in one call. Zero-length arcs stay: they join tangent
    points that coincide (every tangent point of a zero-radius circle, a polygon vertex
    without margin, is the vertex itself)."""
    parts = []
    for i in range(len(radii)):
        nodes = np.nonzero(node_circle == i)[0]
        if len(nodes) < 2:
            continue
        order = nodes[np.argsort(node_angle[nodes], kind="stable")]
        a0 = node_angle[order]
        a1 = np.concatenate([a0[1:], [a0[0] + 2 * math.pi]])
        parts.append((np.full(len(order), i), order, np.concatenate([order[1:], order[:1]]), a0, a1))
    if not parts:
        return None
    ci, k0, k1, a0, a1 = (np.concatenate(x) for x in zip(*parts))
    mid = (a0 + a1) / 2
    good = free.points(centers[ci] + radii[ci, None] * np.column_stack([np.cos(mid), np.sin(mid)]))
    good &= ~_arcs_in_other_circles(ci, a0, a1, centers, radii)
    ci, k0, k1, a0, a1 = ci[good], k0[good], k1[good], a0[good], a1[good]
    wa = radii[ci] * (a1 - a0)
    rows += [k0, k1]
    cols += [k1, k0]
    weights += [wa, wa]
    return ci, k0, k1, a0, a1


def _walk(order, pts, arcs, centers, radii, node_angle, arc_step: float) -> np.ndarray:
    """The polyline of the graph path `order`: straight edges as they are, arcs sampled every
    `arc_step` rad, repeated points dropped."""
    poly = [pts[order[0]]]
    for a, b in zip(order, order[1:]):
        arc = _arc_between(arcs, a, b)
        if arc is not None:
            i, a0, a1 = arc
            steps = max(2, int(math.ceil((a1 - a0) / arc_step)))
            angles = np.linspace(a0, a1, steps + 1)
            if abs((node_angle[a] - a1 + math.pi) % (2 * math.pi) - math.pi) < 1e-12:
                angles = angles[::-1]  # walking the arc from its far end
            poly += [centers[i] + radii[i] * np.array([math.cos(t), math.sin(t)]) for t in angles[1:]]
        else:
            poly.append(pts[b])
    out = [poly[0]]
    for q in poly[1:]:  # zero-length arcs leave repeated points
        if np.linalg.norm(q - out[-1]) > 0:
            out.append(q)
    return np.array(out)


def _arc_between(arcs, a: int, b: int) -> tuple[int, float, float] | None:
    """The arc joining path nodes a and b (either way round), if that edge is an arc."""
    if arcs is None:
        return None
    ci, k0, k1, a0, a1 = arcs
    hit = np.nonzero(((k0 == a) & (k1 == b)) | ((k0 == b) & (k1 == a)))[0]
    if not len(hit):
        return None
    j = hit[np.argmin(a1[hit] - a0[hit])]  # the shorter, as Dijkstra took the lighter edge
    return int(ci[j]), float(a0[j]), float(a1[j])


def _arcs_in_other_circles(ci: np.ndarray, a0: np.ndarray, a1: np.ndarray, centers: np.ndarray,
                           radii: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Arcs (circle ci from angle a0 to a1 >= a0) that pass strictly inside another circle.

    A midpoint test misses an arc that dips into a neighbour which overlaps its circle only
    near one end (two threats that overlap by 100 m leave no gap between them). The part of
    circle i inside open circle j is the angular interval alpha_j -+ beta_j (law of cosines);
    an arc is dropped only where it overlaps such an interval by more than eps, so a free arc
    is never dropped.
    """
    # The circles' own pairs first (m x m, small), then each arc against the few circles that
    # cut its own: (arcs, most cutters), not (arcs, m).
    dv = centers[None, :, :] - centers[:, None, :]  # (m, m, 2): from circle i to circle j
    d = np.hypot(dv[..., 0], dv[..., 1])
    ri, rj = radii[:, None], radii[None, :]
    others = ~np.eye(len(radii), dtype=bool)
    inside = (others & (d + ri < rj - eps)).any(axis=1)  # circle i inside another: all blocked
    cut = others & (d < ri + rj) & (d > np.abs(ri - rj))
    width = int(cut.sum(axis=1).max(initial=0))
    blocked = inside[ci]
    if width == 0:
        return blocked
    with np.errstate(divide="ignore", invalid="ignore"):
        alpha = np.arctan2(dv[..., 1], dv[..., 0])
        beta = np.arccos(np.clip((d ** 2 + ri ** 2 - rj ** 2) / (2 * d * ri), -1, 1))
    # Per circle, its cutters' interval centres and half-widths (`has` marks the padding out).
    order = np.argsort(~cut, axis=1, kind="stable")[:, :width]
    has = np.take_along_axis(cut, order, axis=1)
    alpha = np.take_along_axis(alpha, order, axis=1)
    beta = np.take_along_axis(beta, order, axis=1)
    span = (a1 - a0)[:, None]
    shift = (alpha[ci] - a0[:, None]) % (2 * math.pi)
    half = beta[ci]
    hit = np.zeros(shift.shape, bool)
    for centre in (shift, shift - 2 * math.pi):  # the interval may wrap past a0
        hit |= (centre - half < span - eps) & (centre + half > eps)
    return blocked | (hit & has[ci]).any(axis=1)


#: Segments tested for visibility at once (a block's geometry and candidate pairs).
SEGMENT_BLOCK = 50_000


class _Free:
    """Visibility tests against the grown pieces: discs exactly, polygons through shapely
    polygons that lie inside their true dilation (vertices on the arcs, less a tolerance), so
    that a test can only err towards "free". Both go through STRtrees, so only the pairs whose
    boxes meet are tested exactly."""

    def __init__(self, pieces: Pieces, grow: float, scale: float, box=None) -> None:
        self.tol = 1e-9 * scale
        self.box = box
        disc = pieces.count < 2
        self.disc_c = pieces.vertices[disc, 0]
        self.disc_r = pieces.radius[disc] + grow
        # Disc centres in trees by radius class (within a factor 2): a segment is tested only
        # against the centres within its class's largest radius of it. Bounding boxes let a
        # long diagonal tangent meet most discs' boxes, and 600 small discs took 6 GB.
        self.disc_classes = []
        if len(self.disc_r):
            r = np.maximum(self.disc_r, 1e-12)
            klass = np.floor(np.log2(r)).astype(int)
            for k in np.unique(klass):
                members = np.nonzero(klass == k)[0]
                self.disc_classes.append((members, float(r[members].max()),
                                          shapely.STRtree(shapely.points(self.disc_c[members]))))
        self.union = None
        polys = pieces.select(np.nonzero(~disc)[0])
        if len(polys):
            shapes = [g.buffer(-self.tol) if g.area > 0 else g
                      for g in polys.shapes(grow - self.tol, quad_segs=8)]
            self.union = shapely.union_all(shapes)
            shapely.prepare(self.union)

    def segments(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """Whether each segment p0 -> p1 is free, in blocks of SEGMENT_BLOCK (memory stays
        bounded however many tangents the graph has)."""
        ok = np.ones(len(p0), bool)
        for lo in range(0, len(p0), SEGMENT_BLOCK):
            hi = min(lo + SEGMENT_BLOCK, len(p0))
            ok[lo:hi] = self._segments(p0[lo:hi], p0[lo:hi] if p0 is p1 else p1[lo:hi])
        return ok

    def _segments(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        ok = np.ones(len(p0), bool)
        if self.box is not None:  # a convex box: a segment is inside when both its ends are
            x0, y0, x1, y1 = self.box
            for p in (p0, p1):
                ok &= (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        geoms = (shapely.points(p0) if p0 is p1 else
                 shapely.linestrings(np.stack([p0, p1], axis=1)))
        for members, reach, tree in self.disc_classes:
            # Candidates within the class's largest radius, then the exact test.
            e, jj = tree.query(geoms, predicate="dwithin", distance=reach)
            j = members[jj]
            a, d, c = p0[e], p1[e] - p0[e], self.disc_c[j]
            t = np.clip(((c - a) * d).sum(axis=1) / np.maximum((d * d).sum(axis=1), 1e-300), 0.0, 1.0)
            dist = np.linalg.norm(a + t[:, None] * d - c, axis=1)
            ok[e[dist < self.disc_r[j] - self.tol]] = False
        if self.union is not None and ok.any():
            idx = np.nonzero(ok)[0]
            # One prepared union of the grown pieces against all segments: the same verdict
            # as a test per piece (a segment meets the union iff it meets one of them), with
            # each vertex indexed once (measured in reports/benchmarks.md).
            ok[idx[shapely.intersects(self.union, geoms[idx])]] = False
        return ok

    def points(self, q: np.ndarray) -> np.ndarray:
        return self.segments(q, q)


def _outermost(pieces: Pieces, grow: float) -> Pieces:
    """Discs nested in other discs (duplicates included) add nothing: drop them."""
    disc = np.nonzero(pieces.count < 2)[0]
    if len(disc) < 2:
        return pieces
    _, keep = outermost_discs(pieces.vertices[disc, 0], pieces.radius[disc] + grow,
                              return_index=True)
    drop = set(disc.tolist()) - set(disc[keep].tolist())
    return pieces.select([p for p in range(len(pieces)) if p not in drop])


def outermost_discs(centers: np.ndarray, radii: np.ndarray, return_index: bool = False):
    """The discs not contained in another (of duplicates, the first): the union is unchanged,
    and no remaining circle lies wholly inside another disc, which would block every arc.
    (Dropping a disc can only shorten L*, so the bound stays valid whatever rounding does.)"""
    d = np.hypot(*(centers[:, None, :] - centers[None, :, :]).transpose(2, 0, 1))
    i, k = np.arange(len(radii))[:, None], np.arange(len(radii))[None, :]
    # The smaller (or, for equal radii, the later) of two nested discs goes.
    smaller = (radii[:, None] < radii[None, :]) | ((radii[:, None] == radii[None, :]) & (i > k))
    nested = (i != k) & (d + radii[:, None] <= radii[None, :] * (1 + 1e-12)) & smaller
    keep = np.nonzero(~nested.any(axis=1))[0]
    if return_index:
        return centers[keep].reshape(-1, 2), np.array(keep, int)
    return centers[keep].reshape(-1, 2), radii[keep]


def lower_bound(scenario, inflate: float = -1e-6) -> LowerBound:
    """The certified bound for a scenario: every obstacle (threats, zones, the outside of the
    fences) grown by the margin, less a hair so that a track that passes the audit within its
    1e-6 tolerance is still covered."""
    c = scenario.constraints
    pieces = obstacle_pieces(scenario, outside_fence="circumscribed")
    # The audit holds every node, hence (the box being convex) every segment, inside the bounds
    # within its tolerance: the path may not leave the box grown by twice that.
    (x0, y0), (x1, y1) = scenario.bounds
    e = 2 * TOLERANCE
    length, path = pieces_shortest_path(scenario.start, scenario.goal, pieces,
                                        c.clearance_margin + inflate,
                                        box=(x0 - e, y0 - e, x1 + e, y1 + e))
    return LowerBound(length=length, cost=bound_cost(scenario, length), path=path,
                      climb=_climb_km(scenario))


def bound_cost(scenario, length: float) -> float:
    """The cost bound from L* for the scenario's segment count (L* itself does not depend on
    it, so a re-plan that changes the count reuses its shortest path)."""
    c = scenario.constraints
    # Every track is at least this long: round the obstacles, within L_min, and n segments
    # of at least l_min each. J >= w1 sum l_i^2 >= w1 (sum l_i)^2 / n (Cauchy-Schwarz).
    n = scenario.planner.segments
    effective = max(length, c.min_track_length, n * c.min_segment_length)
    climb = _climb_km(scenario)
    # 3-D: J's length term is w1 sum (lh_i^2 + dz_i^2) >= w1 ((sum lh_i)^2 + dz_total^2) / n,
    # and the 3-D length is at least sqrt(L*^2 + dz^2) (SPEC §6); flying at least min_agl
    # high, w_agl's term is at least w_agl * length * min_agl / 1000.
    low = 0.0
    if scenario.cost.w_agl:
        low = scenario.cost.w_agl * math.hypot(effective, climb) * scenario.altitude.min_agl / 1000
    # Less a relative 1e-12: J is summed in floating point, and a track that meets the bound
    # (a straight one, say) must not come out a rounding error below it.
    return (scenario.cost.w_length * (effective ** 2 + climb ** 2) / n + low) * (1 - 1e-12)


def _climb_km(scenario) -> float:
    """|z_T - z_S| in km for a 3-D scenario (0 for a flat one)."""
    if not scenario.three_d:
        return 0.0

    zs, zt = end_heights(scenario, terrain_of(scenario))
    return abs(zt - zs) / 1000.0

