"""The command line: parsing, exit codes and printing (main.py) and the commands (commands/)."""

from .main import main, run

__all__ = ["main", "run"]
