"""What the robot tests share, as fixtures: `robot(*args)` starts `activepusher robot serve` as its
own process on 127.0.0.1 (stopped after the test), `dataset` is a 60-push cracker_box dataset
collected by the simulator, `cli` says how to start the command as a process."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from components.config import REPO_ROOT


@dataclass(frozen=True)
class Cli:
    """`activepusher` as a process: `argv` through `python -m` (the repository on PYTHONPATH), or
    `console`, the installed console script, which (unlike `python -m`) puts no working
    directory on sys.path: what a user runs."""

    argv: list[str] = field(default_factory=lambda: [sys.executable, "-m", "orchestration.cli.main"])
    env: dict[str, str] = field(default_factory=lambda: {**os.environ, "PYTHONPATH": str(REPO_ROOT),
                                                          "MLFLOW_DISABLE_TELEMETRY": "true"})
    console: list[str] = field(default_factory=lambda: [str(Path(sys.executable).parent / "activepusher")])


class RobotServer:
    """`activepusher robot serve` as its own process; `kill()` stands for a crash, `start()` again
    (same port, token and store) for the robot coming back."""

    def __init__(self, folder: Path, *args: str, cwd: Path | None = None, console: bool = False) -> None:
        self.folder, self.args, self.cwd = folder, list(args), cwd
        self.command = Cli().console if console else Cli().argv
        self.token_file = folder / "token"
        self.store = folder / "labels.sqlite"
        self.err = folder / "server.err"
        self.port = 0
        self.proc: subprocess.Popen | None = None
        self.url = ""

    def start(self) -> RobotServer:
        cmd = [*self.command, "robot", "serve", *self.args, "--port", str(self.port), "--token-file",
               str(self.token_file), "--store", str(self.store)]
        self.proc = subprocess.Popen(cmd, env=Cli().env, cwd=self.cwd, stdout=subprocess.PIPE,
                                     stderr=self.err.open("ab"), text=True)
        line = self.proc.stdout.readline() if self.proc.stdout else ""
        if "robot server on http://" not in line:
            self.stop()
            raise RuntimeError(f"the robot server did not start: {line!r} {self.err.read_text()}")
        self.url = line.split(" ")[3]
        self.port = int(self.url.rsplit(":", 1)[1])
        return self

    def kill(self) -> None:
        if self.proc is not None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=30)
            self.proc = None

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self.proc = None

    def token(self) -> str:
        return self.token_file.read_text().strip()

    def auth(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token()}"}

    def rows(self, table: str) -> list[tuple]:
        with sqlite3.connect(self.store) as db:
            return db.execute(f"SELECT run, push_id, attempt FROM {table}").fetchall()


@pytest.fixture
def cli() -> Cli:
    return Cli()


def _servers(root: Path):
    started: list[RobotServer] = []

    def make(*args: str, cwd: Path | None = None, console: bool = False) -> RobotServer:
        folder = root / f"robot{len(started)}"
        folder.mkdir()
        s = RobotServer(folder, *args, cwd=cwd, console=console)
        started.append(s)
        return s.start()

    yield make
    for s in started:
        s.stop()


@pytest.fixture
def robot(tmp_path: Path):
    """`robot(*args, cwd=None, console=False)` starts a server (stopped after the test)."""
    yield from _servers(tmp_path)


@pytest.fixture(scope="module")
def module_robot(tmp_path_factory):
    """`robot` for a server that several tests of a module share (stopped after the module)."""
    yield from _servers(tmp_path_factory.mktemp("servers"))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("data") / "cracker_box.parquet"
    from orchestration.cli.main import main

    assert main(["collect", "--object", "cracker_box", "--n", "60", "--seed", "0", "--out", str(path),
                 "--backend", "local"]) == 0
    return path
