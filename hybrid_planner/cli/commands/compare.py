"""`compare`: the paper's Table 2 and Fig. 4 measured anew."""

from __future__ import annotations

import argparse

from ...studies.compare import run_compare


def run(args: argparse.Namespace) -> int:
    return run_compare(args)
