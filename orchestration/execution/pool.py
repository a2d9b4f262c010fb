"""The driver's worker actors and their CPU slots: learners, planners and (for live labels)
simulators, sized so none of them starves the others.

Every worker actor holds one logical CPU. Ray would queue an actor that finds no free CPU
behind idle actors forever, so the pool keeps the number of live actors within the cluster's
CPUs itself: simulators for live labelling are reserved first (learners block on them), the
remaining slots go to learners and planners, and an idle actor of one kind is released when
another kind needs its CPU. Learning cells are preferred by the driver (planning needs them).

The pool only runs what it is given: the driver decides which cell runs and hands over its
inputs (an object's arrays, a checkpoint); the pool returns calls, and the driver reads their
results. An object's arrays go into the runtime's object store once (`Runtime.put`, `ray.put` on
Ray) and every learner call gets the reference, instead of the pool tracking which learner holds
which object. `cell_result` turns a finished worker's value into what the driver records.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from components.metrics import labelled_count, learning_metrics, plan_metrics
from components.records import CellResult, RoundRecord
from orchestration.execution.learners import LearnerActor
from orchestration.execution.planners import PlannerActor
from orchestration.sweep.cells import Cell

KIND_ACTOR = {"learn": "learner", "baseline": "learner", "plan": "planner"}


class WorkerPool:
    """Worker actors within the cluster's CPUs. `resources` is the sweep's `resources` section;
    `live_labels` whether learners label with simulators (whose CPUs are then reserved) and
    `simulation` the SimConfig values those simulators run with."""

    def __init__(self, rt: Any, resources: Any, live_labels: bool = False, simulation: dict[str, Any] | None = None):
        self.rt = rt
        res = resources
        self.threads = res.torch_threads
        cpus = max(1, int(rt.num_cpus))
        self.n_sims = (res.simulators or max(1, cpus // 4)) if live_labels else 0
        self.simulation = dict(simulation or {})
        self.asked = {"learner": res.learners, "planner": res.planners}
        self.idle: dict[str, list[Any]] = {"learner": [], "planner": []}
        self.busy: dict[Any, str] = {}
        self.data_refs: dict[str, Any] = {}  # object -> its arrays in the runtime's object store
        self.sims: dict[str, list[Any]] = {}  # object -> its simulator actors (live labels, one object at a time)
        self.on_object: dict[int, str] = {}  # learner actor id -> object of the cell it runs

    # ---- slots -----------------------------------------------------------------------------
    @property
    def slots(self) -> int:
        """Worker slots the cluster has now: read live, so a lost node shrinks the pool (actors
        asked for beyond the CPUs left would wait for them forever) and an added one grows it."""
        return max(1, int(self.rt.num_cpus) - self.n_sims)

    def _count(self, kind: str) -> int:
        return len(self.idle[kind]) + sum(1 for k in self.busy.values() if k == kind)

    def has_slot(self, cell: Cell) -> bool:
        kind = KIND_ACTOR[cell.kind]
        slots = self.slots
        if len(self.busy) >= slots:
            return False
        if cell.kind == "learn" and cell.config["labels"] == "simulator":
            # the simulators' CPUs are reserved for one object at a time: switch only when idle
            others = [o for o in self.sims if o != cell.config["object"]]
            if any(self._learning_on(o) for o in others):
                return False
            for o in others:
                self._stop_simulators(o)
        if self.idle[kind]:
            return True
        return self._count(kind) < min(slots, self.asked[kind] or slots)

    def _actor(self, kind: str) -> Any:
        if self.idle[kind]:
            return self.idle[kind].pop()
        slots = self.slots
        for k in (("planner", "learner") if kind == "learner" else ("learner", "planner")):
            while self._count("learner") + self._count("planner") >= slots and self.idle[k]:
                self._kill(self.idle[k].pop())  # give its CPU to the cell that needs it (a lost node: fewer CPUs)
        cls = LearnerActor if kind == "learner" else PlannerActor
        return self.rt.start_running(cls, self.threads, num_cpus=1)  # its pid: tests kill workers by it

    def _kill(self, actor: Any) -> None:
        self.on_object.pop(actor.id, None)
        self.rt.kill(actor)

    def free(self, actor: Any) -> None:
        kind = self.busy.pop(actor, None)
        if kind is not None and actor.alive:
            self.idle[kind].append(actor)

    def replace(self, actor: Any) -> None:
        """A dead actor: forget it; a fresh one is made when a cell needs it."""
        self.busy.pop(actor, None)
        self._kill(actor)

    def release_idle(self, pending: list[Cell]) -> None:
        """Release idle actors of a kind no pending cell needs any more."""
        needed = {KIND_ACTOR[c.kind] for c in pending}
        for kind in ("learner", "planner"):
            if kind not in needed:
                while self.idle[kind]:
                    self._kill(self.idle[kind].pop())
        learning = {c.config["object"] for c in pending if c.kind == "learn"}
        for obj in [o for o in self.sims if o not in learning and not self._learning_on(o)]:
            self._stop_simulators(obj)

    def _learning_on(self, obj: str) -> bool:
        return any(k == "learner" and self.on_object.get(a.id) == obj for a, k in self.busy.items())

    def shutdown(self) -> None:
        for kind in self.idle:
            while self.idle[kind]:
                self._kill(self.idle[kind].pop())
        for a in list(self.busy):
            self._kill(a)
        self.busy.clear()
        for obj in list(self.sims):
            self._stop_simulators(obj)
        self.data_refs.clear()  # lets the object store free the arrays

    # ---- live-labelling simulators ----------------------------------------------------------
    def simulators(self, obj: str) -> list[Any]:
        """The object's simulator actors for live labels (started on first use)."""
        if obj not in self.sims:
            from components.objects import load_object
            from orchestration.execution.actors import SimulatorActor

            ctor = (load_object(obj).model_dump(mode="json"), None, None, self.simulation)
            self.sims[obj] = [self.rt.start_running(SimulatorActor, *ctor, num_cpus=1) for _ in range(self.n_sims)]
        return self.sims[obj]

    def restart_simulators(self, obj: str) -> None:
        """After a simulator died mid-label: replace the dead ones (a round is then redone)."""
        fresh = []
        for a in self.sims.get(obj, []):
            alive = a.alive
            if alive:
                try:
                    self.rt.call(a, "pid")
                except Exception:  # noqa: BLE001 - any failure means it is gone
                    alive = False
            if alive:
                fresh.append(a)
            else:
                fresh.append(self.rt.restart(a))
        self.sims[obj] = fresh

    def _stop_simulators(self, obj: str) -> None:
        for a in self.sims.pop(obj, []):
            self.rt.kill(a)

    # ---- cells ----------------------------------------------------------------------------
    def submit(self, cell: Cell, inputs: dict[str, Any], records: list[RoundRecord] | None = None,
               actor: Any = None) -> tuple[Any, Any]:
        """Start a cell (or, for learning, its next round) on a free actor or on `actor`.

        `inputs` come from the driver: {"data": the object's arrays} for learning and baseline
        cells, {"checkpoint", "train_u", "dataset_meta"} for planning cells (and "pool", the pool's
        pushes and effects, for those that plan with the pool's pushes)."""
        kind = KIND_ACTOR[cell.kind]
        if actor is None or not actor.alive:
            actor = self._actor(kind)
        self.busy[actor] = kind
        c = cell.config
        if kind == "learner":
            obj = c["object"]
            if obj not in self.data_refs:  # into the object store once; every learner reads it from there
                self.data_refs[obj] = self.rt.put(inputs["data"])
            data = self.data_refs[obj]
            self.on_object[actor.id] = obj
            if cell.kind == "baseline":
                return self.rt.submit(actor, "run_baseline", c, data), actor
            records = records or []
            sims = self.simulators(obj) if c["labels"] == "simulator" else None
            # the rounds so far, replayed; only the last one's checkpoint travels (the model to continue from)
            resume = [r.with_checkpoint(None) for r in records[:-1]] + records[-1:]
            return self.rt.submit(actor, "run_learning", c, data, resume, len(records), sims, self.rt.name), actor
        return self.rt.submit(actor, "run_plan", c, inputs["checkpoint"], inputs["train_u"],
                              inputs["dataset_meta"], pool=inputs.get("pool")), actor


def cell_result(cell: Cell, value: dict[str, Any]) -> CellResult:
    """A baseline or planning worker's return value → what the driver records (metrics, step, files)."""
    if cell.kind == "baseline":
        return CellResult(value["metrics"])
    recs = value["records"]  # ProblemRecords
    files = dict(value.get("files", {}))
    files["problems.csv"] = pd.DataFrame([r.to_dict() for r in recs]).to_csv(index=False).encode()
    return CellResult(plan_metrics(recs), int(cell.config["data_size"]), files)


def learn_result(records: list[RoundRecord], live_labels: int) -> CellResult:
    """The finished learning cell: summary metrics and its files (chosen indices, curve)."""
    import json

    chosen = [{"round": r["round"], "n_labelled": labelled_count(r), "pool_indices": [int(x) for x in r["chosen"]]}
              for r in records]
    last = records[-1]
    files = {"chosen_indices.json": json.dumps(chosen, indent=1).encode(),
             "train_indices.json": json.dumps([int(x) for x in last["labelled"]]).encode(),
             "learning_curve.png": _curve_png(records)}
    return CellResult(learning_metrics(records, live_labels), labelled_count(last), files)


def train_indices_at(train_indices: list[int], n: int) -> np.ndarray:
    """The first n labelled pool indices (labelling order), i.e. the training set at size n."""
    if n > len(train_indices):
        raise ValueError(f"asked for the training set at {n} pushes, but only {len(train_indices)} were labelled")
    return np.asarray(train_indices[:n], dtype=np.int64)


def _curve_png(rounds: list[dict[str, Any]]) -> bytes:
    """This cell's test errors against labelled pushes, as a PNG."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [labelled_count(r) for r in rounds]
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.plot(n, [r["test_se2"] for r in rounds], "o-", label="SE(2)")
    ax.plot(n, [r["test_position"] for r in rounds], "s--", ms=3, label="position (m)")
    ax.plot(n, [r["test_rotation"] for r in rounds], "^--", ms=3, label="rotation (rad)")
    ax.set(xlabel="labelled pushes", ylabel="test error")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()
