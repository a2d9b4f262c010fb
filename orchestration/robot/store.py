"""The robot server's label store: every label it answers is in here first, so a retried request
(the learner's connection dropped, the server was restarted) returns the stored label instead of
pushing the object again.

One sqlite file (stdlib, transactional: a commit survives the process being killed). Labels are
keyed by (run, push_id, attempt) and remember the push they answer, so a push id reused for a
different push is refused rather than answered with another push's label. `executions` records
each call to the executor as it starts: a push the server was killed during has a start without a
label, and is executed again when asked (its first execution produced no label).

The file is created mode 0600 (the labels are the robot's measurements, nobody else's business),
and `check_store` refuses, before anything is written, a path that is not a label store: a
folder, a file that is not SQLite, or another program's database (an MLflow store, say), which
opening it would otherwise silently add tables to.
"""

from __future__ import annotations

import json
import os
import sqlite3
import stat
import threading
import time
from pathlib import Path

from components import paths
from components.errors import ActivePusherError
from components.learning.labeller_protocol import PushLabel, PushOrder
from orchestration.store.sqlite_files import table_names

SCHEMA = """
CREATE TABLE IF NOT EXISTS labels (
    run TEXT NOT NULL, push_id INTEGER NOT NULL, attempt INTEGER NOT NULL,
    push TEXT NOT NULL, label TEXT NOT NULL, stored_at REAL NOT NULL,
    PRIMARY KEY (run, push_id, attempt));
CREATE TABLE IF NOT EXISTS executions (
    run TEXT NOT NULL, push_id INTEGER NOT NULL, attempt INTEGER NOT NULL, started_at REAL NOT NULL);
"""


TABLES = {"labels", "executions"}
SQLITE_HEADER = b"SQLite format 3\x00"


def check_store(path: str | Path, what: str = "--store") -> None:
    """Refuse (PathError, one line naming `what` and the file) a store that cannot be opened as a
    label store; writes nothing."""
    p = Path(path)
    try:
        paths.check_output(path, what, folder=False)  # as typed: '' and a trailing / keep their meaning
        if not p.exists():
            return
        st = p.stat()
    except OSError as e:  # a name too long, a folder that cannot be searched
        raise paths.PathError(f"{what} {p}: cannot use it ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise paths.PathError(f"{what} {p} is not a regular file (a device or a pipe), so not a robot label store")
    if st.st_size == 0:  # SQLite's own new-file state
        return
    try:
        with p.open("rb") as f:
            header = f.read(len(SQLITE_HEADER))
    except OSError as e:
        raise paths.PathError(f"{what} {p}: cannot read it ({e.strerror or e})") from None
    if header != SQLITE_HEADER:
        raise paths.PathError(f"{what} {p} is not an SQLite file, so not a robot label store")
    try:
        tables = table_names(p)
    except sqlite3.Error as e:
        raise paths.PathError(f"{what} {p}: cannot read it as SQLite ({e})") from None
    other = sorted(tables - TABLES)
    if other:
        shown = ", ".join(other[:5]) + (", ..." if len(other) > 5 else "")
        raise paths.PathError(f"{what} {p} is another program's database (tables {shown}), not a robot label store; "
                              "name a new file")


class PushConflictError(ActivePusherError):
    """A push id of a run asked again with other push parameters than the ones it was labelled for."""


def _push_key(order: PushOrder) -> str:
    """The parameters a stored label answers (the start hint too: it decides a simulator's label)."""
    return json.dumps(order.model_dump(mode="json", exclude={"attempt"}), sort_keys=True)


class LabelStore:
    def __init__(self, path: str | Path) -> None:
        """Open (or create, 0600) the store; PathError, with nothing left behind, if the file
        `check_store` passed still cannot be opened as SQLite."""
        self.path = Path(path)
        self._lock = threading.Lock()
        created = False
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                os.close(os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))  # before SQLite makes it 0644
                created = True
            except FileExistsError:
                pass
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.executescript(SCHEMA)
        except (OSError, sqlite3.Error) as e:
            if created:
                self.path.unlink(missing_ok=True)
            raise paths.PathError(f"--store {self.path}: cannot open it as a label store ({e})") from None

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
