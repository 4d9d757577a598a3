"""The local frame: x east, y north (km) of a geographic origin, to and from WGS84.

Local points are the azimuthal-equidistant projection (pyproj, PROJ's `aeqd` on the WGS84
ellipsoid) centred on the origin: distances and bearings from the origin are exact, and the
scale along other directions grows slowly with the distance from it (0.04% at 300 km, 0.4%
at 1,000 km). A scenario drawn in local km (the paper's) is defined by this frame; airspace
imported from lon/lat files is projected about its own centre, where the frame is nearly
exact, and circles are grown by the scale there so that the ground circle stays inside
(`ground_radius_km`). `check_frame` refuses points whose round trip does not come back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import InputError

#: A local point's round trip through lat/lon must come back within this (km): 0.1 mm.
ROUND_TRIP_KM = 1e-7
#: Mean Earth radius, km (for the projection's scale bound only).
EARTH_RADIUS_KM = 6371.0088


@dataclass(frozen=True)
class Origin:
    lat: float
    lon: float
    alt: float
    """Altitude of the local origin (and of home, S), metres above the ellipsoid."""


@lru_cache(maxsize=32)
def _aeqd(lat: float, lon: float):
    from pyproj import CRS

    return CRS.from_proj4(f"+proj=aeqd +lat_0={lat!r} +lon_0={lon!r} +datum=WGS84 +units=m +no_defs")


def local_crs(origin: Origin):
    """The local frame as a pyproj CRS (metres)."""
    return _aeqd(float(origin.lat), float(origin.lon))


@lru_cache(maxsize=32)
def _transformer(lat: float, lon: float):
    from pyproj import CRS, Transformer

    return Transformer.from_crs(CRS.from_epsg(4326), _aeqd(lat, lon), always_xy=True)


def to_geodetic(xy_km: np.ndarray, origin: Origin) -> tuple[np.ndarray, np.ndarray]:
    xy = np.asarray(xy_km, float).reshape(-1, 2) * 1000.0
    lon, lat = _transformer(origin.lat, origin.lon).transform(xy[:, 0], xy[:, 1],
                                                              direction="INVERSE")
    return np.atleast_1d(np.asarray(lat, float)), np.atleast_1d(np.asarray(lon, float))


def to_local(lat: np.ndarray, lon: np.ndarray, origin: Origin) -> np.ndarray:
    """Inverse of to_geodetic: local km of lat/lon positions."""
    lat, lon = np.atleast_1d(np.asarray(lat, float)), np.atleast_1d(np.asarray(lon, float))
    x, y = _transformer(origin.lat, origin.lon).transform(lon, lat)
    return np.column_stack([x, y]) / 1000.0


def scale_bound(distance_km: float) -> float:
    """Largest scale factor of the frame within this distance of the origin (>= 1): the
    azimuthal scale (rho/R) / sin(rho/R) of the projection on the sphere."""
    u = min(distance_km / EARTH_RADIUS_KM, math.pi * 0.999)
    return u / math.sin(u) if u > 1e-9 else 1.0


def ground_radius_km(center_km: np.ndarray, radius_m: float) -> float:
    """Local radius that contains a ground circle of `radius_m` about a local centre: the
    ground circle maps to an oval up to scale_bound times wider, so grow it by that (plus the
    ellipsoid's flattening, 0.34%, as a margin on the spherical formula's excess)."""
    r = radius_m / 1000.0
    k = scale_bound(float(np.linalg.norm(center_km)) + r)
    return r * (1.0 + (k - 1.0) * 1.0034)


def ground_radius_m(center_km: np.ndarray, radius_km: float) -> float:
    """Inverse of ground_radius_km: the ground circle (metres) a local disc stands for, which
    lies inside the disc's ground image (exports use it: a fence the planned track clears)."""
    r = radius_km
    for _ in range(8):  # fixed point: k barely depends on r
        k = scale_bound(float(np.linalg.norm(center_km)) + r)
        r = radius_km / (1.0 + (k - 1.0) * 1.0034)
    return r * 1000.0


def check_frame(points_km: np.ndarray, origin: Origin, source: str, field: str = "bounds") -> None:
    """Refuse points the local frame cannot place on the globe one-to-one."""
    pts = np.asarray(points_km, float).reshape(-1, 2)
    lat, lon = to_geodetic(pts, origin)
    back = to_local(lat, lon, origin)
    err = np.linalg.norm(back - pts, axis=1)
    bad = int(np.argmax(err))
    if not (np.all(np.isfinite(err)) and err[bad] <= ROUND_TRIP_KM):
        far = float(np.linalg.norm(pts, axis=1).max())
        raise InputError(source, field, f"reaches {far:,.0f} km from the geographic origin: "
                         "too large for the local frame (points there do not map back "
                         "one-to-one); split the mission or move the origin")


def parse_origin(text: str) -> Origin:
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise InputError("--origin", "", f"must be LAT,LON,ALT, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180) or not math.isfinite(alt):
        raise InputError("--origin", "", f"latitude/longitude out of range in {text!r}")
    return Origin(lat, lon, alt)
