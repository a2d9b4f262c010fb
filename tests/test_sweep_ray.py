"""The smoke sweep on a real local Ray with 2 CPUs: recorded completely in MLflow, the same
learning choices as in-process, and a learner actor killed mid-cell is replaced and its cell
redone with exactly the same labels."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from orchestration.driver import run_sweep
from orchestration.sweep_config import load_sweep

from sweep_checks import check_recorded_sweep, labelled_indices

pytestmark = pytest.mark.ray


def test_smoke_sweep_on_ray_survives_a_killed_learner(tmp_path: Path) -> None:
    data_dir = tmp_path / "datasets"
    cfg = load_sweep("smoke", [f"data.dir={data_dir}"])
    uri = f"sqlite:///{tmp_path / 'ray' / 'mlflow.db'}"
    killed: list[tuple[str, int]] = []

    def kill_first_learner(event, cell, rt, actor):
        if event == "start" and cell.kind == "learn" and not killed:
            os.kill(actor.pid, signal.SIGKILL)  # the worker process dies while running the cell
            killed.append((cell.key, actor.pid))

    s = run_sweep(cfg, backend="ray", num_cpus=2, tracking_uri=uri, results_dir=tmp_path / "ray",
                  progress=False, hook=kill_first_learner)
    assert killed and s.restarts >= 1
    assert s.failed == 0 and s.done == s.total
    runs = check_recorded_sweep(uri, cfg)
    key = killed[0][0]
    assert runs[key].data.metrics["labels"] == cfg.learning.sizes()[-1]

    # the same sweep in-process (reusing the dataset) chooses exactly the same pushes
    local_uri = f"sqlite:///{tmp_path / 'local' / 'mlflow.db'}"
    s2 = run_sweep(cfg, backend="local", tracking_uri=local_uri, results_dir=tmp_path / "local",
                   progress=False, report=False)
    assert s2.failed == 0
    assert labelled_indices(tmp_path / "ray", cfg) == labelled_indices(tmp_path / "local", cfg)
