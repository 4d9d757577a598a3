"""One module per geographic format, each reading and writing it: `qgc` (.plan), `geojson`,
`kml`, `wpl` (QGC WPL 110) and `csv`. They read into `common.GeoFile` (lat/lon); `geofiles`
makes scenarios of it and `trackio` tracks to audit."""

from __future__ import annotations

from importlib import import_module
from pathlib import Path

from ...errors import InputError
from ...io import parse_json_object, read_text_file
from .common import GeoFile

AIRSPACE_SUFFIXES = (".plan", ".geojson", ".json", ".kml", ".mission")

#: Every format with one signature: `read(text, source)` (a GeoFile; csv: its columns and
#: rows) and, for the export formats, `write(nodes, context)` (the file's text; context:
#: common.ExportContext). Airspace readers claim a file in this order (`claims(text, data,
#: suffix)`, data: the parsed JSON or None), by content where it says, else by name.
FORMATS = {"kml": "kml", "wpl": "wpl", "qgc": "qgc", "geojson": "geojson", "csv": "csv"}
AIRSPACE_READERS = ("kml", "wpl", "qgc", "geojson")


def format_module(name: str):
    """The module of format `name` (loaded when asked)."""
    return import_module(f".{FORMATS[name]}", __name__)


def read_geofile(path: str | Path) -> GeoFile:
    """The GeoFile of a .plan / .mission, GeoJSON, KML or WPL file, by suffix and content."""
    source = str(path)
    suffix = Path(path).suffix.lower()
    text = read_text_file(path)
    data = None
    for name in AIRSPACE_READERS:
        module = format_module(name)
        if data is None and name in ("qgc", "geojson"):  # the JSON formats tell by content
            data = parse_json_object(text, source)
        if module.claims(text, data, suffix):
            return module.read(text, source)

    raise InputError(source, "", "is neither a QGroundControl plan nor GeoJSON "
                     "(no fileType 'Plan' and no FeatureCollection)")
