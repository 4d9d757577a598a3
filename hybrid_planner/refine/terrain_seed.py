"""A track laid through the terrain: the 3-D analogue of the bound's graph seed.

Neither the searches' sampled band nor the 2-D refinement sees which valleys a track can fly
within its band and climb limits. A shortest path over (grid cell, altitude level) states
can: a state is kept when its altitude lies in the band over every point of its cell (the
cell's highest terrain + min_agl up to its lowest + max_agl, and under the masking ceiling of
every line-of-sight radar: hidden), an edge joins neighbouring
cells' states whose climb or descent is within the limits, and cells inside an obstacle grown
by the margin and half a cell are left out. The path's cells, resampled to n segments, are one
more candidate; whether it can be flown is the exact profile's verdict, not this grid's.
"""

from __future__ import annotations

import math

import numpy as np

from ..earth.terrain import end_heights
from ..earth.terrain.raster_cache import ceilings_of
from ..geometry.shapes import points_clear
from ..space.track import resample

#: Grid cells across the straight distance S-T (fewer where the DEM itself is coarser).
CELLS_ACROSS = 120
#: Altitude levels across the band (at most 400 m of it).
LEVELS = 4
#: Cells over the bounds at most, whatever the DEM's resolution: a 2 m DEM under 4 x 5 km
#: bounds round a 1 km S-T took 288,000 cells, 6.5 s and 2.3 GB at its peak (tracemalloc);
#: the committed and generated terrain scenarios take at most 30,300.
SEED_MAX_CELLS = 40_000
#: A state under a line-of-sight radar's ceiling keeps this far below it (m): the raster is
#: a guide, the profile and the proof settle the rest.
HIDDEN_MARGIN_M = 5.0
#: The eight neighbours of a cell.
MOVES = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def seed_step(scenario, terrain, cells_across: int = CELLS_ACROSS,
              max_cells: int = SEED_MAX_CELLS) -> float:
    """The graph's cell (km): `cells_across` cells along S-T, no finer than the DEM's, and
    coarser where the bounds would hold more than `max_cells` of them."""
    (x0, y0), (x1, y1) = scenario.bounds
    start, goal = np.array(scenario.start, float), np.array(scenario.goal, float)
    step = max(float(np.linalg.norm(goal - start)) / cells_across, terrain.cell_km)
    # The grid has floor(side / step) + 1 nodes a side, so at most (W u + 1)(H u + 1) with
    # u = 1 / step: the largest u that keeps that within max_cells is a quadratic's root.
    w, h = max(x1 - x0, 1e-9), max(y1 - y0, 1e-9)
    u = (-(w + h) + math.sqrt((w + h) ** 2 + 4 * w * h * (max_cells - 1))) / (2 * w * h)
    return max(step, 1.0 / u)


def terrain_seed(scenario, terrain, pieces, clearance, cells_across: int = CELLS_ACROSS,
                 levels: int = LEVELS, max_cells: int = SEED_MAX_CELLS) -> np.ndarray | None:
    """(n+1, 2) horizontal track from S to T through flyable (cell, altitude) states, or
    None when the grid has no such path. `cells_across` cells along S-T and `levels`
    altitude levels across the band, at most `max_cells` cells (`seed_step`)."""
    from scipy.sparse.csgraph import dijkstra

    alt = scenario.altitude
    start, goal = np.array(scenario.start, float), np.array(scenario.goal, float)
    (x0, y0), (x1, y1) = scenario.bounds
    step = seed_step(scenario, terrain, cells_across, max_cells)
    xs, ys = np.arange(x0, x1 + 1e-9, step), np.arange(y0, y1 + 1e-9, step)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    free = np.ones(len(pts), bool)
    if len(pieces):
        free = points_clear(pts, pieces, clearance + step / 2)
    lo_z, hi_z = _cell_band(scenario, terrain, xs, ys, step)
    level = min(alt.max_agl - alt.min_agl, 400.0) / levels
    base = float(lo_z[free].min()) if free.any() else 0.0
    count = int(math.ceil((float(hi_z.max()) - base) / level)) + 1
    z = base + level * np.arange(count)
    valid = free[:, None] & (z[None, :] >= lo_z[:, None]) & (z[None, :] <= hi_z[:, None])
    ids = np.full(valid.shape, -1, np.int64)
    ids[valid] = np.arange(int(valid.sum()))
    graph = _graph(alt, ids, valid, gx.shape, step, level, count)
    if graph is None:
        return None
    zs, zt = end_heights(scenario, terrain)

    def state(p: np.ndarray, height: float) -> int:
        c = int(np.argmin(np.where(valid.any(axis=1), np.linalg.norm(pts - p, axis=1), np.inf)))
        k = int(np.argmin(np.where(valid[c], np.abs(z - height), np.inf)))
        return int(ids[c, k])

    s_id, t_id = state(start, zs), state(goal, zt)
    if s_id < 0 or t_id < 0:
        return None
    dist, pred = dijkstra(graph, indices=s_id, return_predecessors=True)
    if not np.isfinite(dist[t_id]):
        return None
    cell_of = np.nonzero(valid)[0]  # state id -> cell
    path = [t_id]
    while path[-1] != s_id:
        path.append(int(pred[path[-1]]))
    poly = np.vstack([start, pts[cell_of[path[::-1]]], goal])
    return resample(poly, scenario.planner.segments)


def _cell_band(scenario, terrain, xs: np.ndarray, ys: np.ndarray, step: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) altitude of a state in each cell (flattened row by row): over its
    whole footprint (half a step round its centre) in the band, and hidden under every
    line-of-sight radar's ceiling."""
    alt = scenario.altitude
    ny, nx = len(ys), len(xs)
    (x0, y0), _ = scenario.bounds
    # The terrain over each cell's footprint, sampled on a grid ~4x finer, then the max / min
    # over the footprint.
    fine = 4
    fx = np.linspace(x0 - step / 2, xs[-1] + step / 2, nx * fine + 1)
    fy = np.linspace(y0 - step / 2, ys[-1] + step / 2, ny * fine + 1)
    fgx, fgy = np.meshgrid(np.clip(fx, *terrain.extent[0::2]), np.clip(fy, *terrain.extent[1::2]))
    hf = _footprint_heights(terrain, fgx, fgy)

    def over_cells(values: np.ndarray, reduce) -> np.ndarray:
        # Cell (i, j)'s footprint is rows 4i..4i+4, columns 4j..4j+4 of the fine grid (a
        # window view: no copy, and no scipy.ndimage import, which costs more than the seed).
        windows = np.lib.stride_tricks.sliding_window_view(values, (fine + 1, fine + 1))[::fine, ::fine]
        return reduce(windows, axis=(-1, -2))[:ny, :nx].ravel()

    lo_z, hi_z = over_cells(hf, np.max) + alt.min_agl, over_cells(hf, np.min) + alt.max_agl
    masking = ceilings_of(scenario, terrain)
    if masking is not None:  # hidden states only: under every LOS radar's ceiling over the cell
        ceiling = masking.at(np.stack([fgx, fgy], axis=-1).reshape(-1, 2)).reshape(hf.shape)
        hi_z = np.minimum(hi_z, over_cells(ceiling, np.min) - HIDDEN_MARGIN_M)
    return lo_z, hi_z


#: Fine grids whose heights a terrain keeps (the masked seed and the one round the discs ask
#: the same grid; a Planner re-planning asks it again): each a few MB.
FOOTPRINTS_KEPT = 4


def _footprint_heights(terrain, fgx: np.ndarray, fgy: np.ndarray) -> np.ndarray:
    """The terrain's heights on a fine grid (read-only), kept on the terrain for the next
    seed that asks the same grid."""
    key = (fgx[0].tobytes(), fgy[:, 0].tobytes())
    kept = terrain.__dict__.setdefault("_footprints_kept", {})
    if key not in kept:
        if len(kept) >= FOOTPRINTS_KEPT:
            kept.pop(next(iter(kept)))
        hf = terrain.height(np.stack([fgx, fgy], axis=-1))
        hf.setflags(write=False)
        kept[key] = hf
    return kept[key]


def _graph(alt, ids: np.ndarray, valid: np.ndarray, shape: tuple[int, int], step: float,
           level: float, count: int):
    """The state graph: an edge joins neighbouring cells' states whose climb or descent is
    within the limits, weighted by its 3-D length (km); None without states or edges."""
    from scipy.sparse import csr_matrix

    ny, nx = shape
    up = math.tan(math.radians(min(alt.climb_limit_deg, 89.0)))
    down = math.tan(math.radians(min(alt.descent_limit_deg, 89.0)))
    index = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, costs = [], [], []
    flyable = valid.any(axis=1)  # cells with at least one state: the only ones with edges
    for di, dj in MOVES:
        a = index[max(0, -di):ny - max(0, di), max(0, -dj):nx - max(0, dj)].ravel()
        b = a + di * nx + dj
        keep = flyable[a] & flyable[b]
        ids_a, ids_b = ids[a[keep]], ids[b[keep]]
        length = step * math.hypot(di, dj)
        # A steep limit (a multicopter's 90 degrees) reaches every level: no further.
        reach_up = min(int(math.floor(up * length * 1000.0 / level)), count - 1)
        reach_down = min(int(math.floor(down * length * 1000.0 / level)), count - 1)
        for dk in range(-reach_down, reach_up + 1):
            lo, hi = max(0, -dk), count - max(0, dk)
            src, dst = ids_a[:, lo:hi], ids_b[:, lo + dk:hi + dk]
            ok = (src >= 0) & (dst >= 0)
            rows.append(src[ok])
            cols.append(dst[ok])
            costs.append(np.full(int(ok.sum()), math.hypot(length, dk * level / 1000.0)))
    states = int(valid.sum())
    if not states or not rows:
        return None
    return csr_matrix((np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(states, states))
