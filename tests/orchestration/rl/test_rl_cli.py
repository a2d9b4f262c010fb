"""`activepusher rl train` refuses bad input in one line with exit status 2 before any work,
writing nothing; HACMan's pushes on Ray actors are the pushes run in-process."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from components.planning.tasks import load_task
from components.rl.config import load_hacman_config
from components.rl.training import LocalExecutor, Trainer
from orchestration.cli.main import main


@pytest.mark.parametrize(("extra", "message"), [
    (["--task", "push_to_nowhere"], "unknown task 'push_to_nowhere'; known tasks: push_to_edge, push_to_region"),
    (["--interactions", "0"], "--interactions 0: must be"),
    (["--interactions", "21"], "--interactions 21: must be a multiple of envs = 2"),
    (["--set", "gamma=2"], "gamma = 2"),
    (["--set", "temprature=0.1"], "temprature: unknown key"),
    (["--task-set", "starts.x=[0.3,0.1]"], "starts.x = (0.3, 0.1): the lower limit exceeds the upper"),
])
def test_bad_input_is_one_line_and_exit_2_before_anything_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], message: str) -> None:
    out = tmp_path / "run"
    args = {"--task": "push_to_region", "--interactions": "20"}
    flags = [a for k, v in args.items() if k not in extra for a in (k, v)]
    code = main(["rl", "train", *flags, *extra, "--out", str(out), "--backend", "local", "--no-tracking"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and message in err and "Traceback" not in err
    assert not out.exists()


def test_a_folder_holding_another_run_is_refused_and_kept(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    base = ["rl", "train", "--task", "push_to_region", "--interactions", "4", "--out", str(out), "--backend", "local",
            "--no-tracking", "--set", "eval_problems=1", "--set", "max_pushes=1", "--set", "checkpoint_every=2",
            "--set", "eval_every=2"]
    assert main(base) == 0
    before = (out / "checkpoint.pt").read_bytes()
    capsys.readouterr()
    assert main([*base, "--seed", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "holds a run with another seed" in err and len(err.splitlines()) == 1
    assert (out / "checkpoint.pt").read_bytes() == before


@pytest.mark.ray
def test_rollouts_on_ray_simulator_actors_are_the_in_process_rollouts() -> None:
    from orchestration.execution.rl_rollouts import ActorExecutor
    from orchestration.execution.runtime import make_runtime

    task = load_task("push_to_edge")
    cfg = load_hacman_config(["eval_problems=2", "max_pushes=2", "learning_starts=4", "batch_size=4",
                              "hidden=[16]", "encoder=[8,16]"])
    local = Trainer(task, cfg, 0, LocalExecutor(task), None)
    local.run(12)
    with make_runtime("ray", num_cpus=2) as rt:
        executor = ActorExecutor(rt, task.name, workers=2)
        try:
            ray = Trainer(task, cfg, 0, executor, None)
            ray.run(12)
        finally:
            executor.close()
    n = local.buffer.size()
    np.testing.assert_array_equal(ray.buffer.observations[:n], local.buffer.observations[:n])
    np.testing.assert_array_equal(ray.buffer.rewards[:n], local.buffer.rewards[:n])
    assert [p.success for p in ray.curve] == [p.success for p in local.curve]


def test_a_training_is_one_mlflow_run_with_success_against_interactions_and_its_networks(tmp_path: Path) -> None:
    from orchestration.execution.runtime import LocalRuntime
    from orchestration.store.tracking import Tracker
    from orchestration.sweep.rl_runner import HacmanSpec, read_curve, run_hacman

    tracker = Tracker(f"sqlite:///{tmp_path / 'mlflow.db'}")
    spec = HacmanSpec("push_to_region", 0, 8, ("eval_problems=2", "max_pushes=2", "eval_every=4", "checkpoint_every=2",
                                               "learning_starts=4", "batch_size=4", "hidden=[16]", "encoder=[8,16]"))
    folder = tmp_path / "run"
    with LocalRuntime() as rt:
        curve = run_hacman(spec, tracker, folder, rt)
        again = run_hacman(spec, tracker, folder, rt)  # resumed when already done: nothing new, nothing twice
    assert [p.interactions for p in curve] == [p.interactions for p in again] == [0, 4, 8]
    run_id = json.loads((folder / "mlflow.json").read_text())["run_id"]
    history = tracker.metric_history(run_id, "success")
    assert [step for step, _ in history] == [0, 4, 8]
    assert [v for _, v in history] == [p.success for p in curve]
    run = tracker.client.get_run(run_id)
    assert run.info.status == "FINISHED" and run.data.tags["activepusher.cell_key"] == "rl/push_to_region/hacman/seed0"
    assert run.data.params["hacman.gamma"] == "0.99"
    artifacts = {a.path for a in tracker.client.list_artifacts(run_id)}
    assert {"networks.pt", "curve.csv"} <= artifacts
    rows = read_curve(folder / "curve.csv")
    assert [(r["task"], r["interactions"], r["n_problems"]) for r in rows] == [("push_to_region", "0", "2"),
                                                                            ("push_to_region", "4", "2"),
                                                                            ("push_to_region", "8", "2")]
