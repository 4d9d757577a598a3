"""Reading a track for `audit` and `export`: a result.json stage, a CSV of x,y, or GeoJSON."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .errors import InputError


def _nodes(source: str, field: str, value: object) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(source, field, "must be a list of [x, y] pairs") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 2:
        raise InputError(source, field, "must be a list of at least two [x, y] pairs")
    if not np.isfinite(arr).all():
        raise InputError(source, field, "has a non-finite coordinate")
    return arr


def read_result(path: str | Path) -> dict:
    source = str(path)
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(source, "", "no such file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(source, "", f"is not valid JSON ({exc.__class__.__name__})") from None
    if not isinstance(data, dict):
        raise InputError(source, "", "must be a JSON object")
    return data


def stage_nodes(data: dict, source: str, stage: str) -> np.ndarray:
    stages = data.get("stages")
    if not isinstance(stages, list):
        raise InputError(source, "stages", "is missing: not a result.json")
    for i, st in enumerate(stages):
        if isinstance(st, dict) and st.get("name") == stage:
            return _nodes(source, f"stages[{i}].nodes", st.get("nodes"))
    names = [st.get("name") for st in stages if isinstance(st, dict)]
    raise InputError(source, "stages", f"has no stage {stage!r} (has {', '.join(map(str, names))})")


def read_track(path: str | Path, stage: str = "refined") -> tuple[np.ndarray, dict | None]:
    """Nodes (km) and, for a result.json, the document (it names its scenario)."""
    source = str(path)
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".csv":
        try:
            with p.open(newline="", encoding="utf-8") as fh:
                rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
        except FileNotFoundError:
            raise InputError(source, "", "no such file") from None
        if rows and not _is_number(rows[0][0]):
            rows = rows[1:]  # header
        bad = next((i for i, r in enumerate(rows) if len(r) < 2
                    or not (_is_number(r[0]) and _is_number(r[1]))), None)
        if bad is not None:
            raise InputError(source, f"row {bad + 1}", "needs two numbers x, y")
        return _nodes(source, "rows", [[float(r[0]), float(r[1])] for r in rows]), None
    data = read_result(path)
    if data.get("type") in ("FeatureCollection", "Feature", "LineString"):
        return _geojson_nodes(data, source), None
    return stage_nodes(data, source, stage), data


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _geojson_nodes(data: dict, source: str) -> np.ndarray:
    """GeoJSON written by `export --format geojson` carries local km in `local_km`."""
    feats = data.get("features", [data]) if data.get("type") == "FeatureCollection" else [data]
    for i, f in enumerate(feats):
        geom = f.get("geometry", f) if isinstance(f, dict) else None
        props = f.get("properties", {}) if isinstance(f, dict) else {}
        if isinstance(geom, dict) and geom.get("type") == "LineString":
            if "local_km" in (props or {}):
                return _nodes(source, f"features[{i}].properties.local_km", props["local_km"])
            raise InputError(source, f"features[{i}]", "has lon/lat only; audit needs "
                             "local km (export it with hybrid-planner, or use CSV)")
    raise InputError(source, "features", "has no LineString track")
