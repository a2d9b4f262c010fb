"""MLflow as a listener of the sweep's scheduler: one child run per cell under the sweep's parent
run, opened when the cell first starts, given its rounds' metrics as they arrive, its result's
metrics and its folder (`CellRecords`, written first) as artifacts when it is done, its error
when it fails. Only the driver process holds one; workers never talk to MLflow.

Resume reads the store (`resume`): a cell is done when a FINISHED run with its key and config
hash exists; runs left RUNNING by a killed driver are marked KILLED; finished runs of an older
config are hidden (superseded) once the cell finishes again, so a cell is only ever finished once.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from components.config import flatten
from components.metrics import round_metrics
from components.records import CellResult
from orchestration.store.cell_records import CellRecords, RecordedCell, Rounds
from orchestration.store.runs import RunStatus
from orchestration.store.tracking import Tracker

# (name, DataFrame, parquet path, context): a run's MLflow dataset input (`Tracker.log_datasets`)
DatasetInput = tuple[str, Any, str | Path, str]


class MlflowRecorder:
    """The child runs of one sweep's cells. `inputs(key)` names the datasets a cell reads (logged
    when its run opens); `outputs(key)` those it made (logged when it is done)."""

    def __init__(self, tracker: Tracker, experiment_id: str, parent_id: str, sweep: str,
                 cells: Mapping[str, RecordedCell], records: CellRecords,
                 inputs: Callable[[str], list[DatasetInput]] = lambda key: [],
                 outputs: Callable[[str], list[DatasetInput]] = lambda key: []):
        self.tracker = tracker
        self.experiment_id, self.parent_id, self.sweep = experiment_id, parent_id, sweep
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
        tmp = Path(self.tracker.client.download_artifacts(self.done[key], artifact, str(self.records.root / ".download")))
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
    def on_start(self, key: str, attempt: int) -> None:
        self._open(key)  # a retry or a deferred start goes on in the same run

    def on_progress(self, key: str, payload: Any) -> None:
        if isinstance(payload, Rounds):
            self.tracker.log(self._open(key), [m for rec in payload.records for m in round_metrics(rec)])

    def on_done(self, key: str, payload: Any) -> None:
        run_id = self._open(key)
        made = self.outputs(key)
        if made:
            self.tracker.log_datasets(run_id, made)
        if isinstance(payload, CellResult):
            self.tracker.log(run_id, payload.mlflow_metrics())
        self.tracker.log_artifacts(run_id, self.records.dir(self.cells[key]))
        self.tracker.finish(run_id)
        for old in self.superseded.pop(key, []):
            self.tracker.mark_superseded(old, run_id)
        self.done[key] = run_id

    def on_failed(self, key: str, error: str) -> None:
        # a cell that never started (a dependency failed) gets a run of its own, without inputs
        self.tracker.finish(self._open(key, with_inputs=False), RunStatus.FAILED, error=error)
