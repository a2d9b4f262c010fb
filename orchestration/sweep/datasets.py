"""The sweep's datasets: collecting an object's (a data cell's work), and reading each one once
for the cells that need it — the arrays learners get, the frames MLflow records as run inputs,
the metadata planners check their physics against, a learned model's checkpoint and training
pushes. A file finished on another machine is fetched from its run's artifacts.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from components import dataset as ds
from components.objects import load_object
from components.outcomes import Status
from components.records import CellResult, RoundRecord
from orchestration.execution.requests import ObjectData, WorkRequest
from orchestration.store.cell_records import CellRecords
from orchestration.store.lock import output_lock
from orchestration.store.runs import CellKind
from orchestration.store.tracking import DatasetInput
from orchestration.sweep.cells import BaselineSpec, Cell, DataSpec, LearnSpec
from orchestration.sweep.timing import SweepTiming
from orchestration.sweep.work import baseline_request, learn_request, learn_spec, plan_request, spec_of

if TYPE_CHECKING:
    from orchestration.execution.runtime import Runtime

# fetch(key, artifact, dest): a finished cell's artifact copied to dest (`MlflowRecorder.fetch`)
Fetch = Callable[[str, str, Path], Path]
# shown(object, pushes so far, pushes asked, pushes per second): the progress line's collection part
Shown = Callable[[str, int, int, float], None]
TOP_UPS = 5  # collections of one dataset (the first and its top-ups) before the data cell fails


def collect_dataset(cell: Cell, rt: Runtime, timing: SweepTiming,
                    shown: Shown | None = None) -> tuple[CellResult, int]:
    """A data cell's dataset, collected with simulator actors (resuming its own shards) and topped
    up while too few pushes came out ok; its metrics and the worker restarts it took."""
    from orchestration.execution.collection import CollectJob, ShardWritten, collect

    spec = cell.spec
    if not isinstance(spec, DataSpec):
        raise TypeError(f"{cell.key}: a {cell.kind} cell collects no dataset")
    obj = spec.object_config  # the object as resolved into the cell
    n, need, path = spec.n, spec.n_pool + spec.n_test, Path(spec.path)
    t0 = time.perf_counter()
    restarts = 0
    for _ in range(TOP_UPS):
        job = CollectJob(obj=obj, n=n, seed=spec.seed, out=path, sim=spec.simulation, bounds=spec.push_bounds)
        t_c = time.perf_counter()

        def on_shard(info: ShardWritten, job: CollectJob = job, t_c: float = t_c) -> None:
            if shown is not None:
                k = min(job.n, info["shards_done"] * job.shard_size)
                shown(obj.name, k, job.n, k / max(time.perf_counter() - t_c, 1e-9))

        with timing.measure("collection"), output_lock(path, f"the dataset {path}"):  # one writer per output
            rep = collect(job, rt, progress=False, on_shard=on_shard)
        restarts += rep.restarts
        n_ok = rep.statuses.get(Status.OK, 0)
        if n_ok >= need:
            break
        # too many pushes fell off or did not settle: collect more of the same seed
        n = int(np.ceil(n * need / max(n_ok, 1) * 1.05)) + 1
    else:
        raise RuntimeError(f"only {n_ok} ok pushes after collecting {n}; need {need}")
    metrics = {"pushes": rep.n_total, "pushes_ok": n_ok, "collect_seconds": time.perf_counter() - t0,
               "worker_restarts": restarts, **{f"status_{k}": v for k, v in rep.statuses.items()}}
    return CellResult(metrics, extra={"dataset": str(path)}), restarts


class Datasets:
    """Each object's dataset, read once, for the sweep's `cells` (a data cell per object)."""

    def __init__(self, cells: Mapping[str, Cell], records: CellRecords, fetch: Fetch):
        self.cells, self.records, self.fetch = cells, records, fetch
        self._data: dict[str, ObjectData] = {}
        self._frames: dict[str, tuple[Any, Any]] = {}  # object -> (pool, test) DataFrames, for MLflow inputs

    def _spec(self, obj: str) -> DataSpec:
        spec = self.cells[f"{CellKind.DATA}/{obj}"].spec
        if not isinstance(spec, DataSpec):
            raise TypeError(f"{CellKind.DATA}/{obj}: not a data cell")
        return spec

    def _path(self, obj: str) -> Path:
        return Path(self._spec(obj).path)

    def object_data(self, obj: str) -> ObjectData:
        """The object's pool and test arrays (what learners need)."""
        if obj not in self._data:
            spec = self._spec(obj)
            path = Path(spec.path)
            if not path.is_file():  # finished elsewhere (another machine): fetch the run's artifact
                self.fetch(f"{CellKind.DATA}/{obj}", path.name, path)
            pool, test = ds.split_pool_test(ds.read(path), spec.n_pool, spec.n_test)
            self._frames[obj] = (pool, test)
            pu, py = ds.arrays(pool)
            tu, ty = ds.arrays(test)
            sx, sy = load_object(obj).size_xy
            self._data[obj] = ObjectData(object=obj, size_xy=(float(sx), float(sy)), pool_u=pu, pool_y=py,
                                         test_u=tu, test_y=ty, pool_start=pool[ds.START_COLUMNS].to_numpy(np.float64),
                                         pool_push_id=pool["push_id"].to_numpy(np.int64))
        return self._data[obj]

    def dataset_meta(self, obj: str) -> ds.DatasetMeta | None:
        """The metadata (object and simulator config) the object's dataset was collected with."""
        self.object_data(obj)  # makes sure the file is here
        return ds.read_meta(self._path(obj))

    def learned_model(self, learn: Cell, n: int) -> tuple[bytes, np.ndarray]:
        """A finished learning cell's checkpoint at n labelled pushes and its training pushes."""
        from orchestration.execution.results import train_indices_at

        ckpt, idx = self.records.checkpoint(learn, n), self.records.train_indices(learn)
        for p, art in ((ckpt, f"checkpoints/n{n}.pt"), (idx, "train_indices.json")):
            if not p.is_file():  # recorded by an earlier driver elsewhere: fetch the run's artifact
                self.fetch(learn.key, art, p)
        train = train_indices_at(json.loads(idx.read_text()), n)
        return ckpt.read_bytes(), self.object_data(learn_spec(learn).object).pool_u[train]

    def request(self, cell: Cell, resume: list[RoundRecord] | None = None) -> tuple[WorkRequest, ObjectData | None]:
        """The typed request for a cell's worker, built from its spec (`work`), and the object data
        it needs: read here and handed to the pool, which never reads the driver. `resume`: a
        learning cell's rounds so far."""
        spec = spec_of(cell)
        if isinstance(spec, BaselineSpec):
            return baseline_request(spec), self.object_data(spec.object)
        if isinstance(spec, LearnSpec):
            return learn_request(cell, resume), self.object_data(spec.object)
        learn = self.cells[spec.learn_cell]
        ckpt, train_u = self.learned_model(learn, spec.data_size)
        obj = learn_spec(learn).object
        pool = None
        if spec.task_config.planner.controls == "pool":  # the authors' protocol plans with the pool's pushes
            data = self.object_data(obj)
            pool = (data.pool_u, data.pool_y)
        return plan_request(spec, ckpt, train_u, self.dataset_meta(obj), pool), None

    # ---- MLflow dataset inputs (`MlflowRecorder`'s inputs and outputs) ----------------------
    def inputs(self, key: str) -> list[DatasetInput]:
        """The pool and test sets a learning or baseline cell uses."""
        spec = self.cells[key].spec
        if not isinstance(spec, (LearnSpec, BaselineSpec)):
            return []
        obj = spec.object
        self.object_data(obj)
        pool, test = self._frames[obj]
        path = self._path(obj)
        return [(f"{path.stem}/pool", pool, str(path), "train"), (f"{path.stem}/test", test, str(path), "test")]

    def outputs(self, key: str) -> list[DatasetInput]:
        """The dataset a data cell collected."""
        spec = self.cells[key].spec
        if not isinstance(spec, DataSpec):
            return []
        path = Path(spec.path)
        return [(path.stem, ds.read(path), path, "collected")]
