"""The learner actor: holds one object's pool and test set and runs active-learning cells on
them by calling `components.learning`. Thin on purpose: all science is in components.

Results go back to the driver as plain data (a `RoundRecord` per round, its checkpoint as bytes),
because only the driver writes to the tracking store and to results/ — a learner on another
node has neither.

Labels come from the pool (the paper's protocol), from a robot server with `labels: remote`
(`orchestration.execution.remote_labeller`) or, with `labels: simulator`, live from
simulator actors: each chosen pool push is executed again in MuJoCo (from the start pose
recorded for it), as a robot would practise it. The driver runs a cell one round per call and
keeps every finished round, so a simulator (or learner) that dies costs only the round in
flight: the driver replaces it and the round is redone; rounds already labelled are replayed
from their records, never labelled again — no label is lost or counted twice.
"""

from __future__ import annotations

import io
import os
import time
from typing import Any

import numpy as np

from components.errors import ActivePusherError
from components.records import RoundRecord


def _torch_threads(n: int) -> None:
    import torch

    torch.set_num_threads(max(1, int(n)))


def payload_bytes(payload: dict[str, Any]) -> bytes:
    import torch

    buf = io.BytesIO()
    torch.save(payload, buf)
    return buf.getvalue()


def payload_from_bytes(blob: bytes) -> dict[str, Any]:
    import torch

    return torch.load(io.BytesIO(blob), weights_only=True, map_location="cpu")


class LearnerActor:
    """One worker process that runs learning (and physics-baseline) cells one at a time.

    The driver ships an object's arrays with the first cell on that object and the actor
    keeps them, so later cells on the same object do not ship the pool again.
    """

    def __init__(self, torch_threads: int = 1):
        _torch_threads(torch_threads)
        self._data: dict[str, dict[str, Any]] = {}

    def pid(self) -> int:
        return os.getpid()

    def _take(self, cfg: dict[str, Any], data: dict[str, Any] | None) -> dict[str, Any]:
        if data is not None:
            self._data[cfg["object"]] = data
        return self._data[cfg["object"]]

    def run_baseline(self, cfg: dict[str, Any], data: dict[str, Any] | None = None) -> dict[str, Any]:
        """Score the analytical model on the object's test set."""
        from components.metrics import test_errors
        from components.models import build_model, predict
        from orchestration.sweep.config import model_config

        d = self._take(cfg, data)
        model = build_model("physics", d["size_xy"], model_config(cfg.get("model_config") or {}))
        return {"metrics": test_errors(predict(model, d["test_u"]), d["test_y"])}

    def run_learning(self, cfg: dict[str, Any], data: dict[str, Any] | None = None,
                     resume: list[RoundRecord] | None = None, upto: int | None = None,
                     sims: list[Any] | None = None, backend: str = "local") -> dict[str, Any]:
        """Rounds len(resume) … upto of one active-learning run (`components.learning.run`).

        The driver calls this a round at a time with the records it already holds as `resume`:
        each round's record reaches the driver (and disk, and MLflow) as soon as it exists, and a
        learner that dies costs only the round in flight — earlier labels are replayed, never
        asked for again. Checkpoints travel as bytes (torch.save of the payload). With live
        labels, `sims` are the simulator `Actor`s the driver's runtime started, called through
        the `backend` runtime (`orchestration.execution.runtime.attach`).
        """
        from components import learning
        from orchestration.sweep.config import learning_config_from

        d = self._take(cfg, data)
        lc = learning_config_from(cfg)
        upto = lc.rounds if upto is None else min(int(upto), lc.rounds)
        lc = lc.model_copy(update={"rounds": upto})
        prior = [r.for_learner() for r in resume or []]  # RoundRecords → the plain records learning.run replays
        if prior and isinstance(prior[-1].get("checkpoint"), (bytes, bytearray)):
            prior[-1]["checkpoint"] = payload_from_bytes(prior[-1]["checkpoint"])
        labeller: Any = d["pool_y"]
        live = None
        if cfg.get("labels") == "simulator":
            from orchestration.execution.runtime import attach

            live = labeller = SimulatorLabeller(attach(backend), sims or [], d)
        elif cfg.get("labels") == "remote":  # from a robot server (orchestration.execution.remote_labeller)
            from orchestration.execution.remote_labeller import for_cell

            live = labeller = for_cell(cfg, d)
        t0 = time.perf_counter()
        records = learning.run(d["pool_u"], labeller, d["test_u"], d["test_y"], kind=cfg["model"],
                               strategy=cfg["strategy"], size_xy=d["size_xy"], object_name=cfg["object"],
                               config=lc, seed=int(cfg["seed"]), resume=prior)
        new = [RoundRecord.from_dict(rec, checkpoint=payload_bytes(rec["checkpoint"])) for rec in records[len(prior):]]
        return {"rounds": new, "seconds": time.perf_counter() - t0,
                "live_labels": live.labelled if live is not None else 0,
                "live_statuses": live.statuses if live is not None else {}}


class LabellerLostError(ActivePusherError, RuntimeError):
    """A simulator actor died while labelling: the driver restarts the simulators and redoes the cell."""


class SimulatorLabeller:
    """Labels pushes live: each push u (a pool row) is executed in MuJoCo by one of the
    simulator actors, from the start pose recorded for it in the dataset, and the measured ΔT
    is returned (NaN when the push did not end well: the learner then does not train on it).

    `sims` are simulator `Actor`s (`orchestration.execution.runtime`), called through the runtime `rt`,
    never around it: a batch is spread over them and gathered, and a simulator that died comes
    back as the runtime's dead-actor result, raised as LabellerLostError. `labelled` counts the
    labels delivered, so the driver can check none was lost or doubled.
    """

    def __init__(self, rt: Any, sims: list[Any], data: dict[str, Any]):
        if not sims:
            raise ValueError("live labelling needs at least one simulator actor")
        self.rt = rt
        self.sims = list(sims)
        self.pool_u, self.pool_start, self.pool_push_id = data["pool_u"], data["pool_start"], data["pool_push_id"]
        self._index = {row.tobytes(): i for i, row in enumerate(np.ascontiguousarray(self.pool_u))}
        self.labelled = 0
        self.statuses: dict[str, int] = {}

    def _indices(self, u: np.ndarray) -> np.ndarray:
        try:
            return np.array([self._index[row.tobytes()] for row in np.ascontiguousarray(u, dtype=np.float64)])
        except KeyError:
            raise ValueError("live labelling got a push that is not a pool row") from None

    def __call__(self, u: np.ndarray) -> np.ndarray:
        idx = self._indices(u)
        parts = [p for p in np.array_split(idx, min(len(self.sims), max(1, len(idx)))) if len(p)]
        calls = [self.rt.submit(self.sims[k % len(self.sims)], "run_pushes", self.pool_push_id[p].tolist(),
                                self.pool_u[p], self.pool_start[p], tag=k) for k, p in enumerate(parts)]
        got: dict[int, list[dict[str, Any]]] = {}
        for done in self.rt.as_completed(calls):
            if done.actor_died:
                raise LabellerLostError(f"a simulator actor died while labelling: {done.error}") from None
            if done.error is not None:
                raise done.error
            got[done.call.tag] = done.value
        rows = [r for k in range(len(calls)) for r in got[k]]  # in the order asked
        if len(rows) != len(idx):
            raise RuntimeError(f"asked for {len(idx)} labels, got {len(rows)}")
        for r in rows:
            self.statuses[r["status"]] = self.statuses.get(r["status"], 0) + 1
        self.labelled += len(rows)
        return np.array([[r["dx"], r["dy"], r["dtheta"]] for r in rows], dtype=np.float64)
