"""The SPSO repository's scenario (its CreateModel.m): the Christmas Island DEM in pixels."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...errors import InputError

#: Threats [x y z R] in pixels (z is drawn only), start and end [x y z] with z above the
#: terrain, as CreateModel.m sets them.
THREATS = ((400, 500, 100, 80), (600, 200, 150, 70), (500, 350, 150, 80),
           (350, 200, 150, 70), (700, 550, 150, 70), (650, 750, 150, 80))
START, END = (200.0, 100.0, 150.0), (800.0, 800.0, 150.0)
NODES = 10
Z_RANGE = (100.0, 200.0)


@dataclass(frozen=True, eq=False)
class SpsoModel:
    heights: np.ndarray
    """H (rows, cols), m: row 1 is the image's top row; MATLAB's H(y, x) is heights[y-1, x-1]."""
    threats: np.ndarray = field(default_factory=lambda: np.array(THREATS, float))
    start: np.ndarray = field(default_factory=lambda: np.array(START))
    end: np.ndarray = field(default_factory=lambda: np.array(END))
    n: int = NODES
    zmin: float = Z_RANGE[0]
    zmax: float = Z_RANGE[1]

    @property
    def xmax(self) -> int:
        return self.heights.shape[1]

    @property
    def ymax(self) -> int:
        return self.heights.shape[0]

    def ground(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """H(round(y), round(x)) with MATLAB's round (halves away from zero), 1-based."""
        col = np.floor(np.asarray(x) + 0.5).astype(np.int64) - 1
        row = np.floor(np.asarray(y) + 0.5).astype(np.int64) - 1
        return self.heights[np.clip(row, 0, self.ymax - 1), np.clip(col, 0, self.xmax - 1)]


def load_model(path: str | Path) -> SpsoModel:
    """The model over a DEM GeoTIFF read as MATLAB's imread reads it (band 1, raw values),
    negative heights (and the no-data value) set to 0 as CreateModel.m does."""
    import rasterio
    from rasterio.errors import RasterioError

    try:
        with rasterio.open(path) as ds:
            h = ds.read(1).astype(float)
    except (RasterioError, OSError) as exc:
        raise InputError(str(path), "terrain.dem", f"not a readable GeoTIFF ({exc})") from None
    h[~np.isfinite(h) | (h < 0)] = 0.0
    return SpsoModel(heights=h)
