"""Test helpers: free ports, an `mlflow server` started as a separate process on 127.0.0.1 (the
README's cluster recipe), stopped with its whole process group, and what /proc says about the
processes a server left. Imported only by conftest.py: tests get these as fixtures."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from orchestration.cli.commands.ui import command, server_env, stop_group

GUARD = command.__module__  # `ui`'s guard, run as `python -m GUARD PARENT_PID CMD...`


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_healthy(url: str, proc: subprocess.Popen | None = None, timeout_s: float = 180.0) -> None:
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
        # under `ui`'s guard, which stops the server when this process is gone: a pytest killed
        # from outside (a timeout, SIGKILL) would otherwise leave it holding its port
        cmd = [sys.executable, "-m", GUARD, str(os.getpid()),
               *command(f"sqlite:///{self.folder / 'mlflow.db'}", self.port)]
        env = server_env()
        with self.log.open("ab") as log:
            self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            wait_healthy(self.url, self.proc)
        except BaseException:  # a server that never answered is still ours to stop
            self.stop(grace_s=0)
            raise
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


def port_is_free(port: int) -> bool:
    """Whether a server could bind `port` on 127.0.0.1 now."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as a server binds: TIME_WAIT is no holder
        try:
            s.bind(("127.0.0.1", port))
            s.listen()
        except OSError:
            return False
    return True


def processes() -> list[tuple[int, int, int, str]]:
    """(pid, ppid, pgid, state) of every process, from /proc."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            out.append((int(d.name), int(fields[1]), int(fields[2]), fields[0]))
    return out


def server_group(ui_pid: int) -> int | None:
    """The process group of the `mlflow server` that the ui command started (a child of it)."""
    return next((pgid for pid, ppid, pgid, _ in processes() if ppid == ui_pid), None)


def alive_in_group(pgid: int) -> list[int]:
    return [pid for pid, _, g, state in processes() if g == pgid and state != "Z"]


def listening(root: int) -> set[tuple[str, int, str]]:
    """(address, port, process name) of every listening TCP socket of `root`'s process tree."""
    import psutil

    try:
        top = psutil.Process(root)
        tree = {p.pid: p for p in [top, *top.children(recursive=True)]}
    except psutil.NoSuchProcess:
        return set()
    out = set()
    for c in psutil.net_connections(kind="inet"):
        if c.pid in tree and c.status == psutil.CONN_LISTEN:
            try:
                name = tree[c.pid].name()
            except psutil.NoSuchProcess:
                name = "?"
            out.add((c.laddr.ip, c.laddr.port, name))
    return out


def is_loopback(ip: str) -> bool:
    import ipaddress

    addr = ipaddress.ip_address(ip)
    mapped = getattr(addr, "ipv4_mapped", None)  # ::ffff:127.0.0.1
    return (mapped or addr).is_loopback
