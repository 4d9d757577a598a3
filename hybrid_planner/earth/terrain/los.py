"""Radar line of sight over the DEM (SPEC §8): masking ceilings and proven seen lengths.

A radar's antenna A = (c, h(c) + antenna_agl). A point P = (x, y, z) within slant range is
seen iff for every t in (0, 1) the sight line clears the effective terrain:
    z_A + t (z - z_A) > h(A + t (P - A)) + 1000 t (1 - t) D^2 / (2 k R_E) - margin,
D the horizontal distance A -> P (km). The margin (`los_margin_m`) is taken as SPEC §8's words
say, "a point is hidden only where the terrain rises this far above the sight line": it is
subtracted, so that it makes "hidden" harder to claim. (SPEC §8's formula adds it, which would
let a large margin call every track hidden.) The verdict is monotone in z: P is hidden
exactly below its **masking ceiling**
    M(P) = z_A + sup_t N(t) / t,  N(t) = h(A + t (P - A)) + bulge(t) - margin - z_A.
On each piece of the sight line where the surface is a quadratic in t (`Surface.pieces`), N is
a quadratic a t^2 + b t + c and N / t = a t + b + c / t is maximal at a piece end or at
t = sqrt(c / a): the ceiling is exact (less the surface's error bound, so hidden is claimed
only where the DEM itself hides).

Along a segment the hidden margin m(s) = M(P(s)) - z(s) is Lipschitz in s: M's gradient is at
most the terrain's steepest slope plus the bulge's 1000 D / (k R_E) (m per km), z is linear.
`sight` samples s and bisects every interval whose margin the Lipschitz bound cannot settle,
so a segment is proven hidden, or its seen length bounded above, never taken from samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import bilinear
from .window import max_rises

#: Mean Earth radius (km) of the path-profile bulge.
EARTH_RADIUS_KM = 6371.0
#: The radar standard effective-earth factor.
DEFAULT_K = 4.0 / 3.0
#: Bisection stops at intervals this short (segment parameter); what is still unsettled
#: there counts as seen.
MIN_INTERVAL = 1.0 / 65536
#: First samples per segment; bisection adds what the Lipschitz bound needs (on Jacksboro,
#: bench_los.py: 64 first samples took 5.5x the time of 8 for the same verdicts; with the
#: slope taken over each sight-line triangle, 4 took 0.055 s against 0.074 s for 8).
SAMPLES = 4


@dataclass(frozen=True)
class LosRadar:
    name: str
    center: tuple[float, float]
    """km, local frame."""
    antenna_z: float
    """m AMSL: the terrain at the centre plus antenna_agl."""
    range_km: float
    """Slant detection range, km."""


def ceiling(surface, radar: LosRadar, xy: np.ndarray, k: float = DEFAULT_K,
            margin_m: float = 0.0) -> np.ndarray:
    """The masking ceiling M (m AMSL) above each point (n, 2) km: hidden below, seen above
    (within range). Exact over the surface, lowered by its error bound."""
    xy = np.asarray(xy, float).reshape(-1, 2)
    a = np.asarray(radar.center, float)
    out = np.empty(len(xy))
    for i, p in enumerate(xy):
        out[i] = _ceiling_one(surface, a, radar.antenna_z, p, k, margin_m)
    return out - getattr(surface, "error_m", 0.0)


def _ceiling_one(surface, a: np.ndarray, z_a: float, p: np.ndarray, k: float,
                 margin_m: float) -> float:
    d = float(np.hypot(*(p - a)))
    if d == 0.0:
        return -math.inf  # above the antenna itself: nothing between
    t, h3 = surface.pieces(a, p)
    t0, t1 = t[:-1], t[1:]
    w = t1 - t0
    keep = w > 0
    t0, t1, w, h3 = t0[keep], t1[keep], w[keep], h3[keep]
    h0, hm, h1 = h3[:, 0], h3[:, 1], h3[:, 2]
    # The terrain as a quadratic in t over each piece: through (t0, h0), (tm, hm), (t1, h1).
    c2 = 2.0 * (h0 - 2.0 * hm + h1) / (w * w)
    c1 = (h1 - h0) / w - c2 * (t0 + t1)
    c0 = h0 - c1 * t0 - c2 * t0 * t0
    bulge = 1000.0 * d * d / (2.0 * k * EARTH_RADIUS_KM)  # times t (1 - t)
    # N(t) = terrain + bulge t (1 - t) - margin - z_A = qa t^2 + qb t + qc on each piece.
    qa, qb, qc = c2 - bulge, c1 + bulge, c0 - margin_m - z_a
    if t0[0] == 0.0 and qc[0] >= 0:
        return math.inf  # the antenna at or below the terrain (less the margin): it sees nothing
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(qa != 0, qc / qa, -1.0)
        ts = np.sqrt(np.where(ratio > 0, ratio, 0.0))
        inner = (ratio > 0) & (ts > t0) & (ts < t1)
        f_end = qa * t1 + qb + qc / t1
        f_start = np.where(t0 > 0, qa * t0 + qb + qc / np.where(t0 > 0, t0, 1.0), -np.inf)
        f_inner = np.where(inner, qa * ts + qb + qc / np.where(inner, ts, 1.0), -np.inf)
    return z_a + float(max(f_end.max(), f_start.max(), f_inner.max()))


_SLOPES: dict = {}


def slope_bound(surface) -> float:
    """An upper bound on the surface's slope (m per km): the steepest pixel-to-pixel rises
    along columns and rows times the map's largest pixels per km (its lattice Jacobian,
    taken 1% wide). Computed once per surface."""
    hit = _SLOPES.get(id(surface))
    if hit is not None and hit[0] is surface:
        return hit[1]
    if len(_SLOPES) > 16:
        _SLOPES.clear()
    value = _slope_bound(surface)
    _SLOPES[id(surface)] = (surface, value)
    return value


def slope_near(surface, corners: np.ndarray) -> float:
    """An upper bound on the surface's slope (m per km) over the convex hull of `corners`
    (local km): the steepest pixel-to-pixel rises over the pixels its pixel-space bounding
    box covers (two pixels round it: the local -> pixel map is affine only per lattice
    triangle), times the map's largest pixels per km, as `slope_bound` takes them over the
    whole map. The sight lines from an antenna to a segment lie in the triangle (antenna,
    ends): the ceiling's Lipschitz bound needs the terrain there only. The rises are taken
    over the box alone, so a window held on disk is read only there."""
    h = surface.heights
    corners = np.asarray(corners, float).reshape(-1, 2)
    if hasattr(surface, "to_pixels"):
        cr = surface.to_pixels(corners)
        pad = 2
    else:  # a local grid (Terrain): column, row of the point
        cr = np.column_stack([(corners[:, 0] - surface.x0) / surface.dx,
                              (corners[:, 1] - surface.y0) / surface.dy])
        pad = 1
    rows, cols = h.shape
    c0 = max(int(math.floor(cr[:, 0].min())) - pad, 0)
    c1 = min(int(math.ceil(cr[:, 0].max())) + pad, cols - 1)
    r0 = max(int(math.floor(cr[:, 1].min())) - pad, 0)
    r1 = min(int(math.ceil(cr[:, 1].max())) + pad, rows - 1)
    if c0 > c1 or r0 > r1:
        return slope_bound(surface)
    # The rises from each pixel of the box to its next (at least one, where the box is one
    # pixel wide).
    across = h[r0:r1 + 1, c0:max(c1, c0 + 1) + 1]
    down = h[r0:max(r1, r0 + 1) + 1, c0:c1 + 1]
    col = float(np.abs(np.diff(across, axis=1)).max()) if across.shape[1] > 1 else 0.0
    row = float(np.abs(np.diff(down, axis=0)).max()) if down.shape[0] > 1 else 0.0
    if not hasattr(surface, "_jacobian"):
        return math.hypot(col / surface.dx, row / surface.dy) * 1.01
    global_rise = slope_bound(surface) / _per_km(surface)
    return min(col + row, global_rise) * _per_km(surface)


def _per_km(surface) -> float:
    """The local -> pixel map's largest pixels per km (1% wide), over the whole lattice."""
    hit = _SLOPES.get(("per_km", id(surface)))
    if hit is not None and hit[0] is surface:
        return hit[1]
    ny, nx = surface.pixels.shape[:2]
    gx, gy = np.meshgrid(surface.lx0 + surface.hx * (np.arange(nx - 1) + 0.25),
                         surface.ly0 + surface.hy * (np.arange(ny - 1) + 0.75))
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    # One point in each of a lattice cell's two triangles (either side of its diagonal).
    pts = np.vstack([pts, pts + [0.5 * surface.hx, -0.5 * surface.hy]])
    du, dv = surface._jacobian(pts)
    value = float(np.sqrt((du ** 2).sum(axis=-1) + (dv ** 2).sum(axis=-1)).max()) * 1.01
    _SLOPES[("per_km", id(surface))] = (surface, value)
    return value


def _slope_bound(surface) -> float:
    rise_col, rise_row = getattr(surface, "rises", None) or max_rises(surface.heights)
    if not hasattr(surface, "_jacobian"):  # a local grid (Terrain): cells of dx by dy km
        return math.hypot(rise_col / surface.dx, rise_row / surface.dy) * 1.01
    return (rise_col + rise_row) * _per_km(surface)


@dataclass(frozen=True)
class Sight:
    """What one radar sees of one segment."""

    seen_km: float
    """Upper bound on the seen length (km): intervals proven seen plus those left unsettled."""
    worst_margin_m: float
    """The smallest hidden margin M - z found (m; negative where seen)."""
    worst_at: float
    """Segment parameter of that point."""
    evaluations: int
    proven: str
    """How the verdict was made."""


def sight(surface, radar: LosRadar, p: np.ndarray, q: np.ndarray, k: float = DEFAULT_K,
          margin_m: float = 0.0, slope: float | None = None, following: bool = False) -> Sight:
    """The seen length of the segment p -> q (x, y km; z m) by one radar, proven: outside the
    slant range exactly, inside it by Lipschitz-bounded bisection of the hidden margin.
    `following`: the leg is flown at a height above the terrain interpolated between its
    ends' (MAVLink's terrain frame), so z follows the terrain under it; then the horizontal
    range bounds the slant one, and the terrain's slope along the leg joins the bound."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    length = float(np.hypot(*(q[:2] - p[:2])))
    lo, hi = _in_range(radar, p, q) if not following else _in_horizontal_range(radar, p, q)
    if lo >= hi:
        return Sight(0.0, math.inf, 0.0, 0, "outside the slant range (exact)")
    a = np.asarray(radar.center, float)
    if slope is None:  # over the triangle the sight lines to the segment sweep
        slope = slope_near(surface, np.array([a, p[:2], q[:2]]))
    reach = max(float(np.hypot(*(p[:2] - a))), float(np.hypot(*(q[:2] - a))))
    lip_m = (slope + 1000.0 * reach / (k * EARTH_RADIUS_KM)) * length
    if following:
        ends = surface.height(np.array([p[:2], q[:2]]))
        a0, a1 = float(p[2] - ends[0]), float(q[2] - ends[1])
        lip_m += slope_near(surface, np.array([p[:2], q[:2]])) * length + abs(a1 - a0)
    else:
        lip_m += abs(q[2] - p[2])

    def margin(s: np.ndarray) -> np.ndarray:
        pts = p[None, :2] + s[:, None] * (q[:2] - p[:2])
        if following:
            z = surface.height(pts) + a0 + s * (a1 - a0)
        else:
            z = p[2] + s * (q[2] - p[2])
        return ceiling(surface, radar, pts, k, margin_m) - z

    s = np.linspace(lo, hi, SAMPLES + 1)
    m = margin(s)
    count = len(s)
    seen = 0.0
    worst = (float(m.min()), float(s[int(np.argmin(m))]))
    stack = [(s[i], s[i + 1], m[i], m[i + 1]) for i in range(len(s) - 1)]
    while stack:
        s0, s1, m0, m1 = stack.pop()
        w = s1 - s0
        if (m0 + m1 - lip_m * w) / 2 > 0:
            continue  # proven hidden on [s0, s1]
        if m0 <= 0 and m1 <= 0 and (m0 + m1 + lip_m * w) / 2 <= 0:
            seen += w  # proven seen on [s0, s1] (the margin's upper envelope stays <= 0)
            continue
        if w <= MIN_INTERVAL:
            seen += w  # unsettled: counted as seen
            continue
        sm = (s0 + s1) / 2
        mm = float(margin(np.array([sm]))[0])
        count += 1
        if mm < worst[0]:
            worst = (mm, sm)
        stack += [(s0, sm, m0, mm), (sm, s1, mm, m1)]
    proven = (f"{count} ceilings along the segment, every interval settled by a Lipschitz "
              f"bound of {lip_m:.4g} m per unit of the segment (slope and bulge)")
    return Sight(seen * length, worst[0], worst[1], count, proven)


def slant_km(radar: LosRadar, xy, z: float) -> float:
    """The slant distance (km) from the antenna to the point (x, y km; z m AMSL)."""
    return math.hypot(math.dist(xy, radar.center), (z - radar.antenna_z) / 1000.0)


def _in_horizontal_range(radar: LosRadar, p: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """The segment parameters [lo, hi] within the radar's range horizontally: the slant
    range is never shorter, so outside this interval nothing is seen (exact, a quadratic)."""
    flat = lambda v: np.array([v[0], v[1], 0.0])
    ground = LosRadar(radar.name, radar.center, 0.0, radar.range_km)
    return _in_range(ground, flat(p), flat(q))


def _in_range(radar: LosRadar, p: np.ndarray, q: np.ndarray) -> tuple[float, float]:
    """The segment parameters [lo, hi] within the radar's slant range (exact: a quadratic)."""
    a = np.array([*radar.center, radar.antenna_z / 1000.0])
    p3 = np.array([p[0], p[1], p[2] / 1000.0])
    d = np.array([q[0] - p[0], q[1] - p[1], (q[2] - p[2]) / 1000.0])
    f = p3 - a
    qa, qb, qc = float(d @ d), 2.0 * float(f @ d), float(f @ f) - radar.range_km ** 2
    if qa == 0:
        return (0.0, 1.0) if qc <= 0 else (1.0, 0.0)
    disc = qb * qb - 4 * qa * qc
    if disc < 0:
        return 1.0, 0.0
    r = math.sqrt(disc)
    return max((-qb - r) / (2 * qa), 0.0), min((-qb + r) / (2 * qa), 1.0)


@dataclass(frozen=True, eq=False)
class CeilingRaster:
    """Masking ceilings on a regular local grid (the search's and the profile's guide, not a
    proof): `values[r, c]` (m AMSL) above (x0 + c step, y0 + r step), the lowest over the
    radars, FREE where no radar reaches. Bilinear between nodes."""

    x0: float
    y0: float
    step: float
    """km."""
    values: np.ndarray

    def at(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, float).reshape(-1, 2)
        ny, nx = self.values.shape
        # Held at the edge nodes' values outside the raster (not the edge cells' planes
        # carried on: a ceiling extrapolated past the radars' reach means nothing).
        u = np.clip((xy[:, 0] - self.x0) / self.step, 0, nx - 1)
        v = np.clip((xy[:, 1] - self.y0) / self.step, 0, ny - 1)
        r, c, fu, fv = bilinear.cell(u, v, self.values.shape)
        corners = bilinear.corners(self.values, r, c)
        blend = bilinear.blend(corners, fu, fv)
        corners = np.stack(corners)
        # At a range's edge a blend with FREE would raise the ceiling hundreds of metres:
        # there the lowest corner within range stands (the safe side).
        reached = corners < FREE / 2
        edge = reached.any(axis=0) & ~reached.all(axis=0)
        return np.where(edge, np.where(reached, corners, np.inf).min(axis=0), blend)


#: The ceiling where no radar reaches (m AMSL): finite so that bilinear blends stay numbers.
FREE = 1e6
#: Bounds on a ceiling raster's work: samples along a ray, nodes along a side.
MAX_RAY_STEPS = 1000
MAX_NODES_SIDE = 2000


def ceiling_rays(surface, radar: LosRadar, k: float = DEFAULT_K, margin_m: float = 0.0,
                 step_km: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The masking ceiling along rays from the radar, by a sweep: on a ray the sight line to
    the point at distance D clears every sample before it iff its slope beats the running
    maximum G(D) of (h(s) - margin - z_A - 1000 s^2 / (2 k R_E)) / s over s < D, so
    M(D) = z_A + D G(D) + 1000 D^2 / (2 k R_E) (the bulge written out of the path profile).
    Sampled at `step_km` (the DEM's cell): the terrain between samples is missed, so this
    guides and `sight` proves. Returns (angles (a,), distances (d,), ceilings (a, d)); at the
    antenna and one step from it nothing lies between: -FREE, seen at any height (finite, so
    that bilinear blends stay numbers)."""
    # Beyond the DEM's farthest corner no ray meets terrain or a node: the range is cut there
    # (a hostile range of 1e7 km costs what the map does), and at most MAX_RAY_STEPS a ray.
    cx, cy = radar.center
    x0, y0, x1, y1 = surface.extent
    far = max(math.hypot(x - cx, y - cy) for x in (x0, x1) for y in (y0, y1))
    reach = min(radar.range_km, far)
    step = max(step_km or surface.cell_km, reach / MAX_RAY_STEPS)
    n_d = max(int(math.ceil(reach / step)), 2)
    n_a = max(int(math.ceil(2 * math.pi * reach / step)), 8)
    angles = np.linspace(0.0, 2 * math.pi, n_a, endpoint=False)
    dist = np.linspace(0.0, reach, n_d + 1)
    s = dist[1:]
    px = cx + np.cos(angles)[:, None] * s[None, :]
    py = cy + np.sin(angles)[:, None] * s[None, :]
    pts = np.stack([px.ravel(), py.ravel()], -1)
    if px.min() >= x0 and px.max() <= x1 and py.min() >= y0 and py.max() <= y1:
        h = surface.height(pts).reshape(n_a, n_d)
    else:
        h = np.full(len(pts), -1e9)  # off the DEM: no terrain in the way
        inside = surface.covers(pts)
        h[inside] = surface.height(pts[inside])
        h = h.reshape(n_a, n_d)
    curve = 1000.0 / (2.0 * k * EARTH_RADIUS_KM)  # m per km^2
    # In place, on the one (a, d) array: the slope to each sample, then its running maximum.
    h += (getattr(surface, "error_m", 0.0) - margin_m - radar.antenna_z) - curve * s * s
    h *= 1.0 / s
    np.maximum.accumulate(h, axis=1, out=h)
    out = np.empty((n_a, n_d + 1))
    out[:, :2] = -FREE
    out[:, 2:] = h[:, :-1] * s[1:] + (radar.antenna_z + curve * s[1:] * s[1:])  # s < D only
    return angles, dist, out


def ceiling_raster(surface, radars, k: float = DEFAULT_K, margin_m: float = 0.0,
                   step_km: float | None = None, extent=None) -> CeilingRaster:
    """The lowest masking ceiling over `radars` on a grid of `step_km` covering `extent`
    (x0, y0, x1, y1; default the surface's), from each radar's rays (`ceiling_rays`): for
    each node the lower of its two neighbouring rays, each linear in distance. Beyond a
    radar's range it does not count (FREE)."""
    x0, y0, x1, y1 = extent or surface.extent
    # At most MAX_NODES_SIDE nodes a side: a guide need not be finer on a large map.
    step = max(step_km or surface.cell_km, max(x1 - x0, y1 - y0) / MAX_NODES_SIDE)
    xs = np.arange(x0, x1 + step, step)
    ys = np.arange(y0, y1 + step, step)
    out = np.full((len(ys), len(xs)), FREE)
    for radar in radars:
        angles, dist, m = ceiling_rays(surface, radar, k, margin_m, step)
        cx, cy = radar.center
        r = radar.range_km
        c0, c1 = np.searchsorted(xs, [cx - r, cx + r])  # only the nodes the range reaches
        r0, r1 = np.searchsorted(ys, [cy - r, cy + r])
        if c0 >= c1 or r0 >= r1:
            continue
        dx = np.broadcast_to((xs[c0:c1] - cx)[None, :], (r1 - r0, c1 - c0))
        dy = np.broadcast_to((ys[r0:r1] - cy)[:, None], dx.shape)
        d = np.hypot(dx, dy)
        near = d <= min(r, dist[-1])  # the rays end at the DEM's farthest corner
        a = np.arctan2(dy[near], dx[near]) * (len(angles) / (2 * math.pi))
        a0 = np.floor(a).astype(np.int64) % len(angles)
        a1 = (a0 + 1) % len(angles)
        u = d[near] * ((len(dist) - 1) / dist[-1])
        j = np.minimum(u.astype(np.int64), len(dist) - 2)
        f = u - j
        flat, w = m.ravel(), m.shape[1]
        along = lambda ray: (1 - f) * flat.take(ray * w + j) + f * flat.take(ray * w + j + 1)
        block = out[r0:r1, c0:c1]
        block[near] = np.minimum(block[near], np.minimum(along(a0), along(a1)))
    return CeilingRaster(float(xs[0]), float(ys[0]), step, out)


def radars_of(scenario, terrain) -> tuple[LosRadar, ...]:
    """The scenario's line-of-sight radars, each antenna at its terrain plus antenna_agl."""
    out = []
    for t in scenario.threats:
        if t.line_of_sight:
            z_a = float(terrain.height(np.array([t.center], float))[0]) + t.antenna_agl
            out.append(LosRadar(t.name, (float(t.center[0]), float(t.center[1])), z_a, t.radius))
    return tuple(out)
