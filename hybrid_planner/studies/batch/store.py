"""The batch result store: one SQLite (WAL) row per finished run, committed as it finishes."""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

import numpy as np

from ...errors import InputError

STORE = "runs.sqlite"
"""File name of the store inside a batch's output folder."""

COLUMNS = ("key", "scenario", "scenario_hash", "algorithm", "seed", "settings_hash", "settings",
           "status", "error", "best_cost", "feasible", "convergence_generation", "evaluations",
           "search_seconds", "refined_cost", "refined_passed", "refined_status", "lower_bound",
           "gap", "seconds", "record", "finished_at")


SQLITE_HEADER = b"SQLite format 3\x00"


def check_store(path: str | Path) -> None:
    """Refuse, without touching it, a file that is not a batch store of this schema."""
    p = Path(path)
    if not p.exists():
        return
    source = str(p)
    if not p.is_file():
        raise InputError(source, "", "is not a file (expected the batch store)")
    try:
        with p.open("rb") as fh:
            head = fh.read(len(SQLITE_HEADER))
    except OSError as exc:
        raise InputError(source, "", f"cannot be read ({exc.strerror})") from None
    if not head:
        return  # an empty file is an empty SQLite database
    if head != SQLITE_HEADER:
        raise InputError(source, "", "is not an SQLite file, so not a batch store; move it "
                         "away or choose another --out")
    try:
        # immutable: no lock, no -shm/-wal file created: the file stays exactly as it is.
        con = sqlite3.connect(f"{p.resolve().as_uri()}?mode=ro&immutable=1", uri=True)
        try:
            tables = {n for (n,) in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
            columns = tuple(r[1] for r in con.execute("PRAGMA table_info(runs)"))
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise InputError(source, "", f"is a damaged SQLite file ({exc})") from None
    if tables and columns != COLUMNS:
        found = "no 'runs' table" if "runs" not in tables else "a 'runs' table of other columns"
        raise InputError(source, "runs", f"foreign schema ({found}): not a batch store of "
                         "this version; move it away or choose another --out")


class Store:
    """The SQLite result store: one row per finished run."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        check_store(self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path, timeout=30)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        cols = ", ".join(f"{c} {'TEXT PRIMARY KEY' if c == 'key' else ''}" for c in COLUMNS)
        self.db.execute(f"CREATE TABLE IF NOT EXISTS runs ({cols})")
        self.db.commit()

    def done_keys(self, retry_failed: bool = False) -> set[str]:
        """Keys of the rows that count as done (with retry_failed: only the successful ones)."""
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
