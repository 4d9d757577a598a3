"""Command line: parse, call the API, print. Bad input is one line on stderr and exit 2."""

from __future__ import annotations

import argparse
import os
import sys
from importlib import import_module

from .. import __version__
from ..errors import InputError
from .arguments import ARGUMENTS


def _command(name: str):
    """The module of commands/ that runs `name` (`run(args) -> int`), loaded when asked."""
    module = {"import": "import_"}.get(name, name)  # `import` is a keyword of Python
    return import_module(f".commands.{module}", __package__)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (the sub-command's --help has the rest)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


DESCRIPTION = """Plan a flyable UAV track from a start to a target past radar and artillery
threats, no-fly zones and geofences: a global search (Gradient PSO), then two refinement
stages, an independent check of every flight constraint, a certified bound on how far the
track can be from the best one, and a report. Tracks export to QGroundControl, Mission
Planner (WPL), GeoJSON and KML."""

EPILOG = """exit status: 0 done; 1 planned but no track passes the audit, an audit failed, an
export was refused or a batch run failed; 2 bad input or unusable environment; 3 internal
error; 130 interrupted. Distances are km unless an option says otherwise."""


class _Help(argparse.RawDescriptionHelpFormatter):
    """Every option's help ends with its default (unless it says one already)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS) \
                or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hybrid-planner", description=DESCRIPTION, epilog=EPILOG,
                formatter_class=_Help)
    p.add_argument("--version", action="version", version=f"hybrid-planner {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text, epilog=EPILOG,
                              formatter_class=_Help)

    for add in ARGUMENTS.values():
        add(command)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return _command(args.command).run(args)
    except InputError as exc:
        print(f"hybrid-planner: error: {exc.line()}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hybrid-planner: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # the environment, not the input: a full disk, a vanished folder
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"hybrid-planner: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a bug: one line, and the traceback on request
        if os.environ.get("HYBRID_PLANNER_DEBUG"):
            raise
        first = (str(exc).splitlines() or [""])[0][:300]
        print(f"hybrid-planner: internal error: {type(exc).__name__}: {first} (a bug; "
              "HYBRID_PLANNER_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 3


#: Commands whose process may end without the interpreter's teardown (no threads, child
#: processes or clusters of their own left to wind down: `plan`'s figure workers have ended


#: before it returns).
QUICK_EXIT = frozenset({"plan", "audit", "export", "import", "replan", "generate", "compare"})


class _ReaderMayLeave:
    """stdout for a reader that may leave early (`plan ... | head`): once the pipe is closed,
    further output is dropped, so the command finishes its work and keeps its own exit
    status instead of failing on a message nobody reads."""

    def __init__(self, stream) -> None:
        self._stream = stream
        self._gone = False

    def write(self, text: str) -> int:
        if not self._gone:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._gone = True
                self._silence()
        return len(text)

    def flush(self) -> None:
        if not self._gone:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._gone = True
                self._silence()

    def _silence(self) -> None:
        # Python flushes the original stream again at exit: point it at /dev/null.
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):
            pass

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


def run() -> None:
    """The console script: `main`, then, for most commands, a quick exit.

    Tearing down an interpreter that has cvxpy, CasADi and matplotlib loaded takes 0.2 s, a
    seventh of the `plan` command; by the time a command returns every file it wrote is closed
    and renamed into place, so only the standard streams need flushing.
    """
    argv = sys.argv[1:]
    sys.stdout = _ReaderMayLeave(sys.stdout)
    code = main(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    if command not in QUICK_EXIT:
        raise SystemExit(code)
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    except (BrokenPipeError, ValueError):  # a reader that left (`| head`), a closed stream
        pass  # the work is done and written; the exit status stays the command's
    os._exit(code)
