"""A DEM window larger than memory (issue 25: "a large window is tiled, never thinned"): a 1 m
UTM GeoTIFF of N x N pixels (default 9,000: 81 M pixels, twice the in-memory limit) read under
bounds that cover it, on disk strip by strip, against the same file read into memory (the peer,
the limit lifted) in the same process. Prints load time, anonymous resident memory after the
load (RssAnon: the mapped file's pages are the page cache's, not the process's), and the exact
band of 200 random 1 km segments, for both, with their ratios; and checks that both give the
same heights. GDAL's own block cache (GDAL_CACHEMAX, 5% of RAM by default) is anonymous memory
too: run with GDAL_CACHEMAX=64 to see the window's share alone.
Usage: python benchmarks/bench_big_window.py [N]
"""

from __future__ import annotations

import gc
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from hybrid_planner.earth.frame import Origin
from hybrid_planner.earth.terrain import window
from hybrid_planner.earth.terrain.dem import load_terrain

ORIGIN = Origin(46.5, 7.5, 0.0)


def rss_anon_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("RssAnon:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def write_dem(path: Path, n: int) -> None:
    import rasterio
    from pyproj import Transformer
    from rasterio.transform import from_origin

    e0, n0 = Transformer.from_crs(4326, 32632, always_xy=True).transform(7.5, 46.5)
    t = from_origin(e0 - n / 2, n0 + n / 2, 1.0, 1.0)
    with rasterio.open(path, "w", driver="GTiff", height=n, width=n, count=1, dtype="int16",
                       crs="EPSG:32632", transform=t, tiled=True, blockxsize=512,
                       blockysize=512, compress="deflate") as dst:
        for r0 in range(0, n, 512):
            r1 = min(r0 + 512, n)
            y, x = np.mgrid[r0:r1, 0:n]
            block = 800 + 300 * np.sin(x / 701.0) * np.cos(y / 523.0) + 20 * np.sin(x / 9.0)
            dst.write(block.astype("int16"), 1, window=rasterio.windows.Window(0, r0, n, r1 - r0))


def measure(path: Path, bounds, segments) -> tuple[float, float, float, object]:
    gc.collect()
    before = rss_anon_mb()
    t0 = time.perf_counter()
    surface = load_terrain(path, bounds, ORIGIN)
    load_s = time.perf_counter() - t0
    memory = rss_anon_mb() - before
    t0 = time.perf_counter()
    lows = [surface.band(p, q).lowest for p, q in segments]
    band_s = time.perf_counter() - t0
    return load_s, memory, band_s, (surface, lows)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 9000
    half = (n / 2 - 200) / 1000  # km, inside the pixel centres (UTM is turned ~1.1 deg here)
    bounds = [[-half, -half], [half, half]]
    rng = np.random.default_rng(0)
    a = rng.uniform(-half + 1, half - 1, size=(200, 2))
    ang = rng.uniform(0, 2 * np.pi, 200)
    b = a + np.column_stack([np.cos(ang), np.sin(ang)])
    segments = [(np.r_[p, 2000.0], np.r_[q, 2000.0]) for p, q in zip(a, b)]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "big.tif"
        write_dem(path, n)
        print(f"DEM {n:,} x {n:,} px of 1 m ({n * n / 1e6:.0f} M px); in-memory limit "
              f"{window.IN_MEMORY_PX / 1e6:.0f} M px")
        disk = measure(path, bounds, segments)
        limit = window.IN_MEMORY_PX
        window.IN_MEMORY_PX = 10**12
        try:
            memory = measure(path, bounds, segments)
        finally:
            window.IN_MEMORY_PX = limit
    s_disk, s_mem = disk[3][0], memory[3][0]
    same = np.array_equal(s_disk.heights, s_mem.heights) and disk[3][1] == memory[3][1]
    print(f"window {s_disk.heights.shape[0]:,} x {s_disk.heights.shape[1]:,} px; on disk: "
          f"{'held on disk' in s_disk.describe}; same heights and bands: {same}")
    print(f"{'':12}{'load s':>9}{'RssAnon MB':>12}{'200 bands s':>13}")
    for name, m in (("on disk", disk), ("in memory", memory)):
        print(f"{name:12}{m[0]:9.2f}{m[1]:12.0f}{m[2]:13.3f}")
    print(f"ratios disk / memory: load {disk[0] / memory[0]:.2f}x, memory "
          f"{disk[1] / max(memory[1], 1):.2f}x, bands {disk[2] / memory[2]:.2f}x")


if __name__ == "__main__":
    main()
