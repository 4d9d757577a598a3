"""`batch`: scenarios x algorithms x seeds."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    from ...studies.batch import run_batch_cli

    return run_batch_cli(args)
