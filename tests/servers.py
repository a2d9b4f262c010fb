"""Test helpers: free ports and an `mlflow server` started as a separate process on 127.0.0.1
(the README's cluster recipe), stopped with its whole process group."""

from __future__ import annotations

import os
import socket
import subprocess
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from orchestration.commands.ui import command, stop_group


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_healthy(url: str, proc: subprocess.Popen | None = None, timeout_s: float = 90.0) -> None:
    deadline = time.time() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(url + "/health", timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            if time.time() > deadline or (proc is not None and proc.poll() is not None):
                raise
        time.sleep(0.3)


class MlflowServer:
    """`mlflow server` on 127.0.0.1:port over a sqlite store in `folder`; stop() and start() again
    (same port, same store) stand for a tracking server that goes away and comes back."""

    def __init__(self, folder: Path, port: int | None = None):
        self.folder = folder
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.proc: subprocess.Popen | None = None
        self.log = folder / "mlflow-server.log"

    def start(self) -> MlflowServer:
        self.folder.mkdir(parents=True, exist_ok=True)
        cmd = command(f"sqlite:///{self.folder / 'mlflow.db'}", self.port)
        env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
        with self.log.open("ab") as log:
            self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        wait_healthy(self.url, self.proc)
        return self

    def stop(self, grace_s: float = 10.0) -> None:
        if self.proc is not None:
            stop_group(self.proc, grace_s)
            self.proc.wait(timeout=30)
            self.proc = None


@contextmanager
def mlflow_server(folder: Path) -> Iterator[MlflowServer]:
    server = MlflowServer(folder).start()
    try:
        yield server
    finally:
        server.stop()
