"""Actor classes: thin holders of state that call components. They run unchanged in-process
(`local` backend) or as Ray actors, so they take and return plain picklable data: the typed
requests and replies of `orchestration.execution.requests`."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from components import dataset
from components.objects import ObjectConfig
from components.outcomes import Status
from components.scene import ObstacleConfig, TableConfig
from orchestration.execution.requests import DatasetRow, PushBatch


class Worker:
    """What every actor answers: its process id (the runtime waits for it to see an actor run)."""

    def pid(self) -> int:
        return os.getpid()


def push_row(push_id: int, r: Any) -> DatasetRow:
    """One dataset row from a PushResult, keyed by `components.dataset`'s columns (required, then
    extra, in order); effect NaN unless ok."""
    ok = r.status == Status.OK
    d = r.delta if ok else np.full(3, np.nan)
    values = [int(push_id), int(r.u[0]), float(r.u[1]), float(r.u[2]), *map(float, r.start_pose), *map(float, d),
              str(r.status), *map(float, r.end_pose), float(r.max_tilt), float(r.settle_time), float(r.tracking_error)]
    return dict(zip([*dataset.REQUIRED_COLUMNS, *dataset.EXTRA_COLUMNS], values, strict=True))


class SimulatorActor(Worker):
    """Holds one PushSimulator (one MjModel + MjData) and labels pushes with it."""

    def __init__(self, obj: dict, table: dict | None = None, obstacles: list[dict] | None = None,
                 sim: dict | None = None) -> None:
        from components.simulation import PushSimulator, SimConfig

        self.sim = PushSimulator(
            ObjectConfig.model_validate(obj),
            TableConfig.model_validate(table or {}),
            [ObstacleConfig.model_validate(o) for o in obstacles or []],
            SimConfig.model_validate(sim or {}),
        )

    def run_pushes(self, batch: PushBatch) -> list[DatasetRow]:
        """Simulate each push of the batch from its start pose; one dataset row per push id."""
        return [push_row(i, self.sim.push(s, u)) for i, u, s in zip(batch.push_ids, batch.pushes, batch.starts)]
