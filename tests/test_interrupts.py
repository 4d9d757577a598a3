"""Ctrl-C stops a plan: CasADi catches the KeyboardInterrupt inside an Ipopt solve, so without
`refine.solvers.interrupts_kept` the plan went on from a half-solved stage and ended with exit 0
and a worse track (seen on Jacksboro: J 39.41 against 39.05)."""

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from hybrid_planner.refine.solvers import interrupts_kept

ROOT = Path(__file__).resolve().parents[1]


def test_a_swallowed_interrupt_is_raised_when_the_block_ends():
    ran_on = []
    with pytest.raises(KeyboardInterrupt):
        with interrupts_kept():
            try:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):  # the handler runs between bytecodes
                    pass
            except KeyboardInterrupt:  # what CasADi does with it
                ran_on.append("swallowed")
    assert ran_on == ["swallowed"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_no_interrupt_no_exception_and_other_threads_untouched():
    with interrupts_kept():
        pass
    seen = []
    thread = threading.Thread(target=lambda: seen.append(_enter_off_main_thread()))
    thread.start()
    thread.join()
    assert seen == [True]


def _enter_off_main_thread() -> bool:
    with interrupts_kept():  # signal.signal would raise off the main thread
        return True


def test_an_ipopt_solve_interrupted_raises():
    ca = pytest.importorskip("casadi")
    n = 3000
    x = ca.SX.sym("x", n)
    f = ca.sum1(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": f},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.max_iter": 100000, "error_on_fail": False})
    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        with interrupts_kept():
            solver(x0=np.full(n, -1.2))
    timer.join()


@pytest.mark.slow
def test_ctrl_c_during_a_long_plan_exits_130_with_one_line_and_nothing_written(tmp_path):
    # The MyCost NLP runs for 15 s or more: the signal lands inside it (Ipopt via Opti).
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "hybrid_planner", "plan",
                             str(ROOT / "scenarios" / "spso-christmas.toml"), "--objective",
                             "spso", "--out", str(out)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        for line in proc.stderr:  # the line that says the long part has started
            if "MyCost" in line:
                break
        threading.Event().wait(1.0)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert err.strip().splitlines()[-1] == "hybrid-planner: interrupted"
    assert "Traceback" not in err
    assert not out.exists()
