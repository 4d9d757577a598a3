import contextlib
import io
import os
import subprocess
import tempfile
import warnings
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("MPLBACKEND", "Agg")
# The ceiling rasters' disk cache (terrain/raster_cache.py): a folder of the run's own, so
# that no run reads what another left.
os.environ.setdefault("HYBRID_PLANNER_CACHE", tempfile.mkdtemp(prefix="hybrid-planner-cache-"))
# Hypothesis draws the same examples on every run, so that whether a submission lands (and
# what a user's `python -m pytest` says) does not depend on the draw; HYPOTHESIS_PROFILE=explore
# draws new ones each run (and hypothesis keeps what failed in .hypothesis/ to replay it).
settings.register_profile("fixed", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fixed"))
ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.toml"


@pytest.fixture(scope="session")
def paper():
    from hybrid_planner.interop.loading import load_scenario

    return load_scenario(PAPER)


def small_scenario_text(**over) -> str:
    """A minimal valid scenario (one threat between S and T) for edits in tests."""
    base = {
        "threat": '[[threats]]\nname = "A"\nkind = "radar"\ncenter = [50.0, 0.0]\nradius = 10.0\nstrength = 1.0e9\n',
        "constraints": "[constraints]\nmin_segment_length = 2.0\nmax_turn_angle_deg = 60.0\nmax_track_length = 200.0\nclearance_margin = 1.0\n",
        "planner": "[planner]\nsegments = 10\nswarm = 30\niterations = 30\n",
        "head": 'name = "small"\nstart = [0.0, 0.0]\ngoal = [100.0, 0.0]\nbounds = [[-10.0, -60.0], [110.0, 60.0]]\n',
    }
    base.update(over)
    return base["head"] + "\n" + base["threat"] + "\n" + base["constraints"] + "\n" + base["planner"]


def cli(*args, cwd=None) -> subprocess.CompletedProcess:
    """The command line run in this process (`hybrid_planner.cli.main`), its exit status and
    output captured as a subprocess's would be. Where the new interpreter is not the point (start-up,
    the console script's quick exit, signals, a kill), this is the same command without the
    second or so that each new one spends loading Python, the solvers and the figures."""
    from hybrid_planner.cli.main import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.ExitStack() as stack:
        if cwd is not None:
            stack.enter_context(contextlib.chdir(cwd))
        stack.enter_context(contextlib.redirect_stdout(out))
        stack.enter_context(contextlib.redirect_stderr(err))
        # Python's warnings go to this stderr, under the interpreter's default filters, as
        # they would in a new process (pytest would otherwise keep them for its summary, and a
        # one-line check of stderr could not see them).
        stack.enter_context(warnings.catch_warnings())
        warnings.resetwarnings()
        for quiet in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                      ResourceWarning):
            warnings.simplefilter("ignore", quiet)
        warnings.showwarning = lambda message, category, filename, lineno, file=None, \
            line=None: err.write(warnings.formatwarning(message, category, filename, lineno, line))
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own exits: --help, --version, usage errors
            code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    return subprocess.CompletedProcess(["hybrid-planner", *argv], code, out.getvalue(),
                                       err.getvalue())
