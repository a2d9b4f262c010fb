"""An rl cell end to end on a real local Ray with a real MLflow store: `activepusher sweep`
SIGKILLed mid-training, the same command run again continues the cell from its checkpoint and
ends exactly where an uninterrupted training ends (same replay buffer, networks and curve: no
interaction lost or repeated); the cell's finished run holds the whole curve, each evaluation
once, and the networks; the killed driver's run is marked KILLED; a third run skips the cell."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from mlflow.tracking import MlflowClient
from rl_checks import kill_mid_training

from components.planning.tasks import load_task
from components.rl.config import load_hacman_config
from components.rl.training import CHECKPOINT, LocalExecutor, Trainer
from orchestration.store import tracking as tr
from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep
from orchestration.sweep.rl_runner import read_curve

pytestmark = pytest.mark.ray

# a training of a few seconds: small networks, 2 evaluation problems of at most 3 pushes
TINY = {"hidden": [16], "encoder": [8, 16], "batch_size": 8, "eval_problems": 2, "eval_every": 30, "max_pushes": 3,
        "checkpoint_every": 4, "learning_starts": 8, "updates_per_interaction": 1}
N = 60
KEY = "rl/push_to_region/hacman/seed0"
SETS = ["hacman.tasks=[push_to_region]", f"hacman.interactions={N}",
        "hacman.set={" + ", ".join(f"{k}: {v}" for k, v in TINY.items()) + "}"]


def test_a_killed_sweep_resumes_its_rl_cell_from_the_checkpoint(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cmd = [sys.executable, "-m", "orchestration.cli.main", "sweep", "hacman", "--backend", "ray", "--tracking-uri", uri,
           "--results-dir", str(tmp_path), "--no-report"]
    for s in SETS:
        cmd += ["--set", s]
    folder = tmp_path / "sweeps" / "hacman" / KEY.replace("/", "__")

    at_kill = kill_mid_training(cmd, folder / CHECKPOINT, at_least=12, timeout_s=300)
    assert 12 <= at_kill < N

    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]

    # the uninterrupted training, pushes in this process (the actors' outcomes are the same)
    task = load_task("push_to_region")
    ref = Trainer(task, load_hacman_config([f"{k}={v}" for k, v in TINY.items()]), 0, LocalExecutor(task), None)
    ref.run(N)
    got = torch.load(folder / CHECKPOINT, weights_only=False)
    n = ref.buffer.size()
    assert got["interactions"] == N and got["buffer"].size() == n == N // 2
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(getattr(got["buffer"], name)[:n], getattr(ref.buffer, name)[:n])
    assert got["agent"]["updates"] == ref.agent.updates > 0
    for key, value in got["agent"]["actor"].items():
        torch.testing.assert_close(value, ref.agent.actor.state_dict()[key], rtol=0, atol=0)
    assert [r["interactions"] for r in read_curve(folder / "curve.csv")] == ["0", "30", "60"]  # each evaluation once

    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("hacman").experiment_id
    runs = client.search_runs([exp], filter_string=f"tags.`{tr.TAG_CELL_KEY}` = '{KEY}'")
    assert sorted(r.info.status for r in runs) == ["FINISHED", "KILLED"]
    run = next(r for r in runs if r.info.status == "FINISHED")
    assert run.data.tags[tr.TAG_CELL_KIND] == "rl" and run.data.params["hacman.eval_every"] == "30"
    history = sorted(client.get_metric_history(run.info.run_id, "success"), key=lambda m: m.step)
    assert [(m.step, m.value) for m in history] == [(p.interactions, p.success) for p in ref.curve]
    assert {"networks.pt", "curve.csv"} <= {a.path for a in client.list_artifacts(run.info.run_id)}

    again = run_sweep(load_sweep("hacman", SETS), backend="local", tracking_uri=uri, results_dir=tmp_path,
                      progress=False, report=False)
    assert (again.skipped, again.done, again.failed) == (1, 0, 0)
