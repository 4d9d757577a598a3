"""Pixels of the SPSO DEM (MATLAB's 1-based x = column, y = row, at pixel centres) to and from
the scenario's local frame, through the GeoTIFF's EPSG:28348 (MGA zone 48) transform."""

from __future__ import annotations

import functools

import numpy as np

from ...earth.frame import to_geodetic, to_local
from .cost import my_cost

#: The GeoTIFF's top-left corner (m, EPSG:28348) and pixel size (m).
EASTING0, NORTHING0, PIXEL = 566710.0, 8842640.0, 5.0
CRS = 28348


@functools.lru_cache(maxsize=1)
def _transformers():
    """Both transformers, built once: pyproj's from_crs costs ~60 ms each."""
    from pyproj import Transformer

    return (Transformer.from_crs(CRS, 4326, always_xy=True),
            Transformer.from_crs(4326, CRS, always_xy=True))


def pixels_to_local(x: np.ndarray, y: np.ndarray, origin) -> np.ndarray:
    to_ll, _ = _transformers()
    lon, lat = to_ll.transform(EASTING0 + (np.asarray(x, float) - 0.5) * PIXEL,
                               NORTHING0 - (np.asarray(y, float) - 0.5) * PIXEL)
    return to_local(lat, lon, origin)


def local_to_pixels(xy_km: np.ndarray, origin) -> tuple[np.ndarray, np.ndarray]:
    _, to_mga = _transformers()
    lat, lon = to_geodetic(np.asarray(xy_km, float)[:, :2], origin)
    e, n = to_mga.transform(lon, lat)
    return (np.asarray(e) - EASTING0) / PIXEL + 0.5, (NORTHING0 - np.asarray(n)) / PIXEL + 0.5


def track_cost(model, nodes: np.ndarray, origin) -> float:
    """MyCost of a planned 3-D track (x, y km; z m AMSL) with S and T as its ends: its
    interior nodes in pixels, heights above MyCost's terrain at each node."""
    x, y = local_to_pixels(nodes, origin)
    z = np.asarray(nodes, float)[:, 2] - model.ground(x, y)
    return float(my_cost(model, x[None, 1:-1], y[None, 1:-1], z[None, 1:-1])[0])
