"""How many straight segments a way round the obstacles needs (2-D): the shortest path kept a
little wider than the clearance margin, walked greedily by the longest chords that keep the
margin from every obstacle.

A track of n segments is n chords. Where the way out winds (S inside a spiral, a long bay),
a count chosen for open water cannot follow it: the chords cut the corners, and the solvers
start deep inside the obstacles. The walk gives a count that does follow it: an upper bound
on the fewest chords along that path, not a lower bound on any track's, so it says what
would let the plan fly, never that it cannot. `segments = "auto"` starts from it.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from ..geometry.shapes import obstacle_pieces, segment_pieces
from ..geometry.simplify import simplified
from .bound import pieces_shortest_path

#: The path is taken this much wider than the margin, so that its chords can cut the arcs
#: it wraps round the obstacles and still keep the margin (at the margin itself, every chord
#: across an arc would enter it).
WIDER = (1.5, 1.2, 1.05)
#: Points the path is walked by.
POINTS = 4000


def _dense(path: np.ndarray) -> np.ndarray:
    path = np.asarray(path, float)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))]
    at = np.linspace(0.0, s[-1], POINTS)
    return np.column_stack([np.interp(at, s, path[:, 0]), np.interp(at, s, path[:, 1])])


def clear_chords(path: np.ndarray, pieces, margin: float, max_turn: float | None = None
                 ) -> np.ndarray | None:
    """Nodes (k+1, 2) of the greedy walk along the polyline `path`: from each node the
    farthest point along the path whose chord keeps `margin` from every piece (and, with
    `max_turn` in radians, turns at most that from the chord before); None where no chord
    from a node will do (the path comes closer than the margin, or turns too sharply)."""
    dense = _dense(path)
    last = len(dense) - 1

    def clear(i: int, j: int) -> bool:
        if not len(pieces):
            return True
        gap, _ = segment_pieces(dense[i][None], dense[j][None], pieces, within=margin)
        return bool(gap.min() >= margin)

    def turns_ok(i: int, j: int, before) -> bool:
        if max_turn is None or before is None:
            return True
        d = dense[j] - dense[i]
        cos = float(np.dot(d, before)) / max(float(np.linalg.norm(d) * np.linalg.norm(before)),
                                              1e-300)
        return math.acos(min(max(cos, -1.0), 1.0)) <= max_turn

    nodes, i, before = [0], 0, None
    while i < last:
        if clear(i, last):
            j = lo = last
        else:  # the farthest clear point, then back from it until the turn is within limit
            lo, hi = i, last
            while hi - lo > 1:
                mid = (lo + hi) // 2
                lo, hi = (mid, hi) if clear(i, mid) else (lo, mid)
            j = lo
        while j > i and not (turns_ok(i, j, before) and (j == lo or clear(i, j))):
            j -= 1
        if j == i or not turns_ok(i, j, before):
            return None
        before = dense[j] - dense[i]
        nodes.append(j)
        i = j
    return dense[nodes]


def chord_seed(scenario, segments: int) -> np.ndarray | None:
    """A start of `segments` segments that keeps the clearance margin and the turn limit: the
    greedy turn-limited walk of clear chords along the planning geometry's shortest path
    (taken WIDER than the margin), its last chord merged while shorter than l_min, its longest
    chords halved until the count is reached; None where the walk needs more chords or finds
    none. For the solvers to start from where the resampled shortest path cuts the corners
    of a winding way out."""
    walk = _walk(scenario, turn=True)
    if walk is None or len(walk) - 1 > segments:
        return None
    nodes = walk.copy()
    l_min = scenario.constraints.min_segment_length
    while len(nodes) > 2 and np.hypot(*(nodes[-1] - nodes[-2])) < l_min:
        nodes = np.delete(nodes, -2, axis=0)  # T reached from the node before
    while len(nodes) - 1 < segments:
        lengths = np.hypot(*np.diff(nodes, axis=0).T)
        k = int(np.argmax(lengths))
        nodes = np.insert(nodes, k + 1, (nodes[k] + nodes[k + 1]) / 2, axis=0)
    return nodes


@lru_cache(maxsize=8)  # the rescue and the failure note of one plan ask the same walk
def _walk(scenario, turn: bool) -> np.ndarray | None:
    margin = scenario.constraints.clearance_margin
    if scenario.three_d or margin <= 0:
        return None
    pieces = obstacle_pieces(simplified(scenario, "plan"), outside_fence="inscribed")
    exact = obstacle_pieces(scenario, outside_fence="inscribed")
    (x0, y0), (x1, y1) = scenario.bounds
    for wider in WIDER:
        length, path = pieces_shortest_path(scenario.start, scenario.goal, pieces,
                                            margin * wider, box=(x0, y0, x1, y1))
        if not math.isfinite(length):
            continue
        # Clear of the planning geometry where it can be (the solvers' start is then clear
        # for them too), else of the zones as given.
        turn_limit = scenario.constraints.max_turn_angle if turn else None
        nodes = clear_chords(path, pieces, margin, turn_limit)
        if nodes is None and pieces is not exact:
            nodes = clear_chords(path, exact, margin, turn_limit)
        if nodes is not None:
            nodes.setflags(write=False)  # kept: callers copy before they change it
            return nodes
    return None


def chords_needed(scenario) -> int | None:
    """Chords of the greedy walk that keeps the margin and the turn limit along the planning
    geometry's shortest path taken WIDER than the margin (the first width whose walk goes
    through); None where the scenario is 3-D, has no margin, or no such walk exists."""
    nodes = _walk(scenario, turn=True)
    return None if nodes is None else len(nodes) - 1
