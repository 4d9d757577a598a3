"""The batch result store: one SQLite (WAL) row per finished run, committed as it finishes."""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

import numpy as np

STORE = "runs.sqlite"
"""File name of the store inside a batch's output folder."""

COLUMNS = ("key", "scenario", "scenario_hash", "algorithm", "seed", "settings_hash", "settings",
           "status", "error", "best_cost", "feasible", "convergence_generation", "evaluations",
           "search_seconds", "refined_cost", "refined_passed", "refined_status", "lower_bound",
           "gap", "seconds", "record", "finished_at")


class Store:
    """The SQLite result store: one row per finished run."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=30)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        cols = ", ".join(f"{c} {'TEXT PRIMARY KEY' if c == 'key' else ''}" for c in COLUMNS)
        self.db.execute(f"CREATE TABLE IF NOT EXISTS runs ({cols})")
        self.db.commit()

    def done_keys(self, retry_failed: bool = False) -> set[str]:
        q = "SELECT key FROM runs" + (" WHERE status = 'ok'" if retry_failed else "")
        return {k for (k,) in self.db.execute(q)}

    def put(self, row: dict) -> None:
        row = {**row, "finished_at": time.strftime("%Y-%m-%dT%H:%M:%S")}
        values = [row.get(c) for c in COLUMNS]
        values = [int(v) if isinstance(v, (bool, np.bool_)) else v for v in values]
        self.db.execute(f"INSERT OR REPLACE INTO runs ({', '.join(COLUMNS)}) VALUES "
                        f"({', '.join('?' for _ in COLUMNS)})", values)
        self.db.commit()

    def rows(self) -> list[dict]:
        cur = self.db.execute(f"SELECT {', '.join(COLUMNS)} FROM runs ORDER BY scenario, algorithm, seed")
        return [dict(zip(COLUMNS, r)) for r in cur]

    def close(self) -> None:
        self.db.close()
