"""Memory pressure from another program is the machine's fault, not the cell's: under a lowered
`RAY_memory_usage_threshold`, a helper process takes a few GB while the smoke sweep learns (or as
it starts its workers), Ray's memory monitor kills our worker (it cannot kill the helper), the
helper then frees its memory, and the sweep retries after the pause, says in one line what
happened, and finishes with every cell FINISHED exactly once.

The helper holds memory only until a worker of ours died (or 60 s at most), and is always
stopped; the threshold leaves the sweep's own growth and other programs' a few GB of headroom.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from orchestration.execution import restart
from orchestration.execution.restart import RestartPolicy
from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep

pytestmark = pytest.mark.ray

GB = 1e9
HEADROOM_GB = 4.0  # between the memory used when the sweep starts and Ray's kill threshold
OVERSHOOT_GB = 1.5  # how far the helper takes the node above the threshold
MAX_HOLD_GB = 6.0
MAX_HOLD_S = 60.0

HOLDER = """
import sys, time
import numpy as np
block = np.ones(int(float(sys.argv[1]) / 8))  # every page touched: resident, not just reserved
print("held", flush=True)
deadline = time.monotonic() + float(sys.argv[2])
while time.monotonic() < deadline:
    time.sleep(0.1)
"""


def _used_bytes() -> tuple[float, float]:
    import psutil

    vm = psutil.virtual_memory()
    return float(vm.total - vm.available), float(vm.total)


def test_a_worker_killed_for_memory_is_retried_and_the_sweep_finishes(tmp_path: Path, monkeypatch, capsys,
                                                                     check_recorded_sweep_without_report) -> None:
    import psutil

    used, total = _used_bytes()
    threshold = min(0.99, (used + HEADROOM_GB * GB) / total)
    monkeypatch.setenv("RAY_memory_usage_threshold", f"{threshold:.4f}")  # read by the raylet Ray starts
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    # the policy's memory pause, shortened: the helper frees its memory at once (the default 30 s,
    # for pressure that lasts, is test_pool's)
    monkeypatch.setattr(restart, "DEFAULT_POLICY", RestartPolicy(memory_backoff_s=3.0))
    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'datasets'}"])
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    helper: list[subprocess.Popen[str]] = []
    watched: set[int] = set()
    killed: list[int] = []

    def free_when_a_worker_died() -> None:
        proc = helper[0]
        deadline = time.monotonic() + MAX_HOLD_S
        while time.monotonic() < deadline and proc.poll() is None:
            gone = [p for p in list(watched) if not psutil.pid_exists(p)]
            if gone:
                killed.extend(gone)
                break
            time.sleep(0.1)
        proc.kill()  # frees its memory at once
        proc.wait()

    def press_memory(event, cell, rt, actor) -> None:
        if event != "start" or cell.kind != "learn":
            return
        watched.update(a.pid for a in rt.actors if a.pid)
        if helper:
            return
        now, _ = _used_bytes()
        hold = min(MAX_HOLD_GB * GB, threshold * total - now + OVERSHOOT_GB * GB)
        helper.append(subprocess.Popen([sys.executable, "-c", HOLDER, str(max(hold, 0.5 * GB)), str(MAX_HOLD_S)],
                                       stdout=subprocess.PIPE, text=True))
        assert helper[0].stdout is not None and helper[0].stdout.readline().strip() == "held"
        threading.Thread(target=free_when_a_worker_died, daemon=True).start()

    try:
        s = run_sweep(cfg, backend="ray", num_cpus=2, tracking_uri=uri, results_dir=tmp_path, progress=False,
                      report=False, hook=press_memory)
    finally:
        for p in helper:
            if p.poll() is None:
                p.kill()
                p.wait()
    err = capsys.readouterr().err
    assert helper and killed, "the memory monitor killed none of our workers"
    assert s.failed == 0 and s.done == s.total, s.failures
    assert s.restarts >= 1
    lines = [ln for ln in err.splitlines() if "worker killed by Ray" in ln and "retrying" in ln]
    assert lines and "node memory at" in lines[0] and "other processes" in lines[0], err[-3000:]
    assert "retrying" in lines[0] and " in 3 s (fault 1)" in lines[0], lines[0]  # the memory pause
    check_recorded_sweep_without_report(uri, cfg)  # every cell FINISHED exactly once
    assert os.environ.get("RAY_memory_usage_threshold") == f"{threshold:.4f}"


START_HEADROOM_GB = 2.5  # the start-up case: the sweep has loaded nothing yet when the helper presses


class _SaidKill:
    """stderr as the sweep writes it, calling `then()` once the sweep has said that Ray killed one
    of its workers for memory: the moment the other program goes away."""

    def __init__(self, stream, then) -> None:
        self.stream, self.then, self.said = stream, then, 0

    def write(self, text: str) -> int:
        n = self.stream.write(text)
        if "worker killed by Ray" in text:
            self.said += 1
            self.then()
        return n

    def __getattr__(self, name: str):
        return getattr(self.stream, name)


def test_workers_killed_for_memory_as_they_start_are_retried_and_the_sweep_finishes(
        tmp_path: Path, monkeypatch, capsys, check_recorded_sweep_without_report) -> None:
    """Another program holds memory as the sweep starts its first simulators, and again as it
    starts its learners: Ray kills each before its first reply. Today's failure was every cell
    failed in a second with Ray's paragraph; each start must instead be a fault retried after the
    memory pause, said in one line."""
    used, total = _used_bytes()
    threshold = min(0.99, (used + START_HEADROOM_GB * GB) / total)
    monkeypatch.setenv("RAY_memory_usage_threshold", f"{threshold:.4f}")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(restart, "DEFAULT_POLICY", RestartPolicy(memory_backoff_s=2.0))
    # a dataset, a baseline and a learning cell: simulators, then learners start (planners start as learners do)
    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'datasets'}", "planning.enabled=false",
                               "learning.strategies=[random]"])
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    helpers: list[subprocess.Popen[str]] = []

    def free() -> None:
        for p in helpers:
            if p.poll() is None:
                p.kill()
                p.wait()

    def press(event, cell, rt, actor) -> None:
        # before the first simulator starts, and as the learners start once the dataset is in
        if (event, cell.kind) not in (("start", "data"), ("done", "data")):
            return
        now, _ = _used_bytes()
        hold = min(MAX_HOLD_GB * GB, threshold * total - now + OVERSHOOT_GB * GB)
        proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(max(hold, 0.5 * GB)), str(MAX_HOLD_S)],
                                stdout=subprocess.PIPE, text=True)
        helpers.append(proc)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"

    said = _SaidKill(sys.stderr, free)
    monkeypatch.setattr(sys, "stderr", said)
    try:
        s = run_sweep(cfg, backend="ray", num_cpus=2, tracking_uri=uri, results_dir=tmp_path, progress=False,
                      report=False, hook=press)
    finally:
        free()
    monkeypatch.undo()
    err = capsys.readouterr().err
    assert len(helpers) == 2 and said.said >= 2, (s.describe(), err[-3000:])
    assert s.failed == 0 and s.done == s.total, s.describe()
    kills = [ln for ln in err.splitlines() if "worker killed by Ray" in ln]
    starts = [ln for ln in kills if "retrying the start of 2 simulators in 2 s (fault 1)" in ln]
    assert starts and starts[0].startswith("node memory at ") and "Ray kills above" in starts[0], kills
    cells = [ln for ln in kills if ln.split("retrying ")[-1].startswith(("learn/", "baseline/"))]
    assert cells, kills  # a learner killed before its first reply: its cell is retried, not failed
    assert "Refer to the documentation" not in err and "Object store memory usage" not in err, err[-3000:]
    check_recorded_sweep_without_report(uri, cfg)  # every cell FINISHED exactly once
