"""The smoke sweep on a real local Ray with 2 CPUs, labels live from simulator actors: recorded
completely in MLflow, and with a learner actor and a simulator actor killed mid-cell, every
learning cell still ends with exactly the labels, choices and errors of an undisturbed run.

While it runs, every socket its process tree listens on (the driver, gcs_server, raylet, the
workers, the dashboard agent, the monitor, the runtime-env agent; collection, live-labelling
simulators, learners and planners all started) is bound to 127.0.0.1: a local Ray is loopback only."""

from __future__ import annotations

import json
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from orchestration.execution.actors import SimulatorActor
from orchestration.sweep.cells import expand
from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep

pytestmark = pytest.mark.ray


def test_smoke_sweep_on_ray_survives_killed_learner_and_simulator_and_listens_on_loopback_only(
        tmp_path: Path, check_recorded_sweep, labelled_indices, reference_learning, listening, is_loopback,
        monkeypatch) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'datasets'}", "learning.labels=simulator"])
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    killed: list[str] = []

    def kill_workers(event, cell, rt, actor):
        if event != "start" or cell.kind != "learn":
            return
        if not killed:  # the learner running the first learning cell
            os.kill(actor.pid, signal.SIGKILL)
            killed.append(f"learner {cell.key}")
        elif len(killed) == 1:  # a simulator labelling for the second one
            sim = next(a for a in rt.actors if a.cls is SimulatorActor)
            os.kill(sim.pid, signal.SIGKILL)
            killed.append(f"simulator {cell.key}")

    seen: set[tuple[str, int, str]] = set()
    running = threading.Event()

    def watch_sockets() -> None:
        while not running.wait(0.5):
            seen.update(listening(os.getpid()))

    watcher = threading.Thread(target=watch_sockets, daemon=True)
    watcher.start()
    try:
        s = run_sweep(cfg, backend="ray", num_cpus=2, tracking_uri=uri, results_dir=tmp_path, progress=False,
                      hook=kill_workers)
    finally:
        running.set()
        watcher.join(timeout=30)
    names = {n for _, _, n in seen}  # the sockets of every kind of process were seen: the check covers them
    assert {"gcs_server", "raylet"} <= names and any(n.startswith("ray::") for n in names), names
    assert any("SimulatorActor" in n for n in names) and any("LearnerActor" in n for n in names), names
    assert any("PlannerActor" in n for n in names), names
    assert not sorted(x for x in seen if not is_loopback(x[0])), "listening beyond loopback"
    assert len(killed) == 2 and s.restarts >= 2
    assert s.failed == 0 and s.done == s.total
    runs = check_recorded_sweep(uri, cfg)

    # reference: the same runs in this process, labels from the pool, nothing killed
    refs = reference_learning(cfg)
    got = labelled_indices(tmp_path, cfg)
    for c in expand(cfg):
        if c.kind != "learn":
            continue
        ref = refs[c.key]
        assert got[c.key] == ref[-1]["labelled"], c.key  # same pushes, in the same order, none twice
        r = runs[c.key]
        assert r.data.metrics["labels"] == r.data.metrics["live_labels"] == len(ref[-1]["labelled"])
        np.testing.assert_allclose(r.data.metrics["final_test_se2"], ref[-1]["test_se2"], rtol=1e-6)
        rounds = sorted((tmp_path / "sweeps" / "smoke" / c.slug / "rounds").glob("round*.json"))
        assert [json.loads(p.read_text())["round"] for p in rounds] == list(range(cfg.learning.rounds + 1))
