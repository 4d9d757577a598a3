"""Which fitness kernel the searches use.

`compiled` is the C kernel (`_fastcost.c`, built at install where a C compiler is found);
`numpy` is `CostModel.evaluate_xy`, the reference the C kernel is tested against. They agree to
rounding (about 1e-15 relative), not bit for bit, so a seed reproduces a run exactly on the same
kernel; `NAME` is recorded in every result. `HYBRID_PLANNER_KERNEL=numpy` forces the reference.
`Inputs` lays a cost model's numbers out as the C functions read them; `heights` and
`altitude_terms` are the 3-D searches' terrain calls (references: `Terrain.height`,
`altitude.search_terms_numpy`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tolerance import REPEATED_NODE_KM

from ..native import kernel as compiled

NAME = "compiled" if compiled is not None else "numpy"

#: The paper's threat index is sampled at these fractions of each segment (eq. 4), by the C kernel
#: and by its NumPy reference (cost.py) alike.
SAMPLE_FRACTIONS = np.array([0.2, 0.5, 0.8])
#: Distances below this fraction of R_j are clamped, so the index stays finite (SPEC §1).
CLAMP_FRACTION = 1e-3


#: The zone grid's cells per side (zone_length_inside in _fastcost.c).
GRID_CELLS = 16


@dataclass(frozen=True, eq=False)
class Inputs:
    """A cost model's numbers laid out as the C kernel reads them (layouts: _fastcost.c)."""

    discs: np.ndarray
    """(m, 4): cx, cy, R, K."""
    params: np.ndarray
    """(16,): the P_* values; the last one, the node count, is set per call."""
    samples: np.ndarray
    zones: np.ndarray
    """(P, 8 + 3K): box, holding disc, disc flag, then K edges (nx, ny, offset), or for a disc
    its centre and radius."""
    edges: int
    margin: float
    grid: np.ndarray
    cell_start: np.ndarray
    cell_items: np.ndarray

    @classmethod
    def of(cls, model) -> Inputs:
        discs = np.column_stack([model.centers, model.radii, model.strengths]).reshape(-1, 4)
        h = (0.0, 0.0) if model.heading is None else tuple(model.heading)
        params = np.array([model.w_length, model.w_threat, model.min_segment, model.max_turn,
                           model.max_length, model.min_length, *model.lower, *model.upper,
                           float(model.heading is not None), *h, CLAMP_FRACTION,
                           REPEATED_NODE_KM, 0.0], float)
        z = model.zones
        if len(z):
            nx, ny, off, _ = z.halfplanes
            centres, radii = z.circles
            disc = z.count < 3
            edges = np.stack([nx, ny, off], axis=-1)  # (P, K, 3)
            edges[disc, 0] = np.column_stack([z.vertices[disc, 0], z.radius[disc]])
            rows = np.column_stack([z.boxes, centres, radii, disc.astype(float),
                                    edges.reshape(len(z), -1)])
            grid, start, items = _zone_grid(z.boxes, model.margin, model.lower, model.upper)
        else:
            rows, grid = np.zeros((0, 8 + 3 * z.vertices.shape[1])), np.zeros(6)
            start, items = np.zeros(1, np.int64), np.zeros(0, np.int64)
        return cls(np.ascontiguousarray(discs, float), params, np.asarray(SAMPLE_FRACTIONS, float),
                   np.ascontiguousarray(rows, float), z.vertices.shape[1], float(model.margin),
                   grid, start, items)

    def _params(self, nodes: int) -> np.ndarray:
        params = self.params.copy()
        params[-1] = nodes
        return params

    def cost_violation(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J and V (zones excluded) of tracks given as (pop, n+1) node coordinates."""
        x = np.ascontiguousarray(x, dtype=float)
        y = np.ascontiguousarray(y, dtype=float)
        out = np.empty((x.shape[0], 2))
        compiled.threat_cost_violation(x.shape[0], x, y, self.discs, self.samples,
                                       self._params(x.shape[1]), out)
        return out[:, 0], out[:, 1]

    def lateral_cost_violation(self, offsets: np.ndarray, frame: np.ndarray
                               ) -> tuple[np.ndarray, np.ndarray]:
        """J and V (zones excluded) of tracks given as lateral offsets (pop, n-1)."""
        offsets = np.ascontiguousarray(offsets, dtype=float)
        out = np.empty((offsets.shape[0], 2))
        compiled.lateral_cost_violation(offsets.shape[0], offsets, frame, self.discs,
                                        self.samples, self._params(offsets.shape[1] + 2), out)
        return out[:, 0], out[:, 1]

    def zone_length(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Length of each track inside the zone pieces grown by the margin."""
        x = np.ascontiguousarray(x, dtype=float)
        y = np.ascontiguousarray(y, dtype=float)
        out = np.empty(x.shape[0])
        compiled.zone_length_inside(x.shape[0], x.shape[1], x, y, self.zones, self.edges,
                                    self.margin, self.grid, self.cell_start, self.cell_items, out)
        return out


def _zone_grid(boxes: np.ndarray, margin: float, lower: np.ndarray, upper: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A GRID_CELLS x GRID_CELLS grid over the bounds listing, per cell, the pieces whose box
    grown by the margin meets it: a segment is tested against the pieces of its cells only."""
    cells = GRID_CELLS
    width = np.maximum(upper - lower, 1e-9) / cells
    grown = boxes + np.array([-1.0, -1.0, 1.0, 1.0]) * margin

    def cell(v, axis):  # the same clamped floor as cell_of in _fastcost.c
        c = np.floor((v - lower[axis]) / width[axis])
        return int(np.clip(np.nan_to_num(c, nan=0.0), 0, cells - 1))

    lists: list[list[int]] = [[] for _ in range(cells * cells)]
    for p, (x0, y0, x1, y1) in enumerate(grown):
        for r in range(cell(y0, 1), cell(y1, 1) + 1):
            for c in range(cell(x0, 0), cell(x1, 0) + 1):
                lists[r * cells + c].append(p)
    start = np.concatenate([[0], np.cumsum([len(v) for v in lists])]).astype(np.int64)
    items = np.array([p for v in lists for p in v], dtype=np.int64)
    grid = np.array([lower[0], lower[1], width[0], width[1], cells, cells], float)
    return grid, start, items


def _grid(terrain) -> np.ndarray:
    return np.array([terrain.x0, terrain.y0, terrain.dx, terrain.dy], float)


def heights(terrain, xy: np.ndarray) -> np.ndarray:
    """Terrain heights (m AMSL) at local points (..., 2) km, as `Terrain.height`."""
    terrain = terrain.grid
    xy = np.ascontiguousarray(xy, dtype=float)
    out = np.empty(xy.shape[:-1])
    ny, nx = terrain.heights.shape
    compiled.terrain_heights(out.size, xy, terrain.heights, nx, ny, _grid(terrain), out)
    return out


def altitude_terms(scenario, terrain, nodes: np.ndarray, samples: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """`altitude.search_terms` for tracks (pop, n+1, 3), in C."""
    terrain = terrain.grid
    alt, cost = scenario.altitude, scenario.cost
    nodes = np.ascontiguousarray(nodes, dtype=float)
    params = np.array([alt.min_agl, alt.max_agl,
                       np.tan(np.radians(min(alt.climb_limit_deg, 89.999))),
                       np.tan(np.radians(min(alt.descent_limit_deg, 89.999))),
                       cost.w_length, cost.w_agl, samples], float)
    out = np.empty((nodes.shape[0], 2))
    ny, nx = terrain.heights.shape
    compiled.altitude_terms(nodes.shape[0], nodes.shape[1], nodes, terrain.heights, nx, ny,
                            _grid(terrain), params, out)
    return out[:, 0], out[:, 1]
