"""An independent reference for the terrain under a track: the DEM read whole by rasterio,
placed by its own geotransform and CRS (pyproj straight from the file's WKT), and its bilinear
surface over pixel centres (SPEC §6) sampled by brute force every metre along each segment.

Nothing here is shared with `hybrid_planner.terrain`: the local frame is PROJ's aeqd written
out again, the scale, offset and mask are rasterio's own, and the bilinear interpolation is
written out separately.
"""

from __future__ import annotations

import numpy as np


class SourceSurface:
    def __init__(self, path, origin_lat: float, origin_lon: float) -> None:
        import rasterio
        from pyproj import CRS, Transformer

        with rasterio.open(path) as ds:
            a = ds.read(1, masked=True).astype(float)
            scale = ds.scales[0] if ds.scales and ds.scales[0] is not None else 1.0
            offset = ds.offsets[0] if ds.offsets and ds.offsets[0] is not None else 0.0
            self.heights = np.ma.filled(a * scale + offset, np.nan)
            self.inverse = ~ds.transform
            dem_crs = CRS.from_wkt(ds.crs.to_wkt())
        aeqd = CRS.from_proj4(f"+proj=aeqd +lat_0={origin_lat!r} +lon_0={origin_lon!r} "
                              "+datum=WGS84 +units=m +no_defs")
        self.to_dem = Transformer.from_crs(aeqd, dem_crs, always_xy=True)

    def pixels(self, xy_km: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xy = np.asarray(xy_km, float).reshape(-1, 2) * 1000.0
        x, y = self.to_dem.transform(xy[:, 0], xy[:, 1])
        inv = self.inverse
        col = inv.a * np.asarray(x) + inv.b * np.asarray(y) + inv.c - 0.5
        row = inv.d * np.asarray(x) + inv.e * np.asarray(y) + inv.f - 0.5
        return col, row

    def height(self, xy_km: np.ndarray) -> np.ndarray:
        col, row = self.pixels(xy_km)
        rows, cols = self.heights.shape
        c0 = np.clip(np.floor(col).astype(int), 0, cols - 2)
        r0 = np.clip(np.floor(row).astype(int), 0, rows - 2)
        u, v = col - c0, row - r0
        h = self.heights
        top = h[r0, c0] + u * (h[r0, c0 + 1] - h[r0, c0])
        bottom = h[r0 + 1, c0] + u * (h[r0 + 1, c0 + 1] - h[r0 + 1, c0])
        return top + v * (bottom - top)

    def agl_range(self, nodes: np.ndarray, step_m: float = 1.0) -> tuple[float, float]:
        """Lowest and highest height above this surface of the 3-D track, sampled every
        `step_m` along every segment (nodes x, y km; z m AMSL)."""
        nodes = np.asarray(nodes, float)
        lo, hi = np.inf, -np.inf
        for p, q in zip(nodes[:-1], nodes[1:]):
            length_m = float(np.hypot(*(q[:2] - p[:2]))) * 1000.0
            t = np.linspace(0.0, 1.0, max(int(np.ceil(length_m / step_m)), 1) + 1)
            pts = p + t[:, None] * (q - p)
            agl = pts[:, 2] - self.height(pts[:, :2])
            lo, hi = min(lo, float(agl.min())), max(hi, float(agl.max()))
        return lo, hi
