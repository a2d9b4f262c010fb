"""A local Ray listens on loopback only: every socket that the smoke sweep's process tree listens
on while it runs with `--backend ray` (driver, gcs_server, raylet, workers, dashboard agent,
monitor, runtime-env agent; collection, live-labelling simulators, learners and planners all
started) is bound to 127.0.0.1."""

from __future__ import annotations

import ipaddress
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ray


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
    addr = ipaddress.ip_address(ip)
    mapped = getattr(addr, "ipv4_mapped", None)  # ::ffff:127.0.0.1
    return (mapped or addr).is_loopback


def test_a_local_ray_sweep_listens_on_loopback_only(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")}
    cmd = [sys.executable, "-m", "orchestration.cli.main", "sweep", "smoke", "--backend", "ray",
           "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}", "--results-dir", str(tmp_path),
           "--set", f"data.dir={tmp_path / 'datasets'}", "--set", "learning.labels=simulator"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: set[tuple[str, int, str]] = set()
    names: set[str] = set()
    try:
        deadline = time.monotonic() + 600
        while proc.poll() is None and time.monotonic() < deadline:
            now = listening(proc.pid)
            seen |= now
            names |= {n for _, _, n in now}
            time.sleep(0.5)
    finally:
        if proc.poll() is None:
            proc.kill()
        out = proc.communicate()[0]
    assert proc.returncode == 0, out[-3000:]
    assert "0 failed" in out, out[-3000:]
    # the sockets of every kind of process were seen, so the check covers them
    assert {"gcs_server", "raylet"} <= names and any(n.startswith("ray::") for n in names), names
    assert any("SimulatorActor" in n for n in names) and any("LearnerActor" in n for n in names), names
    wide = sorted(s for s in seen if not is_loopback(s[0]))
    assert not wide, f"listening beyond loopback: {wide}"
