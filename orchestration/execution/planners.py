"""The pool of planners: worker actors that plan one cell's problems with SST and execute the
plans in MuJoCo (`components.planning.evaluation.plan_and_evaluate`), returning per-problem records
(`components.records.ProblemRecord`) and figures as plain data to the driver; the cell's scores
are `components.metrics.plan_metrics` of those records.

Planning and execution happen in the same worker on purpose: a plan is a handful of pushes,
cheaper to simulate where it was planned than to ship to a simulator actor and back, and the
worker already holds the task's scene. The driver keeps as many planners busy as there are free
CPU slots once learners have what they need.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from components.dataset import DatasetMeta
from components.simulation.config import SimConfig
from orchestration.execution.actors import Worker
from orchestration.execution.requests import PlanReply, PlanRequest

if TYPE_CHECKING:  # planning (OMPL) is imported in the worker only
    from components.planning.evaluation import Physics, PlanJob
    from components.planning.tasks import Task

os.environ.setdefault("MPLBACKEND", "Agg")


class PlannerActor(Worker):
    def __init__(self, torch_threads: int = 1):
        import torch

        torch.set_num_threads(max(1, int(torch_threads)))

    def run_plan(self, req: PlanRequest) -> PlanReply:
        """Plan and execute `req.problems` problems; figures for the first `req.figures` of them.
        The plans run under the physics the model's dataset was collected with
        (`req.dataset_meta`), checked first against the sweep's `data.simulation`. `req.pool` (the
        dataset's pool pushes and recorded effects) serves `planner.controls: pool` and
        `planner.execution: lookup` (the authors' protocol)."""
        from components.learning.models import model_from_payload, payload_from_bytes
        from components.planning.evaluation import check_model_object, run_job
        from components.planning.tasks import Task

        task = Task(req.task_config)
        model, meta = model_from_payload(payload_from_bytes(req.checkpoint))
        check_model_object(task, meta, model)
        physics = check_physics(req.simulation, req.dataset_meta, task, req.learn_cell)
        files: dict[str, bytes] = {}
        with tempfile.TemporaryDirectory() as tmp:
            k = min(req.problems, req.figures)
            # all problems in one job, then the surplus figures dropped: problem i is seeded by (seed, i)
            records = run_job(plan_job(req, task, model, physics, figures_dir=tmp if k else None))
            for rec in records:
                if rec.figure and rec.problem < k:
                    files[f"figures/{Path(rec.figure).name}"] = Path(rec.figure).read_bytes()
        return PlanReply([rec.with_figure(None) for rec in records], files)


def plan_job(req: PlanRequest, task: Task, model: Any, physics: Physics, figures_dir: str | None) -> PlanJob:
    """The request as the one planning job (`components.planning.evaluation.PlanJob`), executed in MuJoCo."""
    from components.planning.evaluation import PlanJob

    return PlanJob(task, model, train_u=np.asarray(req.train_u), sampler=req.sampler, problems=req.problems,
                   seed=req.problem_seed, plan_seed=req.plan_seed, closed_loop=req.closed_loop, world="sim",
                   pool=req.pool, physics=physics, figures_dir=figures_dir, data_size=req.data_size,
                   model_seed=req.model_seed, repetition=req.repetition, strategy=req.strategy)


def check_physics(want: SimConfig, dataset_meta: DatasetMeta | Mapping[str, Any] | None, task: Task,
                  learn_cell: str = "this cell") -> Physics:
    """The physics to execute under: the dataset's (object and SimConfig), which must equal the
    sweep's resolved `data.simulation` (`want`); a ConfigError when they differ or the dataset has none."""
    from components.config import ConfigError
    from components.planning.evaluation import dataset_physics

    physics = dataset_physics(dataset_meta, task, source=f"the dataset of {learn_cell}")
    if physics.sim != want:
        diff = sorted(k for k, v in want.model_dump().items() if physics.sim.model_dump()[k] != v)
        raise ConfigError(f"the dataset of {learn_cell} was collected with other simulator settings than "
                          f"the sweep's data.simulation (differs in: {', '.join(diff)}): executions would run under "
                          "other physics than the model learned")
    return physics
