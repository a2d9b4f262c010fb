"""One HACMan training as a unit of work: what `activepusher rl train` runs, and what a sweep
cell `rl/<task>/hacman/seed<k>` calls (`run_hacman`: a typed spec, a tracker, a folder).

The folder is the cell's record, written before MLflow: `checkpoint.pt` (everything to resume,
`components.rl.training`), `curve.csv` (task, seed, interactions, success, n_problems: one row per
evaluation), `networks.pt` (the trained maps), and `mlflow.json` (the run the training logs to,
and the last evaluation logged, so a resumed run neither opens a second run nor logs a point
twice). In MLflow: success (and successes, pushes used, updates) against interactions as stepped
metrics, the resolved settings as params, the networks and the curve as artifacts.

In a sweep the cell's run is the sweep's (the driver opens it, records the cell's folder in it
and closes it): a resumed cell logs to the run of the driver that resumes it, so the curve's
points so far are logged to it again first (`run_hacman`'s replay), and the new run holds the
whole curve. The folder is kept across drivers while the cell's settings but its interactions
stay the same (`keep_training`): a killed cell resumes, and a cell given more interactions trains
on from where it stopped.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from components.config import config_hash, flatten
from components.planning.tasks import load_task
from components.records import CellResult
from components.rl.config import HACManConfig, load_hacman_config
from components.rl.training import CHECKPOINT, CurvePoint, Trainer
from components.simulation.config import SimConfig
from orchestration.execution.rl_rollouts import ActorExecutor
from orchestration.execution.runtime import Runtime
from orchestration.store.runs import CellKind, RunStatus
from orchestration.store.tracking import Tracker
from orchestration.sweep.cells import rl_key

EXPERIMENT = "hacman"
CURVE_COLUMNS = ("task", "seed", "interactions", "success", "n_problems")


@dataclass(frozen=True)
class HacmanSpec:
    """One training: the task (and `--set` overrides of it), HACMan's settings (overrides of
    `configs/rl/hacman.yaml`, or `settings` resolved already: a sweep cell's), the seed, the
    interactions to train for and the simulator's settings (None: its defaults)."""

    task: str
    seed: int
    interactions: int
    overrides: tuple[str, ...] = ()
    task_overrides: tuple[str, ...] = field(default=())
    settings: HACManConfig | None = None
    simulation: SimConfig | None = None

    @property
    def key(self) -> str:
        return rl_key(self.task, self.seed)

    def config(self) -> HACManConfig:
        return self.settings if self.settings is not None else load_hacman_config(list(self.overrides))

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
    """The MLflow side of one training, resumable through the folder's `mlflow.json`. A run given
    (a sweep cell's) is the sweep's to record the folder in and close; one the folder names, or
    opens in `experiment`, is this record's."""

    def __init__(self, spec: HacmanSpec, tracker: Tracker | None, folder: Path, run_id: str | None,
                 experiment: str) -> None:
        self.tracker, self.path = tracker, folder / "mlflow.json"
        state = json.loads(self.path.read_text()) if self.path.is_file() else {}
        self.owned = run_id is None
        self.run_id = run_id or state.get("run_id")
        # a run other than the folder's has none of the curve yet
        self.logged = int(state.get("logged_through", -1)) if self.run_id == state.get("run_id") else -1
        if tracker is not None and self.run_id is None:
            params = spec.params()
            exp = tracker.experiment(experiment)
            parent = tracker.parent_run(exp, experiment, params={})
            self.run_id = tracker.start_cell(exp, parent, spec.key, CellKind.RL, config_hash(params), params,
                                             sweep=experiment)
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
        if self.tracker is not None and self.run_id is not None and self.owned:
            for name in ("networks.pt", "curve.csv"):
                self.tracker.log_artifacts(self.run_id, folder / name)

    def finish(self, status: RunStatus, error: str | None = None) -> None:
        if self.tracker is not None and self.run_id is not None and self.owned:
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
    executor = ActorExecutor(runtime, spec.task, spec.task_overrides, sim=spec.simulation, workers=workers)
    try:
        trainer = Trainer(task, cfg, spec.seed, executor, folder)
        for point in trainer.curve:  # a resumed training's evaluations, for a run that lacks them
            record.evaluation(point)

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


# ---- a sweep cell's folder and result ------------------------------------------------------------

STAMP = "training.json"  # the cell's settings but its interactions, which the folder's training has


def keep_training(folder: Path, settings: dict[str, Any], interactions: int) -> bool:
    """Whether `folder` holds a training to go on with (a killed cell's, or one of fewer
    interactions with every other setting the same, `settings`); if not, it is emptied and
    stamped with `settings` for the training that starts in it."""
    stamp = folder / STAMP
    mine = json.dumps(settings, sort_keys=True)
    if stamp.is_file() and stamp.read_text() == mine and _trained(folder) <= interactions:
        return True
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    _write_atomic(stamp, mine)
    return False


def _trained(folder: Path) -> int:
    """The interactions the folder's checkpoint holds (0 without one)."""
    path = folder / CHECKPOINT
    return int(torch.load(path, weights_only=False)["interactions"]) if path.is_file() else 0


def rl_result(curve: list[CurvePoint]) -> CellResult:
    """A finished training as a sweep cell's result: its last evaluation, at its interactions
    (the curve itself is the run's stepped metrics and curve.csv, in the cell's folder)."""
    last = curve[-1]
    best = max(curve, key=lambda p: p.success)
    metrics = {"final_success": last.success, "final_successes": float(last.successes),
               "eval_problems": float(last.n_problems), "interactions_trained": float(last.interactions),
               "updates_trained": float(last.updates), "best_success": best.success,
               "best_success_at": float(best.interactions)}
    return CellResult(metrics, last.interactions)


# ---- what a sweep's rl cells cost, before they run (`sweep --dry-run`) ---------------------------

# `activepusher bench rl --interactions 100 --updates 40` on push_to_edge, 2 Ray workers, this
# project's 2-core development machine at load 6.2 (docs/measurements.md): interactions (pushes)
# per second and HACMan's gradient updates per second. Learning bounds a training here.
RATES_MEASURED = "2026-12-18"
INTERACTIONS_PER_S = 48.0
UPDATES_PER_S = 8.9


@dataclass(frozen=True)
class RLCost:
    """The rl cells of a sweep: their interactions and updates, and the seconds they take at the
    measured rates (the cells train one after another, so this is wall time as well)."""

    cells: int
    interactions: int
    updates: int
    seconds: float

    def describe(self) -> str:
        hours = self.seconds / 3600
        return (f"rl: {self.cells} cells, {self.interactions:,} interactions, {self.updates:,} updates: at least "
                f"{hours:.1f} h here, one training after another (at {INTERACTIONS_PER_S:g} interactions/s and "
                f"{UPDATES_PER_S:g} updates/s, `bench rl` {RATES_MEASURED}; evaluations counted at one push a problem)")


def rl_cost(specs: list[tuple[int, HACManConfig]]) -> RLCost:
    """The cost of trainings given as (interactions, settings): every interaction and every
    evaluation's first push at the simulation's rate, every update (`updates_per_interaction` per
    interaction after `learning_starts`) at the learning's."""
    interactions = updates = 0
    seconds = 0.0
    for n, cfg in specs:
        u = int(max(0, n - cfg.learning_starts) * cfg.updates_per_interaction)
        evaluations = n // cfg.eval_every + 1
        interactions, updates = interactions + n, updates + u
        seconds += (n + evaluations * cfg.eval_problems) / INTERACTIONS_PER_S + u / UPDATES_PER_S
    return RLCost(len(specs), interactions, updates, seconds)
