"""A DEM's files: one file, a folder of tiles or a list of them; their digest and name."""

from __future__ import annotations

import hashlib
import math
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from ...errors import InputError
from ..frame import to_geodetic


@lru_cache(maxsize=16)
def _digest(path: str, stamp: tuple[int, int]) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


#: What a DEM tile's file name ends with (a folder's other files are not tiles).
DEM_SUFFIXES = (".tif", ".tiff", ".hgt", ".npz")
#: Tiles a DEM may list (a folder may hold more: only those under the bounds are read).
MAX_TILES = 400


def dem_files(dem: str | Path | tuple) -> tuple[Path, ...]:
    """The files of a DEM: the file itself, a folder's tiles (by name), or the listed tiles."""
    if isinstance(dem, (tuple, list)):
        return tuple(Path(p) for p in dem)
    p = Path(dem)
    if p.is_dir():
        return tuple(sorted(f for f in p.iterdir() if f.is_file()
                            and f.suffix.lower() in DEM_SUFFIXES))
    return (p,)


def dem_digest(path: str | Path | tuple) -> str:
    """SHA-256 of a DEM file's bytes (cached while the file is unchanged); of tiles, the
    SHA-256 of their names and digests, one a line, so that any tile changed changes it."""
    files = dem_files(path)
    digests = []
    for f in files:
        st = f.stat()
        digests.append(_digest(str(f), (st.st_mtime_ns, st.st_size)))
    if isinstance(path, (tuple, list)) or Path(path).is_dir():
        lines = "".join(f"{f.name} {d}\n" for f, d in zip(files, digests))
        return hashlib.sha256(lines.encode()).hexdigest()
    return digests[0]


def dem_name(dem: str | tuple) -> str:
    """How a report names a DEM: its file name, or its tiles and where they are."""
    files = dem_files(dem)
    if isinstance(dem, str) and not Path(dem).is_dir():
        return Path(dem).name
    where = f"{Path(dem).name}/" if isinstance(dem, str) else "listed"
    return f"{len(files)} tiles {where}: " + ", ".join(f.name for f in files[:6]) + \
        (", ..." if len(files) > 6 else "")


#: `[terrain] dem = "auto"`: SRTM tiles by name from this folder (a local tile cache).
DEM_DIR_ENV = "HYBRID_PLANNER_DEM_DIR"
#: The bounds' edges are sampled this often (km) to find the tiles under them.
AUTO_EDGE_STEP_KM = 0.05


def srtm_name(lat: float, lon: float) -> str:
    """The SRTM tile that holds (lat, lon), named by its south-west corner."""
    south, west = math.floor(lat), math.floor(lon)
    return (f"{'N' if south >= 0 else 'S'}{abs(south):02d}"
            f"{'E' if west >= 0 else 'W'}{abs(west):03d}.hgt")


def tiles_under(bounds, origin) -> list[str]:
    """The SRTM tile names under a local box (km): those holding a point of its edges (every
    AUTO_EDGE_STEP_KM) or of a grid over it finer than a tile."""
    (x0, y0), (x1, y1) = bounds
    n = [max(int(np.ceil(side / AUTO_EDGE_STEP_KM)), 1) + 1 for side in (x1 - x0, y1 - y0)]
    xs, ys = np.linspace(x0, x1, n[0]), np.linspace(y0, y1, n[1])
    edges = np.vstack([np.column_stack([xs, np.full_like(xs, y0)]),
                       np.column_stack([xs, np.full_like(xs, y1)]),
                       np.column_stack([np.full_like(ys, x0), ys]),
                       np.column_stack([np.full_like(ys, x1), ys])])
    inner = np.stack(np.meshgrid(np.linspace(x0, x1, 64), np.linspace(y0, y1, 64)), -1).reshape(-1, 2)
    lat, lon = to_geodetic(np.vstack([edges, inner]), origin)
    lon = (lon + 180.0) % 360.0 - 180.0
    return sorted({srtm_name(a, b) for a, b in zip(lat, lon)})


def auto_tiles(folder: Path, names: list[str]) -> tuple[list[Path], list[str]]:
    """(the tiles found in the cache folder, the names missing), case-insensitively."""
    held = {f.name.upper(): f for f in folder.iterdir() if f.is_file()} if folder.is_dir() else {}
    found = [held[n.upper()] for n in names if n.upper() in held]
    return found, [n for n in names if n.upper() not in held]


def auto_dem(source: str, origin, bounds, field: str = "terrain.dem") -> list[Path]:
    """`dem = "auto"`: the SRTM tiles under the bounds from the tile cache ($DEM_DIR_ENV);
    InputError naming the tiles that are not there."""
    cache = os.environ.get(DEM_DIR_ENV, "")
    if not cache:
        raise InputError(source, field, f"'auto' reads SRTM tiles from the folder "
                         f"${DEM_DIR_ENV} names, and it is not set")
    names = tiles_under(bounds, origin)
    found, missing = auto_tiles(Path(cache), names)
    if missing:
        one = len(missing) == 1
        raise InputError(source, field, f"'auto': {', '.join(missing[:8])}"
                         f"{', ...' if len(missing) > 8 else ''} under the bounds "
                         f"{'is' if one else 'are'} not in {cache} (${DEM_DIR_ENV}): add "
                         f"{'it' if one else 'them'}")
    return found
