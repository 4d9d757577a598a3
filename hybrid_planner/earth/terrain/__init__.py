"""Terrain for 3-D scenarios (SPEC §6): the DEM's own surface and what stages ask of it."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from ..frame import Origin
from .dem import load_terrain
from .files import dem_files
from .source import DemSurface
from .surface import Band, Surface, Terrain

__all__ = ["Band", "DemSurface", "Surface", "Terrain", "end_heights", "terrain_of"]


def terrain_of(scenario) -> DemSurface:
    """The DEM's own surface under the scenario's bounds (read once per DEM file, bounds and
    origin); its `grid` is the searches' local copy."""
    if scenario.terrain is None or scenario.geo is None:
        raise ValueError(f"scenario {scenario.name!r} has no [terrain] (and [geo] origin)")

    dem = scenario.terrain.dem
    key = tuple((str(f), f.stat().st_mtime_ns, f.stat().st_size) if f.is_file() else (str(f),)
                for f in dem_files(dem))
    return _load(dem if isinstance(dem, tuple) else str(Path(dem)), key, scenario.bounds,
                 tuple(scenario.geo.origin), scenario.terrain.fill_voids)


@lru_cache(maxsize=8)
def _load(path: str, stamp, bounds, origin, fill_voids: bool = False) -> DemSurface:
    return load_terrain(path, bounds, Origin(*origin), fill_voids=fill_voids)


def end_heights(scenario, terrain) -> tuple[float, float]:
    """z of S and T (m AMSL): their terrain plus start_agl / goal_agl, kept inside the band by
    the surface's error bound (a DEM's is a millimetre or so), so that an end given at the
    band's very edge holds it over the DEM itself; the audit judges the ends within 0.1 m."""
    alt = scenario.altitude
    hs, ht = terrain.height(np.array([scenario.start, scenario.goal], float))
    e = min(getattr(terrain, "error_m", 0.0), (alt.max_agl - alt.min_agl) / 4)

    def inside(agl: float) -> float:
        return min(max(agl, alt.min_agl + e), alt.max_agl - e)

    return float(hs) + inside(alt.start_height), float(ht) + inside(alt.goal_height)
