"""MLflow as a listener of the sweep's scheduler: one child run per cell under the sweep's parent
run, opened when the cell first starts, given its rounds' metrics as they arrive, its result's
metrics and its folder (`CellRecords`, written first) as artifacts when it is done, its error
when it fails. Only the driver process holds one; workers never talk to MLflow.

Resume reads the store (`resume`): a cell is done when a FINISHED run with its key and config
hash exists; runs left RUNNING by a killed driver are marked KILLED; finished runs of an older
config are hidden (superseded) once the cell finishes again, so a cell is only ever finished once.

The parent run (`ParentRun`) is a listener too: opened (or reopened, on resume) with the sweep's
resolved config before any cell, given the sweep's closing figures and status when it ends.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from pathlib import Path

from components.config import flatten
from components.metrics import round_metrics
from components.records import CellResult
from orchestration.store.cell_records import CellRecords, RecordedCell
from orchestration.store.listener import Rounds, SweepEnd, SweepListener
from orchestration.store.runs import RunStatus
from orchestration.store.tracking import DatasetInput, Tracker


class ParentRun(SweepListener):
    """The sweep's parent run in its experiment (both made on the first start, reopened on a
    resume): the resolved config as params, `config_file` as an artifact; the cells' runs are its
    children. When the sweep ends it gets the closing figures and the sweep's status, unless the
    store was lost."""

    def __init__(self, tracker: Tracker, sweep: str, params: Mapping[str, object], tags: Mapping[str, str],
                 config_file: Path) -> None:
        self.tracker, self.sweep = tracker, sweep
        self.experiment_id = tracker.experiment(sweep)
        self.run_id = tracker.parent_run(self.experiment_id, sweep, params, tags=tags)
        tracker.log_artifacts(self.run_id, config_file)

    def on_sweep_end(self, end: SweepEnd) -> None:
        if end.store_lost:  # nothing can be recorded; the driver's error says why
            return
        self.tracker.log(self.run_id, [(k, v, 0) for k, v in end.metrics.items()])
        self.tracker.finish(self.run_id, end.status)


class MlflowRecorder(SweepListener):
    """The child runs of one sweep's cells, under `parent`. `inputs(key)` names the datasets a
    cell reads (logged when its run opens); `outputs(key)` those it made (logged when it is done)."""

    def __init__(self, tracker: Tracker, parent: ParentRun, cells: Mapping[str, RecordedCell], records: CellRecords,
                 inputs: Callable[[str], list[DatasetInput]] = lambda key: [],
                 outputs: Callable[[str], list[DatasetInput]] = lambda key: []) -> None:
        self.tracker = tracker
        self.experiment_id, self.parent_id, self.sweep = parent.experiment_id, parent.run_id, parent.sweep
        self.cells = cells
        self.records = records
        self.inputs, self.outputs = inputs, outputs
        self.runs: dict[str, str] = {}  # key -> this driver's run of the cell
        self.done: dict[str, str] = {}  # key -> its finished run (this driver's or an earlier one's)
        self.superseded: dict[str, list[str]] = {}  # key -> finished runs of an older config, hidden on success

    def resume(self) -> dict[str, str]:
        """What earlier drivers finished (key → run id), after closing the runs they left open."""
        for key, recs in self.tracker.cell_runs(self.experiment_id, self.parent_id).items():
            cell = self.cells.get(key)
            for r in recs:
                if r.status == RunStatus.RUNNING:  # left behind by a driver that was killed
                    self.tracker.finish(r.run_id, RunStatus.KILLED, error="the driver stopped before this cell finished")
            if cell is None:
                continue
            fin = [r for r in recs if r.status == RunStatus.FINISHED and r.config_hash == cell.config_hash]
            if fin:
                self.done[key] = fin[-1].run_id
                for extra in fin[:-1]:  # never two finished runs per cell
                    self.tracker.mark_superseded(extra.run_id, fin[-1].run_id)
            else:
                self.superseded[key] = [r.run_id for r in recs if r.status == RunStatus.FINISHED]
        return dict(self.done)

    def fetch(self, key: str, artifact: str, dest: Path) -> Path:
        """An artifact of the cell's finished run (recorded by a driver on another machine) at `dest`."""
        tmp = self.tracker.download_artifact(self.done[key], artifact, self.records.root / ".download")
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(tmp, dest)
        return dest

    def _open(self, key: str, with_inputs: bool = True) -> str:
        if key not in self.runs:
            cell = self.cells[key]
            params = {"cell.key": cell.key, "cell.kind": cell.kind, **flatten(cell.config)}
            self.runs[key] = self.tracker.start_cell(self.experiment_id, self.parent_id, cell.key, cell.kind,
                                                     cell.config_hash, params, sweep=self.sweep)
            datasets = self.inputs(key) if with_inputs else []
            if datasets:
                self.tracker.log_datasets(self.runs[key], datasets)
        return self.runs[key]

    # ---- scheduler listener -------------------------------------------------------------
    def on_started(self, key: str, attempt: int) -> None:
        self._open(key)  # a retry or a deferred start goes on in the same run

    def on_round(self, key: str, rounds: Rounds) -> None:
        self.tracker.log(self._open(key), [m for rec in rounds.records for m in round_metrics(rec)])

    def on_finished(self, key: str, result: CellResult) -> None:
        run_id = self._open(key)
        made = self.outputs(key)
        if made:
            self.tracker.log_datasets(run_id, made)
        self.tracker.log(run_id, result.mlflow_metrics())
        self.tracker.log_artifacts(run_id, self.records.dir(self.cells[key]))
        self.tracker.finish(run_id)
        for old in self.superseded.pop(key, []):
            self.tracker.mark_superseded(old, run_id)
        self.done[key] = run_id

    def on_failed(self, key: str, why: str) -> None:
        # a cell that never started (a dependency failed) gets a run of its own, without inputs
        self.tracker.finish(self._open(key, with_inputs=False), RunStatus.FAILED, error=why)
