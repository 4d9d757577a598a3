"""The altitude profile of a horizontal track over terrain: an exact convex problem (SPEC §6).

With the horizontal track fixed, every 3-D constraint is convex in the node altitudes z:
- the band, for every point of segment i: z_i + t (z_{i+1} - z_i) - H_i(t) in [min, max]. H_i
  is piecewise quadratic (one piece per DEM cell crossed); a line lies above H_i + min iff it
  lies above the upper hull of H_i's points, so the constraint is kept at the hull points of
  H_i's breakpoints and piece midpoints, and where the exact band check still finds a dip
  inside a piece that point is added and the problem solved again (a cutting plane);
- climb and descent: |z_{i+1} - z_i| <= tan(angle) * horizontal length, linear;
- the 3-D length budget: sum_i sqrt(lh_i^2 + dz_i^2) <= L_max, a second-order cone.
J's length term sum_i w1 (lh_i^2 + dz_i^2) (km) is a convex quadratic in z, so the profile is
the optimum for its horizontal track, solved by Clarabel through cvxpy. The horizontal stages
stay the 2-D ones; this lifts each of their tracks.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ..earth.terrain import end_heights
from ..earth.terrain.los import DEFAULT_K, FREE, ceiling, radars_of, sight
from ..earth.terrain.raster_cache import ceilings_of
from ..space import nodes as layout
from ..status import Status
from .cvxpy_import import load_cvxpy

#: The band is tightened by this (m) so that the solver's tolerance stays inside the audit's.
INFLATE_M = 1e-3
#: Cutting-plane rounds before giving up on a dip the hull points miss.
ROUNDS = 6


@dataclass(frozen=True)
class Profile:
    nodes: np.ndarray
    """(n+1, 3): x, y km; z m AMSL."""
    status: Status
    message: str
    seconds: float
    rounds: int


@dataclass(frozen=True, eq=False)
class _Limits:
    """What both statements of the profile problem share (altitudes in m, lengths in km)."""

    lh: np.ndarray
    """(n,) horizontal segment lengths."""
    zs: float
    zt: float
    rise: np.ndarray
    """(n,) largest climb of each segment (m), tightened by INFLATE_M."""
    fall: np.ndarray
    max_length: float
    w_len: float
    w_agl: float
    means: np.ndarray
    """(n,) mean terrain height under each segment (for w_agl)."""


@dataclass(frozen=True, eq=False)
class LegsAndTarget:
    """An objective for `lift` in place of J's altitude terms, stated to Clarabel directly:
    w_legs sum_i |(flat_i, e_{i+1} - e_i)| + w_target sum_{inner j} |z_j - target_j|, with e the
    altitudes but its first and last entries replaced by `ends` (SPSO's MyCost counts its legs
    in pixels beside metres, and its own ends). `cvxpy(cp, z)` states the same expression for
    cvxpy (tests hold the two statements to each other)."""

    flat: np.ndarray
    """(n,) each leg's horizontal part, in the objective's own unit."""
    ends: tuple[float, float]
    target: np.ndarray
    """(n - 1,) the inner nodes' target altitudes (m)."""
    w_legs: float
    w_target: float

    def cvxpy(self, cp, z):
        e = cp.hstack([self.ends[0], z[1:-1], self.ends[1]])
        legs = cp.norm(cp.vstack([self.flat, e[1:] - e[:-1]]), 2, axis=0)
        return (self.w_legs * cp.sum(legs)
                + self.w_target * cp.sum(cp.abs(z[1:-1] - self.target)))


def _hull(t: np.ndarray, h: np.ndarray, upper: bool) -> np.ndarray:
    """Indices of the upper (or lower) convex hull of points sorted by t (monotone chain)."""
    sign = 1.0 if upper else -1.0
    # A point on or under the chord of its two neighbours is no vertex of the hull: a few
    # vectorised passes drop most of a segment's hundreds of points before the chain.
    idx = np.arange(len(t))
    for _ in range(4):
        if len(idx) < 3:
            break
        a, b, c = idx[:-2], idx[1:-1], idx[2:]
        cross = (t[b] - t[a]) * (h[c] - h[a]) - (h[b] - h[a]) * (t[c] - t[a])
        vertex = sign * cross < 0
        if vertex.all():
            break
        idx = np.concatenate([idx[:1], b[vertex], idx[-1:]])
    # Python floats: indexing numpy arrays element by element costs ten times as much.
    ts, hs = t[idx].tolist(), h[idx].tolist()
    keep: list[int] = []
    for k, (tk, hk) in enumerate(zip(ts, hs)):
        while len(keep) >= 2:
            a, b = keep[-2], keep[-1]
            cross = (ts[b] - ts[a]) * (hk - hs[a]) - (hs[b] - hs[a]) * (tk - ts[a])
            if sign * cross >= 0:  # b lies on or under the chord a-k: not on the hull
                keep.pop()
            else:
                break
        keep.append(k)
    return idx[keep]


def _segment_points(terrain, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t, h3 = terrain.pieces(p, q)
    ts = np.concatenate([t, (t[:-1] + t[1:]) / 2])
    hs = np.concatenate([h3[:, 0], h3[-1:, 2], h3[:, 1]])
    order = np.argsort(ts, kind="stable")
    return ts[order], hs[order]


def with_heights(scenario, terrain, nodes) -> np.ndarray:
    """A copy of the track with its heights: a horizontal one gets its exact profile (the 3-D
    stages start from either)."""
    if np.asarray(nodes).shape[1] == 2:
        nodes = lift(scenario, terrain, nodes).nodes
    return np.asarray(nodes, float).copy()


def lift(scenario, terrain, nodes: np.ndarray, w_agl: float | None = None,
         objective=None) -> Profile:
    """The best altitudes for the horizontal track `nodes` (n+1, 2 or 3) over `terrain`.

    `objective`, when given, is minimised instead of J's altitude terms under the same exact
    band and limits: a `LegsAndTarget` (stated to Clarabel directly), or any `objective(cp, z)`
    returning a convex cvxpy expression of the n+1 altitudes z (m AMSL)."""
    t0 = time.perf_counter()
    xy = layout.ground(nodes)
    n = len(xy) - 1
    alt = scenario.altitude
    c = scenario.constraints
    w_agl = scenario.cost.w_agl if w_agl is None else w_agl
    lh = np.hypot(*np.diff(xy, axis=0).T)  # km
    zs, zt = end_heights(scenario, terrain)
    lo_band, hi_band = alt.min_agl + INFLATE_M, alt.max_agl - INFLATE_M
    rise = np.tan(np.radians(min(alt.climb_limit_deg, 89.999))) * lh * 1000 - INFLATE_M
    fall = np.tan(np.radians(min(alt.descent_limit_deg, 89.999))) * lh * 1000 - INFLATE_M
    below, above, means = _hull_points(terrain, xy)
    los = _Ceilings.of(scenario, terrain)
    if los is not None:
        for i in range(n):  # z <= the raster's ceiling at samples; the exact cut follows
            above[i] += los.rows(xy[i], xy[i + 1], hi_band, first=i == 0, last=i == n - 1)
    limits = _Limits(lh, zs, zt, rise, fall, c.max_track_length, scenario.cost.w_length, w_agl,
                     means)
    err = getattr(terrain, "error_m", 0.0)
    status, message, z_val, rounds = Status.FAILED, "", None, 0
    for rounds in range(1, ROUNDS + 1):
        A, b, kinds = _band_rows(below, above, n, lo_band, hi_band)
        z_val, failed, why = _solved(limits, A, b, kinds, alt, objective)
        if failed is not None:
            if z_val is None:
                z_val = _fallback(xy, terrain, zs, zt, alt)
            z_val[0], z_val[-1] = zs, zt
            return Profile(_with_z(xy, z_val), failed, why, time.perf_counter() - t0, rounds)
        z_val[0], z_val[-1] = zs, zt
        # The exact check: where a segment still dips out of the band inside a piece, add
        # that point and solve again.
        track = _with_z(xy, z_val)
        added = False
        for i, band in enumerate(terrain.bands(track)):
            if band.lowest < alt.min_agl and not _fixed_end(band.lowest_at, i, n, alt.min_agl
                                                             - band.lowest):
                h = float(terrain.height(xy[i] + band.lowest_at * (xy[i + 1] - xy[i])))
                below[i].append((band.lowest_at, h + err))
                added = True
            if band.highest > alt.max_agl and not _fixed_end(band.highest_at, i, n,
                                                              band.highest - alt.max_agl):
                h = float(terrain.height(xy[i] + band.highest_at * (xy[i + 1] - xy[i])))
                above[i].append((band.highest_at, h - err))
                added = True
        if los is not None and not added:  # the band holds: now what the radars see
            cuts = los.cuts(track, hi_band)
            for i, row in cuts:
                above[i].append(row)
            added = bool(cuts)
        status = Status.OPTIMAL
        message = f"profile: {rounds} round{'s' if rounds > 1 else ''}"
        if not added:
            break
    else:
        status, message = Status.FAILED, f"profile: the band still fails after {ROUNDS} rounds"
    return Profile(_with_z(xy, z_val), status, message, time.perf_counter() - t0, rounds)


def _fixed_end(t: float, i: int, n: int, excess_m: float) -> bool:
    """Whether a segment's worst point out of the band is S or T itself, at most INFLATE_M
    out: its given height on the band's very edge (the default is min_agl), which no row can
    move and the audit judges within its tolerance. Every other point of the segment is
    then at most as far out."""
    return excess_m <= INFLATE_M and ((i == 0 and t == 0.0) or (i == n - 1 and t == 1.0))


def _hull_points(terrain, xy: np.ndarray):
    """Per segment the (t, H) points its line must stay above (the upper hull of the terrain
    under it, + error_m) and below (the lower hull, - error_m), and its mean terrain."""
    n = len(xy) - 1
    below: list[list[tuple[float, float]]] = []  # per segment: (t, H) the line stays above
    above: list[list[tuple[float, float]]] = []  # ... and below (+ the band)
    means = np.zeros(n)
    err = getattr(terrain, "error_m", 0.0)
    for i in range(n):
        up, dn, means[i] = _segment_hulls(terrain, xy[i], xy[i + 1], i == 0, i == n - 1, err)
        below.append(list(up))
        above.append(list(dn))
    return below, above, means


#: Segments whose hull points are kept (least recently asked dropped): the MyCost NLP's
#: structural moves and hops change a few of a track's segments and ask the rest again.
HULLS_KEPT = 4096
_HULLS: OrderedDict = OrderedDict()


def _segment_hulls(terrain, p: np.ndarray, q: np.ndarray, first: bool, last: bool,
                   err: float) -> tuple[tuple, tuple, float]:
    """One segment's upper-hull points (+ err), lower-hull points (- err) and mean terrain,
    kept for the last HULLS_KEPT segments asked of this terrain."""
    key = (id(terrain), np.asarray(p, float)[:2].tobytes(), np.asarray(q, float)[:2].tobytes(),
           first, last, err)
    hit = _HULLS.get(key)
    if hit is not None and hit[0] is terrain:
        _HULLS.move_to_end(key)
        return hit[1]
    t, h = _segment_points(terrain, np.r_[p[:2], 0.0], np.r_[q[:2], 0.0])
    up, dn = _hull(t, h, True), _hull(t, h, False)
    # S and T sit at their given heights, which may be the band's very edge: the tightened
    # band does not apply at them (the audit judges them within its tolerance).
    keep = lambda idx, e: tuple((t[j], h[j] + e) for j in idx
                                if not ((first and t[j] == 0.0) or (last and t[j] == 1.0)))
    # The surface asked is within error_m of the DEM's: the band is held that much inside.
    value = (keep(up, err), keep(dn, -err),
             float(np.trapezoid(h, t)) if len(t) > 1 else float(h[0]))
    _HULLS[key] = (terrain, value)
    if len(_HULLS) > HULLS_KEPT:
        _HULLS.popitem(last=False)
    return value


def _band_rows(below, above, n: int, lo_band: float, hi_band: float):
    """The band as rows A z >= b over the n+1 altitudes (one per hull point, from the two
    nodes of its segment), and each row's segment."""
    import scipy.sparse as sp

    rows, cols, vals, lo_rhs, kinds = [], [], [], [], []

    def point_rows(table, sign):
        for i, pts in enumerate(table):
            for t, h in pts:
                r = len(lo_rhs)
                rows.extend([r, r])
                cols.extend([i, i + 1])
                vals.extend([sign * (1 - t), sign * t])
                lo_rhs.append(sign * (h + (lo_band if sign > 0 else hi_band)))
                kinds.append(i)

    point_rows(below, 1.0)    # z(t) - H >= min
    point_rows(above, -1.0)   # -(z(t) - H) >= -max
    A = sp.csr_matrix((vals, (rows, cols)), shape=(len(lo_rhs), n + 1))
    return A, np.array(lo_rhs), kinds


def _solved(limits: _Limits, A, b, kinds, alt, objective):
    """(altitudes, failed status or None, why): Clarabel directly where it can state the
    objective, else (or when it reports neither) cvxpy."""
    direct = objective is None or isinstance(objective, LegsAndTarget)
    solved = _direct(limits, A, b, kinds, alt, objective) if direct else None
    if solved is None:
        stated = objective.cvxpy if isinstance(objective, LegsAndTarget) else objective
        solved = _with_cvxpy(load_cvxpy(), limits, A, b, stated, kinds, alt)
    return solved


#: The profile keeps this far (m) under a line-of-sight radar's masking ceiling, so that its
#: solver's tolerance leaves the audit's proof a margin to settle quickly.
CEILING_SAFETY_M = 1.0


@dataclass(frozen=True, eq=False)
class _Ceilings:
    """Masking ceilings for the profile: rows z(t) <= ceiling - CEILING_SAFETY_M at the
    raster's samples, and cuts at the worst point the exact proof finds seen."""

    scenario: object
    terrain: object
    raster: object
    radars: tuple

    @classmethod
    def of(cls, scenario, terrain):
        if not scenario.sight_radars:
            return None

        return cls(scenario, terrain, ceilings_of(scenario, terrain), radars_of(scenario, terrain))

    def rows(self, p, q, hi_band: float, first: bool, last: bool) -> list[tuple[float, float]]:
        lh = float(np.hypot(*(q - p)))
        count = max(int(math.ceil(2 * lh / self.raster.step)), 1)
        t = np.linspace(0.0, 1.0, count + 1)
        keep = (t > 0 if first else t >= 0) & (t < 1 if last else t <= 1)
        t = t[keep]
        at = p + t[:, None] * (q - p)
        ceiling = self.raster.at(at)
        near = ceiling < FREE / 2
        if self.scenario.constraints.max_seen_km > 0:  # seen at any height of the band there:
            floor = self.terrain.height(at) + self.scenario.altitude.min_agl  # not held, but
            near &= ceiling >= floor  # counted against max_seen_km by the audit
        return [(float(tk), float(ck) - CEILING_SAFETY_M - hi_band)
                for tk, ck in zip(t[near], ceiling[near])]

    def cuts(self, track: np.ndarray, hi_band: float) -> list[tuple[int, tuple[float, float]]]:
        """(segment, row) where some radar sees the segment, at its worst point (the exact
        ceiling there), by the proof the audit runs."""
        s, c = self.scenario, self.scenario.constraints
        k = s.terrain.refraction_k or DEFAULT_K
        out = []
        for i, (p, q) in enumerate(zip(track[:-1], track[1:])):
            for radar in self.radars:
                seen = sight(self.terrain, radar, p, q, k, c.los_margin_m)
                if seen.seen_km > 0 or seen.worst_margin_m < 0:
                    at = p[:2] + seen.worst_at * (q[:2] - p[:2])
                    m = float(ceiling(self.terrain, radar, at[None], k, c.los_margin_m)[0])
                    if c.max_seen_km > 0 and \
                            m < float(self.terrain.height(at[None])[0]) + s.altitude.min_agl:
                        continue  # seen at any height of the band: the allowance's to pay
                    out.append((i, (float(seen.worst_at), m - CEILING_SAFETY_M - hi_band)))
        return out


def _unflyable(alt, segment: int) -> str:
    return (f"profile: the band [{alt.min_agl:g}, {alt.max_agl:g}] m cannot be held over "
            f"segment {segment} within the climb limits (least excess kept)")


def _direct(d: _Limits, A, b, kinds, alt, objective=None):
    """The profile problem (J's altitude terms, or a LegsAndTarget) straight to Clarabel: the
    problem `_with_cvxpy` states, without cvxpy's compile, which a 3-D plan pays some forty
    times; when Clarabel finds it infeasible, the least total band excess under the same hard
    climbs and length budget. `_with_cvxpy`'s (altitudes, failed, why), or None when Clarabel
    reports neither (cvxpy then states it again and says why)."""
    import clarabel

    z = _clarabel(d, A, b, least=False, objective=objective)
    if isinstance(z, np.ndarray):
        return z, None, ""
    if z != clarabel.SolverStatus.PrimalInfeasible:
        return None
    # No profile holds the band over this track: the least total excess instead, so that the
    # audit says where and by how much.
    least = _clarabel(d, A, b, least=True)
    if not isinstance(least, tuple):
        return None
    z, slack = least
    return z, Status.INFEASIBLE, _unflyable(alt, int(kinds[int(np.argmax(slack))]) + 1)


def _clarabel(d: _Limits, A, b, least: bool, objective: LegsAndTarget | None = None):
    """One Clarabel solve of the profile problem: J's altitude terms (or `objective`) under
    the band rows A z >= b (least=False: the altitudes, or Clarabel's status when not
    solved), or the least sum of band slacks A z + s >= b (least=True: (altitudes, slacks), or
    the status). Matrices are laid out as triplets: scipy's block stacking of small pieces
    costs more than the solve."""
    import clarabel
    import scipy.sparse as sp

    n = len(d.lh)
    m = n + 1
    nb = A.shape[0]
    soc = d.max_length < math.inf
    legs = objective if not least else None
    # Columns: z (m AMSL); t_i >= |(lh_i, dz_i)| (km) per segment for the length budget; then
    # the band slacks (least), or the objective's leg epigraphs (n) and |z_j - target_j| (n - 1).
    k0 = m + (n if soc else 0)
    k = k0 + (nb if least else 0) + (2 * n - 1 if legs is not None else 0)
    P, q = _objective(d, k, k0, least, legs)
    rows, cols, vals, rhs, r = _linear_rows(d, A, b, k0, least, legs)
    nonneg = r - 2
    cones = [clarabel.ZeroConeT(2)]
    seg = np.arange(n)
    if soc:
        rows += [r] * n
        cols += list(m + seg)
        vals += [1.0] * n
        rhs.append(d.max_length - 2e-6)
        r += 1
        nonneg += 1
    cones.append(clarabel.NonnegativeConeT(nonneg))
    if soc:
        for i in range(n):  # s = (t_i, lh_i, (z_{i+1} - z_i) / 1000)
            rows += [r, r + 2, r + 2]
            cols += [m + i, i, i + 1]
            vals += [-1.0, 1e-3, -1e-3]
            rhs += [0.0, d.lh[i], 0.0]
            r += 3
            cones.append(clarabel.SecondOrderConeT(3))
    if legs is not None:
        r = _leg_cones(legs, n, k0, r, rows, cols, vals, rhs, cones, clarabel.SecondOrderConeT)
    M = sp.csc_matrix((vals, (rows, cols)), shape=(r, k))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    sol = clarabel.DefaultSolver(P, q, M, np.array(rhs, float), cones, settings).solve()
    if sol.status != clarabel.SolverStatus.Solved:
        return sol.status
    x = np.array(sol.x, float)
    return (x[:m], x[k0:]) if least else x[:m]


def _objective(d: _Limits, k: int, k0: int, least: bool, legs):
    """1/2 x'Px + q'x over the k columns: the band slacks' sum (least), the legs' and
    targets' weights (a LegsAndTarget), or J's altitude terms."""
    import scipy.sparse as sp

    lh, w_len = d.lh, d.w_len
    n = len(lh)
    m = n + 1
    seg = np.arange(n)
    q = np.zeros(k)
    if least:
        P = sp.csc_matrix((k, k))
        q[k0:] = 1.0
    elif legs is not None:
        P = sp.csc_matrix((k, k))
        q[k0:k0 + n] = legs.w_legs
        q[k0 + n:] = legs.w_target
    else:
        # Objective 1/2 x'Px + q'x with P = 2 w_len D'D (upper triangle), D the differences.
        diag = np.full(m, 4.0 * w_len)
        diag[[0, -1]] = 2.0 * w_len
        P = sp.csc_matrix((np.r_[diag, np.full(n, -2.0 * w_len)],
                           (np.r_[np.arange(m), seg], np.r_[np.arange(m), seg + 1])),
                          shape=(k, k))
        if d.w_agl:
            q[:m] += 1000.0 * d.w_agl * (np.r_[lh, 0.0] + np.r_[0.0, lh]) / 2
    return P, q


def _linear_rows(d: _Limits, A, b, k0: int, least: bool, legs):
    """Clarabel's A x + s = b, s in the cones, as triplets: the fixed ends (zero cone);
    climbs, descents, the band points (with their slacks), the slacks' signs and the
    objective's |.| rows (s >= 0). Returns (rows, cols, vals, rhs, rows so far)."""
    n = len(d.lh)
    nb = A.shape[0]
    seg = np.arange(n)
    band = A.tocoo()
    rows, cols, vals, rhs = [0, 1], [0, n], [1.0, 1.0], [d.zs, d.zt]
    r = 2
    rows += [*(r + seg), *(r + seg)]
    cols += [*(seg + 1), *seg]
    vals += [1.0] * n + [-1.0] * n
    r += n
    rows += [*(r + seg), *(r + seg)]
    cols += [*seg, *(seg + 1)]
    vals += [1.0] * n + [-1.0] * n
    r += n
    rhs += [*d.rise, *d.fall]
    rows += list(r + band.row)
    cols += list(band.col)
    vals += list(-band.data)
    rhs += list(-b)
    r += nb
    if least:
        rows += list(r - nb + np.arange(nb)) + list(r + np.arange(nb))
        cols += list(k0 + np.arange(nb)) * 2
        vals += [-1.0] * (2 * nb)
        rhs += [0.0] * nb
        r += nb
    if legs is not None:  # u_j >= z_j - target_j and u_j >= target_j - z_j, inner nodes j
        inner = np.arange(1, n)
        u = k0 + n + inner - 1
        rows += [*(r + inner - 1), *(r + inner - 1), *(r + n - 1 + inner - 1),
                 *(r + n - 1 + inner - 1)]
        cols += [*inner, *u, *inner, *u]
        vals += [1.0] * (n - 1) + [-1.0] * (n - 1) + [-1.0] * (n - 1) + [-1.0] * (n - 1)
        rhs += [*legs.target, *(-np.asarray(legs.target, float))]
        r += 2 * (n - 1)
    return rows, cols, vals, rhs, r


def _leg_cones(legs, n: int, k0: int, r: int, rows, cols, vals, rhs, cones, soc_cone) -> int:
    """The LegsAndTarget's second-order cones, s = (w_i, flat_i, e_{i+1} - e_i) with the
    ends given, appended to the triplets; returns the rows so far."""
    for i in range(n):
        rows.append(r)
        cols.append(k0 + i)
        vals.append(-1.0)
        rise = 0.0
        if i + 1 < n:
            rows.append(r + 2)
            cols.append(i + 1)
            vals.append(-1.0)
        else:
            rise += legs.ends[1]
        if i > 0:
            rows.append(r + 2)
            cols.append(i)
            vals.append(1.0)
        else:
            rise -= legs.ends[0]
        rhs += [0.0, float(legs.flat[i]), rise]
        r += 3
        cones.append(soc_cone(3))
    return r


def _with_cvxpy(cp, d: _Limits, A, b, objective, kinds, alt):
    """The profile problem through cvxpy (a given objective, or what Clarabel alone did not
    solve): (altitudes, None, "") when solved; else (the least-excess altitudes or None, the
    status, the reason)."""
    n = len(d.lh)
    z = cp.Variable(n + 1)
    dz = (z[1:] - z[:-1]) / 1000.0  # km
    flight = [z[0] == d.zs, z[n] == d.zt, z[1:] - z[:-1] <= d.rise, z[:-1] - z[1:] <= d.fall]
    if d.max_length < math.inf:
        flight.append(cp.sum(cp.norm(cp.vstack([d.lh, dz]), 2, axis=0)) <= d.max_length - 2e-6)
    # J's altitude terms in metres squared, so that the solver's tolerance is millimetres,
    # not the 0.3 m it would be on km^2.
    if objective is not None:
        cost = objective(cp, z)
    else:
        cost = d.w_len * cp.sum_squares(z[1:] - z[:-1])
        if d.w_agl:  # flying low: w_agl sum lh_i (mean z_i - mean H_i) / 1000 (lh for l_i)
            cost += d.w_agl * 1000.0 * cp.sum(cp.multiply(d.lh, (z[1:] + z[:-1]) / 2 - d.means))
    prob = cp.Problem(cp.Minimize(cost), [*flight, A @ z >= b])
    try:
        prob.solve(solver=cp.CLARABEL)
        if prob.status == "infeasible":
            # No profile holds the band over this track: the least total excess instead,
            # so that the audit says where and by how much.
            slack = cp.Variable(len(b), nonneg=True)
            least = cp.Problem(cp.Minimize(cp.sum(slack)), [*flight, A @ z + slack >= b])
            least.solve(solver=cp.CLARABEL)
            if least.status in ("optimal", "optimal_inaccurate") and z.value is not None:
                worst = int(kinds[int(np.argmax(slack.value))])
                return np.array(z.value, float), Status.INFEASIBLE, _unflyable(alt, worst + 1)
    except cp.error.SolverError as exc:
        return None, Status.FAILED, f"profile: {exc}"[:200]
    if prob.status not in ("optimal", "optimal_inaccurate") or z.value is None:
        return None, Status.INFEASIBLE, (f"profile: no altitudes meet the climb limits and the "
                                         f"length budget over this track ({prob.status})")
    return np.array(z.value, float), None, ""


def _with_z(xy: np.ndarray, z: np.ndarray) -> np.ndarray:
    return np.column_stack([xy, z])


def _fallback(xy, terrain, zs, zt, alt) -> np.ndarray:
    """Mid-band over each node's terrain (ends fixed): what a failed solve still carries."""
    z = terrain.height(xy) + (alt.min_agl + alt.max_agl) / 2
    z[0], z[-1] = zs, zt
    return z
