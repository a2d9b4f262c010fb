"""The sweep driver: wires the scheduler, the worker pool and the store to run or resume a sweep.

Everything is checked before any work (config, stored datasets, the tracking store), then the sweep
directory's one-writer lock is taken; resume comes from the store (a cell with a FINISHED run of its
config is done). Datasets are collected first, then the other cells share the pool's CPU slots
(`dispatch`); the RL baseline's cells, if any, train one after another in this process between
the two, their pushes on simulator actors (`rl_runner`). The work's results go to the scheduler,
whose listeners keep them: on disk first
(`CellRecords`), then MLflow (`MlflowRecorder`), the progress line, the parent run (`ParentRun`,
closed when the sweep ends), the summary and the tests' hook (the driver itself)."""

from __future__ import annotations

import os
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict, Unpack

from components import paths
from components.config import dump, flatten
from components.records import CellResult
from orchestration.execution.runtime import Backend, Runtime
from orchestration.store import tracking as tr
from orchestration.store.cell_records import CellRecords
from orchestration.store.listener import SweepEnd, SweepListener
from orchestration.store.lock import output_lock
from orchestration.store.recorder import MlflowRecorder, ParentRun
from orchestration.store.runs import CellKind, RunStatus
from orchestration.sweep.cells import Cell, RLSpec, check_stored_datasets, count_by_kind, expand
from orchestration.sweep.config import SweepConfig, check_sweep
from orchestration.sweep.datasets import Datasets, collect_dataset
from orchestration.sweep.dispatch import Dispatcher
from orchestration.sweep.progress import ProgressLine
from orchestration.sweep.scheduler import CellState, Scheduler
from orchestration.sweep.summary import SweepSummary, planning_cost
from orchestration.sweep.timing import SweepTiming

if TYPE_CHECKING:
    from components.rl.training import Trainer
    from orchestration.execution.runtime import Actor

# tests act at a precise moment: (event "start" (the actor holds the cell)|"done"|"failed", cell, runtime, actor)
Hook = Callable[[str, Cell, "Runtime | None", "Actor[Any] | None"], None]


class RunOptions(TypedDict, total=False):
    """Where a sweep runs and records, and what it shows (`run_sweep`'s keywords, each default
    given where `run_sweep` reads it): the CLI, the benchmarks and the tests set a few each."""

    backend: Backend  # "ray" (default) or "local"
    address: str | None  # a Ray cluster to join (backend ray)
    num_cpus: int | None  # a local Ray's CPUs; also the cores the dry run's planning cost is shown on
    tracking_uri: str | None  # default: the sweep's tracking_uri, else the embedded store under the results
    results_dir: str | Path | None  # default: results/
    report: bool  # REPORT.md written from the store at the end (default True)
    progress: bool  # the progress line (default True)
    hook: Hook | None  # the tests' moment to act


def run_sweep(cfg: SweepConfig, *, dry_run: bool = False, **options: Unpack[RunOptions]) -> SweepSummary:
    """Run or resume `cfg` (with `dry_run`, list its cells and what they cost instead); returns a
    summary (failed cells are counted, not raised)."""
    from orchestration.execution.runtime import make_runtime

    check_sweep(cfg)
    results_dir = options.get("results_dir")
    for d in (paths.sweep_dir(cfg.name, results_dir), paths.report_dir(cfg.name, results_dir)):
        paths.check_output(d, "--results-dir" if results_dir is not None else "")  # before any file
    cfg = journal_under(cfg, results_dir)
    cells = expand(cfg)
    check_stored_datasets(cells)
    tracker = tr.Tracker(tr.resolve_tracking_uri(options.get("tracking_uri") or cfg.tracking_uri, results_dir))
    backend, address, num_cpus = options.get("backend", "ray"), options.get("address"), options.get("num_cpus")
    if dry_run:
        _list_cells(cfg, cells, tracker, num_cpus)
        return SweepSummary(cfg.name, len(cells), tracking_uri=tracker.uri)
    with output_lock(paths.sweep_dir(cfg.name, results_dir), f"sweep {cfg.name}"):  # one writer, input checked
        tracker.check()
        if backend == "ray" and address and tracker.is_sqlite:
            print(f"note: joining the Ray cluster at {address} with the embedded store {tracker.uri}: only this "
                  "driver writes to it, so it works, but the results stay on this machine; pass --tracking-uri "
                  "http://HOST:PORT (an `mlflow server`) to share them with the cluster", flush=True)
        with make_runtime(backend, address=address, num_cpus=num_cpus) as rt:
            driver = Driver(cfg, cells, tracker, Path(results_dir) if results_dir else None, options.get("hook"),
                            options.get("progress", True))
            summary = driver.run(rt)
    if options.get("report", True):
        from orchestration.reports.report import write_report

        out = paths.report_dir(cfg.name, results_dir)
        write_report(tracker, cfg.name, out)
        summary.report_dir = str(out)
    return summary


def _list_cells(cfg: SweepConfig, cells: list[Cell], tracker: tr.Tracker, num_cpus: int | None) -> None:
    """The dry run: the cells with their hashes, where the labels come from, and what the
    planning and RL cells will cost (SST's budget is wall time: here and on a cluster)."""
    print(f"sweep {cfg.name}: {len(cells)} cells ({', '.join(f'{n} {k}' for k, n in count_by_kind(cells).items())}); "
          f"store {tracker.uri}")
    remote = cfg.learning.remote_labels
    if remote is not None:
        print(f"labels from the robot at {remote.url}; journals under {paths.in_repo(remote.journal_dir)}")
    for c in cells:
        print(f"  {c.key}  [{c.config_hash}]")
    if cfg.planning.enabled:
        print(planning_cost(cells).describe((num_cpus or os.cpu_count() or 1, 64, 256)))
    if cfg.hacman is not None:
        from orchestration.sweep.rl_runner import rl_cost

        rl = [s for s in (c.spec for c in cells) if isinstance(s, RLSpec)]
        print(rl_cost([(s.interactions, s.hacman) for s in rl]).describe())


def journal_under(cfg: SweepConfig, results_dir: str | Path | None) -> SweepConfig:
    """`cfg` with its robot-label journals under `results_dir` (a sweep's --results-dir), where its
    records and store go, unless learning.remote.journal_dir was set: a results folder holds the
    whole of a sweep's outputs, and another one never reads this one's labels."""
    remote = cfg.learning.remote
    if results_dir is None or "journal_dir" in remote.model_fields_set:
        return cfg
    try:
        default = paths.in_repo(remote.journal_dir).relative_to(paths.RESULTS_DIR)
    except ValueError:  # a default outside results/ is not a results folder's to move
        return cfg
    moved = remote.model_copy(update={"journal_dir": str(Path(results_dir).resolve() / default)})
    return cfg.model_copy(update={"learning": cfg.learning.model_copy(update={"remote": moved})})


class Driver(SweepListener):
    """One sweep's run: the scheduler and its listeners (the cell folders, the cells' MLflow runs,
    the parent run, the progress line), the datasets first, then the dispatcher. As a listener
    itself it counts outcomes into the summary and tells the tests' hook."""

    def __init__(self, cfg: SweepConfig, cells: list[Cell], tracker: tr.Tracker, results_dir: Path | None,
                 hook: Hook | None = None, progress: bool = True) -> None:
        self.cfg, self.hook, self.show = cfg, hook, progress
        self.cells = {c.key: c for c in cells}
        self.timing = SweepTiming()
        self.tracker = self.timing.timed(tracker, "mlflow")  # every MLflow call counted in the summary
        self.records = CellRecords(paths.sweep_dir(cfg.name, results_dir), self.cells)
        self.summary = SweepSummary(cfg.name, len(cells), tracking_uri=tracker.uri)
        self.sched = Scheduler({c.key: c.deps for c in cells}, lambda k: int(self.cells[k].kind == CellKind.PLAN))

    def _listen(self, rt: Runtime) -> None:
        """The parent run opened, resume read from the store, the listeners subscribed (disk
        before MLflow)."""
        name = self.cfg.name
        self.records.root.mkdir(parents=True, exist_ok=True)  # before the parent run: it never stays RUNNING for it
        (self.records.root / "sweep.yaml").write_text(dump(self.cfg))  # the resolved config of the latest start
        parent = ParentRun(self.tracker, name, flatten(self.cfg), config_file=self.records.root / "sweep.yaml",
                           tags={"activepusher.cells": str(len(self.cells)), "activepusher.backend": rt.name})
        self.summary.experiment_id, self.summary.parent_run_id = parent.experiment_id, parent.run_id
        mlflow = self.mlflow = MlflowRecorder(self.tracker, parent, self.cells, self.records,
                                              inputs=lambda k: self.data.inputs(k),
                                              outputs=lambda k: self.data.outputs(k))
        self.data = Datasets(self.cells, self.records, mlflow.fetch)
        for key in mlflow.resume():
            self.sched.resumed(key)
        self.summary.skipped = self.sched.count(CellState.DONE)
        self.line = ProgressLine(self.sched, self.cells, f"sweep {name}", self.show)
        for listener in (self.records, mlflow, self.line, parent, self):
            self.sched.subscribe(listener)

    def run(self, rt: Runtime) -> SweepSummary:
        t0 = time.perf_counter()
        self._listen(rt)
        status, lost = RunStatus.FINISHED, False
        try:
            for key in [k for k in self.sched.ready() if self.cells[k].kind == CellKind.DATA]:
                self._collect(self.cells[key], rt)
            for key in [k for k in self.sched.ready() if self.cells[k].kind == CellKind.RL]:
                with self.timing.measure("rl_training"):  # in this process: not the driver's scheduling
                    self._train(self.cells[key], rt)
            Dispatcher(self.cfg, self.cells, self.sched, self.records, self.data, self.timing, self.summary,
                       self.tell_hook).run(rt)
        except Exception as e:
            status = RunStatus.KILLED
            if not self.tracker.answers():  # the store went away mid-sweep: say so, keep what is on disk
                lost = True
                raise tr.TrackingLostError(
                    f"the tracking store {self.tracker.uri} stopped answering during the sweep "
                    f"({type(e).__name__}); {self.summary.done} cells were recorded before. Results computed "
                    f"since are kept under {self.records.root} and are recorded, without computing them again, "
                    "when the same command runs with the store back") from e
            raise
        except BaseException:
            status = RunStatus.KILLED
            raise
        finally:
            self.sched.end(self._end(time.perf_counter() - t0, status, lost))
        return self.summary

    def _end(self, seconds: float, status: RunStatus, lost: bool) -> SweepEnd:
        """The summary's closing figures, and the parent run's: a sweep that ran to its end with a
        failed cell is FAILED."""
        s = self.summary
        s.seconds = seconds
        s.timing = self.timing.summary(s.seconds, s.done)
        metrics = {"cells_done": self.sched.count(CellState.DONE), "cells_failed": self.sched.count(CellState.FAILED),
                   "sweep_seconds": s.seconds, **s.timing}
        return SweepEnd(RunStatus.FAILED if status == RunStatus.FINISHED and s.failed else status, metrics, lost)

    def tell_hook(self, cell: Cell, rt: Runtime | None = None, actor: Actor[Any] | None = None,
                  event: str = "start") -> None:
        if self.hook is not None:
            self.hook(event, cell, rt, actor)

    # ---- scheduler listener: the summary's counts and the tests' hook ---------------------
    def on_finished(self, key: str, result: CellResult) -> None:
        self.summary.on_done(key, result)
        self.tell_hook(self.cells[key], event="done")

    def on_failed(self, key: str, why: str) -> None:
        self.summary.on_failed(key, why)
        self.tell_hook(self.cells[key], event="failed")

    def _train(self, cell: Cell, rt: Runtime) -> None:
        """An rl cell: HACMan trained in this process, resumed from the cell's folder when it
        holds the same training (`rl_runner.keep_training`), its evaluations logged to the cell's
        run as they come; a result an earlier driver could not record is recorded as it is."""
        from orchestration.sweep.rl_runner import HacmanSpec, keep_training, rl_result, run_hacman

        self.sched.start(cell.key)
        self.tell_hook(cell, rt, None)
        try:
            result = self.records.stored_result(cell)
            if result is None:
                spec = cell.spec
                if not isinstance(spec, RLSpec):
                    raise TypeError(f"{cell.key}: an rl cell without an RLSpec")
                folder = self.records.dir(cell)
                keep_training(folder, spec.model_dump(mode="json", exclude={"interactions"}), spec.interactions)
                hacman = HacmanSpec(spec.task, spec.seed, spec.interactions, settings=spec.hacman,
                                    simulation=spec.simulation)

                def shown(t: Trainer) -> None:
                    p = t.curve[-1]
                    self.line.show(f"{cell.key}: {t.interactions}/{spec.interactions} interactions, "
                                   f"success {p.success:.2f} at {p.interactions}")

                workers = self.cfg.hacman.workers if self.cfg.hacman is not None else 2
                result = rl_result(run_hacman(hacman, self.tracker, folder, rt, workers=workers,
                                              run_id=self.mlflow.runs[cell.key], progress=shown))
            self.sched.finish(cell.key, result)
        except Exception:  # noqa: BLE001 - a failing cell is recorded and the rest goes on
            self.sched.fail(cell.key, traceback.format_exc())

    def _collect(self, cell: Cell, rt: Runtime) -> None:
        self.sched.start(cell.key)
        self.tell_hook(cell, rt, None)
        try:
            result, restarts = collect_dataset(cell, rt, self.timing, self.line.collecting)
            self.summary.restarts += restarts
            self.records.keep_copy(cell, Path(result.extra["dataset"]))
            self.sched.finish(cell.key, result)
        except Exception:  # noqa: BLE001 - a failing cell is recorded and the rest goes on
            self.sched.fail(cell.key, traceback.format_exc())
