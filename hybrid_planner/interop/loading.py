"""Scenarios by path, whatever the file's format: a scenario TOML, or mission software's
airspace (.plan, GeoJSON, KML) with the documented defaults. It sits above the formats and the
scenario model, which read text and hold data; nothing below imports it."""

from __future__ import annotations

from pathlib import Path

from .geofiles import is_airspace_file, read_airspace
from ..io import parse_toml, read_text_file
from ..model.scenario import PAPER_SCENARIO, Scenario, paper_scenario, parse_scenario


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read a scenario file (TOML, or a .plan / GeoJSON / KML airspace file); with no path,
    the embedded paper scenario.

    Bad input raises InputError naming the file, the field and the reason.

    Examples
    --------
    >>> import hybrid_planner as hp
    >>> sc = hp.load_scenario()
    >>> sc.name, len(sc.threats), sc.planner.segments
    ('paper', 8, 20)
    """
    if path is None or str(path) == PAPER_SCENARIO:
        return paper_scenario()
    p = Path(path)
    source = str(p)
    if is_airspace_file(p):  # mission software's airspace, with the documented defaults
        return read_airspace(p)
    return parse_scenario(parse_toml(read_text_file(p), source), source)
