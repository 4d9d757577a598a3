"""Track CSVs: `x,y` in local km (no header needed), or `lon,lat` / `lat,lon` in degrees with
that header. A byte-order mark (Excel's "CSV UTF-8") and CRLF line ends are read."""

from __future__ import annotations

import csv as _csv
import math

from ..errors import InputError

HEADERS = {("x", "y"): "km", ("lon", "lat"): "lonlat", ("lat", "lon"): "latlon"}


def read(text: str, source: str) -> tuple[str, list[list[float]]]:
    """(columns, rows): columns is km, lonlat or latlon."""
    text = text.lstrip("\ufeff")
    rows = [(i + 1, r) for i, r in enumerate(_csv.reader(text.splitlines()))
            if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(source, "", "has no rows")
    line, first = rows[0]
    columns = "km"
    if not all(_is_number(c) for c in first):
        key = tuple(c.strip().lower() for c in first)
        if key not in HEADERS:
            raise InputError(source, f"line {line}", f"header {','.join(first)!r} is not one of "
                             "x,y (local km), lon,lat or lat,lon (degrees)")
        columns = HEADERS[key]
        rows = rows[1:]
    values = []
    for line, r in rows:
        if len(r) != 2:
            raise InputError(source, f"line {line}", f"has {len(r)} columns; a track has two "
                             "(x,y in km, or lon,lat / lat,lon with a header)")
        if not (_is_number(r[0]) and _is_number(r[1])):
            raise InputError(source, f"line {line}", "needs two finite numbers")
        values.append([float(r[0]), float(r[1])])
    return columns, values


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False
