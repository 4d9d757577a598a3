"""A start for tracks that must leave S on a given heading (a re-plan, a via leg).

The shortest path ignores the heading. When the goal lies behind it (a leg that reverses at a
via point), every start the graph and the swarm give turns too sharply at S, and from there
the solvers do not find the turn-limited way round (measured: a U-turn leg of 6 segments at
60 degrees, 0 of 3 seeds passed). This start turns first, then flies straight: the first m
segments each turn by a little less than the limit (a discrete circle of chord L, the first
turn taken from the heading), the other n - m go straight and evenly to T. Of the (side, m, L)
whose turn onto the straight run is within the limit too, the shortest is kept. It keeps the
turn limit and the segment lengths, not the clearance: the NLP takes it from there.
"""

from __future__ import annotations

import math

import numpy as np

#: The arc's turns are this fraction of the limit, leaving the NLP room to move.
TURN_SHARE = 0.9
#: Chord lengths tried, as fractions of |T - S| / n.
CHORDS = np.geomspace(0.05, 2.0, 24)


def turn_seed(start, goal, heading, max_turn: float, n: int, min_segment: float = 0.0
              ) -> np.ndarray | None:
    """(n+1, 2) nodes from `start`, leaving along `heading`, to `goal` with every turn within
    `max_turn` (rad) and every segment at least `min_segment`; None when no such arc-then-line
    exists in n segments."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    span = float(np.linalg.norm(goal - start))
    if n < 2 or span == 0.0 or heading is None:
        return None
    phi0 = math.atan2(heading[1], heading[0])
    alpha = TURN_SHARE * max_turn
    best, best_length = None, math.inf
    for side in (1.0, -1.0):
        for m in range(1, n):
            angles = phi0 + side * alpha * np.arange(1, m + 1)
            steps = np.column_stack([np.cos(angles), np.sin(angles)])
            for chord in CHORDS * span / n:
                if chord < min_segment:
                    continue
                arc = start + chord * np.cumsum(steps, axis=0)
                rest = goal - arc[-1]
                straight = float(np.linalg.norm(rest))
                if straight / (n - m) < max(min_segment, 1e-9):
                    continue
                turn = math.atan2(steps[-1, 0] * rest[1] - steps[-1, 1] * rest[0],
                                  float(steps[-1] @ rest))
                if abs(turn) > alpha:
                    continue
                length = chord * m + straight
                if length < best_length:
                    line = arc[-1] + np.outer(np.arange(1, n - m + 1) / (n - m), rest)
                    best, best_length = np.vstack([start, arc, line]), length
    if best is not None:
        best[-1] = goal
    return best


def first_turn(nodes: np.ndarray, heading) -> float:
    """The turn (rad) from `heading` onto a track's first segment."""
    d = np.asarray(nodes, float)[1, :2] - np.asarray(nodes, float)[0, :2]
    h = np.asarray(heading, float)
    return math.atan2(abs(h[0] * d[1] - h[1] * d[0]), float(h @ d))
