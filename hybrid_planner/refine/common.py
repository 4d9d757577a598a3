"""What both refinement stages share: the stage result, the problem data, pair selection.

Refinement works in normalised coordinates z = (x - S) / L0, L0 = |T - S|, so that both
solvers see numbers of order one whatever the scenario's size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..earth.terrain import terrain_of
from ..geometry.shapes import Pieces, obstacle_pieces, segment_pieces
from ..model.scenario import Scenario
from ..status import Status
from .solvers import SHARED, SolverCache

#: Constraints are tightened by these amounts (km, rad) so that answers within the solvers'
#: tolerances still pass the audit's 1e-6 (SPEC §3).
INFLATE_KM = 2e-6
INFLATE_RAD = 2e-7


@dataclass(frozen=True, eq=False)
class StageResult:
    nodes: np.ndarray
    """(n+1, 2) track, km."""
    status: Status
    iterations: int
    seconds: float
    message: str = ""

    @property
    def success(self) -> bool:
        """The solver reports a solution (the audit judges it apart)."""
        return self.status.has_solution


@dataclass(frozen=True, eq=False)
class RefineProblem:
    """A scenario's refinement data as arrays (km), shared by the convex and NLP stages."""

    start: np.ndarray
    goal: np.ndarray
    scale: float
    pieces: Pieces
    """Every hard obstacle as convex pieces: threats, exclusion zones, outside the fences."""
    clearance: np.ndarray
    """(P,) distance each piece must be cleared by: margin + inflation."""
    lower: np.ndarray
    upper: np.ndarray
    min_segment: float
    max_turn: float
    max_length: float
    min_length: float
    w_length: float
    turn_radius: float = 0.0
    """Vehicle turn radius, km (0: corners are points); the NLP then fits the fillets."""
    heading: np.ndarray | None = None
    """Unit direction flown into S (a re-plan): the first segment turns at most max_turn."""
    solvers: SolverCache = SHARED
    """Where the stages keep their built solvers (a Planner's own, or the shared one)."""
    scenario: Scenario | None = None
    terrain: object | None = None
    """3-D scenarios: the terrain.Terrain the NLP flies over (None: a flat scenario)."""

    @classmethod
    def from_scenario(cls, s: Scenario, solvers: SolverCache | None = None) -> RefineProblem:
        c = s.constraints
        start, goal = np.array(s.start, float), np.array(s.goal, float)
        pieces = obstacle_pieces(s)
        # S and T are fixed: where one lies closer than the inflation to a margin ring (on it,
        # say), inflating that piece would make every track infeasible. Inflate it only as far
        # as they allow; the audit's tolerance still covers the solver's.
        ends = np.array([start, goal])
        signed, _ = segment_pieces(ends, ends, pieces,  # zero-length segments: the points
                                   within=c.clearance_margin + INFLATE_KM)
        room = signed.min(axis=0) - c.clearance_margin if len(pieces) else np.zeros(0)
        return cls(
            start=start, goal=goal, scale=float(np.linalg.norm(goal - start)),
            pieces=pieces, clearance=c.clearance_margin + np.clip(room, 0.0, INFLATE_KM),
            lower=np.array(s.bounds[0], float), upper=np.array(s.bounds[1], float),
            min_segment=c.min_segment_length + INFLATE_KM,
            max_turn=max(c.max_turn_angle - INFLATE_RAD, 1e-6),
            max_length=c.max_track_length - INFLATE_KM,
            min_length=c.min_track_length + INFLATE_KM if c.min_track_length > 0 else 0.0,
            w_length=s.cost.w_length,
            turn_radius=s.vehicle.min_turn_radius + (INFLATE_KM if s.vehicle.min_turn_radius else 0.0),
            heading=None if s.heading is None else np.asarray(s.heading, float) / np.hypot(*s.heading),
            solvers=SHARED if solvers is None else solvers,
            scenario=s, terrain=_terrain(s),
        )

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, float) - self.start) / self.scale

    def from_unit(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z, float) * self.scale + self.start

    def track_from_unit(self, z: np.ndarray) -> np.ndarray:
        """A track back in km with S and T exactly as given (no round-off at the ends)."""
        nodes = self.from_unit(z)
        nodes[0], nodes[-1] = self.start, self.goal
        return nodes

    def geometry(self, nodes: np.ndarray, within: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(n, P) clearance of each segment from each piece beyond what it must keep (negative:
        too close), and the (n, P, 2) normals of the best separating lines. With `within`
        (km), exact only where the clearance may be at most that; elsewhere a lower bound
        above it (geometry/shapes.py: segment_pieces)."""
        signed, normals = segment_pieces(nodes[:-1], nodes[1:], self.pieces,
                                         None if within is None else within + self.clearance)
        return signed - self.clearance, normals

    def clearances(self, nodes: np.ndarray, within: float | None = 0.0) -> np.ndarray:
        """(n, P) clearances, exact where they are negative (`within`, as for geometry)."""
        return self.geometry(nodes, within)[0]

    def near_pairs(self, nodes: np.ndarray, reach: float, geometry=None) -> list[list[int]]:
        """Per segment, the pieces whose grown region is within `reach` km of it (`geometry`:
        this track's self.geometry, when already at hand)."""
        if len(self.pieces) == 0:
            return [[] for _ in range(len(nodes) - 1)]
        clear = (geometry or self.geometry(nodes, reach))[0]
        return [list(np.nonzero(row <= reach)[0]) for row in clear]

    def separating_lines(self, nodes: np.ndarray, slots: list[list[int]], k: int, geometry=None
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For each (segment, slot): the unit normal a of a separating line, its offset
        h(a) + clearance (a segment clears the piece when a.x >= offset at both ends), and the
        piece's vertices (K, 2) and grown radius (its radius + clearance).

        Unused slots get offsets and radii far below anything, which make them void."""
        n = len(nodes) - 1
        K = self.pieces.vertices.shape[1]
        normals = np.zeros((n, k, 2))
        normals[..., 0] = 1.0
        offsets = np.full((n, k), -10.0 * self.scale)
        verts = np.zeros((n, k, K, 2)) + self.start
        grown = np.full((n, k), -10.0 * self.scale)
        if len(self.pieces):
            _, best = geometry or self.geometry(nodes)
            seg = np.array([i for i, pieces in enumerate(slots) for _ in pieces], int)
            slot = np.array([s for pieces in slots for s in range(len(pieces))], int)
            piece = np.array([j for pieces in slots for j in pieces], int)
            a = best[seg, piece]
            normals[seg, slot] = a
            offsets[seg, slot] = self.pieces.support(a, piece) + self.clearance[piece]
            verts[seg, slot] = self.pieces.vertices[piece]
            grown[seg, slot] = self.pieces.radius[piece] + self.clearance[piece]
        return normals, offsets, verts, grown


def _terrain(s: Scenario):
    if not s.three_d:
        return None

    return terrain_of(s)


def slot_count(slots: list[list[int]]) -> int:
    """Slots per segment, rounded up to a power of two so solvers are reused across tracks."""
    need = max([len(s) for s in slots] + [1])
    return 1 << (need - 1).bit_length()
