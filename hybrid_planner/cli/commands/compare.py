"""`compare`: the paper's Table 2 and Fig. 4 measured anew."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    from ...studies.compare import run_compare

    return run_compare(args)
