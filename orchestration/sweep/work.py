"""A cell's typed spec → the execution layer's typed request for its worker
(`orchestration.execution.requests`): the one place where cell fields meet worker fields."""

from __future__ import annotations

from typing import Any

import numpy as np

from components.dataset import DatasetMeta
from components.records import RoundRecord
from orchestration.execution.requests import BaselineRequest, LearnRequest, PlanRequest
from orchestration.sweep.cells import BaselineSpec, Cell, LearnSpec, PlanSpec


def baseline_request(spec: BaselineSpec) -> BaselineRequest:
    return BaselineRequest(object=spec.object, physics=spec.physics)


def learn_request(spec: LearnSpec, resume: list[RoundRecord] | None = None,
                  cell_config: dict[str, Any] | None = None) -> LearnRequest:
    """The next round of a learning cell, after the rounds in `resume`; `cell_config` (the cell's
    config) goes along with `labels: remote`, whose labeller it identifies the run by."""
    return LearnRequest(object=spec.object, model=spec.model, strategy=spec.strategy, seed=spec.seed,
                        learning=spec.learning, live=spec.labels == "simulator", resume=tuple(resume or ()),
                        remote_cell=cell_config if spec.labels == "remote" else None)


def plan_request(spec: PlanSpec, checkpoint: bytes, train_u: np.ndarray, dataset_meta: DatasetMeta | None,
                 pool: tuple[np.ndarray, np.ndarray] | None = None) -> PlanRequest:
    """`pool`: the dataset's pool pushes and recorded effects, which the authors' protocol plans
    with (`planner.controls: pool`) and scores by (`planner.execution: lookup`)."""
    return PlanRequest(task_config=spec.task_config, sampler=spec.sampler, problems=spec.problems,
                       problem_seed=spec.problem_seed, closed_loop=spec.closed_loop, learn_cell=spec.learn_cell,
                       simulation=spec.simulation, checkpoint=checkpoint, train_u=train_u, dataset_meta=dataset_meta,
                       plan_seed=spec.plan_seed, pool=pool, data_size=spec.data_size, model_seed=spec.learn_seed,
                       repetition=spec.repetition, strategy=spec.strategy)


def spec_of(cell: Cell) -> BaselineSpec | LearnSpec | PlanSpec:
    """The spec of a cell the dispatcher runs on a worker (each names the object it reads)."""
    spec = cell.spec
    if not isinstance(spec, (BaselineSpec, LearnSpec, PlanSpec)):
        raise TypeError(f"{cell.key}: a {cell.kind} cell has no worker request")
    return spec


def learn_spec(cell: Cell) -> LearnSpec:
    spec = cell.spec
    if not isinstance(spec, LearnSpec):
        raise TypeError(f"{cell.key}: a {cell.kind} cell is not a learning run")
    return spec
