"""`keys`: every key of the scenario file."""

from __future__ import annotations

import argparse

from ...errors import InputError
from ...model.scenario import TABLES, Scenario
from ...model.schema import describe


def run(args: argparse.Namespace) -> int:
    if args.table is not None and args.table not in TABLES:
        raise InputError("keys", "table", f"unknown table {args.table!r} (one of "
                                          f"{', '.join(TABLES)})")
    if args.table is None:
        print("top level")
        for line in describe(Scenario, skip_kinds=("table", "tables")):
            print("  " + line)
    for name, cls in TABLES.items():
        if args.table in (None, name):
            print(f"[[{name}]]" if name in ("threats", "zones") else f"[{name}]")
            for line in describe(cls):
                print("  " + line)
    return 0
