"""One module per geographic format, each reading and writing it: `qgc` (.plan), `geojson`,
`kml`, `wpl` (QGC WPL 110) and `csv`. They read into `common.GeoFile` (lat/lon); `geofiles`
makes scenarios of it and `trackio` tracks to audit."""

from __future__ import annotations

from pathlib import Path

from .common import GeoFile

AIRSPACE_SUFFIXES = (".plan", ".geojson", ".json", ".kml", ".mission")


def read_geofile(path: str | Path) -> GeoFile:
    """The GeoFile of a .plan / .mission, GeoJSON, KML or WPL file, by suffix and content."""
    from ...io import parse_json_object, read_text_file

    source = str(path)
    suffix = Path(path).suffix.lower()
    text = read_text_file(path)
    if suffix == ".kml":
        from . import kml

        return kml.read(text, source)
    if suffix in (".waypoints", ".wpl") or text.startswith("QGC WPL"):
        from . import wpl

        return wpl.read(text, source)
    from . import geojson, qgc

    data = parse_json_object(text, source)
    if qgc.is_plan(data) or suffix in (".plan", ".mission"):
        return qgc.read(data, source)
    if geojson.is_geojson(data) or suffix == ".geojson":
        return geojson.read(data, source)
    from ...errors import InputError

    raise InputError(source, "", "is neither a QGroundControl plan nor GeoJSON "
                     "(no fileType 'Plan' and no FeatureCollection)")
