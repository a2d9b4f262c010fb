"""A cell's typed spec → the execution layer's typed request for its worker
(`orchestration.execution.requests`): the one place where cell fields meet worker fields."""

from __future__ import annotations

import numpy as np

from components.dataset import DatasetMeta
from components.method import Method
from components.records import RoundRecord
from orchestration.execution.remote_labels_config import RemoteLabelsConfig
from orchestration.execution.requests import (
    BaselineRequest,
    LearnRequest,
    PlanRequest,
    RemoteCell,
    identity_text,
)
from orchestration.sweep.cells import BaselineSpec, Cell, LearnSpec, PlanSpec


def baseline_request(spec: BaselineSpec) -> BaselineRequest:
    return BaselineRequest(object=spec.object, physics=spec.physics)


def learn_request(cell: Cell, resume: list[RoundRecord] | None = None) -> LearnRequest:
    """The next round of a learning cell, after the rounds in `resume`; with `labels: remote`, the
    robot server and the run's identity there (`RemoteCell`), which the cell's config gives."""
    spec = learn_spec(cell)
    remote = None if spec.remote is None else _remote_cell(cell, spec, spec.remote)
    return LearnRequest(object=spec.object, model=spec.model, strategy=spec.strategy, seed=spec.seed,
                        learning=spec.learning, live=spec.live, resume=tuple(resume or ()), remote_cell=remote)


def _remote_cell(cell: Cell, spec: LearnSpec, settings: RemoteLabelsConfig) -> RemoteCell:
    identity = dict(cell.config)  # the spec as JSON with its upstream hashes: what decides the labels asked for
    del identity["remote"]  # how the robot is reached changes no label
    return RemoteCell(settings, spec.object, Method(spec.model, spec.strategy), spec.seed, identity_text(identity))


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
