"""The learner actor: holds one object's pool and test set and runs active-learning cells on
them by calling `components.learning.rounds`. Thin on purpose: all science is in components.

Results go back to the driver as plain data (a `RoundRecord` per round, its checkpoint as bytes),
because only the driver writes to the tracking store and to results/ — a learner on another
node has neither.

Labels come from the pool (the paper's protocol), from a robot server with `labels: remote`
(`orchestration.execution.remote_labeller`) or, with `labels: simulator`, live from
simulator actors: each chosen pool push is executed again in MuJoCo (from the start pose
recorded for it), as a robot would practise it. The driver runs a cell one round per call and
keeps every finished round, so a simulator (or learner) that dies costs only the round in
flight: the driver replaces it and the round is redone; rounds already labelled are replayed
from their records, never labelled again — no label is lost or counted twice. Pool-labelled cells
that differ only in their seed come as one group (`run_learning_group`): each of its runs goes one
round per call too, their fits one batched network (`components.learning.rounds.run_seeds`).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from components.errors import ActivePusherError
from components.learning.labellers import Labeller, LiveLabeller
from orchestration.execution.actors import SimulatorActor, Worker
from orchestration.execution.requests import (
    BaselineReply,
    BaselineRequest,
    DatasetRow,
    LearnGroupReply,
    LearnGroupRequest,
    LearnReply,
    LearnRequest,
    ObjectData,
    PushBatch,
)
from orchestration.execution.runtime import Actor, Runtime


def _torch_threads(n: int) -> None:
    import torch

    torch.set_num_threads(max(1, int(n)))


class LearnerActor(Worker):
    """One worker process that runs learning (and physics-baseline) cells, a round per call.

    The object's arrays arrive with every call as a reference into the runtime's object store
    (put there once by the pool), so the actor holds nothing between calls but its torch setup.
    """

    def __init__(self, torch_threads: int = 1):
        _torch_threads(torch_threads)

    def run_baseline(self, req: BaselineRequest, data: ObjectData) -> BaselineReply:
        """Score the analytical model on the object's test set."""
        from components.learning.models import build_model, predict
        from components.metrics import test_errors

        model = build_model("physics", data.size_xy, req.physics)
        return BaselineReply(test_errors(predict(model, data.test_u), data.test_y))

    def run_learning(self, req: LearnRequest, data: ObjectData) -> LearnReply:
        """Rounds len(req.resume) … req.last_round of one active-learning run (`components.learning.rounds.run`).

        The driver calls this a round at a time with the records it already holds as `resume`:
        each round's record reaches the driver (and disk, and MLflow) as soon as it exists, and a
        learner that dies costs only the round in flight — earlier labels are replayed, never
        asked for again. Checkpoints travel as bytes (torch.save of the payload). With live
        labels, `req.simulators` are the simulator `Actor`s the driver's runtime started, called
        through the `req.backend` runtime (`orchestration.execution.runtime.attach`).
        """
        labeller: np.ndarray | Labeller = data.pool_y
        live: LiveLabeller | None = None  # a labeller that counts what it labelled (simulators or a robot)
        if req.live:
            from orchestration.execution.runtime import attach

            live = labeller = SimulatorLabeller(attach(req.backend), list(req.simulators), data)
        elif req.remote_cell is not None:  # from a robot server (orchestration.execution.remote_labeller)
            from orchestration.execution.remote_labeller import for_cell

            arrays = {f.name: getattr(data, f.name) for f in dataclasses.fields(data)}
            live = labeller = for_cell(req.remote_cell, arrays)
        (reply,) = _run_seeds((req,), labeller, data)
        if live is None:
            return reply
        return dataclasses.replace(reply, live_labels=live.labelled, live_statuses=dict(live.statuses))

    def run_learning_group(self, req: LearnGroupRequest, data: ObjectData) -> LearnGroupReply:
        """The next round of each of the group's runs, labelled from the pool and fitted
        together (`components.learning.rounds.run_seeds`): per run, what `run_learning` would return."""
        return LearnGroupReply(_run_seeds(req.members, data.pool_y, data))


def _run_seeds(reqs: tuple[LearnRequest, ...], labeller: np.ndarray | Labeller,
               data: ObjectData) -> tuple[LearnReply, ...]:
    """Each request's next rounds after its `resume` (`LearnRequest.last_round`), as replies whose
    rounds carry their checkpoints as bytes. The requests share object, model, strategy and config."""
    from components.learning import rounds as learning

    first = reqs[0]
    spec = learning.RunSpec(object_name=first.object, size_xy=data.size_xy, kind=first.model,
                            strategy=first.strategy, config=first.learning)
    t0 = time.perf_counter()
    runs = learning.run_seeds(learning.LearningData(data.pool_u, data.test_u, data.test_y), labeller, spec,
                              seeds=[r.seed for r in reqs], resumes=[r.resume for r in reqs],
                              last_rounds=[r.last_round for r in reqs])
    seconds = (time.perf_counter() - t0) / len(reqs)  # each run's share of the call
    return tuple(LearnReply(records[len(req.resume):], seconds) for records, req in zip(runs, reqs))


class LabellerLostError(ActivePusherError, RuntimeError):
    """A simulator actor died while labelling: the driver restarts the simulators and redoes the cell."""


class SimulatorLabeller(LiveLabeller):
    """Labels pool rows live (`components.learning.labellers.Labeller`): each push is executed in
    MuJoCo by one of the simulator actors, from the start pose recorded for it in the dataset, and
    the measured ΔT is returned (NaN when the push did not end well: the learner then does not
    train on it).

    `sims` are simulator `Actor`s (`orchestration.execution.runtime`), called through the runtime `rt`,
    never around it: a batch is spread over them and gathered, and a simulator that died comes
    back as the runtime's dead-actor result, raised as LabellerLostError. `labelled` counts the
    labels delivered, so the driver can check none was lost or doubled.
    """

    def __init__(self, rt: Runtime, sims: list[Actor[SimulatorActor]], data: ObjectData):
        if not sims:
            raise ValueError("live labelling needs at least one simulator actor")
        super().__init__(data.pool_u, data.pool_start, data.pool_push_id)
        self.rt = rt
        self.sims = list(sims)

    def label(self, rows: np.ndarray) -> np.ndarray:
        idx = np.asarray(rows, dtype=np.int64)
        parts = [p for p in np.array_split(idx, min(len(self.sims), max(1, len(idx)))) if len(p)]
        calls = [self.rt.submit(self.sims[k % len(self.sims)], SimulatorActor.run_pushes,
                                PushBatch(self.pool_push_id[p].tolist(), self.pool_u[p], self.pool_start[p]))
                 for k, p in enumerate(parts)]
        part_of = {c.id: k for k, c in enumerate(calls)}
        got: dict[int, list[DatasetRow]] = {}
        for done in self.rt.as_completed(calls):
            if done.actor_died:
                raise LabellerLostError(f"a simulator actor died while labelling: {done.error}") from None
            if done.error is not None or done.value is None:
                raise done.error or RuntimeError("a simulator returned nothing")
            got[part_of[done.call.id]] = done.value
        results = [r for k in range(len(calls)) for r in got[k]]  # in the order asked
        if len(results) != len(idx):
            raise RuntimeError(f"asked for {len(idx)} labels, got {len(results)}")
        self.delivered(r["status"] for r in results)
        return np.array([[r["dx"], r["dy"], r["dtheta"]] for r in results], dtype=np.float64)
