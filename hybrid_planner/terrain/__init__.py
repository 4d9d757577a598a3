"""Terrain for 3-D scenarios (SPEC §6): the DEM in the local frame and what stages ask of it."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from .surface import Band, Terrain

__all__ = ["Band", "Terrain", "end_heights", "terrain_of"]


def terrain_of(scenario) -> Terrain:
    """The scenario's terrain window (read once per DEM file, bounds and origin)."""
    if scenario.terrain is None or scenario.geo is None:
        raise ValueError(f"scenario {scenario.name!r} has no [terrain] (and [geo] origin)")
    p = Path(scenario.terrain.dem)
    stat = p.stat() if p.is_file() else None
    key = (stat.st_mtime_ns, stat.st_size) if stat else None
    return _load(str(p), key, scenario.bounds, tuple(scenario.geo.origin))


@lru_cache(maxsize=8)
def _load(path: str, stamp, bounds, origin) -> Terrain:
    from ..frame import Origin
    from .dem import load_terrain

    return load_terrain(path, bounds, Origin(*origin))


def end_heights(scenario, terrain) -> tuple[float, float]:
    """z of S and T (m AMSL): their terrain plus start_agl / goal_agl."""
    alt = scenario.altitude
    hs, ht = terrain.height(np.array([scenario.start, scenario.goal], float))
    return float(hs) + alt.start_height, float(ht) + alt.goal_height
