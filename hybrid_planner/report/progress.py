"""Progress of long commands: a tqdm bar on a terminal, plain lines (every 5 s) otherwise."""

from __future__ import annotations

import sys
import time


class Progress:
    """Live counts of a long command (`batch`, `compare`) on stderr."""

    def __init__(self, total: int, enabled: bool | None, label: str, unit: str) -> None:
        self.total, self.label, self.unit = total, label, unit
        self.tty = sys.stderr.isatty() if enabled is None else enabled
        self.bar = None
        self.t0 = time.perf_counter()
        self.last = 0.0

    def __enter__(self) -> Progress:
        if self.tty and self.total:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit=self.unit, dynamic_ncols=True, desc=self.label)
        return self

    def update(self, counts: dict) -> None:
        """counts: 'done' plus any other numbers to show (failed, feasible, ...)."""
        extra = {k: v for k, v in counts.items() if k != "done"}
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(**extra, refresh=False)
            return
        now = time.perf_counter()
        if counts["done"] == self.total or now - self.last >= 5.0:
            self.last = now
            rate = counts["done"] / max(now - self.t0, 1e-9)
            eta = (self.total - counts["done"]) / rate if rate else float("inf")
            shown = "".join(f", {v} {k}" for k, v in extra.items())
            print(f"{self.label}: {counts['done']}/{self.total} done{shown}, ETA {eta:.0f} s",
                  file=sys.stderr, flush=True)

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()
