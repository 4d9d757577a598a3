"""The `plan` command's fixed costs were cut three ways; each cut must leave behaviour intact:
cvxpy loads without scipy.stats and scipy.optimize (and all still work), log-axis ticks are plain text, and the
console script's quick exit still delivers its output and exit status."""

import math
import subprocess
import sys
import textwrap

import pytest

from hybrid_planner.report.figures import tick_label


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True,
                          text=True, timeout=120)


@pytest.mark.slow
def test_convex_stage_loads_cvxpy_without_scipy_stats_and_both_still_work():
    proc = _python("""
        import sys
        import numpy as np
        import hybrid_planner.refine.convex3d  # loads cvxpy
        import cvxpy as cp
        print("stats loaded:", "scipy.stats" in sys.modules)
        # The atom whose import wanted scipy.stats, evaluated: D(X||Y) for diagonal X, Y.
        x, y = np.diag([0.5, 0.5]), np.diag([0.25, 0.75])
        print("qre:", cp.quantum_rel_entr(cp.Constant(x), cp.Constant(y)).value)
        import scipy.stats
        print("real:", hasattr(scipy.stats, "norm"), scipy.stats.entropy([0.5, 0.5]))
        a = cp.Variable(2)
        cp.Problem(cp.Minimize(cp.sum_squares(a - 1)), [a[0] <= 0]).solve(solver="CLARABEL")
        print("solve:", *np.round(a.value, 6))
    """)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(": ", 1) for line in proc.stdout.splitlines())
    assert lines["stats loaded"] == "False"
    by_hand = 0.5 * math.log(0.5 / 0.25) + 0.5 * math.log(0.5 / 0.75)
    assert math.isclose(float(lines["qre"]), by_hand, rel_tol=1e-9)
    real, entropy = lines["real"].split()
    assert real == "True" and math.isclose(float(entropy), math.log(2), rel_tol=1e-12)
    assert [float(v) for v in lines["solve"].split()] == [0.0, 1.0]


@pytest.mark.slow
def test_cvxpy_loads_without_scipy_optimize_and_its_scipy_solver_still_runs():
    proc = _python("""
        import sys
        import hybrid_planner.refine.convex3d  # loads cvxpy
        import cvxpy as cp
        print("optimize loaded:", "scipy.optimize" in sys.modules)
        print("listed:", "SCIPY" in cp.installed_solvers())
        import scipy.optimize
        print("real:", type(scipy.optimize).__name__, hasattr(scipy.optimize, "linprog"))
        # cvxpy's SCIPY interface (linprog) on an LP solved by hand: min x + y, x + 2y >= 2,
        # x, y >= 0 gives y = 1, x = 0.
        x = cp.Variable(2)
        p = cp.Problem(cp.Minimize(cp.sum(x)), [x[0] + 2 * x[1] >= 2, x >= 0])
        print("lp:", round(p.solve(solver="SCIPY"), 9))
    """)
    assert proc.returncode == 0, proc.stderr
    lines = dict(line.split(": ", 1) for line in proc.stdout.splitlines())
    assert lines["optimize loaded"] == "False" and lines["listed"] == "True"
    assert lines["real"] == "module True" and float(lines["lp"]) == 1.0


@pytest.mark.parametrize("first", ["scipy.stats", "scipy.optimize"])
def test_cvxpy_loaded_after_scipy_stats_or_optimize_leaves_them_alone(first):
    proc = _python(f"""
        import {first}, sys
        real = sys.modules["{first}"]
        from hybrid_planner.refine.cvxpy_import import load_cvxpy
        load_cvxpy()
        print(sys.modules["{first}"] is real)
    """)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True"


def test_cvxpy_loaded_after_scipy_stats_is_left_alone():
    proc = _python("""
        import scipy.stats, sys
        real = sys.modules["scipy.stats"]
        from hybrid_planner.refine.cvxpy_import import load_cvxpy
        load_cvxpy()
        print(sys.modules["scipy.stats"] is real)
    """)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "True"


def test_log_tick_labels_by_hand():
    assert tick_label(0.0) == "0"
    assert tick_label(0.01) == "0.01"
    assert tick_label(1.0) == "1"
    assert tick_label(300.0) == "300"
    assert tick_label(1e-5) == "10⁻⁵"
    assert tick_label(1e4) == "10⁴"
    assert tick_label(3e4) == "3×10⁴"
    assert tick_label(-2e-7) == "-2×10⁻⁷"


@pytest.mark.slow
def test_console_script_quick_exit_flushes_output_and_keeps_the_status(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "hybrid_planner", "plan", "--out",
                         str(tmp_path / "run")], capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0, ok.stderr
    assert ok.stdout.splitlines()[-1].startswith("wrote ")  # the last line made it out
    assert (tmp_path / "run" / "report.html").stat().st_size > 0
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n")
    fail = subprocess.run([sys.executable, "-m", "hybrid_planner", "plan", str(bad), "--out",
                           str(tmp_path / "bad")], capture_output=True, text=True, timeout=120)
    assert fail.returncode == 2
    assert fail.stderr.startswith("hybrid-planner: error: ") and fail.stderr.count("\n") == 1
