"""A gate through the line-of-sight radars' viewsheds (SPEC §8, `max_seen_km > 0`): where
the viewshed zones (geometry/masking.py) close every hidden way from S to T and the track
may be seen, the least-exposed way is found on a grid and cut through them, and is one more
start. The profile then flies the ground no height hides without holding the ceiling there
(refine/profile.py), and the audit counts what is seen against max_seen_km."""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely

from ..earth.terrain import terrain_of
from ..geometry.masking import simple_parts
from ..geometry.shapes import obstacle_pieces, points_clear
from ..geometry.simplify import simplified
from ..model.scenario import Scenario
from .bound import lower_bound

#: Each km the least-exposed route flies through a viewshed counts as this many km flown.
EXPOSURE_WEIGHT = 50.0
#: The route's grid has about this many nodes on its longer side (or the DEM's cell).
ROUTE_NODES = 300


def open_gates(scenario: Scenario, work: Scenario) -> tuple[Scenario, np.ndarray | None, str]:
    """Where max_seen_km > 0 lets the track be seen and the viewshed zones of `work`
    (for_planning's) close every way from S to T: the least-exposed way (a shortest path on a
    grid clear of the other obstacles by the margin, each km inside a viewshed counting
    EXPOSURE_WEIGHT km), `work` with a gate cut through the viewsheds along its seen parts,
    and a note; else (work, None, ""). The profile then flies the gate as low as the band
    lets it (refine/profile.py), and the audit counts what is seen against max_seen_km."""
    c = scenario.constraints
    views = [z for z in work.zones if z.kind == "viewshed"]
    if c.max_seen_km <= 0 or not views or not scenario.three_d:
        return work, None, ""

    if np.isfinite(lower_bound(simplified(work, "plan")).length):
        return work, None, ""  # a way round the viewsheds exists
    seen = shapely.union_all([shapely.Polygon(z.polygon) for z in views])
    route = _least_exposed(scenario, seen)
    if route is None:
        return work, None, ""
    line = shapely.LineString(route)
    exposed = line.intersection(seen).length
    gate = line.intersection(seen).buffer(max(c.clearance_margin, 0.0) + 2 * _step(scenario))
    zones = [z for z in work.zones if z.kind != "viewshed"]
    cell = _step(scenario) / 2  # the gate is 2 steps wider than the margin each side
    for z in views:
        rest = shapely.Polygon(z.polygon).difference(gate)
        if rest.is_empty:
            continue
        for k, part in enumerate(simple_parts(rest, cell), start=1):
            part = part.difference(gate)  # simple_parts grows by half a cell: the gate stays cut
            for piece in getattr(part, "geoms", [part]):
                if piece.geom_type != "Polygon" or piece.is_empty or piece.area <= 0:
                    continue
                ring = [(float(x), float(y)) for x, y in list(piece.exterior.coords)[:-1]]
                if len(ring) >= 3:
                    zones.append(dataclasses.replace(z, name=f"{z.name} {k}",
                                                     polygon=tuple(ring)))
    note = (f"The line-of-sight radars' viewsheds close every hidden way from S to T; "
            f"max_seen_km = {c.max_seen_km:g} lets the track be seen, so a gate is opened "
            f"along the least-exposed way (about {exposed:.2f} km inside the viewsheds at "
            f"{scenario.altitude.min_agl:g} m plus the headroom).")
    return dataclasses.replace(work, zones=tuple(zones)), route, note


def _step(scenario: Scenario) -> float:
    (x0, y0), (x1, y1) = scenario.bounds
    return max(terrain_of(scenario).cell_km, max(x1 - x0, y1 - y0) / ROUTE_NODES)


def _least_exposed(scenario: Scenario, seen) -> np.ndarray | None:
    """S -> T (k, 2) on an 8-connected grid clear of the scenario's obstacles by the margin,
    each edge weighted by its length times 1 + EXPOSURE_WEIGHT x its share inside `seen`;
    None where the grid has no way."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    (x0, y0), (x1, y1) = scenario.bounds
    h = _step(scenario)
    xs, ys = np.arange(x0, x1 + h / 2, h), np.arange(y0, y1 + h / 2, h)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    margin = max(scenario.constraints.clearance_margin, 0.0)
    ok = points_clear(pts, obstacle_pieces(scenario), margin)
    inside = shapely.contains_xy(seen, pts[:, 0], pts[:, 1]).astype(float)
    ny, nx = gx.shape
    index = np.arange(len(pts)).reshape(ny, nx)
    rows, cols, weights = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        b = index[max(0, di):ny + min(0, di) or None, max(0, dj):nx + min(0, dj) or None].ravel()
        a = index[max(0, -di):ny - max(0, di) or None, max(0, -dj):nx - max(0, dj) or None].ravel()
        keep = ok[a] & ok[b]
        a, b = a[keep], b[keep]
        length = h * float(np.hypot(di, dj))
        w = length * (1.0 + EXPOSURE_WEIGHT * (inside[a] + inside[b]) / 2)
        rows += [a, b]
        cols += [b, a]
        weights += [w, w]
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(len(pts), len(pts))).tocsr()
    ends = []
    for p in (scenario.start, scenario.goal):
        d = np.hypot(*(pts - np.asarray(p, float)).T)
        d[~ok] = np.inf
        ends.append(int(np.argmin(d)))
    dist, pred = dijkstra(graph, indices=ends[0], return_predecessors=True)
    if not np.isfinite(dist[ends[1]]):
        return None
    path, k = [], ends[1]
    while k != ends[0] and k >= 0:
        path.append(pts[k])
        k = pred[k]
    path.append(pts[ends[0]])
    route = np.vstack([np.asarray(scenario.start, float), *path[::-1],
                       np.asarray(scenario.goal, float)])
    simple = shapely.LineString(route).simplify(h / 2)
    return np.asarray(simple.coords)
