"""The sweep driver: expand a sweep into cells, run them on a runtime (in-process or Ray),
record each in MLflow, and resume where an earlier run stopped.

Order of work, and why:
1. Everything is validated (config cross checks, tracking store reachable) before any work.
2. Resume bookkeeping from the store: a cell is done when a FINISHED run with its key and
   config hash exists. Runs left RUNNING by a killed driver are marked KILLED; failed ones
   stay FAILED (with their error) and the cell runs again. A cell is only ever finished once.
3. Data cells: each object's dataset is collected with simulator actors if missing
   (`orchestration.execution.collection`, which resumes its own shards), topped up when too few pushes
   came out ok.
4. Learning, physics-baseline and planning cells share one pool of CPU slots: a slot is one
   worker actor holding one logical CPU. Learning cells go first (planning cells need their
   checkpoints); planning cells fill the slots left. With `labels: simulator` the simulator
   actors get their own slots first, so learners waiting for labels can never starve them.
   Idle actors are released, so a planner is never kept waiting by an idle learner.
5. Results come back to the driver as plain data; the driver writes them under
   results/sweeps/SWEEP/CELL/ first (so nothing computed is lost if the store then fails), then
   logs them to MLflow in batches. Only the driver talks to MLflow.
A cell that raises is recorded as FAILED with its traceback; the others go on. A worker that
dies (killed, OOM, lost node) is restarted and its cell redone from scratch with the same seed,
so no label is lost or doubled.
"""

from __future__ import annotations

import json
import shutil
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from components import dataset as ds
from components import paths
from components.config import dump, flatten
from components.objects import ObjectConfig, load_object
from components.outcomes import Status
from components.push import PushBounds
from components.records import CellResult, RoundRecord
from orchestration.execution.learners import LabellerLostError
from orchestration.execution.runtime import NoCapacityError
from orchestration.store import tracking as tr
from orchestration.sweep.cells import Cell, check_stored_datasets, count_by_kind, expand
from orchestration.sweep.config import SweepConfig, check_sweep
from orchestration.sweep.timing import SweepTiming

MAX_WORKER_RESTARTS = 3  # per cell


@dataclass
class SweepSummary:
    sweep: str
    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    seconds: float = 0.0
    restarts: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    experiment_id: str = ""
    parent_run_id: str = ""
    tracking_uri: str = ""
    report_dir: str | None = None
    timing: dict[str, float] = field(default_factory=dict)  # `SweepTiming.summary`: where the time went

    def describe(self) -> str:
        lines = [f"sweep {self.sweep}: {self.total} cells — {self.skipped} already finished, {self.done} run now, "
                 f"{self.failed} failed; {self.seconds:.0f} s; {self.restarts} worker restarts"]
        if self.parent_run_id:  # a dry run records nothing
            lines.append(f"MLflow: {self.tracking_uri}  experiment {self.experiment_id}  parent run {self.parent_run_id}")
        if self.timing:
            lines.append(SweepTiming.describe(self.timing))
        for key, err in self.failures:
            lines.append(f"  FAILED {key}: {err.strip().splitlines()[-1] if err.strip() else '?'}")
        if self.report_dir:
            lines.append(f"report: {self.report_dir}/REPORT.md")
        return "\n".join(lines)


# Hooks let tests interrupt a sweep or kill a worker at a precise moment (events: "start",
# "done", "failed"; the runtime and the actor running the cell are passed along).
Hook = Callable[[str, Cell, Any, Any], None]


def sweep_dir(cfg: SweepConfig, results_dir: Path | None = None) -> Path:
    return paths.sweep_dir(cfg.name, results_dir)


def run_sweep(cfg: SweepConfig, backend: str = "ray", address: str | None = None,
              tracking_uri: str | None = None, report: bool = True, dry_run: bool = False,
              results_dir: str | Path | None = None, num_cpus: int | None = None,
              hook: Hook | None = None, progress: bool = True) -> SweepSummary:
    """Run or resume `cfg`; returns a summary (failed cells are counted, not raised)."""
    check_sweep(cfg)
    cells = expand(cfg)
    check_stored_datasets(cells)
    tracker = tr.Tracker(tracking_uri or cfg.tracking_uri)
    if dry_run:
        kinds = ", ".join(f"{n} {k}" for k, n in count_by_kind(cells).items())
        print(f"sweep {cfg.name}: {len(cells)} cells ({kinds}); store {tracker.uri}")
        for c in cells:
            print(f"  {c.key}  [{c.config_hash}]")
        return SweepSummary(cfg.name, len(cells), tracking_uri=tracker.uri)
    tracker.check()
    if backend == "ray" and address and tracker.is_sqlite:
        print(f"note: joining the Ray cluster at {address} with the embedded store {tracker.uri}: only this "
              "driver writes to it, so it works, but the results stay on this machine; pass --tracking-uri "
              "http://HOST:PORT (an `mlflow server`) to share them with the cluster", flush=True)
    driver = Driver(cfg, cells, tracker, Path(results_dir) if results_dir else None, hook, progress)
    from orchestration.execution.runtime import make_runtime

    with make_runtime(backend, address=address, num_cpus=num_cpus) as rt:
        summary = driver.run(rt)
    if report:
        from orchestration.reports.report import write_report

        out = paths.report_dir(cfg.name, results_dir)
        write_report(tracker, cfg.name, out)
        summary.report_dir = str(out)
    return summary


class Driver:
    def __init__(self, cfg: SweepConfig, cells: list[Cell], tracker: tr.Tracker, results_dir: Path | None,
                 hook: Hook | None = None, progress: bool = True):
        self.cfg = cfg
        self.cells = {c.key: c for c in cells}
        self.order = [c.key for c in cells]
        self.timing = SweepTiming()
        self.tracker = self.timing.timed(tracker, "mlflow")  # every MLflow call counted in the summary
        self.dir = sweep_dir(cfg, results_dir)
        self.hook = hook
        self.progress = progress
        self.done: dict[str, str] = {}  # key -> finished run id
        self.failed: dict[str, str] = {}  # key -> error
        self.superseded: dict[str, list[str]] = {}  # key -> finished runs of an older config, to hide on success
        self.summary = SweepSummary(cfg.name, len(cells), tracking_uri=tracker.uri)
        self._data: dict[str, dict[str, Any]] = {}
        self._frames: dict[str, tuple[Any, Any]] = {}  # object -> (pool, test) DataFrames, for MLflow inputs
        self.partial: dict[str, list[RoundRecord]] = {}  # learning cell -> rounds so far (with checkpoints)
        self.live_labels: dict[str, int] = {}
        self.bar: tqdm | None = None
        self.running: dict[str, float] = {}

    # ---- bookkeeping --------------------------------------------------------------------
    def cell_dir(self, cell: Cell) -> Path:
        return self.dir / cell.slug

    def _resume_state(self) -> None:
        prior = self.tracker.cell_runs(self.exp, self.parent)
        for key, recs in prior.items():
            cell = self.cells.get(key)
            for r in recs:
                if r.status == "RUNNING":  # left behind by a driver that was killed
                    self.tracker.finish(r.run_id, "KILLED", error="the driver stopped before this cell finished")
            if cell is None:
                continue
            fin = [r for r in recs if r.status == "FINISHED" and r.config_hash == cell.config_hash]
            if fin:
                self.done[key] = fin[-1].run_id
                for extra in fin[:-1]:  # never two finished runs per cell
                    self.tracker.mark_superseded(extra.run_id, fin[-1].run_id)
            else:
                self.superseded[key] = [r.run_id for r in recs if r.status == "FINISHED"]
        self.summary.skipped = len(self.done)

    def _stored_result(self, cell: Cell) -> CellResult | None:
        """The result an earlier driver wrote to disk for this very config, if any."""
        f = self.cell_dir(cell) / "result.json"
        if not f.is_file():
            return None
        try:
            data = json.loads(f.read_text())
        except ValueError:
            return None
        if data.get("config_hash") != cell.config_hash:
            return None
        return CellResult.from_json(data)

    def _start_run(self, cell: Cell) -> str:
        params = {"cell.key": cell.key, "cell.kind": cell.kind, **flatten(cell.config)}
        return self.tracker.start_cell(self.exp, self.parent, cell.key, cell.kind, cell.config_hash, params,
                                       sweep=self.cfg.name)

    def _log_inputs(self, cell: Cell, run_id: str) -> None:
        """The pool and test sets a learning or baseline cell uses, as MLflow dataset inputs."""
        if cell.kind in ("learn", "baseline"):
            obj = cell.config["object"]
            self.object_data(obj)
            pool, test = self._frames[obj]
            path = self.cells[f"data/{obj}"].config["path"]
            stem = Path(path).stem
            self.tracker.log_datasets(run_id, [(f"{stem}/pool", pool, path, "train"), (f"{stem}/test", test, path, "test")])

    def _record_success(self, cell: Cell, run_id: str, result: CellResult) -> None:
        """Persist to disk first, then log metrics and artifacts, then finish the run."""
        d = self.cell_dir(cell)
        d.mkdir(parents=True, exist_ok=True)
        for name, blob in result.files.items():
            p = d / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(blob)
        (d / "result.json").write_text(result.to_json(key=cell.key, config_hash=cell.config_hash, config=cell.config))
        self.tracker.log(run_id, result.mlflow_metrics())
        self.tracker.log_artifacts(run_id, d)
        self.tracker.finish(run_id)
        for old in self.superseded.pop(cell.key, []):
            self.tracker.mark_superseded(old, run_id)
        self.done[cell.key] = run_id
        self.summary.done += 1
        self._event("done", cell)

    def _record_failure(self, cell: Cell, run_id: str | None, error: str) -> None:
        if run_id is None:
            run_id = self._start_run(cell)
        self.tracker.finish(run_id, "FAILED", error=error)
        self.failed[cell.key] = error
        self.summary.failed += 1
        self.summary.failures.append((cell.key, error))
        self._event("failed", cell)

    def _event(self, what: str, cell: Cell, rt: Any = None, actor: Any = None) -> None:
        if self.bar is not None:
            if what in ("done", "failed"):
                self.bar.update(1)
            self.bar.set_postfix_str(f"done {len(self.done)} running {len(self.running)} failed {len(self.failed)}")
        if self.hook is not None:
            self.hook(what, cell, rt, actor)

    # ---- the run ------------------------------------------------------------------------
    def run(self, rt: Any) -> SweepSummary:
        t0 = time.perf_counter()
        self.exp = self.tracker.experiment(self.cfg.name)
        self.summary.experiment_id = self.exp
        self.parent = self.tracker.parent_run(
            self.exp, self.cfg.name, flatten(self.cfg),
            tags={"activepusher.cells": str(len(self.cells)), "activepusher.backend": rt.name})
        self.summary.parent_run_id = self.parent
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "sweep.yaml").write_text(dump(self.cfg))  # the resolved config of the latest start
        self.tracker.log_artifacts(self.parent, self.dir / "sweep.yaml")
        self._resume_state()
        todo = [k for k in self.order if k not in self.done]
        self.bar = tqdm(total=len(self.cells), initial=len(self.done), desc=f"sweep {self.cfg.name}", unit="cell",
                        disable=not self.progress, smoothing=0.05)
        status = "FINISHED"
        try:
            for key in todo:
                if self.cells[key].kind == "data":
                    self._run_data(self.cells[key], rt)
            self._run_workers([self.cells[k] for k in todo if self.cells[k].kind != "data"], rt)
        except Exception as e:
            status = "KILLED"
            if not self.tracker.answers():  # the store went away mid-sweep: say so, keep what is on disk
                status = "LOST"
                raise tr.TrackingLostError(
                    f"the tracking store {self.tracker.uri} stopped answering during the sweep "
                    f"({type(e).__name__}); {self.summary.done} cells were recorded before. Results computed "
                    f"since are kept under {self.dir} and are recorded, without computing them again, when the "
                    "same command runs with the store back") from e
            raise
        except BaseException:
            status = "KILLED"
            raise
        finally:
            self.bar.close()
            self.summary.seconds = time.perf_counter() - t0
            if status == "FINISHED" and self.failed:
                status = "FAILED"
            self.summary.timing = self.timing.summary(self.summary.seconds, self.summary.done)
            if status != "LOST":  # a lost store records nothing; the error raised above says why
                self.tracker.log(self.parent, [("cells_done", len(self.done), 0), ("cells_failed", len(self.failed), 0),
                                               ("sweep_seconds", self.summary.seconds, 0),
                                               *[(k, v, 0) for k, v in self.summary.timing.items()]])
                self.tracker.client.set_terminated(self.parent, status=status)
        return self.summary

    # ---- data cells -------------------------------------------------------------------
    def _run_data(self, cell: Cell, rt: Any) -> None:
        from orchestration.execution.collection import CollectJob, collect
        from orchestration.sweep.config import simulation_config

        c = cell.config
        self.running[cell.key] = time.time()
        run_id = self._start_run(cell)
        self._event("start", cell, rt)
        try:
            obj = ObjectConfig.model_validate(c["object_config"])  # the object as resolved into the cell
            sim = simulation_config(c["simulation"])
            n = int(c["n"])
            need = c["n_pool"] + c["n_test"]
            path = Path(c["path"])
            t0 = time.perf_counter()
            restarts = 0
            for _ in range(5):
                job = CollectJob(obj=obj, n=n, seed=int(c["seed"]), out=path, sim=sim,
                                 bounds=PushBounds(**c["push_bounds"]))
                t_c = time.perf_counter()

                def shown(info: dict[str, Any], job: CollectJob = job, t_c: float = t_c) -> None:
                    # the sweep's one progress line also shows the collection's
                    if self.bar is not None:
                        k = min(job.n, info["shards_done"] * job.shard_size)
                        rate = k / max(time.perf_counter() - t_c, 1e-9)
                        self.bar.set_postfix_str(f"done {len(self.done)} running {len(self.running)} failed "
                                                 f"{len(self.failed)} | collecting {obj.name}: {k}/{job.n} new pushes, "
                                                 f"{rate:.0f}/s")

                with self.timing.measure("collection"):
                    rep = collect(job, rt, progress=False, on_shard=shown)
                restarts += rep.restarts
                n_ok = rep.statuses.get(Status.OK, 0)
                if n_ok >= need:
                    break
                # too many pushes fell off or did not settle: collect more of the same seed
                n = int(np.ceil(n * need / max(n_ok, 1) * 1.05)) + 1
            else:
                raise RuntimeError(f"only {n_ok} ok pushes after collecting {n}; need {need}")
            self.summary.restarts += restarts
            metrics = {"pushes": rep.n_total, "pushes_ok": n_ok, "collect_seconds": time.perf_counter() - t0,
                       "worker_restarts": restarts, **{f"status_{k}": v for k, v in rep.statuses.items()}}
            d = self.cell_dir(cell)
            d.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, d / path.name)
            self.tracker.log_datasets(run_id, [(path.stem, ds.read(path), path, "collected")])
            self.running.pop(cell.key, None)
            self._record_success(cell, run_id, CellResult(metrics, extra={"dataset": str(path)}))
        except Exception:  # noqa: BLE001 - a failing cell is recorded and the rest goes on
            self.running.pop(cell.key, None)
            self._record_failure(cell, run_id, traceback.format_exc())

    def object_data(self, obj: str) -> dict[str, Any]:
        """The object's pool and test arrays (what learners need), read once."""
        if obj not in self._data:
            c = self.cells[f"data/{obj}"].config
            path = Path(c["path"])
            if not path.is_file():  # finished elsewhere (another machine): fetch the run's artifact
                self._download(self.done[f"data/{obj}"], path.name, path)
            df = ds.read(path)
            pool, test = ds.split_pool_test(df, c["n_pool"], c["n_test"])
            self._frames[obj] = (pool, test)
            pu, py = ds.arrays(pool)
            tu, ty = ds.arrays(test)
            self._data[obj] = {"object": obj, "size_xy": list(load_object(obj).size_xy), "pool_u": pu, "pool_y": py,
                               "test_u": tu, "test_y": ty,
                               "pool_start": pool[ds.START_COLUMNS].to_numpy(np.float64),
                               "pool_push_id": pool["push_id"].to_numpy(np.int64)}
        return self._data[obj]

    def dataset_meta(self, obj: str) -> ds.DatasetMeta | None:
        """The object's dataset metadata (object and simulator config it was collected with)."""
        self.object_data(obj)  # makes sure the file is here
        return ds.read_meta(Path(self.cells[f"data/{obj}"].config["path"]))

    def learned_model(self, learn: Cell, n: int) -> tuple[bytes, np.ndarray]:
        """A finished learning cell's checkpoint at n labelled pushes and its training pushes."""
        d = self.cell_dir(learn)
        ckpt, idx = d / "checkpoints" / f"n{n}.pt", d / "train_indices.json"
        for p, art in ((ckpt, f"checkpoints/n{n}.pt"), (idx, "train_indices.json")):
            if not p.is_file():  # recorded by an earlier driver elsewhere: fetch the run's artifact
                self._download(self.done[learn.key], art, p)
        from orchestration.execution.pool import train_indices_at

        train = train_indices_at(json.loads(idx.read_text()), n)
        return ckpt.read_bytes(), self.object_data(learn.config["object"])["pool_u"][train]

    # ---- learning rounds: on disk as they arrive, so a killed driver resumes mid-cell --------
    def _rounds_dir(self, cell: Cell) -> Path:
        return self.cell_dir(cell) / "rounds"

    def _load_rounds(self, cell: Cell, run_id: str) -> list[RoundRecord]:
        """Rounds an earlier driver finished for this very config (hash-checked), re-logged to the new run."""
        d = self._rounds_dir(cell)
        stamp = d / "config_hash"
        if not stamp.is_file() or stamp.read_text() != cell.config_hash:
            shutil.rmtree(self.cell_dir(cell), ignore_errors=True)  # another config's leftovers
            return []
        from components.metrics import labelled_count, round_metrics

        records = []
        for r in range(cell.config["learning"]["rounds"] + 1):
            f = d / f"round{r:03d}.json"
            if not f.is_file():
                break
            rec = RoundRecord.from_dict(json.loads(f.read_text()))
            ck = self.cell_dir(cell) / "checkpoints" / f"n{labelled_count(rec)}.pt"
            if not ck.is_file():
                break
            records.append(rec.with_checkpoint(ck.read_bytes()))
        self.tracker.log(run_id, [m for rec in records for m in round_metrics(rec)])
        return records

    def _learn_rounds(self, cell: Cell, run_id: str, value: dict[str, Any]) -> bool:
        """Keep the new rounds (disk, then MLflow); True once the cell's last round is in."""
        from components.metrics import labelled_count, round_metrics

        d = self._rounds_dir(cell)
        d.mkdir(parents=True, exist_ok=True)
        (d / "config_hash").write_text(cell.config_hash)
        spec = self.cell_dir(cell) / "checkpoints" / "spec.json"  # the resolved spec beside its checkpoints
        spec.parent.mkdir(parents=True, exist_ok=True)
        spec.write_text(json.dumps({"key": cell.key, "config_hash": cell.config_hash, "config": cell.config}, indent=1))
        records = self.partial.setdefault(cell.key, [])
        self.timing.learn_rounds(value["rounds"])
        for rec in value["rounds"]:
            ck = self.cell_dir(cell) / "checkpoints" / f"n{labelled_count(rec)}.pt"
            ck.parent.mkdir(parents=True, exist_ok=True)
            ck.write_bytes(rec.checkpoint)
            (d / f"round{rec.round:03d}.json").write_text(rec.to_json())
            records.append(rec)
            self.tracker.log(run_id, round_metrics(rec))
        self.live_labels[cell.key] = self.live_labels.get(cell.key, 0) + int(value.get("live_labels", 0))
        if self.bar is not None and records:
            self.bar.set_postfix_str(f"done {len(self.done)} running {len(self.running)} failed {len(self.failed)} "
                                     f"| {cell.key} round {records[-1]['round']}/{cell.config['learning']['rounds']}")
        return bool(records) and records[-1]["round"] >= cell.config["learning"]["rounds"]

    def _download(self, run_id: str, artifact: str, dest: Path) -> Path:
        tmp = Path(self.tracker.client.download_artifacts(run_id, artifact, str(self.dir / ".download")))
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(tmp, dest)
        return dest

    # ---- learning, baseline and planning cells ------------------------------------------
    def _worker_inputs(self, cell: Cell) -> dict[str, Any]:
        """What a cell's worker needs, read here and handed to the pool (which never reads the driver)."""
        c = cell.config
        if cell.kind in ("learn", "baseline"):
            return {"data": self.object_data(c["object"])}
        learn = self.cells[c["learn_cell"]]
        ckpt, train_u = self.learned_model(learn, int(c["data_size"]))
        inputs: dict[str, Any] = {"checkpoint": ckpt, "train_u": train_u,
                                  "dataset_meta": self.dataset_meta(learn.config["object"])}
        if c["task_config"]["planner"]["controls"] == "pool":  # the authors' protocol plans with the pool's pushes
            data = self.object_data(learn.config["object"])
            inputs["pool"] = (data["pool_u"], data["pool_y"])
        return inputs

    def _deps_state(self, cell: Cell) -> str:
        if any(d in self.failed for d in cell.deps):
            return "blocked"
        return "ready" if all(d in self.done for d in cell.deps) else "wait"

    def _run_workers(self, cells: list[Cell], rt: Any) -> None:
        from orchestration.execution.pool import WorkerPool, cell_result

        pool = WorkerPool(rt, self.cfg.resources, live_labels=self.cfg.learning.labels == "simulator",
                          simulation=dict(self.cfg.data.simulation))
        pending = list(cells)
        inflight: dict[Any, tuple[Cell, str, Any, int]] = {}  # call -> (cell, run id, actor, attempts)
        retry: dict[str, tuple[str, int]] = {}  # cell key -> (run id, attempts) of a cell whose worker died
        try:
            while pending or inflight:
                # cells whose dependency failed cannot run: record them as failed, with the reason
                for cell in [c for c in pending if self._deps_state(c) == "blocked"]:
                    pending.remove(cell)
                    bad = [d for d in cell.deps if d in self.failed]
                    self._record_failure(cell, None, f"not run: the cell it needs failed ({', '.join(bad)})")
                ready = [c for c in pending if self._deps_state(c) == "ready"]
                ready.sort(key=lambda c: 0 if c.kind in ("learn", "baseline") else 1)
                for cell in ready:
                    if not pool.has_slot(cell):
                        continue
                    pending.remove(cell)
                    if cell.key in retry:  # its worker died: redo what was in flight, in the same run
                        run_id, attempts = retry.pop(cell.key)
                    else:
                        run_id, attempts = self._start_run(cell), 0
                        stored = self._stored_result(cell)
                        if stored is not None:  # computed by an earlier driver that could not record it
                            self._log_inputs(cell, run_id)
                            if cell.kind == "learn":
                                self._load_rounds(cell, run_id)
                            self._record_success(cell, run_id, stored)
                            continue
                    self.running[cell.key] = time.time()
                    try:
                        if not attempts and cell.key not in self.partial:
                            self._log_inputs(cell, run_id)
                        if cell.kind == "learn" and cell.key not in self.partial:
                            self.partial[cell.key] = self._load_rounds(cell, run_id)
                        elif cell.kind != "learn":  # no files of an earlier attempt or config end up in this run
                            shutil.rmtree(self.cell_dir(cell), ignore_errors=True)
                        call, actor = pool.submit(cell, self._worker_inputs(cell), self.partial.get(cell.key))
                    except NoCapacityError:  # fewer CPUs than workers (a node was lost): wait for a free one
                        retry[cell.key] = (run_id, attempts)
                        pending.insert(0, cell)
                        break
                    except Exception:  # noqa: BLE001 - e.g. bad input found while preparing the cell
                        self.running.pop(cell.key, None)
                        self._record_failure(cell, run_id, traceback.format_exc())
                        continue
                    inflight[call] = (cell, run_id, actor, attempts)
                    if not attempts:
                        self._event("start", cell, rt, actor)
                pool.release_idle(pending)
                if not inflight:
                    if pending:  # nothing running and nothing can start: a dependency never finished
                        for cell in pending:
                            self._record_failure(cell, None, "not run: its dependencies did not finish")
                        pending.clear()
                    break
                with self.timing.measure("waiting"):
                    done = next(iter(rt.as_completed(list(inflight))))
                cell, run_id, actor, attempts = inflight.pop(done.call)
                lost_sims = done.error is not None and isinstance(done.error, LabellerLostError)
                if done.actor_died or lost_sims:
                    self.summary.restarts += 1
                    if lost_sims:
                        pool.free(actor)
                        pool.restart_simulators(cell.config["object"])
                    else:
                        pool.replace(actor)
                    if attempts + 1 > MAX_WORKER_RESTARTS:
                        self.running.pop(cell.key, None)
                        self._record_failure(cell, run_id, f"its worker died {attempts + 1} times: {done.error}")
                        continue
                    # redo what was in flight (learning resumes after its last recorded round) once a
                    # slot is free: a lost node leaves fewer CPUs than actors were started for
                    retry[cell.key] = (run_id, attempts + 1)
                    pending.insert(0, cell)
                    continue
                if done.error is None and cell.kind == "learn":
                    try:
                        finished = self._learn_rounds(cell, run_id, done.value)
                    except Exception:  # noqa: BLE001
                        pool.free(actor)
                        self.running.pop(cell.key, None)
                        self._record_failure(cell, run_id, traceback.format_exc())
                        continue
                    if not finished:  # next round on the same learner, which keeps the data
                        call, actor = pool.submit(cell, self._worker_inputs(cell), self.partial[cell.key], actor)
                        inflight[call] = (cell, run_id, actor, attempts)
                        continue
                pool.free(actor)
                started = self.running.pop(cell.key, None)
                if done.error is None and cell.kind == "plan" and started is not None:
                    self.timing.planning_cell(done.value.get("records", []), time.time() - started)
                if done.error is not None:
                    err = "".join(traceback.format_exception(done.error))
                    self._record_failure(cell, run_id, err)
                    continue
                try:
                    if cell.kind == "learn":
                        from orchestration.execution.pool import learn_result

                        result = learn_result(self.partial.pop(cell.key), self.live_labels.pop(cell.key, 0))
                    else:
                        result = cell_result(cell, done.value)
                    self._record_success(cell, run_id, result)
                except Exception:  # noqa: BLE001
                    self._record_failure(cell, run_id, traceback.format_exc())
        finally:
            pool.shutdown()
