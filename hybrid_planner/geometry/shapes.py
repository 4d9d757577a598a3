"""One shape abstraction for every stage: a convex piece, the convex hull of a few vertices
dilated by a radius.

A threat or a circular zone is a piece with one vertex (its centre) and its radius; a convex
polygon is a piece with radius 0; a non-convex polygon is split into convex pieces (shapely's
constrained Delaunay triangles, merged back while their union stays convex); an inclusion
fence becomes the convex pieces of what lies outside it. Stages ask the pieces for what they
need, and nothing else knows a shape's kind:
- support h(a) = max_k a.v_k + r|a| (separating lines read a.x >= h(a) + margin);
- signed distance of segments to pieces, with the normal of a separating line;
- length of segments inside a piece dilated by the margin (the search's penalty);
- the shapely geometry (figures, the bound's visibility tests).
A new shape is one more way to make pieces.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
import shapely

_TINY = 1e-300


@dataclass(frozen=True, eq=False)
class Pieces:
    """Convex pieces packed for vectorised kernels. Piece p is the convex hull of
    vertices[p, :count[p]] (counter-clockwise) dilated by radius[p]; shorter vertex lists are
    padded by repeating their last vertex, which changes neither hull nor support."""

    vertices: np.ndarray
    """(P, K, 2) km."""
    count: np.ndarray
    """(P,) vertices in use."""
    radius: np.ndarray
    """(P,) dilation, km (0 for polygons)."""
    owner: np.ndarray
    """(P,) index of the obstacle (threat or zone) each piece belongs to."""
    names: tuple[str, ...]
    """Name of each obstacle (indexed by owner)."""
    inner: np.ndarray | None = None
    """(P, K) for a vertex that is a reflex corner of its source polygon, the shorter of its two
    edges there (a path around the grown polygon never touches such a corner when both edges
    are longer than the growth); 0 elsewhere. None: no such knowledge."""

    def __len__(self) -> int:
        return len(self.radius)

    @classmethod
    def empty(cls) -> Pieces:
        return cls(np.zeros((0, 1, 2)), np.zeros(0, int), np.zeros(0), np.zeros(0, int), ())

    @classmethod
    def build(cls, items: list[tuple[np.ndarray, float, int]], names: tuple[str, ...],
              reflex: dict[tuple[int, float, float], float] | None = None) -> Pieces:
        """From (vertices (k, 2), radius, owner) triples; `reflex` maps (owner, x, y) of the
        reflex corners of each owner's source polygon to the shorter edge there (a disc
        centred on another polygon's corner, or another polygon's vertex there, is not it)."""
        if not items:
            return cls(np.zeros((0, 1, 2)), np.zeros(0, int), np.zeros(0), np.zeros(0, int), names)
        k = max(len(v) for v, _, _ in items)
        verts = np.zeros((len(items), k, 2))
        inner = np.zeros((len(items), k))
        for p, (v, _, _) in enumerate(items):
            v = np.asarray(v, float).reshape(-1, 2)
            verts[p, :len(v)] = v
            verts[p, len(v):] = v[-1]
            if reflex and len(v) >= 3:
                owner = items[p][2]
                inner[p, :len(v)] = [reflex.get((owner, float(x), float(y)), 0.0) for x, y in v]
        return cls(verts, np.array([len(v) for v, _, _ in items]),
                   np.array([float(r) for _, r, _ in items]), np.array([o for _, _, o in items]),
                   names, inner)

    @cached_property
    def centroids(self) -> np.ndarray:
        """(P, 2) a point inside each piece (for homotopy signatures)."""
        total = self.vertices.sum(axis=1) - (self.vertices.shape[1] - self.count)[:, None] * \
            self.vertices[:, -1]
        return total / self.count[:, None]

    @cached_property
    def boxes(self) -> np.ndarray:
        """(P, 4) xmin, ymin, xmax, ymax of each piece."""
        lo = self.vertices.min(axis=1) - self.radius[:, None]
        hi = self.vertices.max(axis=1) + self.radius[:, None]
        return np.hstack([lo, hi])

    @cached_property
    def circles(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, 2) centres and (P,) radii of discs that hold each piece."""
        c = self.centroids
        r = np.linalg.norm(self.vertices - c[:, None], axis=-1).max(axis=1) + self.radius
        return c, r

    @cached_property
    def halfplanes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(P, K) outward unit normals nx, ny of every edge, offsets n.v + r, and a mask of
        the real edges: piece p grown by m is within n.x <= offset + m (sharp corners)."""
        V = self.vertices
        E = np.roll(V, -1, axis=1) - V
        elen = np.hypot(E[..., 0], E[..., 1])
        good = (elen > 1e-12) & (self.count[:, None] >= 3)
        nx = np.where(good, E[..., 1] / np.maximum(elen, _TINY), 0.0)
        ny = np.where(good, -E[..., 0] / np.maximum(elen, _TINY), 0.0)
        off = nx * V[..., 0] + ny * V[..., 1] + self.radius[:, None]
        return nx, ny, np.where(good, off, np.inf), good

    def select(self, idx) -> Pieces:
        idx = np.asarray(idx, int)
        return Pieces(self.vertices[idx], self.count[idx], self.radius[idx], self.owner[idx],
                      self.names, None if self.inner is None else self.inner[idx])

    def support(self, normals: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """h(a) for normals (..., 2) against pieces idx (...): max_k a.v_k + r|a|."""
        v = self.vertices[idx]  # (..., K, 2)
        proj = np.einsum("...kd,...d->...k", v, normals).max(axis=-1)
        return proj + self.radius[idx] * np.linalg.norm(normals, axis=-1)

    def shapes(self, margin: float = 0.0, quad_segs: int = 16):
        """shapely polygons of the pieces dilated by margin (vertices on the true arcs, so each
        lies inside the exact dilation)."""
        out = []
        for p in range(len(self)):
            v = self.vertices[p, :self.count[p]]
            hull = shapely.MultiPoint(v).convex_hull
            r = self.radius[p] + margin
            out.append(hull.buffer(r, quad_segs=quad_segs) if r > 0 else hull)
        return out


def points_clear(pts: np.ndarray, pieces: Pieces, need: np.ndarray) -> np.ndarray:
    """(n,) True where a point lies at least need[p] from every piece p (km): the pairs an
    R-tree (shapely's STRtree) finds within reach, then each pair's distance to the piece's
    hull less its dilation, exact as `segment_pieces` is for a point outside. The dense
    kernel costs n x P x K, hundreds of times this on a seed's grid against a viewshed's
    hundreds of pieces."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    clear = np.ones(len(pts), bool)
    if not len(pieces):
        return clear
    need = np.broadcast_to(np.asarray(need, float), (len(pieces),))
    hulls = [shapely.MultiPoint(pieces.vertices[p, :pieces.count[p]]).convex_hull
             for p in range(len(pieces))]
    points = shapely.points(pts)
    tree = shapely.STRtree(hulls)
    reach = float((need + pieces.radius).max())
    i, j = tree.query(points, predicate="dwithin", distance=reach)
    gap = shapely.distance(points[i], np.array(hulls, dtype=object)[j]) - pieces.radius[j]
    clear[i[gap < need[j]]] = False
    return clear


# --- kernels -------------------------------------------------------------------------------------


def _point_segment(px, py, ax, ay, dx, dy):
    """Closest point of segments a + t d to points p, broadcasting; returns (qx, qy, dist)."""
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / np.maximum(dx * dx + dy * dy, _TINY), 0.0, 1.0)
    qx, qy = ax + t * dx, ay + t * dy
    return qx, qy, np.hypot(px - qx, py - qy)


def segment_pieces(p0: np.ndarray, p1: np.ndarray, pieces: Pieces, within=None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance from each segment to each piece, and the unit normal of the best
    separating line (pointing from the piece to the segment).

    p0, p1: (n, 2). Returns (n, P) distances (negative: the segment enters the piece; then the
    value is the deepest separation over the SAT axes, a lower bound on -depth) and (n, P, 2)
    normals. Exact for separated pairs: the closest points of segment and hull.

    `within` (km, a scalar or (P,)): only pairs that may be that close are computed exactly;
    the others get a lower bound above `within` (the distance to the disc holding the piece)
    and the normal from that disc's centre. Every comparison with a threshold up to `within`
    comes out as with the exact values, and the exact values are the same to the bit (the
    kernel is elementwise per pair). The dense kernel costs n x P x K: a 1,000-vertex spiral
    is 499 pieces, 40 ms for 30 segments, where a few pairs are near.
    """
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    n, P = len(p0), len(pieces)
    if P == 0:
        return np.zeros((n, 0)), np.zeros((n, 0, 2))
    if within is None:
        return _pair_kernel(p0[:, None, None, 0], p0[:, None, None, 1], p1[:, None, None, 0],
                            p1[:, None, None, 1], pieces.vertices[None], pieces.count[None, :],
                            pieces.radius[None, :])
    signed, normal = _disc_bound(p0, p1, pieces)
    # The slack covers the round-off of the bound (a disc's centroid is its vertex to 1e-15).
    i, j = np.nonzero(signed <= np.broadcast_to(np.asarray(within, float), (P,)) + 1e-9)
    if len(i):
        signed[i, j], normal[i, j] = _pair_kernel(
            p0[i, None, 0], p0[i, None, 1], p1[i, None, 0], p1[i, None, 1], pieces.vertices[j],
            pieces.count[j], pieces.radius[j])
    return signed, normal


def _disc_bound(p0: np.ndarray, p1: np.ndarray, pieces: Pieces) -> tuple[np.ndarray, np.ndarray]:
    """(n, P) a lower bound on `segment_pieces`'s signed distance, the distance from each
    segment to the centre of the disc holding each piece less that disc's radius (the hull
    lies within it; for a segment that enters the hull, the SAT axis normal to the segment
    already separates by at least this), and (n, P, 2) the unit normal from the centre."""
    centre, r = pieces.circles
    d = (p1 - p0)[:, None, :]
    qx, qy, dist = _point_segment(centre[None, :, 0], centre[None, :, 1], p0[:, None, 0],
                                  p0[:, None, 1], d[..., 0], d[..., 1])
    away = np.stack([qx - centre[None, :, 0], qy - centre[None, :, 1]], -1)
    normal = np.where((dist > 1e-12)[..., None], away / np.maximum(dist, _TINY)[..., None],
                      np.array([1.0, 0.0]))
    return dist - r[None, :], normal


def _pair_kernel(ax, ay, bx, by, V, count, radius) -> tuple[np.ndarray, np.ndarray]:
    """`segment_pieces` for segments a -> b (shapes (..., 1)) against pieces of vertices V
    (..., K, 2), counts and radii (...), broadcasting over the leading axes."""
    E = np.roll(V, -1, axis=-2) - V  # edges v_k -> v_k+1
    vx, vy, ex, ey = V[..., 0], V[..., 1], E[..., 0], E[..., 1]
    dx, dy = bx - ax, by - ay
    lead = np.broadcast_shapes(ax.shape[:-1], vx.shape[:-1])
    # Candidates for the closest pair: segment ends against hull edges, vertices against the segment.
    best = np.full(lead, np.inf)
    seg_pt = np.zeros(lead + (2,))
    hull_pt = np.zeros(lead + (2,))
    for px, py in ((ax, ay), (bx, by)):
        qx, qy, d = _point_segment(px, py, vx, vy, ex, ey)  # (..., K)
        k = d.argmin(axis=-1)[..., None]
        dk = np.take_along_axis(d, k, -1)[..., 0]
        better = dk < best
        best = np.where(better, dk, best)
        pxy = np.stack(np.broadcast_arrays(px, py), -1)[..., 0, :]
        seg_pt = np.where(better[..., None], np.broadcast_to(pxy, seg_pt.shape), seg_pt)
        hull_pt = np.where(better[..., None], np.stack([np.take_along_axis(qx, k, -1)[..., 0],
                                                        np.take_along_axis(qy, k, -1)[..., 0]], -1),
                           hull_pt)
    qx, qy, d = _point_segment(vx, vy, ax, ay, dx, dy)
    k = d.argmin(axis=-1)[..., None]
    dk = np.take_along_axis(d, k, -1)[..., 0]
    better = dk < best
    best = np.where(better, dk, best)
    seg_pt = np.where(better[..., None], np.stack([np.take_along_axis(qx, k, -1)[..., 0],
                                                   np.take_along_axis(qy, k, -1)[..., 0]], -1), seg_pt)
    hull_v = np.take_along_axis(np.broadcast_to(V, lead + V.shape[-2:]), k[..., None], -2)[..., 0, :]
    hull_pt = np.where(better[..., None], hull_v, hull_pt)
    # Separating axes (SAT): outward edge normals of the hull, and both segment normals.
    elen = np.hypot(ex, ey)
    valid = (elen > 1e-12) & (count[..., None] >= 3)
    nx, ny = ey / np.maximum(elen, _TINY), -ex / np.maximum(elen, _TINY)  # outward for CCW
    K = nx.shape[-1]
    nx, ny = np.broadcast_to(nx, lead + (K,)), np.broadcast_to(ny, lead + (K,))
    slen = np.maximum(np.hypot(dx, dy), _TINY)[..., 0]
    sx, sy = (-dy[..., 0] / slen), (dx[..., 0] / slen)
    axes_x = np.concatenate([nx, np.broadcast_to(sx[..., None], lead + (1,)),
                             np.broadcast_to(-sx[..., None], lead + (1,))], -1)
    axes_y = np.concatenate([ny, np.broadcast_to(sy[..., None], lead + (1,)),
                             np.broadcast_to(-sy[..., None], lead + (1,))], -1)
    ok = np.concatenate([np.broadcast_to(valid, nx.shape), np.ones(lead + (2,), bool)], -1)
    hull_max = (V[..., None, :, 0] * axes_x[..., None]
                + V[..., None, :, 1] * axes_y[..., None]).max(-1)  # (..., A)
    seg_min = np.minimum(ax * axes_x + ay * axes_y, bx * axes_x + by * axes_y)
    sep = np.where(ok, seg_min - hull_max, -np.inf)
    a_best = sep.argmax(-1)[..., None]
    sat = np.take_along_axis(sep, a_best, -1)[..., 0]
    sat_n = np.stack([np.take_along_axis(axes_x, a_best, -1)[..., 0],
                      np.take_along_axis(axes_y, a_best, -1)[..., 0]], -1)
    apart = (sat > 0) | ((count < 3) & (best > 1e-12))
    diff = seg_pt - hull_pt
    norm = np.linalg.norm(diff, axis=-1)
    normal = np.where((apart & (norm > 1e-12))[..., None], diff / np.maximum(norm, _TINY)[..., None],
                      sat_n)
    signed = np.where(apart, best, np.minimum(sat, 0.0)) - radius
    return signed, normal


def length_inside(x0: np.ndarray, y0: np.ndarray, dx: np.ndarray, dy: np.ndarray,
                  pieces: Pieces, margin: float) -> np.ndarray:
    """Length of each segment inside each piece grown by `margin` (sharp-cornered for polygons,
    which contains the rounded dilation), summed over pieces: (pop, n) -> (pop, n).

    The search's zone penalty: sparse, like the threat kernel (a box test first)."""
    out = np.zeros(x0.size)
    if len(pieces) == 0:
        return out.reshape(x0.shape)
    box = pieces.boxes + np.array([-margin, -margin, margin, margin])
    x1, y1 = x0 + dx, y0 + dy
    lo_x, hi_x = np.minimum(x0, x1).ravel(), np.maximum(x0, x1).ravel()
    lo_y, hi_y = np.minimum(y0, y1).ravel(), np.maximum(y0, y1).ravel()
    near = (lo_x <= box[:, 2:3]) & (hi_x >= box[:, 0:1]) & (lo_y <= box[:, 3:4]) & (hi_y >= box[:, 1:2])
    p, seg = np.divmod(np.flatnonzero(near), near.shape[1])
    ax, ay, ddx, ddy = x0.ravel()[seg], y0.ravel()[seg], dx.ravel()[seg], dy.ravel()[seg]
    length = np.hypot(ddx, ddy)
    # A long diagonal segment's box meets many boxes: keep the pairs whose line passes within
    # the piece's holding disc (grown by the margin).
    cc, cr = pieces.circles
    cx, cy = cc[p, 0] - ax, cc[p, 1] - ay
    close = np.abs(cx * ddy - cy * ddx) <= (cr[p] + margin) * np.maximum(length, _TINY)
    p, seg, ax, ay, ddx, ddy, length = (v[close] for v in (p, seg, ax, ay, ddx, ddy, length))
    if not len(seg):
        return out.reshape(x0.shape)
    disc = pieces.count[p] < 3
    t_in = np.zeros(len(seg))
    t_out = np.ones(len(seg))
    if disc.any():  # a disc of radius r + margin around the single vertex
        c = pieces.vertices[p[disc], 0]
        r = pieces.radius[p[disc]] + margin
        fx, fy = ax[disc] - c[:, 0], ay[disc] - c[:, 1]
        a = np.maximum(ddx[disc] ** 2 + ddy[disc] ** 2, _TINY)
        b = fx * ddx[disc] + fy * ddy[disc]
        root = np.sqrt(np.maximum(b * b - a * (fx * fx + fy * fy - r * r), 0.0))
        hit = b * b - a * (fx * fx + fy * fy - r * r) > 0
        t_in[disc] = np.where(hit, np.maximum((-b - root) / a, 0.0), 1.0)
        t_out[disc] = np.where(hit, np.minimum((-b + root) / a, 1.0), 0.0)
    poly = ~disc
    if poly.any():  # Cyrus-Beck against the edges pushed out by radius + margin
        nx, ny, off, good = (h[p[poly]] for h in pieces.halfplanes)
        ax_, ay_, dx_, dy_ = ax[poly, None], ay[poly, None], ddx[poly, None], ddy[poly, None]
        num = off + margin - (nx * ax_ + ny * ay_)  # n.(a + t d) <= off + margin
        den = nx * dx_ + ny * dy_
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        lo = np.where(good & (den < 0), t, 0.0).max(axis=1)
        hi = np.where(good & (den > 0), t, 1.0).min(axis=1)
        outside = (good & (den == 0) & (num < 0)).any(axis=1)  # parallel and beyond an edge
        lo, hi = np.maximum(lo, 0.0), np.minimum(hi, 1.0)
        t_in[poly], t_out[poly] = lo, np.where(outside, lo, hi)
    inside = np.maximum(t_out - t_in, 0.0) * length
    return (out + np.bincount(seg, weights=inside, minlength=len(out))).reshape(x0.shape)


# --- making pieces -------------------------------------------------------------------------------


def convex_parts(polygon) -> list[np.ndarray]:
    """Convex pieces (CCW vertex arrays) whose union is the polygon (holes allowed).

    Hertel-Mehlhorn: the constrained Delaunay triangles, then every diagonal between two
    pieces removed where their union stays convex, each diagonal once (a union-find keeps the
    pieces): linear in the diagonals, at most four times the fewest pieces. The stages ask for
    the same polygon's parts several times in a plan, so they are kept by the polygon's WKB."""
    return [part.copy() for part in _convex_parts(polygon.wkb)]


@lru_cache(maxsize=256)
def _convex_parts(wkb: bytes) -> tuple[np.ndarray, ...]:
    polygon = shapely.from_wkb(wkb)
    if _is_convex(polygon):
        return (_ccw(polygon),)
    tris = [t for t in shapely.constrained_delaunay_triangles(polygon).geoms if t.area > 0]
    parent = list(range(len(tris)))
    shape = list(tris)

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    edges: dict[tuple, list[int]] = {}
    for i, t in enumerate(tris):
        pts = [tuple(v) for v in np.asarray(t.exterior.coords)[:-1]]
        for a, b in zip(pts, pts[1:] + pts[:1]):
            edges.setdefault((min(a, b), max(a, b)), []).append(i)
    for owners in edges.values():
        if len(owners) != 2:
            continue  # a boundary edge: no diagonal to remove
        a, b = root(owners[0]), root(owners[1])
        if a == b:
            continue
        u = shapely.union(shape[a], shape[b])
        if u.geom_type == "Polygon" and _is_convex(u):
            parent[b] = a
            shape[a] = u.simplify(0)
    return tuple(_ccw(shape[i]) for i in range(len(tris)) if root(i) == i)

def reflex_corners(polygon) -> dict[tuple[float, float], float]:
    """Reflex corners of a region (holes included) -> the shorter of the two edges there."""
    region = shapely.geometry.polygon.orient(polygon, 1.0)  # the region on the left of each ring
    out = {}
    for ring in [region.exterior, *region.interiors]:
        pts = np.asarray(ring.coords)[:-1]
        prev, nxt = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
        a, b = pts - prev, nxt - pts
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        for v, c, la, lb in zip(pts, cross, np.hypot(*a.T), np.hypot(*b.T)):
            if c < 0:
                out[(float(v[0]), float(v[1]))] = float(min(la, lb))
    return out


def _is_convex(poly) -> bool:
    return not list(poly.interiors) and poly.convex_hull.area <= poly.area * (1 + 1e-12) + 1e-12


def _ccw(poly) -> np.ndarray:
    ring = shapely.geometry.polygon.orient(poly.convex_hull if _is_convex(poly) else poly, 1.0)
    return np.asarray(ring.exterior.coords)[:-1]


def obstacle_pieces(scenario, include_threats: bool = True, outside_fence: str = "inscribed"
                    ) -> Pieces:
    """Every hard obstacle of a scenario as convex pieces: threats (discs), exclusion zones,
    and what lies outside the inclusion fences (within the bounds grown by a margin).

    A circular fence's outside is cut from a polygon inscribed in the circle (its outside is
    larger: safe for planning) or, for the lower bound, circumscribed (smaller: the bound stays
    valid)."""
    items: list[tuple[np.ndarray, float, int]] = []
    names: list[str] = []
    reflex: dict[tuple[int, float, float], float] = {}

    def corners_of(owner: int, shape) -> None:
        reflex.update({(owner, x, y): e for (x, y), e in reflex_corners(shape).items()})

    if include_threats:
        for t in scenario.disc_threats:
            items.append((np.array([t.center]), t.radius, len(names)))
            names.append(t.name)
    for z in scenario.zones:
        if z.inclusion:
            continue
        if z.is_circle:
            items.append((np.array([z.center]), z.radius, len(names)))
        else:
            shape = shapely.Polygon(z.polygon)
            corners_of(len(names), shape)
            for part in convex_parts(shape):
                items.append((part, 0.0, len(names)))
        names.append(z.name)
    grow = 1.0 / np.cos(np.pi / 128) if outside_fence == "circumscribed" else 1.0
    fences = [shapely.Polygon(z.polygon) if not z.is_circle
              else shapely.Point(z.center).buffer(z.radius * grow, quad_segs=32)
              for z in scenario.zones if z.inclusion]
    if fences:
        union = shapely.union_all(fences)
        (x0, y0), (x1, y1) = scenario.bounds
        pad = scenario.constraints.clearance_margin + 0.01 * max(x1 - x0, y1 - y0)
        lo = np.minimum([x0, y0], np.array(union.bounds[:2])) - pad
        hi = np.maximum([x1, y1], np.array(union.bounds[2:])) + pad
        outside = shapely.box(*lo, *hi).difference(union)
        owner = len(names)
        names.append("outside the geofence" if len(fences) == 1 else "outside the geofences")
        geoms = getattr(outside, "geoms", [outside])
        for g in geoms:
            if g.area > 0:
                corners_of(owner, g)
                for part in convex_parts(g):
                    items.append((part, 0.0, owner))
    return Pieces.build(items, tuple(names), reflex)
