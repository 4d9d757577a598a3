"""Write jacksboro.tif from matplotlib's Jacksboro fault sample DEM (USGS, public domain).

    python scenarios/terrain/make_jacksboro.py

The sample (`jacksboro_fault_dem.npz`, shipped with every matplotlib) is 344 x 403 int16
heights (m) on a 3 arc-second lon/lat grid. Its keys `xmin`..`ymax` are the grid's outer
edges, and `ymin` (36.733) is the edge of row 0: row 0 is the northern row (the key names
say min, the numbers say north; (ymin - ymax) / rows equals `dy` exactly, and matplotlib's
own hillshade example draws row 0 at the top). The GeoTIFF states that as a north-up
transform in EPSG:4326, so nothing downstream has to guess.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rasterio
from matplotlib.cbook import get_sample_data
from rasterio.transform import from_origin


def main() -> None:
    dem = get_sample_data("jacksboro_fault_dem.npz")
    z = np.asarray(dem["elevation"], dtype=np.int16)
    rows, cols = z.shape
    west, north = float(dem["xmin"]), float(dem["ymin"])
    dx, dy = float(dem["dx"]), float(dem["dy"])
    assert np.isclose((float(dem["xmax"]) - west) / cols, dx)
    assert np.isclose((north - float(dem["ymax"])) / rows, dy)
    out = Path(__file__).with_name("jacksboro.tif")
    with rasterio.open(out, "w", driver="GTiff", height=rows, width=cols, count=1,
                       dtype="int16", crs="EPSG:4326", transform=from_origin(west, north, dx, dy),
                       compress="deflate", nodata=-32768) as dst:
        dst.write(z, 1)
        dst.update_tags(1, units="m", source="matplotlib sample_data/jacksboro_fault_dem.npz (USGS)")
        dst.set_band_unit(1, "m")
    print(f"wrote {out} ({rows} x {cols}, {z.min()}-{z.max()} m)")


if __name__ == "__main__":
    main()
