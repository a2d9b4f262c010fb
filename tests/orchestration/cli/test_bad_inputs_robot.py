"""The robot rows of the bad-input table (tests/orchestration/cli/test_bad_inputs.py, whose helpers
this reuses): `robot serve`, and `learn` / a sweep's --dry-run with remote labels. Each row: exit
2, one stderr line naming the flag or file, no traceback, and the same listing of every folder
the command could write to before and after (the token file and the store are created only
once every input is good; the address is bound first, and released)."""

from __future__ import annotations

import os
import socket
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from test_bad_inputs import _refused, files, workdir  # noqa: F401 - the table's fixtures

SERVE = ["robot", "serve", "--port", "0"]
SIM = ["--executor", "sim", "--object", "cracker_box"]
OUTS = ["--token-file", "{w}/robot/token", "--store", "{w}/robot/labels.sqlite"]
LEARN = ["learn", "--data", "{d}/good.parquet", "--model", "mlp", "--strategy", "random", "--pool", "40", "--test",
         "10", "--initial", "8", "--rounds", "1", "--batch", "5", "--epochs", "1", "--out", "{w}/l", "--labels", "remote"]
DRY = ["sweep", "smoke", "--backend", "local", "--dry-run", "--set", "data.dir={w}/data", "--results-dir", "{w}/res",
       "--set", "learning.labels=remote"]

# executors in the folder the server is started from, each broken in its own way
MODULES = {
    "broken_syntax": "class Pusher:\n    def push(self, command)\n        return None\n",
    "raises_on_import": "raise RuntimeError('no arm on this network')\n",
    "raises_in_init": "class Pusher:\n    def __init__(self):\n        raise ConnectionError('arm 192.168.1.20 "
                      "unreachable')\n\n    def push(self, command):\n        return None\n",
}

# (id, argv with {d} the table's input files, {r} this table's, {w} the working folder, {port} one in use, words)
ROWS = [
    ("serve-relative-executor", [*SERVE, "--executor", ".rel:X", *OUTS], ["--executor '.rel:X'", "not a module"]),
    ("serve-retries-huge", [*SERVE, *SIM, "--retries", "99", *OUTS], ["--retries 99", "0..10"]),
    ("serve-pace-text", [*SERVE, *SIM, "--option", "pace=abc", *OUTS], ["--option", "pace"]),
    ("serve-pace-list", [*SERVE, *SIM, "--option", "pace=[1,2]", *OUTS], ["--option", "pace"]),
    ("serve-pace-nan", [*SERVE, *SIM, "--option", "pace=nan", *OUTS], ["--option", "pace", "finite"]),
    ("serve-token-blank", [*SERVE, *SIM, "--token-file", "{r}/blank-token", "--store", "{w}/s.sqlite"],
     ["blank-token", "holds no token"]),
    ("serve-token-not-utf8", [*SERVE, *SIM, "--token-file", "{r}/latin1-token", "--store", "{w}/s.sqlite"],
     ["latin1-token", "not UTF-8"]),
    ("serve-token-under-a-file", [*SERVE, *SIM, "--token-file", "{d}/plain.txt/token", "--store", "{w}/s.sqlite"],
     ["token file", "plain.txt", "cannot be created"]),
    ("serve-token-readable-by-others", [*SERVE, *SIM, "--token-file", "{r}/open-token", "--store", "{w}/s.sqlite"],
     ["open-token", "other users may read it", "chmod 600"]),
    ("serve-store-a-folder", [*SERVE, *SIM, "--token-file", "{w}/t", "--store", "{d}/folder"],
     ["--store", "folder", "is a folder"]),
    ("serve-store-not-sqlite", [*SERVE, *SIM, "--token-file", "{w}/t", "--store", "{d}/plain.txt"],
     ["--store", "plain.txt", "not an SQLite file"]),
    ("serve-store-an-mlflow-database", [*SERVE, *SIM, "--token-file", "{w}/t", "--store", "{r}/mlflow.db"],
     ["--store", "mlflow.db", "another program's database", "alembic_version"]),
    ("serve-store-a-device", [*SERVE, *SIM, "--token-file", "{w}/t", "--store", "/dev/null"],
     ["--store /dev/null", "not a regular file"]),
    ("serve-store-is-the-token-file", [*SERVE, *SIM, "--token-file", "{w}/same", "--store", "{w}/same"],
     ["--store and --token-file both name", "same"]),
    ("serve-store-name-too-long", [*SERVE, *SIM, "--token-file", "{w}/t", "--store", "{w}/" + "s" * 300],
     ["--store", "File name too long"]),
    ("serve-store-empty", [*SERVE, *SIM, "--token-file", "{w}/t", "--store", ""], ["--store is empty"]),
    ("serve-store-ends-in-slash", [*SERVE, *SIM, "--token-file", "{w}/t", "--store", "{w}/new/"],
     ["--store", "ends in /"]),
    ("serve-token-empty", [*SERVE, *SIM, "--token-file", "", "--store", "{w}/s.sqlite"], ["token file", "empty"]),
    ("serve-token-a-pipe", [*SERVE, *SIM, "--token-file", "{r}/fifo-token", "--store", "{w}/s.sqlite"],
     ["fifo-token", "not a regular file"]),
    ("serve-token-name-too-long", [*SERVE, *SIM, "--token-file", "{w}/" + "t" * 300, "--store", "{w}/s.sqlite"],
     ["token file", "File name too long"]),
    ("serve-option-without-value", [*SERVE, *SIM, "--option", "pace", *OUTS],
     ["--option", "pace", "key.path=value"]),
    ("serve-offset-max-nan", [*SERVE, *SIM, "--offset-max", "nan", *OUTS], ["--offset-max nan", "offset_max"]),
    ("serve-distance-max-absurd", [*SERVE, *SIM, "--distance-max", "1e300", *OUTS], ["--distance-max", "distance_max"]),
    ("serve-executor-syntax-error", [*SERVE, "--executor", "broken_syntax:Pusher", *OUTS],
     ["--executor 'broken_syntax:Pusher'", "broken_syntax.py, line 2: SyntaxError"]),
    ("serve-executor-raises-on-import", [*SERVE, "--executor", "raises_on_import:Pusher", *OUTS],
     ["--executor 'raises_on_import:Pusher'", "RuntimeError: no arm on this network"]),
    ("serve-executor-raises-in-init", [*SERVE, "--executor", "raises_in_init:Pusher", *OUTS],
     ["--executor 'raises_in_init:Pusher'", "Pusher(**{{}}) raised ConnectionError: arm 192.168.1.20 unreachable"]),
    ("serve-host-not-this-machine", ["robot", "serve", *SIM, "--host", "8.8.8.8", "--port", "0", *OUTS],
     ["--host 8.8.8.8", "not an address of this machine"]),
    ("serve-host-unresolvable", ["robot", "serve", *SIM, "--host", "robot-pc.invalid", "--port", "0", *OUTS],
     ["--host robot-pc.invalid", "cannot resolve"]),
    ("serve-port-in-use", ["robot", "serve", *SIM, "--port", "{port}", *OUTS], ["--port {port}", "already in use"]),
    ("learn-robot-port-out-of-range", [*LEARN, "--robot", "http://127.0.0.1:99999"], ["--robot", "url", "99999"]),
    ("learn-robot-bracket", [*LEARN, "--robot", "http://[::1"], ["--robot", "url", "http://[::1"]),
    ("learn-robot-space", [*LEARN, "--robot", "http://robot pc:8765"], ["--robot", "url", "no spaces"]),
    ("learn-token-blank", [*LEARN, "--token-file", "{r}/blank-token"], ["blank-token", "holds no token"]),
    ("learn-token-not-utf8", [*LEARN, "--token-file", "{r}/latin1-token"], ["latin1-token", "not UTF-8"]),
    ("learn-token-under-a-file", [*LEARN, "--token-file", "{d}/plain.txt/token"], ["token file", "plain.txt"]),
    ("learn-token-readable-by-others", [*LEARN, "--token-file", "{r}/open-token"], ["open-token", "chmod 600"]),
    ("learn-token-empty", [*LEARN, "--token-file", ""], ["token_file", "at least 1 character"]),
    ("learn-give-up-after-0", [*LEARN, "--give-up-after", "0"], ["--give-up-after", "greater than 0"]),
    ("sweep-robot-port-out-of-range", [*DRY, "--set", "learning.remote.url=http://127.0.0.1:99999"],
     ["learning.remote.url", "99999"]),
    ("sweep-robot-space", [*DRY, "--set", "learning.remote.url=http://robot pc:8765"], ["learning.remote.url"]),
    ("sweep-robot-bracket", [*DRY, "--set", "learning.remote.url=http://[::1"], ["learning.remote.url", "IPv6"]),
    ("sweep-token-not-utf8", [*DRY, "--set", "learning.remote.token_file={r}/latin1-token"],
     ["learning.remote.token_file", "latin1-token", "not UTF-8"]),
    ("sweep-token-blank", [*DRY, "--set", "learning.remote.token_file={r}/blank-token"],
     ["learning.remote.token_file", "blank-token", "holds no token"]),
    ("sweep-token-empty", [*DRY, "--set", "learning.remote.token_file="], ["learning.remote.token_file"]),
    ("sweep-token-under-a-file", [*DRY, "--set", "learning.remote.token_file={d}/plain.txt/token"],
     ["learning.remote.token_file", "plain.txt", "cannot read it"]),
]


@pytest.fixture(scope="module")
def robot_files(tmp_path_factory) -> Path:
    """Token files that are not tokens, and a real MLflow store."""
    import mlflow

    d = tmp_path_factory.mktemp("robot-inputs")
    for name, content, mode in [("blank-token", b"   \n\t\n", 0o600), ("latin1-token", "clé-" .encode("latin-1") * 8, 0o600),
                                ("open-token", b"o" * 43 + b"\n", 0o644)]:
        (d / name).write_bytes(content)
        (d / name).chmod(mode)
    os.mkfifo(d / "fifo-token", 0o600)  # reading it would block: refused before it is opened
    mlflow.MlflowClient(tracking_uri=f"sqlite:///{d / 'mlflow.db'}").search_experiments()  # creates its tables
    return d


@pytest.fixture
def busy_port() -> Iterator[int]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        yield s.getsockname()[1]


@pytest.mark.parametrize("argv, words", [pytest.param(a, w, id=i) for i, a, w in ROWS])
def test_bad_robot_input_is_one_line_exit_2_and_writes_nothing(files, robot_files, workdir, busy_port,  # noqa: F811
                                                               monkeypatch, capsys, argv, words) -> None:
    for name, text in MODULES.items():
        (workdir / f"{name}.py").write_text(text)
    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # Python's cache of the user's module is not ours
    monkeypatch.setattr(sys, "path", list(sys.path))
    for name in MODULES:
        monkeypatch.delitem(sys.modules, name, raising=False)
    fill = {"d": files, "r": robot_files, "w": workdir, "port": busy_port}
    argv = [a.format(**fill) for a in argv]
    words = [w.format(**fill) for w in words]
    _refused(argv, words, (files, robot_files, workdir), capsys)  # the main table's check: one line, exit 2, nothing written
