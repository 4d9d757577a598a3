"""Helpers shared by the benchmark scripts: machine line, medians, timing."""

import os
import platform
import statistics
import time


def machine() -> str:
    model = ""
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((l.split(":", 1)[1].strip() for l in fh if l.startswith("model name")), "")
    except OSError:
        pass
    line = f"{platform.machine()} {model or platform.processor()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        # Every fresh process then compiles the package's sources again (pip compiled the
        # dependencies when it installed them): start-up costs read high against a user's.
        line += " (PYTHONDONTWRITEBYTECODE set: no bytecode cache)"
    return line


def median_time(fn, repeat: int = 7, warmup: int = 1) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)
