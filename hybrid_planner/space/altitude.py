"""What a 3-D track's altitudes are judged by (SPEC §6): the band over the terrain, the climb
and descent limits, S and T at their heights, 3-D lengths; and the 3-D terms of J.

Heights above the terrain are exact for every point of every segment (terrain.Terrain.band).
Beside them, each segment records what QGroundControl's own check would see: the terrain
sampled every 30 m under the straight leg, which can miss a ridge between samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..earth.frame import Origin, to_geodetic
from ..earth.terrain import end_heights, terrain_of
from ..earth.terrain.los import DEFAULT_K, radars_of, sight
from . import kernel
from .kernel import CLAMP_FRACTION, SAMPLE_FRACTIONS
from .nodes import heights, lengths_3d

#: QGroundControl samples the terrain under a leg this often (m) in its collision check.
QGC_SPACING_M = 30.0
#: S and T must sit this close (m) to their stated heights: a mission file rounds altitudes
#: (the band and climb checks keep the audit's own tolerance).
END_HEIGHT_TOLERANCE_M = 0.1


@dataclass(frozen=True)
class SegmentAltitude:
    segment: int
    lowest_agl: float
    """m above the terrain, exact over the whole segment."""
    lowest_at_km: float
    """Horizontal distance from the segment's start of the lowest point."""
    highest_agl: float
    highest_at_km: float
    climb_deg: float
    """Flight-path angle: positive climbing, negative descending."""
    qgc_lowest_agl: float
    """The lowest height above the terrain QGroundControl's 30 m sampling sees."""
    descent_deg: float | None = None
    """A terrain-following leg (`following`): its steepest descent (positive), beside its
    steepest climb in `climb_deg`; None for a straight leg, whose one angle is `climb_deg`."""
    length_km: float | None = None
    """A terrain-following leg's 3-D length (over the terrain's rises and falls)."""

    @property
    def following(self) -> bool:
        return self.descent_deg is not None


def start_agl_at(scenario, node: np.ndarray) -> float:
    """The height above the terrain of a 3-D node (x, y km; z m), kept inside the band: the
    start_agl of a flight that goes on from there (a re-plan, a whole flight exported)."""
    alt = scenario.altitude
    node = np.asarray(node, float)
    agl = float(node[2] - terrain_of(scenario).height(node[None, :2])[0])
    return min(max(agl, alt.min_agl), alt.max_agl)


def following_leg(terrain, i: int, p: np.ndarray, q: np.ndarray) -> SegmentAltitude:
    """A leg flown at a height above the terrain interpolated between its ends' (what an
    autopilot holds in MAVLink's terrain frame): its band is its ends' heights, exactly; its
    flight-path angle is the terrain's slope under it plus the height's own change, exact on
    each piece of the DEM's surface (the slope is linear there, so its extremes are at the
    pieces' ends); its length the integral of sqrt(1 + slope^2), in closed form per piece."""
    lh_m = float(math.hypot(*(q[:2] - p[:2]))) * 1000.0
    hp_, hq = (float(h) for h in terrain.height(np.array([p[:2], q[:2]])))
    a0, a1 = float(p[2]) - hp_, float(q[2]) - hq
    if lh_m == 0.0:
        dz = float(q[2] - p[2])
        climb = 90.0 if dz > 0 else (-90.0 if dz < 0 else 0.0)
        return SegmentAltitude(i, min(a0, a1), 0.0, max(a0, a1), 0.0, climb, min(a0, a1),
                               descent_deg=max(-climb, 0.0), length_km=abs(dz) / 1000.0)
    t, h3 = terrain.pieces(p, q)
    a, b, c = h3[:, 0], h3[:, 1], h3[:, 2]
    lin, quad = -3 * a + 4 * b - c, 2 * a - 4 * b + 2 * c
    span = np.diff(t) * lh_m  # metres of each piece
    ok = span > 0
    u0 = np.where(ok, lin / np.where(ok, span, 1.0), 0.0) + (a1 - a0) / lh_m
    u1 = np.where(ok, (lin + 2 * quad) / np.where(ok, span, 1.0), 0.0) + (a1 - a0) / lh_m
    steepest_up = float(max(u0.max(), u1.max()))
    steepest_down = float(min(u0.min(), u1.min()))

    def primitive(u):
        return (u * np.sqrt(1 + u * u) + np.arcsinh(u)) / 2

    du = u1 - u0
    flat = np.abs(du) < 1e-12
    pieces_m = np.where(flat, span * np.sqrt(1 + u0 * u0),
                        span * (primitive(u1) - primitive(u0)) / np.where(flat, 1.0, du))
    lo_at, hi_at = (0.0, lh_m) if a0 <= a1 else (lh_m, 0.0)
    return SegmentAltitude(i, min(a0, a1), lo_at / 1000.0, max(a0, a1), hi_at / 1000.0,
                           math.degrees(math.atan(steepest_up)), min(a0, a1),
                           descent_deg=math.degrees(math.atan(-steepest_down)),
                           length_km=float(pieces_m.sum()) / 1000.0)


def segment_altitudes(terrain, nodes: np.ndarray, following=None) -> list[SegmentAltitude]:
    nodes = np.asarray(nodes, float)
    out = []
    for i, (p, q) in enumerate(zip(nodes[:-1], nodes[1:]), start=1):
        if following is not None and following[i - 1]:
            out.append(following_leg(terrain, i, p, q))
            continue
        band = terrain.band(p, q)
        lh = float(math.hypot(*(q[:2] - p[:2])))
        samples = max(int(math.ceil(lh * 1000.0 / QGC_SPACING_M)), 1)
        t = np.linspace(0.0, 1.0, samples + 1)
        qgc = float((p[2] + t * (q[2] - p[2]) - terrain.height(p[:2] + t[:, None] * (q[:2] - p[:2]))).min())
        climb = math.degrees(math.atan2(q[2] - p[2], lh * 1000.0))
        out.append(SegmentAltitude(i, band.lowest, band.lowest_at * lh, band.highest,
                                   band.highest_at * lh, climb, qgc))
    return out


def los_checks(scenario, terrain, nodes: np.ndarray, add, tolerance: float,
               following=None) -> None:
    """Line-of-sight radars (SPEC §8): per segment and radar the seen length (m, proven: an
    upper bound), the worst point and how it was proven; then the track's total against
    [constraints] max_seen_km. A terrain-frame leg (`following`) is judged as flown: at its
    height above the terrain, not along the straight line between its ends."""
    radars = scenario.sight_radars
    if not radars:
        return

    c = scenario.constraints
    k = scenario.terrain.refraction_k or DEFAULT_K
    limit_m = c.max_seen_km * 1000.0
    total = 0.0
    for t, radar in zip(radars, radars_of(scenario, terrain)):
        for i, (p, q) in enumerate(zip(nodes[:-1], nodes[1:]), start=1):
            along = bool(following is not None and following[i - 1])
            s = sight(terrain, radar, p, q, k, c.los_margin_m, following=along)
            total += s.seen_km
            worst = "" if not math.isfinite(s.worst_margin_m) else \
                f"; worst margin {s.worst_margin_m:.1f} m at {s.worst_at:.3f} of it"
            how = " (terrain frame)" if along else ""
            add("line_of_sight", f"segment {i}{how} / {t.name} (seen m{worst}; {s.proven})",
                s.seen_km * 1000.0, limit_m, limit_m - s.seen_km * 1000.0, tolerance * 1000.0)
    add("line_of_sight", "track / all line-of-sight radars (seen km)", total, c.max_seen_km,
        c.max_seen_km - total, tolerance)


def los_exposure(scenario, terrain, nodes: np.ndarray) -> float:
    """A line-of-sight radar's part of J (SPEC §8): its threat index f_j integrated over the
    parts of each segment it sees, as §1 integrates a disc's over the chord inside it:
    (1/3) seen_ij [f_j(x_i(0.2)) + f_j(x_i(0.5)) + f_j(x_i(0.8))], seen_ij the proven seen
    length (km, an upper bound) and f_j = K_j / max(d, 1e-3 R_j)^4 within R_j of the centre
    (horizontal distance d), 0 beyond. 0 for a hidden track."""
    radars = scenario.sight_radars
    if not radars:
        return 0.0

    nodes = np.asarray(nodes, float)
    k = scenario.terrain.refraction_k or DEFAULT_K
    total = 0.0
    for t, radar in zip(radars, radars_of(scenario, terrain)):
        c = np.asarray(t.center, float)
        for p, q in zip(nodes[:-1], nodes[1:]):
            seen = sight(terrain, radar, p, q, k, scenario.constraints.los_margin_m).seen_km
            if seen <= 0:
                continue
            # The cost model's own quadrature (cost.CostModel._segment_threat).
            x = p[:2] + SAMPLE_FRACTIONS[:, None] * (q[:2] - p[:2])
            d = np.hypot(*(x - c).T)
            f = np.where(d <= t.radius,
                         t.strength / np.maximum(d, CLAMP_FRACTION * t.radius) ** 4, 0.0)
            total += seen * float(f.sum()) / len(SAMPLE_FRACTIONS)
    return total


def _rate_checks(vehicle, rows, add, tolerance: float) -> None:
    """[vehicle] max_climb_rate_ms / max_descent_rate_ms: each segment's steepest climb and
    descent as vertical speeds at the cruise speed (speed x sin of the flight-path angle)."""
    speed = vehicle.cruise_speed
    tol = speed * tolerance if speed else 0.0  # d(rate) / d(angle) <= speed
    for name, limit in (("max_climb_rate", vehicle.max_climb_rate_ms),
                        ("max_descent_rate", vehicle.max_descent_rate_ms)):
        if limit is None or not speed:
            continue
        for r in rows:
            up = r.climb_deg if r.following else max(r.climb_deg, 0.0)
            down = r.descent_deg if r.following else max(-r.climb_deg, 0.0)
            angle = up if name == "max_climb_rate" else down
            rate = speed * math.sin(math.radians(angle))
            how = " (terrain frame)" if r.following else ""
            add(name, f"segment {r.segment}{how} (m/s)", rate, limit, limit - rate, tol)


def altitude_checks(scenario, nodes: np.ndarray, flat_lengths: np.ndarray, add, tolerance: float,
                    following=None) -> tuple[np.ndarray, tuple[SegmentAltitude, ...]]:
    """Adds the altitude checks of a 3-D track through `add`; returns its 3-D segment lengths
    and the per-segment altitudes. Heights are judged within tolerance km as metres;
    `following` marks the segments flown above the terrain (terrain frame)."""
    terrain = terrain_of(scenario)
    alt = scenario.altitude
    tol_m = tolerance * 1000.0
    zs, zt = end_heights(scenario, terrain)
    for item, z, want in (("start", nodes[0, 2], zs), ("goal", nodes[-1, 2], zt)):
        off = abs(float(z) - want)
        add(item, f"node {0 if item == 'start' else len(nodes) - 1} altitude (m)", off, 0.0,
            -off, max(tol_m, END_HEIGHT_TOLERANCE_M))
    rows = segment_altitudes(terrain, nodes, following)
    tol_deg = math.degrees(tolerance)
    for r in rows:
        how = " (terrain frame)" if r.following else ""
        add("min_agl", f"segment {r.segment}{how} at {r.lowest_at_km:.3f} km (m)", r.lowest_agl,
            alt.min_agl, r.lowest_agl - alt.min_agl, tol_m)
        add("max_agl", f"segment {r.segment}{how} at {r.highest_at_km:.3f} km (m)", r.highest_agl,
            alt.max_agl, alt.max_agl - r.highest_agl, tol_m)
        if r.following:  # over the terrain it climbs and descends: both limits, steepest point
            add("max_climb_angle", f"segment {r.segment}{how}", r.climb_deg, alt.climb_limit_deg,
                alt.climb_limit_deg - r.climb_deg, tol_deg)
            add("max_descent_angle", f"segment {r.segment}{how}", r.descent_deg,
                alt.descent_limit_deg, alt.descent_limit_deg - r.descent_deg, tol_deg)
        elif r.climb_deg >= 0:
            add("max_climb_angle", f"segment {r.segment}", r.climb_deg, alt.climb_limit_deg,
                alt.climb_limit_deg - r.climb_deg, tol_deg)
        else:
            add("max_descent_angle", f"segment {r.segment}", -r.climb_deg, alt.descent_limit_deg,
                alt.descent_limit_deg + r.climb_deg, tol_deg)
    _rate_checks(scenario.vehicle, rows, add, tolerance)
    los_checks(scenario, terrain, nodes, add, tolerance, following)
    lengths = lengths_3d(nodes)
    for r in rows:
        if r.length_km is not None:
            lengths[r.segment - 1] = r.length_km
    return lengths, tuple(rows)


def cost_terms(scenario, nodes: np.ndarray) -> tuple[float, float]:
    """The 3-D additions to J: w1 sum dz_i^2 (km^2, beside the horizontal w1 sum lh_i^2) and
    w_agl sum_i l_i mean AGL_i / 1000, the mean exact (Simpson is exact on each quadratic
    piece of the terrain under the segment)."""
    nodes = np.asarray(nodes, float)
    dz = np.diff(heights(nodes)) / 1000.0
    climb = scenario.cost.w_length * float(np.sum(dz * dz))
    if not scenario.cost.w_agl:
        return climb, 0.0
    terrain = terrain_of(scenario)
    lengths = lengths_3d(nodes)
    low = 0.0
    for length, p, q in zip(lengths, nodes[:-1], nodes[1:]):
        t, h3 = terrain.pieces(p, q)
        mean_h = float(np.sum(np.diff(t) * (h3[:, 0] + 4 * h3[:, 1] + h3[:, 2]) / 6))
        low += length * ((p[2] + q[2]) / 2 - mean_h) / 1000.0
    return climb, scenario.cost.w_agl * low


#: The searches sample each segment's band at this many points (the refinement and the audit
#: judge every point; the search only has to find the right valleys).
SEARCH_SAMPLES = 8


def search_terms(scenario, terrain, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For tracks (pop, n+1, 3): the 3-D additions to J and the altitude violation for the
    searches' V: band excess at SEARCH_SAMPLES points a segment and climb/descent excess, in
    band widths. In C where the kernel is compiled (equal to rounding: kernel.py)."""
    nodes = np.asarray(nodes, float)
    if kernel.compiled is not None and nodes.ndim == 3:
        return kernel.altitude_terms(scenario, terrain, nodes, SEARCH_SAMPLES)
    return search_terms_numpy(scenario, terrain, nodes)


def search_terms_numpy(scenario, terrain, nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`search_terms` in numpy: the reference the C kernel is tested against."""
    nodes = np.asarray(nodes, float)
    alt = scenario.altitude
    band = alt.max_agl - alt.min_agl
    d = np.diff(nodes, axis=-2)
    dz_m = d[..., 2]
    lh_m = np.hypot(d[..., 0], d[..., 1]) * 1000.0
    cost = scenario.cost.w_length * np.sum((dz_m / 1000.0) ** 2, axis=-1)
    t = (np.arange(SEARCH_SAMPLES) + 0.5) / SEARCH_SAMPLES
    pts = nodes[..., :-1, None, :] + t[:, None] * d[..., None, :]  # (pop, n, m, 3)
    agl = pts[..., 2] - terrain.height(pts[..., :2])
    v = (np.maximum(alt.min_agl - agl, 0.0).sum(axis=(-1, -2))
         + np.maximum(agl - alt.max_agl, 0.0).sum(axis=(-1, -2))) / (band * SEARCH_SAMPLES)
    rise = np.tan(np.radians(min(alt.climb_limit_deg, 89.999))) * lh_m
    fall = np.tan(np.radians(min(alt.descent_limit_deg, 89.999))) * lh_m
    v = v + (np.maximum(dz_m - rise, 0.0) + np.maximum(-dz_m - fall, 0.0)).sum(axis=-1) / band
    if scenario.cost.w_agl:
        lengths = np.sqrt(lh_m ** 2 + dz_m ** 2) / 1000.0
        cost = cost + scenario.cost.w_agl * np.sum(lengths * agl.mean(axis=-1), axis=-1) / 1000.0
    return cost, v


def where_the_band_fails(scenario, terrain, nodes: np.ndarray) -> str:
    """Where a 3-D track leaves the band worst (the segment, local km and lat/lon) and what
    would let it fly there: for a failure message a mission planner can act on."""
    nodes = np.asarray(nodes, float)
    alt = scenario.altitude
    worst, at = 0.0, None
    for i, b in enumerate(terrain.bands(nodes)):
        for excess, t in ((alt.min_agl - b.lowest, b.lowest_at), (b.highest - alt.max_agl, b.highest_at)):
            if excess > worst:
                worst, at = excess, (i, t, excess == alt.min_agl - b.lowest)
    if at is None:
        return ""
    i, t, low = at
    xy = nodes[i, :2] + t * (nodes[i + 1, :2] - nodes[i, :2])
    place = f"segment {i + 1} at ({xy[0]:.3f}, {xy[1]:.3f}) km"
    if scenario.geo is not None:
        lat, lon = to_geodetic(xy[None], Origin(*scenario.geo.origin))
        place += f" ({lat[0]:.5f}, {lon[0]:.5f})"
    side = "below min_agl" if low else "above max_agl"
    return (f"; worst {worst:.1f} m {side} on {place}: a wider band, a steeper climb limit "
            "or more segments (planner.segments) would let it fly there")
