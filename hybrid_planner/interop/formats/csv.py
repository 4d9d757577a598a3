"""Track CSVs: `x,y` in local km (no header needed), or `lon,lat` / `lat,lon` in degrees with
that header; over terrain a third column, the altitude in m above mean sea level (`x,y,z`,
`lon,lat,alt`, `lat,lon,alt`). A byte-order mark (Excel's "CSV UTF-8") and CRLF line ends are
read."""

from __future__ import annotations

import csv as _csv
import math

from ...errors import InputError

HEADERS = {("x", "y"): "km", ("lon", "lat"): "lonlat", ("lat", "lon"): "latlon",
           ("x", "y", "z"): "km", ("lon", "lat", "alt"): "lonlat", ("lat", "lon", "alt"): "latlon"}


def read(text: str, source: str) -> tuple[str, list[list[float]]]:
    """(columns, rows): columns is km, lonlat or latlon; each row two numbers, or three with
    the altitude (m AMSL) last."""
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
                             "x,y (local km), lon,lat or lat,lon (degrees), each with a third "
                             "column z or alt (m above mean sea level) over terrain")
        columns = HEADERS[key]
        width = len(key)
        rows = rows[1:]
    else:
        width = len(first)
    if width not in (2, 3):
        raise InputError(source, f"line {line}", f"has {width} columns; a track has two (x,y "
                         "in km, or lon,lat / lat,lon with a header) or three (an altitude, "
                         "m above mean sea level, last)")
    values = []
    for line, r in rows:
        if len(r) != width:
            raise InputError(source, f"line {line}", f"has {len(r)} columns where the first "
                             f"row has {width}")
        if not all(_is_number(c) for c in r):
            raise InputError(source, f"line {line}", f"needs {width} finite numbers")
        values.append([float(c) for c in r])
    return columns, values


def _is_number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False
