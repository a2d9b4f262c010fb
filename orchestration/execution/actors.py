"""Actor classes: thin holders of state that call components. They run unchanged in-process
(`local` backend) or as Ray actors, so they take and return picklable data: the configs'
pydantic models and the typed requests and replies of `orchestration.execution.requests`."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from components.objects import ObjectConfig
from components.outcomes import PushResult, Status
from components.scene import ObstacleConfig, TableConfig
from components.simulation.config import SimConfig
from orchestration.execution.requests import DatasetRow, PushBatch


class Worker:
    """What every actor answers: its process id (the runtime waits for it to see an actor run)."""

    def pid(self) -> int:
        return os.getpid()


def push_row(push_id: int, r: PushResult) -> DatasetRow:
    """One dataset row from a PushResult, its columns in the dataset's order (`components.dataset.Row`);
    effect NaN unless ok."""
    d = r.delta if r.status == Status.OK else np.full(3, np.nan)
    start, end = [float(v) for v in r.start_pose], [float(v) for v in r.end_pose]
    return DatasetRow(push_id=int(push_id), side=int(r.u[0]), offset=float(r.u[1]), distance=float(r.u[2]),
                      start_x=start[0], start_y=start[1], start_theta=start[2],
                      dx=float(d[0]), dy=float(d[1]), dtheta=float(d[2]), status=str(r.status),
                      end_x=end[0], end_y=end[1], end_theta=end[2], max_tilt=float(r.max_tilt),
                      settle_time=float(r.settle_time), tracking_error=float(r.tracking_error))


class SimulatorActor(Worker):
    """Holds one PushSimulator (one MjModel + MjData) and labels pushes with it."""

    def __init__(self, obj: ObjectConfig, table: TableConfig | None = None,
                 obstacles: Sequence[ObstacleConfig] = (), sim: SimConfig | None = None) -> None:
        from components.simulation import PushSimulator

        self.sim = PushSimulator(obj, table or TableConfig(), list(obstacles), sim or SimConfig())

    def run_pushes(self, batch: PushBatch) -> list[DatasetRow]:
        """Simulate each push of the batch from its start pose; one dataset row per push id."""
        return [push_row(i, self.sim.push(s, u)) for i, u, s in zip(batch.push_ids, batch.pushes, batch.starts)]
