"""`batch`: scenarios x algorithms x seeds."""

from __future__ import annotations

import argparse

from ...studies.batch import run_batch_cli


def run(args: argparse.Namespace) -> int:
    return run_batch_cli(args)
