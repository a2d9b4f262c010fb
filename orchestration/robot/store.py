"""The robot server's label store: every label it answers is in here first, so a retried request
(the learner's connection dropped, the server was restarted) returns the stored label instead of
pushing the object again.

One sqlite file (stdlib, transactional: a commit survives the process being killed). Labels are
keyed by (run, push_id, attempt) and remember the push they answer, so a push id reused for a
different push is refused rather than answered with another push's label. `executions` records
each call to the executor as it starts: a push the server was killed during has a start without a
label, and is executed again when asked (its first execution produced no label).
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from pathlib import Path

from components.errors import ActivePusherError
from components.labeller_protocol import PushLabel, PushOrder

SCHEMA = """
CREATE TABLE IF NOT EXISTS labels (
    run TEXT NOT NULL, push_id INTEGER NOT NULL, attempt INTEGER NOT NULL,
    push TEXT NOT NULL, label TEXT NOT NULL, stored_at REAL NOT NULL,
    PRIMARY KEY (run, push_id, attempt));
CREATE TABLE IF NOT EXISTS executions (
    run TEXT NOT NULL, push_id INTEGER NOT NULL, attempt INTEGER NOT NULL, started_at REAL NOT NULL);
"""


class PushConflictError(ActivePusherError):
    """A push id of a run asked again with other push parameters than the ones it was labelled for."""


def _push_key(order: PushOrder) -> str:
    """The parameters a stored label answers (the start hint too: it decides a simulator's label)."""
    return json.dumps(order.model_dump(mode="json", exclude={"attempt"}), sort_keys=True)


class LabelStore:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self._db.execute("PRAGMA synchronous=FULL")
        self._db.executescript(SCHEMA)

    def get(self, run: str, order: PushOrder) -> PushLabel | None:
        """The stored label of (run, push, attempt), or None; PushConflictError if that key
        answers another push."""
        with self._lock:
            row = self._db.execute("SELECT push, label FROM labels WHERE run=? AND push_id=? AND attempt=?",
                                   (run, order.push_id, order.attempt)).fetchone()
        if row is None:
            return None
        if row[0] != _push_key(order):
            raise PushConflictError(f"push {order.push_id} of run {run!r} was labelled as {row[0]}; "
                                    f"asked now as {_push_key(order)}")
        return PushLabel.model_validate_json(row[1])

    def started(self, run: str, order: PushOrder) -> None:
        with self._lock:
            self._db.execute("INSERT INTO executions VALUES (?, ?, ?, ?)",
                             (run, order.push_id, order.attempt, time.time()))

    def put(self, run: str, order: PushOrder, label: PushLabel) -> None:
        with self._lock:
            self._db.execute("INSERT INTO labels VALUES (?, ?, ?, ?, ?, ?)",
                             (run, order.push_id, order.attempt, _push_key(order), label.model_dump_json(), time.time()))

    def counts(self, run: str | None = None) -> dict[str, int]:
        """Labels stored and executor calls made (of one run, or all)."""
        where, args = ("WHERE run=?", (run,)) if run is not None else ("", ())
        with self._lock:
            labels = self._db.execute(f"SELECT COUNT(*) FROM labels {where}", args).fetchone()[0]
            executions = self._db.execute(f"SELECT COUNT(*) FROM executions {where}", args).fetchone()[0]
        return {"labels": int(labels), "executions": int(executions)}

    def close(self) -> None:
        with self._lock:
            self._db.close()
