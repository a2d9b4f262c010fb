"""Reading an SQLite file someone named, without changing it: the MLflow store `ui` and `report`
are pointed at, and the robot's label store, are both checked for their tables before use, and
a check must never create the file or its journal (a read-only URI connection does neither)."""

from __future__ import annotations

import sqlite3
from pathlib import Path


def table_names(path: Path) -> set[str]:
    """The tables of the SQLite file at `path`, read-only; sqlite3.Error if it is not one."""
    con = sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True)
    try:
        return {row[0] for row in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    finally:
        con.close()
