"""HACMan's pushes on parallel simulator actors: the executor `components.rl.training` hands its
rounds to, on Ray or in-process (`LocalRuntime`), through the one worker pool and its restart
policy.

A round's pushes are cut into one contiguous share per actor and come back in order. A push
starts from a fresh scene (`PushSimulator`), so the outcome does not depend on which actor ran
it: a share whose actor died is run again on a fresh actor, and the round's outcomes are the
ones an uninterrupted run gets. Each actor keeps MuJoCo scenes for the obstacle layouts it met
recently (`components.rl.env.LayoutWorlds`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from components.outcomes import PushResult
from components.planning.tasks import load_task
from components.rl.env import LayoutWorlds, PushRequest
from components.simulation.config import SimConfig
from orchestration.execution.actors import Worker
from orchestration.execution.pool import Role, WorkerKind, WorkerPool
from orchestration.execution.runtime import Actor, Call, Runtime

RL_SIMULATOR = Role.RL_SIMULATOR


class RLSimulatorActor(Worker):
    """MuJoCo scenes of one task's object and table, for whatever obstacles a push runs among."""

    def __init__(self, task: str, overrides: list[str], sim: SimConfig | None = None) -> None:
        self.worlds = LayoutWorlds(load_task(task, overrides), sim or SimConfig())

    def run_pushes(self, requests: list[PushRequest]) -> list[PushResult]:
        return [self._lean(self.worlds.push(r)) for r in requests]

    @staticmethod
    def _lean(r: PushResult) -> PushResult:
        """The outcome without its paths (what the learner never reads): less to send back."""
        r.pusher_path, r.object_path = np.zeros((0, 2)), np.zeros((0, 3))
        return r


class ActorExecutor:
    """`PushExecutor` over `workers` RLSimulatorActors of `runtime`."""

    def __init__(self, runtime: Runtime, task: str, overrides: list[str] | tuple[str, ...] = (),
                 sim: SimConfig | None = None, workers: int = 2) -> None:
        self.pool = WorkerPool(runtime)
        args = (task, list(overrides), sim or SimConfig())
        self.pool.add_kind(WorkerKind(RL_SIMULATOR, RLSimulatorActor, args, limit=workers))
        self.actors: list[Actor[Any]] = self.pool.start(RL_SIMULATOR, workers)
        self.pool.idle[RL_SIMULATOR].clear()  # this executor keeps them; the pool still restarts them
        for a in self.actors:
            self.pool.busy[a] = RL_SIMULATOR
        self.round = 0

    def submit(self, requests: Sequence[PushRequest]) -> list[tuple[list[PushRequest], Call[Any]]]:
        shares = [list(s) for s in np.array_split(np.arange(len(requests)), len(self.actors)) if len(s)]
        self.round += 1
        return [([requests[i] for i in s], self.pool.run(a, RLSimulatorActor.run_pushes, [requests[i] for i in s]))
                for a, s in zip(self.actors, shares)]

    def gather(self, handle: list[tuple[list[PushRequest], Call[Any]]]) -> list[PushResult]:
        out: list[PushResult] = []
        for k, (share, call) in enumerate(handle):
            while True:
                done = self.pool.wait([call])
                if done.ok:
                    out.extend(done.value or [])
                    break
                if not done.actor_died:  # the pushes themselves failed: no restart would help
                    raise done.error or RuntimeError("a simulator actor failed")
                retry = self.pool.fault(("rl-share", self.round, k), done.error, call.actor,
                                        what=f"{len(share)} pushes of round {self.round}")
                if retry is None:
                    raise done.error or RuntimeError("a simulator actor failed")
                self.pool.retries.pause(retry)
                fresh = self.pool.acquire(RL_SIMULATOR)
                self.actors[self.actors.index(call.actor)] = fresh
                call = self.pool.run(fresh, RLSimulatorActor.run_pushes, share)
        return out

    def close(self) -> None:
        self.pool.shutdown()
