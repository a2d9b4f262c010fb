"""The smoke sweep on a real local Ray with 2 CPUs, labels live from simulator actors: recorded
completely in MLflow, and with a learner actor and a simulator actor killed mid-cell, every
learning cell still ends with exactly the labels, choices and errors of an undisturbed run."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from orchestration.execution.actors import SimulatorActor
from orchestration.sweep.cells import expand
from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep

pytestmark = pytest.mark.ray


def test_smoke_sweep_on_ray_survives_killed_learner_and_simulator(tmp_path: Path, check_recorded_sweep,
                                                                  labelled_indices, reference_learning) -> None:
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

    s = run_sweep(cfg, backend="ray", num_cpus=2, tracking_uri=uri, results_dir=tmp_path, progress=False,
                  hook=kill_workers)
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
