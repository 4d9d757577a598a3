"""A track's nodes, as every layer asks for them: the one place that knows their layout.

A flat scenario's track is (k, 2): x, y in local km. Over terrain it is (k, 3): x, y km and z,
the height in metres AMSL (SPEC §6). The audit, the exports, the reports and the figures ask
these functions for the ground track, the heights and the lengths instead of slicing columns.
"""

from __future__ import annotations

import numpy as np

#: Metres to the kilometres of the ground track.
M_PER_KM = 1000.0


def dims(scenario) -> int:
    """The columns of a scenario's track: 3 over terrain, else 2."""
    return 3 if scenario.three_d else 2


def has_heights(nodes: np.ndarray) -> bool:
    return np.shape(nodes)[1] == 3


def ground(nodes: np.ndarray) -> np.ndarray:
    """The ground track, (k, 2) km, contiguous (shapely and the C kernel read it whole)."""
    return np.ascontiguousarray(np.asarray(nodes, float)[:, :2])


def heights(nodes: np.ndarray) -> np.ndarray | None:
    """The heights, m AMSL, or None for a flat track."""
    return np.asarray(nodes, float)[:, 2] if has_heights(nodes) else None


def split(nodes: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(ground track, heights or None)."""
    return ground(nodes), heights(nodes)


def joined(xy: np.ndarray, z: np.ndarray | None) -> np.ndarray:
    """Nodes from a ground track and its heights (None: the flat track itself)."""
    xy = np.asarray(xy, float)
    return xy if z is None else np.column_stack([xy[:, :2], np.asarray(z, float)])


def ground_legs_km(nodes: np.ndarray) -> np.ndarray:
    """Each segment's length over the ground, km."""
    return np.linalg.norm(np.diff(np.asarray(nodes, float)[:, :2], axis=0), axis=1)


def along_km(nodes: np.ndarray) -> np.ndarray:
    """The distance over the ground from the first node to each node, km (k,)."""
    return np.concatenate([[0.0], np.cumsum(ground_legs_km(nodes))])


def lengths_3d(nodes: np.ndarray) -> np.ndarray:
    """Segment lengths, km, of (n+1, 3) nodes (x, y km; z m)."""
    d = np.diff(np.asarray(nodes, float), axis=0)
    return np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (d[:, 2] / M_PER_KM) ** 2)


def legs_km(nodes: np.ndarray) -> np.ndarray:
    """Each segment's length as flown, km: in 3-D with the climb in it."""
    return lengths_3d(nodes) if has_heights(nodes) else ground_legs_km(nodes)


def track_km(nodes: np.ndarray) -> float:
    """The length of a track, km: of (x, y) km nodes, or in 3-D of (x, y km, z m) nodes."""
    return float(legs_km(nodes).sum())
