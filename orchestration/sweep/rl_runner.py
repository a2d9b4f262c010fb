"""One HACMan training as a unit of work: what `activepusher rl train` runs, and what a sweep
cell `rl/<task>/hacman/seed<k>` calls (`run_hacman`: a typed spec, a tracker, a folder).

The folder is the cell's record, written before MLflow: `checkpoint.pt` (everything to resume,
`components.rl.training`), `curve.csv` (task, seed, interactions, success, n_problems: one row per
evaluation), `networks.pt` (the trained maps), and `mlflow.json` (the run the training logs to,
and the last evaluation logged, so a resumed run neither opens a second run nor logs a point
twice). In MLflow: success (and successes, pushes used, updates) against interactions as stepped
metrics, the resolved settings as params, the networks and the curve as artifacts.
"""

from __future__ import annotations

import csv
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from components.config import config_hash, flatten
from components.planning.tasks import load_task
from components.rl.config import HACManConfig, load_hacman_config
from components.rl.training import CurvePoint, Trainer
from orchestration.execution.rl_rollouts import ActorExecutor
from orchestration.execution.runtime import Runtime
from orchestration.store.runs import RunStatus
from orchestration.store.tracking import Tracker

CELL_KIND = "rl"
EXPERIMENT = "hacman"
CURVE_COLUMNS = ("task", "seed", "interactions", "success", "n_problems")


@dataclass(frozen=True)
class HacmanSpec:
    """One training: the task (and `--set` overrides of it), HACMan's settings (overrides of
    `configs/rl/hacman.yaml`), the seed and the interactions to train for."""

    task: str
    seed: int
    interactions: int
    overrides: tuple[str, ...] = ()
    task_overrides: tuple[str, ...] = field(default=())

    @property
    def key(self) -> str:
        return f"rl/{self.task}/hacman/seed{self.seed}"

    def config(self) -> HACManConfig:
        return load_hacman_config(list(self.overrides))

    def params(self) -> dict[str, Any]:
        """The resolved settings as MLflow params (what the config hash is taken over)."""
        task = load_task(self.task, list(self.task_overrides))
        return {"task": self.task, "seed": self.seed, "interactions": self.interactions,
                **{f"hacman.{k}": v for k, v in flatten(self.config()).items()},
                **{f"task.{k}": v for k, v in flatten(task.cfg).items()}}


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_curve(path: Path, task: str, seed: int, curve: list[CurvePoint]) -> None:
    rows = [",".join(CURVE_COLUMNS)] + [f"{task},{seed},{p.interactions},{p.success:.4f},{p.n_problems}" for p in curve]
    _write_atomic(path, "\n".join(rows) + "\n")


def read_curve(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


class _Record:
    """The MLflow side of one training, resumable through the folder's `mlflow.json`."""

    def __init__(self, spec: HacmanSpec, tracker: Tracker | None, folder: Path, run_id: str | None,
                 experiment: str) -> None:
        self.tracker, self.path = tracker, folder / "mlflow.json"
        state = json.loads(self.path.read_text()) if self.path.is_file() else {}
        self.logged = int(state.get("logged_through", -1))
        self.run_id = run_id or state.get("run_id")
        if tracker is not None and self.run_id is None:
            params = spec.params()
            exp = tracker.experiment(experiment)
            parent = tracker.parent_run(exp, experiment, params={})
            self.run_id = tracker.start_cell(exp, parent, spec.key, CELL_KIND, config_hash(params), params, sweep=experiment)
        self._save()

    def _save(self) -> None:
        _write_atomic(self.path, json.dumps({"run_id": self.run_id, "logged_through": self.logged}))

    def evaluation(self, p: CurvePoint) -> None:
        if self.tracker is None or self.run_id is None or p.interactions <= self.logged:
            return
        metrics = [("success", p.success, p.interactions), ("successes", float(p.successes), p.interactions),
                   ("mean_pushes", p.mean_pushes, p.interactions), ("updates", float(p.updates), p.interactions)]
        metrics += [(f"failed_{k}_rate", v / p.n_problems, p.interactions) for k, v in p.failures.items()]
        self.tracker.log(self.run_id, metrics)
        self.logged = p.interactions
        self._save()

    def artifacts(self, folder: Path) -> None:
        if self.tracker is not None and self.run_id is not None:
            for name in ("networks.pt", "curve.csv"):
                self.tracker.log_artifacts(self.run_id, folder / name)

    def finish(self, status: RunStatus, error: str | None = None) -> None:
        if self.tracker is not None and self.run_id is not None:
            self.tracker.finish(self.run_id, status, error)


def run_hacman(spec: HacmanSpec, tracker: Tracker | None, folder: str | Path, runtime: Runtime, workers: int = 2,
               run_id: str | None = None, experiment: str = EXPERIMENT, progress: Any = None) -> list[CurvePoint]:
    """Train (or resume) `spec` in `folder` with pushes on `workers` simulator actors of
    `runtime`; log to `run_id` (a sweep cell's run) or to the folder's own run in `experiment`.
    Returns the curve. A SIGKILL at any point loses nothing: rerun the same call."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cfg = spec.config()
    task = load_task(spec.task, list(spec.task_overrides))
    record = _Record(spec, tracker, folder, run_id, experiment)
    executor = ActorExecutor(runtime, spec.task, spec.task_overrides, workers=workers)
    try:
        trainer = Trainer(task, cfg, spec.seed, executor, folder)

        def checkpoint(t: Trainer) -> None:
            write_curve(folder / "curve.csv", spec.task, spec.seed, t.curve)
            tmp = folder / f".networks.pt.{os.getpid()}.tmp"
            torch.save(t.networks(), tmp)
            os.replace(tmp, folder / "networks.pt")
            if progress is not None:
                progress(t)

        curve = trainer.run(spec.interactions, on_eval=record.evaluation, on_checkpoint=checkpoint)
        record.artifacts(folder)
        record.finish(RunStatus.FINISHED)
        return curve
    except KeyboardInterrupt:
        record.finish(RunStatus.KILLED)  # the folder resumes it
        raise
    except Exception as e:
        record.finish(RunStatus.FAILED, f"{type(e).__name__}: {e}")
        raise
    finally:
        executor.close()
