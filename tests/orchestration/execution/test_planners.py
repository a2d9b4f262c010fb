"""The two ways a user reaches planning, the `plan` command and the sweep's planner actor, run
one planning job: for the same model, pushes, physics and seeds they write the same records."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import torch

from components import dataset
from components import push as push_mod
from components.dataset import DatasetMeta
from components.objects import load_object
from components.physics import push_physics
from components.planning import load_task
from components.simulation.config import SimConfig
from orchestration.cli.main import main
from orchestration.execution.planners import PlannerActor
from orchestration.execution.requests import PlanRequest
from orchestration.execution.results import plan_result

TASK, OVERRIDES = "push_to_region", ["planner.mode=first"]
WALL_CLOCK = ["planning_time", "first_planning_time"]  # SST's seconds, which differ run to run
# SST stops at its first exact plan, so an exact problem is fixed by its seed; without one it refines an
# approximate plan until the wall-clock budget ends, so only who and where the problem is are then fixed
WHO_AND_WHERE = ["task", "object", "model", "strategy", "sampler", "protocol", "closed_loop", "seed", "problem",
                 "repetition", "data_size", "model_seed", "start_x", "start_y", "start_theta", "start_in_goal"]


def _model_and_data(d, task):
    """A small residual model of the task's object, and the pushes it learned from, as a dataset
    that records the physics they were collected with."""
    from components.learning import models

    u = push_mod.sample(30, np.random.default_rng(0))
    y = push_physics(torch.as_tensor(u), task.size_xy).numpy()
    df = pd.DataFrame({"push_id": np.arange(30), "side": u[:, 0].astype(np.int8), "offset": u[:, 1],
                       "distance": u[:, 2], "start_x": 0.0, "start_y": 0.0, "start_theta": 0.0,
                       "dx": y[:, 0], "dy": y[:, 1], "dtheta": y[:, 2], "status": "ok"})
    meta = DatasetMeta(object_config=load_object(task.cfg.object).model_dump(mode="json"),
                       sim=SimConfig().model_dump(mode="json"))
    data = dataset.write(df, d / "train.parquet", meta)
    m = models.build_model("residual", task.size_xy, config=models.ModelConfig(hidden=[16, 16]))
    models.fit(m, u, y, models.TrainingConfig(epochs=30), seed=0)
    return models.save_checkpoint(d / "model.pt", m, {"object": task.cfg.object}), data


def test_the_plan_command_and_the_planner_actor_write_the_same_records(tmp_path, capsys):
    task = load_task(TASK, OVERRIDES)
    checkpoint, data = _model_and_data(tmp_path, task)
    rc = main(["plan", "--task", TASK, *[a for o in OVERRIDES for a in ("--set", o)], "--model", str(checkpoint),
               "--train-data", str(data), "--sampler", "uniform", "--problems", "2", "--seed", "3", "--no-figures",
               "--out", str(tmp_path / "plan")])
    assert rc == 0, capsys.readouterr().err
    command = pd.read_csv(tmp_path / "plan" / "results.csv")

    train_u = dataset.arrays(dataset.read(data))[0]
    meta = DatasetMeta.model_validate(dataset.read_metadata(data))
    req = PlanRequest(task_config=task.cfg, sampler="uniform", problems=2, problem_seed=3, closed_loop=False,
                      learn_cell="the test's model", simulation=SimConfig(), checkpoint=checkpoint.read_bytes(),
                      train_u=train_u, dataset_meta=meta, figures=0, data_size=len(train_u))
    reply = PlannerActor().run_plan(req)
    actor = pd.read_csv(io.BytesIO(plan_result(reply, len(train_u)).files["problems.csv"]))

    assert list(command.columns) == list(actor.columns) and len(command) == 2
    pd.testing.assert_frame_equal(command[WHO_AND_WHERE], actor[WHO_AND_WHERE])
    exact = command["plan_solved"] & actor["plan_solved"]
    assert exact.any() and (command.loc[exact, "pushes_used"] > 0).all()  # planned and executed, not refused
    pd.testing.assert_frame_equal(command[exact].drop(columns=WALL_CLOCK), actor[exact].drop(columns=WALL_CLOCK))
