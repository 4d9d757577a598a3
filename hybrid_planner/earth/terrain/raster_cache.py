"""Ceiling rasters kept on disk between processes (issue 28: "cached per scenario by content
hash"): a plan, each export and each batch worker ask the same radars' rasters again.

A raster is filed under the SHA-256 of everything it is computed from: the DEM's bytes (its
digest), whether voids were filled, the local frame's origin, the bounds, each radar (name,
centre, antenna height, range), the refraction factor, the margin, the extent, the DEM's cell
and the source of the code that computes it (terrain/los.py), so a changed input or a
changed algorithm is a new file, never a stale one. The folder is `$HYBRID_PLANNER_CACHE`,
else `$XDG_CACHE_HOME/hybrid_planner` (`~/.cache/hybrid_planner`); `HYBRID_PLANNER_CACHE=off`
turns it off. A file that cannot
be read or does not fit is computed again; one that cannot be written is left out: it is a
cache, and the raster only guides (the audit proves what is seen).
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from functools import lru_cache
from pathlib import Path

import numpy as np

from . import los
from .files import dem_digest
from .los import DEFAULT_K, CeilingRaster, ceiling_raster, radars_of

#: The environment variable naming the cache folder ("off": no cache).
ENV = "HYBRID_PLANNER_CACHE"


def cache_root() -> Path | None:
    value = os.environ.get(ENV, "").strip()
    if value.lower() == "off":
        return None
    if value:
        return Path(value)
    base = os.environ.get("XDG_CACHE_HOME", "").strip()
    return (Path(base) if base else Path.home() / ".cache") / "hybrid_planner"


@lru_cache(maxsize=1)
def _code_digest() -> str:
    return hashlib.sha256(Path(los.__file__).read_bytes()).hexdigest()


def _key(scenario, terrain, radars, k: float, margin: float, extent) -> str:
    spec = {"code": _code_digest(), "dem": dem_digest(scenario.terrain.dem),
            "fill_voids": bool(scenario.terrain.fill_voids), "origin": list(scenario.geo.origin),
            "bounds": [list(p) for p in scenario.bounds],
            "radars": [[r.name, list(r.center), r.antenna_z, r.range_km] for r in radars],
            "k": k, "margin": margin, "extent": list(extent), "cell": terrain.cell_km}
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()


def ceiling_raster_of(scenario, terrain, radars, k: float, margin: float, extent):
    """`los.ceiling_raster(terrain, radars, k, margin, extent=extent)`, from the disk cache
    where an equal one was filed, else computed and filed."""
    root = cache_root()
    path = None
    if root is not None and scenario.terrain is not None and scenario.geo is not None:
        path = root / "ceilings" / f"{_key(scenario, terrain, radars, k, margin, extent)}.npz"
        kept = _read(path, CeilingRaster)
        if kept is not None:
            return kept
    raster = ceiling_raster(terrain, radars, k, margin, extent=extent)
    if path is not None:
        _write(path, raster)
    return raster


def _read(path: Path, cls):
    try:
        with np.load(path, allow_pickle=False) as f:
            values = np.array(f["values"], dtype=float)
            x0, y0, step = (float(f[name]) for name in ("x0", "y0", "step"))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None  # missing, half-written by a process that died, or not ours
    if values.ndim != 2 or min(values.shape) < 1 or not np.isfinite(values).all() or step <= 0:
        return None
    return cls(x0, y0, step, values)


def _write(path: Path, raster) -> None:
    tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            np.savez(fh, values=raster.values, x0=raster.x0, y0=raster.y0, step=raster.step)
        os.replace(tmp, path)  # whole or not at all, whoever reads it meanwhile
    except OSError:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass


#: This process's rasters, by terrain, radars, k, margin and bounds.
_RASTERS: dict = {}


def ceilings_of(scenario, terrain):
    """The lowest masking ceiling (a los.CeilingRaster) of the scenario's LOS radars over its
    bounds, less its los_margin_m, on the DEM's cell: computed once per terrain, radars, k,
    margin and bounds in a process, and kept on disk between processes; None without LOS
    radars."""
    radars = radars_of(scenario, terrain)
    if not radars:
        return None
    k = scenario.terrain.refraction_k or DEFAULT_K
    margin = scenario.constraints.los_margin_m
    (x0, y0), (x1, y1) = scenario.bounds
    key = (id(terrain), radars, k, margin, (x0, y0, x1, y1))
    hit = _RASTERS.get(key)
    if hit is not None and hit[0] is terrain:
        return hit[1]
    if len(_RASTERS) > 16:
        _RASTERS.clear()
    raster = ceiling_raster_of(scenario, terrain, radars, k, margin, (x0, y0, x1, y1))
    _RASTERS[key] = (terrain, raster)
    return raster
