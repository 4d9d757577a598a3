"""`import`: airspace from mission files into a scenario."""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...earth.frame import Origin
from ...earth.terrain import terrain_of
from ...earth.terrain.files import auto_dem
from ...errors import InputError
from ...interop.geofiles import parse_latlon, read_airspace
from ...io import check_not_input, check_output_file, write_text
from ...model.scenario import Altitude, TerrainSpec, check_geometry, scenario_to_toml


def run(args: argparse.Namespace) -> int:
    check_output_file(args.out)
    start = parse_latlon(args.start, "--start") if args.start else None
    goal = parse_latlon(args.goal, "--goal") if args.goal else None
    check_not_input(args.out, [args.file])
    scenario = read_airspace(args.file, start, goal, args.margin, args.segments, args.name,
                             report=print, via=not args.no_via)
    text = scenario_to_toml(scenario)
    if args.dem:
        text = _with_terrain(scenario, args, text)
    write_text(args.out, text)
    fences = len(scenario.fences)
    print(f"wrote {args.out}: {len(scenario.zones) - fences} no-fly zones, {fences} geofences, "
          f"{len(scenario.threats)} threats; origin {scenario.geo.origin[0]:.6f}, "
          f"{scenario.geo.origin[1]:.6f}")
    return 0


#: A mission's home altitude further than this (m) from the DEM's height under it is named.
HOME_ALTITUDE_WARN_M = 10.0


def _with_terrain(scenario, args: argparse.Namespace, text: str) -> str:
    """The imported scenario over the DEM of --dem, checked (the DEM read) before it is
    written; the TOML names the DEM relative to the scenario file."""
    try:
        lo, hi = (float(v) for v in args.band.split("-"))
    except ValueError:
        raise InputError("--band", "", f"must be MIN-MAX metres, e.g. 30-150, got {args.band!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi <= 20000):
        raise InputError("--band", "", f"needs 0 <= MIN < MAX <= 20000, got {args.band!r}")
    climb = 90.0 if args.climb is None else args.climb
    if not 0 < climb <= 90:
        raise InputError("--climb", "", f"must be in (0, 90] degrees, got {args.climb!r}")
    if args.dem == "auto":  # the tiles under the airspace, from the local tile cache
        dem = tuple(str(p) for p in auto_dem(args.file, Origin(*scenario.geo.origin),
                                             scenario.bounds, "--dem"))
    else:
        dem = Path(args.dem).resolve()
        if not (dem.is_file() or dem.is_dir()):
            raise InputError(args.dem, "--dem", "no such DEM file or folder of tiles")
        dem = str(dem)
    # The mission's waypoints stay via points; the planner chooses the segments (each leg's
    # count grows until it holds the band) unless --segments gives them.
    planner = scenario.planner if args.segments is not None else \
        replace(scenario.planner, auto_segments=True)
    s = replace(scenario, terrain=TerrainSpec(dem=dem), planner=planner,
                altitude=Altitude(min_agl=lo, max_agl=hi, max_climb_deg=climb,
                                  max_descent_deg=climb))
    check_geometry(s)
    terrain = terrain_of(s)  # a DEM that does not cover the airspace is refused here

    home_alt = scenario.geo.origin[2] if scenario.geo is not None else None
    if home_alt and scenario.mission:
        ground = float(terrain.height(np.array([scenario.start], float))[0])
        if abs(home_alt - ground) > HOME_ALTITUDE_WARN_M:
            print(f"--dem: the mission's home altitude {home_alt:,.1f} m AMSL is "
                  f"{abs(home_alt - ground):,.1f} m from the DEM's {ground:,.1f} m under it: "
                  "S is placed over the DEM's (start_agl above it)", file=sys.stderr)
    here = Path(args.out).resolve().parent
    # Relative to the scenario written; 'auto' as the tiles it found (they plan without the cache).
    rel = os.path.relpath(dem, here) if isinstance(dem, str) else \
        tuple(os.path.relpath(p, here) for p in dem)
    return scenario_to_toml(replace(s, terrain=TerrainSpec(dem=rel)))
