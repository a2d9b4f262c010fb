"""The bad-input table's rows for the tracking store and the results folder (`sweep
--results-dir`, `ui`, `report`): the real command, in this process, exits 2 with one line on
stderr naming the flag or file at fault, prints no traceback, and writes nothing — the listing of
every folder it could write to (the input files, the working folder, which holds the store it
would create) is the same before and after. A mistyped store is never created, a folder given as
the store is refused at once (MLflow would retry it for minutes), a sweep refused for its results
folder leaves no parent run behind (no store at all)."""

from __future__ import annotations

import socket
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_bad_inputs import _refused, files, workdir  # noqa: F401 - the table's fixtures, used by name

from components import paths
from orchestration.cli.main import main

SWEEP = ["sweep", "smoke", "--backend", "local", "--set", "data.dir={w}/data"]
STORE = "sqlite:///{w}/mlflow.db"  # the store a sweep here would create: its absence is checked by the listing

# (id, argv with {d} = the input files, {w} = the working folder, {port} = a port another socket holds,
#  {free} = a free port, words the line names)
ROWS = [
    ("sweep-results-dir-under-a-file", [*SWEEP, "--tracking-uri", STORE, "--results-dir", "{d}/plain.txt/res"],
     ["--results-dir", "plain.txt", "cannot be created"]),
    ("sweep-results-dir-is-a-file", [*SWEEP, "--tracking-uri", STORE, "--results-dir", "{d}/plain.txt"],
     ["--results-dir", "plain.txt", "is a file"]),
    ("sweep-results-dir-under-a-file-its-own-store", [*SWEEP, "--results-dir", "{d}/plain.txt/res"],
     ["--results-dir", "plain.txt"]),
    ("sweep-dry-run-results-dir-under-a-file", [*SWEEP, "--dry-run", "--results-dir", "{d}/plain.txt/res"],
     ["--results-dir", "plain.txt"]),
    ("ui-mistyped-store", ["ui", "--port", "{free}", "--tracking-uri", "sqlite:///{w}/mlfow.db"],
     ["--tracking-uri", "mlfow.db", "no MLflow store"]),
    ("ui-store-is-a-folder", ["ui", "--port", "{free}", "--tracking-uri", "sqlite:///{d}/folder"],
     ["--tracking-uri", "folder", "is a folder"]),
    ("ui-store-not-sqlite", ["ui", "--port", "{free}", "--tracking-uri", "sqlite:///{d}/plain.txt"],
     ["--tracking-uri", "plain.txt", "not an MLflow store"]),
    ("ui-store-another-database", ["ui", "--port", "{free}", "--tracking-uri", "sqlite:///{d}/labels.db"],
     ["--tracking-uri", "labels.db", "not an MLflow store"]),
    ("ui-port-taken", ["ui", "--port", "{port}", "--tracking-uri", "sqlite:///{d}/mlflow.db"],
     ["--port {port}", "taken", "another --port"]),
    ("report-mistyped-store", ["report", "smoke", "--tracking-uri", "sqlite:///{w}/mlfow.db"],
     ["--tracking-uri", "mlfow.db", "no MLflow store"]),
    ("report-store-is-a-folder", ["report", "smoke", "--tracking-uri", "sqlite:///{d}/folder"],
     ["--tracking-uri", "folder", "is a folder"]),
    ("report-store-another-database", ["report", "smoke", "--tracking-uri", "sqlite:///{d}/labels.db"],
     ["--tracking-uri", "labels.db", "not an MLflow store"]),
    ("report-out-is-a-file", ["report", "smoke", "--tracking-uri", "sqlite:///{d}/mlflow.db", "--out", "{d}/plain.txt"],
     ["--out", "plain.txt", "is a file"]),
    ("report-out-under-a-file", ["report", "smoke", "--tracking-uri", "sqlite:///{d}/mlflow.db",
                                 "--out", "{d}/plain.txt/r"], ["--out", "plain.txt", "cannot be created"]),
    ("report-hacman-curves-missing", ["report", "smoke", "--tracking-uri", "sqlite:///{d}/mlflow.db",
                                      "--hacman-curves", "{d}/no_curves.csv"],
     ["--hacman-curves", "no_curves.csv", "not a file"]),
    ("report-hacman-curves-a-folder", ["report", "smoke", "--tracking-uri", "sqlite:///{d}/mlflow.db",
                                       "--hacman-curves", "{d}/folder"], ["--hacman-curves", "folder", "not a file"]),
    ("report-hacman-curves-not-curves", ["report", "smoke", "--tracking-uri", "sqlite:///{d}/mlflow.db",
                                         "--out", "{w}/rep", "--hacman-curves", "{d}/plain.txt"], ["plain.txt", "HACMan curves"]),
]


@pytest.fixture(scope="module")
def stores(files: Path) -> Path:  # noqa: F811 - the table's fixture, named as the test asks for it
    """Beside the table's files: an MLflow store with one experiment, and another program's
    SQLite database (a robot label store's shape)."""
    from orchestration.store.tracking import Tracker

    t = Tracker(f"sqlite:///{files / 'mlflow.db'}")
    t.check()
    t.experiment("smoke")
    with sqlite3.connect(files / "labels.db") as con:
        con.execute("CREATE TABLE labels (run TEXT, push_id INTEGER, PRIMARY KEY (run, push_id))")
    return files


@pytest.fixture
def taken_port() -> Iterator[int]:
    """A port on 127.0.0.1 that another program listens on."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


@pytest.mark.parametrize("argv, words", [pytest.param(a, w, id=i) for i, a, w in ROWS])
def test_bad_store_or_results_input_is_one_line_exit_2_and_writes_nothing(
        stores, workdir, taken_port, free_port, capsys, argv, words) -> None:  # noqa: F811
    fill = {"d": stores, "w": workdir, "port": taken_port, "free": free_port()}
    argv = [a.format(**fill) for a in argv]
    words = [w.format(**fill) for w in words]
    _refused(argv, words, (stores, workdir), capsys)  # the main table's check: one line, exit 2, nothing written


def test_results_dir_holds_the_store_and_the_robot_label_journals(workdir, capsys) -> None:  # noqa: F811
    """`--results-dir` moves every output of the sweep: its MLflow store and, with labels from a
    robot, the label journals go under it (unless set apart on purpose), not under the repository."""
    token = workdir / "token"
    token.write_text("a-token-of-sufficient-length-0123456789\n")
    token.chmod(0o600)
    res = workdir / "res"
    remote = ["--set", "learning.labels=remote", "--set", f"learning.remote.token_file={token}"]
    assert main([*(a.format(w=workdir) for a in SWEEP), "--dry-run", *remote, "--results-dir", str(res)]) == 0
    out = capsys.readouterr().out
    assert f"store sqlite:///{res / paths.MLFLOW_DB.name}" in out, out
    assert f"journals under {res / 'robot' / 'journal'}" in out, out
    apart = workdir / "journals"
    assert main([*(a.format(w=workdir) for a in SWEEP), "--dry-run", *remote, "--results-dir", str(res),
                 "--set", f"learning.remote.journal_dir={apart}", "--tracking-uri", f"sqlite:///{workdir / 'x.db'}"]) == 0
    out = capsys.readouterr().out
    assert f"store sqlite:///{workdir / 'x.db'}" in out and f"journals under {apart}" in out, out
