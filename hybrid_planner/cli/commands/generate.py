"""`generate`: seeded suites of feasible scenarios."""

from __future__ import annotations

import argparse

from ...errors import InputError
from ...io import check_output_dir
from ...studies.generate import MAX_COUNT, MAX_ZONES, write_suite
from ...studies.generate_terrain import write_terrain_suite


def run(args: argparse.Namespace) -> int:
    check_output_dir(args.out)
    zones = (0, 0)
    if args.zones:
        try:
            lo, hi = (int(v) for v in args.zones.split("-"))
        except ValueError:
            raise InputError("--zones", "", f"must be MIN-MAX, e.g. 10-30, got {args.zones!r}") from None
        if not 0 < lo <= hi:
            raise InputError("--zones", "", f"needs 0 < MIN <= MAX, got {args.zones!r}")
        if hi > MAX_ZONES:
            raise InputError("--zones", "", f"at most {MAX_ZONES} zones per scenario, got {hi}")
        zones = (lo, hi)
    if args.count > MAX_COUNT:
        raise InputError("--count", "", f"at most {MAX_COUNT:,} scenarios, got {args.count:,}")
    if args.terrain:
        if args.zones:
            raise InputError("--terrain", "", "cannot be combined with --zones yet")

        paths = write_terrain_suite(args.out, args.count, args.seed, radars=args.radars)
        print(f"wrote {len(paths)} terrain scenarios (each with its DEM) to {args.out}")
        return 0
    if args.radars:
        raise InputError("--radars", "", "needs --terrain (line of sight is over a DEM)")
    paths = write_suite(args.out, args.count, args.seed, zones)
    print(f"wrote {len(paths)} scenarios to {args.out}")
    return 0
