"""A DEM's files: one file, a folder of tiles or a list of them; their digest and name."""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path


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
