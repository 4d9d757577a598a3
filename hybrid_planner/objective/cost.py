"""The paper's cost model (SPEC §1): J (eqs 2-4), the penalised fitness F, the exact exposure.

Pure functions over arrays: a population of tracks (pop, n+1, 2) in, (pop,) out. The search
loops call `CostModel.fitness` thousands of times, so it does each array operation once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..space import kernel
from ..space.kernel import CLAMP_FRACTION, SAMPLE_FRACTIONS
from ..geometry import chord_params
from ..geometry.shapes import Pieces, length_inside, obstacle_pieces
from ..model.scenario import Scenario
from ..tolerance import REPEATED_NODE_KM, TOLERANCE

#: Default penalty weight M of F = J + M V.
PENALTY = 1e6


@dataclass(frozen=True)
class Evaluation:
    """Every term of the cost of a population of tracks; arrays have leading shape (pop,)."""

    cost: np.ndarray
    """J = sum_i w1 l_i^2 + w2 f_TA,i."""
    length_cost: np.ndarray
    """sum_i w1 l_i^2."""
    threat_cost: np.ndarray
    """sum_i w2 f_TA,i."""
    violation: np.ndarray
    """V, the normalised sum of constraint excesses (0 iff g(gamma) = 0)."""
    fitness: np.ndarray
    """F = J + M V."""
    lengths: np.ndarray
    """(pop, n) segment lengths."""
    turns: np.ndarray
    """(pop, n-1) turn angles, radians."""
    track_length: np.ndarray
    """(pop,) sum of l_i."""
    excess: np.ndarray
    """(pop,) largest excess over any flight constraint, in its own unit (km or rad)."""

    @property
    def feasible(self) -> np.ndarray:
        """g(gamma) = 0 within the audit's tolerance (one tolerance everywhere, SPEC §3)."""
        return self.excess <= TOLERANCE


@dataclass(frozen=True, eq=False)
class CostModel:
    """The scenario's numbers as arrays, and the cost kernels over them."""

    centers: np.ndarray
    radii: np.ndarray
    strengths: np.ndarray
    w_length: float
    w_threat: float
    min_segment: float
    max_turn: float
    max_length: float
    min_length: float
    lower: np.ndarray
    upper: np.ndarray
    penalty: float = PENALTY
    zones: Pieces = Pieces.empty()
    """Exclusion zones and the outside of the geofences, as convex pieces (no threats)."""
    margin: float = 0.0
    """Clearance margin, km: zone violations count the length inside the grown zones."""
    scale: float = 1.0
    """|T - S|, km: zone lengths enter V relative to it."""
    heading: np.ndarray | None = None
    """Unit direction flown into S (a re-plan), or None."""

    @classmethod
    def from_scenario(cls, s: Scenario, penalty: float = PENALTY) -> CostModel:
        discs = s.disc_threats  # a line-of-sight radar costs only where it sees (none hidden)
        m = len(discs)
        zones = obstacle_pieces(s, include_threats=False) if s.zones else Pieces.empty()
        return cls(
            centers=np.array([t.center for t in discs], float).reshape(m, 2),
            radii=np.array([t.radius for t in discs], float),
            strengths=np.array([t.strength for t in discs], float),
            w_length=s.cost.w_length, w_threat=s.cost.w_threat,
            min_segment=s.constraints.min_segment_length,
            max_turn=s.constraints.max_turn_angle,
            max_length=s.constraints.max_track_length,
            min_length=s.constraints.min_track_length,
            lower=np.array(s.bounds[0], float), upper=np.array(s.bounds[1], float),
            penalty=penalty, zones=zones, margin=s.constraints.clearance_margin,
            scale=float(np.hypot(s.goal[0] - s.start[0], s.goal[1] - s.start[1])),
            heading=None if s.heading is None else np.asarray(s.heading, float) / math.hypot(*s.heading),
        )

    @cached_property
    def signature_points(self) -> np.ndarray:
        """A point inside each threat and zone piece: the homotopy classes are winding numbers
        about them."""
        return np.vstack([self.centers, self.zones.centroids]) if len(self.zones) else self.centers

    @cached_property
    def _boxes(self) -> np.ndarray:
        """(4, m, 1): x max, x min, y max, y min of each disc's bounding box."""
        c, r = self.centers, self.radii
        return np.stack([c[:, 0] + r, c[:, 0] - r, c[:, 1] + r, c[:, 1] - r])[..., None]

    # --- kernels ----------------------------------------------------------------------------

    def _segment_threat(self, x0: np.ndarray, y0: np.ndarray, dx: np.ndarray,
                        dy: np.ndarray) -> np.ndarray:
        """f_TA,i from (pop, n) component arrays of segment starts and directions.

        Sparse on purpose: a bounding-box test picks the few (segment, threat) pairs that can
        meet, and only those get chords and sampled indices: this is the hot path of every
        search, and coordinates are kept as separate x/y arrays because numpy is slow on
        trailing axes of length 2.
        """
        out = np.zeros(x0.size)
        if len(self.radii) == 0:
            return out.reshape(x0.shape)
        x1, y1 = x0 + dx, y0 + dy
        # Flat (m, pop*n) layout: contiguous rows compare far faster than a trailing m axis.
        lo_x, hi_x = np.minimum(x0, x1).ravel(), np.maximum(x0, x1).ravel()
        lo_y, hi_y = np.minimum(y0, y1).ravel(), np.maximum(y0, y1).ravel()
        box = self._boxes
        near = lo_x <= box[0]
        near &= hi_x >= box[1]
        near &= lo_y <= box[2]
        near &= hi_y >= box[3]
        # flatnonzero + divmod is several times faster than 2-D nonzero.
        j, seg = np.divmod(np.flatnonzero(near), near.shape[1])
        c, r = self.centers, self.radii
        if len(seg):
            ax, ay = x0.ravel()[seg], y0.ravel()[seg]
            ddx, ddy = dx.ravel()[seg], dy.ravel()[seg]
            cx, cy, rj = c[j, 0], c[j, 1], r[j]
            fx, fy = ax - cx, ay - cy
            a = np.maximum(ddx * ddx + ddy * ddy, 1e-300)
            b = fx * ddx + fy * ddy
            root = np.sqrt(np.maximum(b * b - a * (fx * fx + fy * fy - rj * rj), 0.0))
            chord = np.maximum(np.minimum((root - b) / a, 1.0) - np.maximum((-b - root) / a, 0.0),
                               0.0) * np.sqrt(a)
            hit = chord > 0
            if hit.any():
                seg, j, chord = seg[hit], j[hit], chord[hit]
                fx, fy, ddx, ddy, rj = fx[hit], fy[hit], ddx[hit], ddy[hit], rj[hit]
                r2, clamp2 = rj * rj, (CLAMP_FRACTION * rj) ** 2
                index = np.zeros_like(chord)
                for t in SAMPLE_FRACTIONS:
                    d2 = (fx + t * ddx) ** 2 + (fy + t * ddy) ** 2
                    index += np.where(d2 <= r2, 1.0 / np.maximum(d2, clamp2) ** 2, 0.0)
                out += np.bincount(seg, weights=chord * index * self.strengths[j],
                                   minlength=len(out))
        return out.reshape(x0.shape) / 3.0

    def evaluate(self, nodes: np.ndarray) -> Evaluation:
        """All terms for tracks (pop, n+1, 2) (a single track (n+1, 2) is treated as pop 1)."""
        nodes = np.asarray(nodes, float)
        if nodes.ndim == 2:
            nodes = nodes[None]
        return self.evaluate_xy(np.ascontiguousarray(nodes[..., 0]),
                                np.ascontiguousarray(nodes[..., 1]))

    def evaluate_xy(self, x: np.ndarray, y: np.ndarray) -> Evaluation:
        """All terms from node coordinates as two (pop, n+1) arrays (the searches' fast path)."""
        dx, dy = np.diff(x), np.diff(y)
        l2 = dx * dx + dy * dy
        lengths = np.sqrt(l2)
        length_cost = self.w_length * l2.sum(axis=-1)
        threat_cost = self.w_threat * self._segment_threat(x[:, :-1], y[:, :-1], dx, dy).sum(axis=-1)
        turns = _turns(dx, dy, l2)
        if self.heading is not None:  # the turn at S from the heading flown into it
            hx, hy = self.heading
            first = np.abs(np.arctan2(hx * dy[:, 0] - hy * dx[:, 0], hx * dx[:, 0] + hy * dy[:, 0]))
            turns = np.concatenate([first[:, None], turns], axis=1)
        total = lengths.sum(axis=-1)
        short = np.maximum(0.0, self.min_segment - lengths)
        sharp = np.maximum(0.0, turns - self.max_turn)
        over = np.maximum(0.0, total - self.max_length)
        v = short.sum(axis=-1) / max(self.min_segment, 1e-9)
        v += sharp.sum(axis=-1) / self.max_turn
        v += over / self.max_length
        excess = np.maximum(np.maximum(short.max(axis=-1, initial=0.0),
                                       sharp.max(axis=-1, initial=0.0)), over)
        if self.min_length > 0:
            under = np.maximum(0.0, self.min_length - total)
            v += under / self.min_length
            excess = np.maximum(excess, under)
        inside = (x.min() >= self.lower[0] and y.min() >= self.lower[1]
                  and x.max() <= self.upper[0] and y.max() <= self.upper[1])
        if not inside:  # the encodings keep nodes inside: this is rarely needed
            span = self.upper - self.lower
            for c, lo, sp, hi in ((x, self.lower[0], span[0], self.upper[0]),
                                  (y, self.lower[1], span[1], self.upper[1])):
                below, above = np.maximum(0.0, lo - c), np.maximum(0.0, c - hi)
                v += (below / sp).sum(axis=-1) + (above / sp).sum(axis=-1)
                excess = np.maximum(excess, np.maximum(below, above).max(axis=-1))
        if len(self.zones):  # hard zones: length inside the grown zones, relative to |ST|
            in_zones = length_inside(x[:, :-1], y[:, :-1], dx, dy, self.zones, self.margin)
            v += in_zones.sum(axis=-1) / self.scale
        cost = length_cost + threat_cost
        return Evaluation(cost=cost, length_cost=length_cost, threat_cost=threat_cost,
                          violation=v, fitness=cost + self.penalty * v, lengths=lengths,
                          turns=turns, track_length=total, excess=excess)

    def fitness(self, nodes: np.ndarray) -> np.ndarray:
        """F = J + M V for tracks (pop, n+1, 2) -> (pop,)."""
        return self.evaluate(nodes).fitness

    @cached_property
    def _kernel(self) -> kernel.Inputs:
        return kernel.Inputs.of(self)

    def fitness_xy(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """F from node coordinates as two (pop, n+1) arrays: the searches' hot path, on the
        compiled kernel when there is one (`kernel.NAME`), else `evaluate_xy`."""
        if kernel.compiled is None:
            return self.evaluate_xy(x, y).fitness
        cost, v = self._kernel.cost_violation(x, y)
        if len(self.zones):
            v = v + self._kernel.zone_length(x, y) / self.scale
        return cost + self.penalty * v

    def fitness_lateral(self, offsets: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """F for (pop, n-1) offsets of the lateral encoding (`LateralEncoding.frame`), decoded
        inside the compiled kernel; only for a kernel that is compiled and no zones."""
        cost, v = self._kernel.lateral_cost_violation(offsets, frame)
        return cost + self.penalty * v

    def cost(self, nodes: np.ndarray) -> np.ndarray:
        """The paper's J for tracks (pop, n+1, 2) -> (pop,)."""
        return self.evaluate(nodes).cost

    def exact_exposure(self, nodes: np.ndarray) -> np.ndarray:
        """E = sum_i sum_j integral over segment i inside disc j of K_j / max(d, 1e-3 R_j)^4 ds.

        Closed form, per (segment, threat) pair, for tracks (..., n+1, 2) -> (...,).
        """
        nodes = np.asarray(nodes, float)
        return exposure_per_pair(nodes, self.centers, self.radii, self.strengths).sum(axis=(-1, -2))


def _turns(dx: np.ndarray, dy: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """(pop, n-1) turn angles; across a repeated node (zero-length segment) the turn is taken
    between the nearest segments on either side that have a direction."""
    repeated = l2 <= REPEATED_NODE_KM ** 2
    if repeated.any():  # rare: carry each direction over the repeated nodes after/before it
        pop, n = dx.shape
        idx = np.broadcast_to(np.arange(n), (pop, n))
        last = np.maximum.accumulate(np.where(repeated, -1, idx), axis=-1)
        nxt = np.flip(np.minimum.accumulate(np.flip(np.where(repeated, n, idx), -1), axis=-1), -1)
        before, after = last[:, :-1], nxt[:, 1:]
        valid = (before >= 0) & (after < n)
        rows = np.arange(pop)[:, None]
        b, a = np.clip(before, 0, n - 1), np.clip(after, 0, n - 1)
        ux, uy, vx, vy = dx[rows, b], dy[rows, b], dx[rows, a], dy[rows, a]
        return np.where(valid, np.abs(np.arctan2(ux * vy - uy * vx, ux * vx + uy * vy)), 0.0)
    cross = dx[:, :-1] * dy[:, 1:] - dy[:, :-1] * dx[:, 1:]
    dot = dx[:, :-1] * dx[:, 1:] + dy[:, :-1] * dy[:, 1:]
    return np.abs(np.arctan2(cross, dot))


# --- exact exposure ----------------------------------------------------------------------------


def _tail_integral(t: np.ndarray, h: np.ndarray) -> np.ndarray:
    """H(t) = integral_t^inf ds / (h^2 + s^2)^2 for t >= 0, h >= 0, stable when h -> 0.

    H(t) = g(h/t) / t^3 with g(u) = (atan u - u/(1+u^2)) / (2 u^3); g has the series
    sum_k (-1)^(k+1) k/(2k+1) u^(2k-2), used where u is small to avoid cancellation.
    """
    t = np.asarray(t, float)
    h = np.asarray(h, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = h / t
        direct = (np.arctan(u) - u / (1 + u * u)) / (2 * u ** 3)
        u2 = u * u
        series = np.zeros_like(u2)
        for k in range(8, 0, -1):
            series = series * u2 + (-1) ** (k + 1) * k / (2 * k + 1)
        g = np.where(u < 0.1, series, direct)
        out = g / t ** 3
        at_zero = np.pi / (4 * h ** 3)
    return np.where(t > 0, out, at_zero)


def _one_sided(p: np.ndarray, q: np.ndarray, h: np.ndarray) -> np.ndarray:
    """integral_p^q ds / (h^2+s^2)^2 for 0 <= p <= q (0 where q <= p)."""
    valid = q > p
    p = np.where(valid, p, 1.0)
    q = np.where(valid, q, 2.0)
    return np.where(valid, _tail_integral(p, h) - _tail_integral(q, h), 0.0)


def exposure_per_pair(nodes: np.ndarray, centers: np.ndarray, radii: np.ndarray,
                      strengths: np.ndarray) -> np.ndarray:
    """Exact exposure of each segment to each threat, (..., n, m)."""
    p0, d = nodes[..., :-1, :], np.diff(nodes, axis=-2)
    if len(radii) == 0:
        return np.zeros(p0.shape[:-1] + (0,))
    seg_len = np.maximum(np.sqrt(d[..., 0] ** 2 + d[..., 1] ** 2), 1e-300)[..., None]
    t_in, t_out = chord_params(p0, d, centers, radii)
    # Arc-length coordinate s along the segment's line, 0 at the foot of the perpendicular.
    fx = centers[:, 0] - p0[..., None, 0]
    fy = centers[:, 1] - p0[..., None, 1]
    ux, uy = d[..., None, 0] / seg_len, d[..., None, 1] / seg_len
    foot = fx * ux + fy * uy
    h = np.abs(fx * uy - fy * ux)
    sa = t_in * seg_len - foot
    sb = t_out * seg_len - foot
    inside = sb > sa
    sb = np.where(inside, sb, sa)
    eps = CLAMP_FRACTION * radii
    w = np.sqrt(np.maximum(eps * eps - h * h, 0.0))
    # Clamped core |s| < w has the constant integrand 1/eps^4.
    core = np.maximum(np.minimum(sb, w) - np.maximum(sa, -w), 0.0) / eps ** 4
    right = _one_sided(np.maximum(sa, w), sb, h)
    left = _one_sided(np.maximum(-sb, w), -sa, h)
    return np.where(inside, strengths * (core + right + left), 0.0)
