"""Cells onto workers and replies back: the loop that starts the scheduler's ready cells on the
worker pool's free slots and tells the scheduler what each worker returned.

A learning cell runs one round per call on the same learner, so each round reaches disk and
MLflow (the scheduler's `progress`) as soon as it exists and a dead worker costs one round.
Ready learning cells that differ only in their seed and are labelled from the pool start as one
group on one learner (at most `resources.seeds_per_fit`), which fits their rounds as one batched
network: the same records, a fraction of the worker's time. Each cell of a group is still its
own cell to the scheduler and the store; a group's worker that dies is a fault of each of them. A
worker that died (killed, out of memory, a lost node) or a simulator lost while labelling is a
retry of its cell, in the same run, after the pause the pool's one restart policy gives; after
too many faults of its own the cell fails. A cell whose result an earlier driver computed but
could not record is recorded without running it again.
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from typing import Any

from components.config import config_hash
from components.records import RoundRecord
from orchestration.execution.learners import LabellerLostError
from orchestration.execution.pool import Role, WorkerPool, kind_of
from orchestration.execution.requests import (
    BaselineReply,
    LearnGroupReply,
    LearnGroupRequest,
    LearnReply,
    LearnRequest,
    ObjectData,
    PlanReply,
    PlanRequest,
    WorkRequest,
)
from orchestration.execution.restart import Retry
from orchestration.execution.results import baseline_result, learn_result, plan_result
from orchestration.execution.runtime import Actor, ActorDiedError, Call, Done, NoCapacityError, Runtime
from orchestration.store.cell_records import CellRecords
from orchestration.store.listener import Rounds
from orchestration.store.runs import CellKind
from orchestration.sweep.cells import Cell, LearnSpec, PlanSpec
from orchestration.sweep.config import SweepConfig
from orchestration.sweep.datasets import Datasets
from orchestration.sweep.scheduler import CellState, Scheduler
from orchestration.sweep.summary import SweepSummary
from orchestration.sweep.timing import SweepTiming
from orchestration.sweep.work import learn_spec, spec_of

CPU_POLL_S = 2.0  # how often ready cells that found no CPU look again

StartHook = Callable[[Cell, Runtime, Actor[Any]], None]  # (cell, runtime, actor) once a cell's first worker holds it


class Dispatcher:
    def __init__(self, cfg: SweepConfig, cells: dict[str, Cell], sched: Scheduler, records: CellRecords,
                 data: Datasets, timing: SweepTiming, summary: SweepSummary, started: StartHook | None = None):
        self.cfg, self.cells, self.sched, self.records, self.data = cfg, cells, sched, records, data
        self.timing, self.summary, self.started = timing, summary, started
        self.partial: dict[str, list[RoundRecord]] = {}  # learning cell -> rounds so far (with checkpoints)
        self.live_labels: dict[str, int] = {}
        self.inflight: dict[Call[Any], tuple[tuple[str, ...], Actor[Any]]] = {}  # call -> (its cells' keys, actor)
        self.groups = LearningGroups(cells, sched, cfg.resources.seeds_per_fit)
        self.live = False  # labels from simulators (set from the config when the pool starts)
        self.cpu = CpuWait()

    @staticmethod
    def _kind(cell: Cell) -> Role:
        """The worker kind a cell runs on: that of the request it becomes (`pool.kind_of`)."""
        return kind_of(PlanRequest if isinstance(cell.spec, PlanSpec) else LearnRequest)

    def _has_slot(self, pool: WorkerPool, cell: Cell) -> bool:
        return pool.has_slot(self._kind(cell), spec_of(cell).object, self.live and cell.kind == CellKind.LEARN)

    def run(self, rt: Runtime) -> None:
        res = self.cfg.resources
        self.live = self.cfg.learning.simulated_labels
        n_sims = (res.simulators or max(1, int(rt.num_cpus) // 4)) if self.live else 0
        pool = self.pool = WorkerPool(rt, torch_threads=res.torch_threads,
                                      limits={Role.LEARNER: res.learners, Role.PLANNER: res.planners},
                                      live_simulators=n_sims, simulation=self.cfg.data.simulation,
                                      clock=self.sched.clock)  # one clock for the cells' pauses and the pool's
        try:
            while True:
                pool.prestart(self._wanted(pool))
                for key in self.sched.ready():
                    if self.sched.state(key) == CellState.RUNNING:
                        continue  # it started with its group in this pass
                    if self._has_slot(pool, self.cells[key]) and not self._start(self.groups.of(key), pool, rt):
                        break  # fewer CPUs than workers (a node was lost): wait for a free one
                waiting = [self.cells[k] for k in self.sched.keys(CellState.PENDING, CellState.READY, CellState.RETRY)]
                pool.release_idle({self._kind(c) for c in waiting},
                                  {spec_of(c).object for c in waiting if c.kind == CellKind.LEARN})
                if not self.inflight:
                    at = self.sched.next_retry_at()
                    if at is not None and at > self.sched.clock():  # only retries waiting for their pause
                        pool.retries.wait_until(at)
                        continue
                    if self.sched.keys(CellState.READY, CellState.RETRY) and self.cpu.wait(pool, rt):
                        continue
                    self.sched.fail_unreachable(self.cpu.why)  # nothing runs and nothing can start
                    return
                with self.timing.measure("waiting"):
                    done = pool.wait(self.inflight)
                keys, actor = self.inflight.pop(done.call)
                self._returned([self.cells[k] for k in keys], actor, done, pool)
        finally:
            pool.shutdown()

    def _wanted(self, pool: WorkerPool) -> dict[Role, int]:
        """Workers the ready cells that may start now would take, by kind (a learning group takes
        one; a cell waiting for the live simulators another object's learner uses takes none)."""
        wanted = {Role.LEARNER: 0, Role.PLANNER: 0}
        taken: set[str] = set()
        for key in self.sched.ready():
            if key in taken or self.sched.state(key) == CellState.RUNNING or not self._has_slot(pool, self.cells[key]):
                continue
            taken.update(self.groups.of(key, taken))
            wanted[self._kind(self.cells[key])] += 1
        return wanted

    def _request(self, keys: list[str]) -> tuple[WorkRequest, ObjectData | None]:
        if len(keys) == 1:
            return self.data.request(self.cells[keys[0]], self.partial.get(keys[0]))
        members = [self.data.request(self.cells[k], self.partial[k]) for k in keys]
        return LearnGroupRequest(tuple(req for req, _ in members)), members[0][1]  # type: ignore[misc]

    def _start(self, keys: list[str], pool: WorkerPool, rt: Runtime) -> bool:
        """Start ready cells (one, or a learning group) on one worker; False when no worker could
        be had after all."""
        run = []
        for key in keys:
            cell, first = self.cells[key], self.sched.state(key) == CellState.READY and key not in self.partial
            self.sched.start(key)  # its run opens (or goes on)
            try:
                if first:
                    stored = self.records.stored_result(cell)
                    if cell.kind == CellKind.LEARN:
                        self.partial[key] = self.records.load_rounds(cell, learn_spec(cell).learning.rounds)
                        self.sched.progress(key, Rounds(self.partial[key], replayed=True))
                    elif stored is None:
                        self.records.clear(cell)  # no files of an earlier attempt or config end up in this run
                    if stored is not None:  # computed by an earlier driver that could not record it
                        self.partial.pop(key, None)
                        self.sched.finish(key, stored)
                        continue
            except Exception:  # noqa: BLE001 - e.g. bad input found while preparing the cell
                self.sched.fail(key, traceback.format_exc())
                continue
            run.append(key)
        if not run:
            return True
        try:
            call, actor = pool.submit(*self._request(run))
        except NoCapacityError:
            for key in run:
                self.sched.defer(key)
            return False
        except ActorDiedError as e:  # its worker died as it started: a fault of each of its cells
            for key in run:
                self._fault(key, pool.fault(key, e, what=key), e)
            return True
        except Exception:  # noqa: BLE001 - e.g. bad input found while preparing the cell
            error = traceback.format_exc()
            for key in run:
                self.sched.fail(key, error)
            return True
        self.inflight[call] = (tuple(run), actor)
        self.cpu.since = None
        for key in run:
            if self.started is not None and self.sched.attempt(key) == 0:
                self.started(self.cells[key], rt, actor)
        return True

    def _returned(self, cells: list[Cell], actor: Actor[Any], done: Done[Any], pool: WorkerPool) -> None:
        keys = [c.key for c in cells]
        lost_sims = done.error is not None and isinstance(done.error, LabellerLostError)
        if done.actor_died or lost_sims:
            if lost_sims:  # only a cell labelled live, so never a group
                pool.release(actor)
                pool.sims.restart(spec_of(cells[0]).object)
                self._fault(keys[0], pool.fault(keys[0], done.error, what=f"{keys[0]} (a simulator labelling for it)"),
                            done.error)
                return
            for i, key in enumerate(keys):  # the worker is forgotten once; each cell it held counts a fault
                self._fault(key, pool.fault(key, done.error, actor if i == 0 else None, what=key), done.error)
            return
        if done.error is None and isinstance(done.value, (LearnReply, LearnGroupReply)):
            replies = done.value.members if isinstance(done.value, LearnGroupReply) else (done.value,)
            going = []
            for cell, reply in zip(cells, replies):
                try:
                    finished = self._rounds_in(cell, reply)
                except Exception:  # noqa: BLE001
                    self.sched.fail(cell.key, traceback.format_exc())
                    continue
                if finished:
                    self._finish(cell, None)
                else:
                    going.append(cell.key)
            if going:  # their next round on the same learner
                call, actor = pool.submit(*self._request(going), actor=actor)
                self.inflight[call] = (tuple(going), actor)
            else:
                pool.release(actor)
            return
        pool.release(actor)
        if done.error is not None:  # the work raised: each of its cells fails with the error
            error = "".join(traceback.format_exception(done.error))
            for key in keys:
                self.sched.fail(key, error)
            return
        (cell,) = cells  # only learning runs in groups
        started = self.sched.started_at(cell.key)
        if isinstance(done.value, PlanReply) and started is not None:
            self.timing.planning_cell(done.value.records, self.sched.clock() - started)
        self._finish(cell, done.value)

    def _finish(self, cell: Cell, value: PlanReply | BaselineReply | None) -> None:
        """A cell's work is in (a learning cell's rounds in `partial`): its result to the scheduler."""
        key = cell.key
        try:
            if cell.kind == CellKind.LEARN:
                result = learn_result(self.partial.pop(key), self.live_labels.pop(key, 0))
            elif isinstance(value, PlanReply) and isinstance(cell.spec, PlanSpec):
                result = plan_result(value, cell.spec.data_size)
            elif isinstance(value, BaselineReply):
                result = baseline_result(value)
            else:
                raise TypeError(f"{key}: unexpected reply {type(value).__name__}")
            self.sched.finish(key, result)
        except Exception:  # noqa: BLE001
            self.sched.fail(key, traceback.format_exc())

    def _fault(self, key: str, again: Retry | None, error: BaseException | None) -> None:
        """A worker of the cell died: redo it (learning after its last recorded round) after the
        restart policy's pause, or fail it after too many faults of its own."""
        self.summary.restarts += 1
        lines = str(error or "").strip().splitlines()  # a worker's error about its simulator carries its traceback
        said = lines[-1] if lines else "?"
        if again is None:
            self.sched.fail(key, f"its worker died {self.pool.faults.of(key)} times: {said}")
        else:
            self.sched.retry(key, said, delay_s=max(0.0, again.not_before - self.sched.clock()))

    def _rounds_in(self, cell: Cell, value: LearnReply) -> bool:
        """Keep a learner's new rounds (disk, then MLflow); True once the cell's last round is in."""
        self.timing.learn_rounds(value.rounds)
        records = self.partial.setdefault(cell.key, [])
        records.extend(value.rounds)
        self.live_labels[cell.key] = self.live_labels.get(cell.key, 0) + value.live_labels
        self.sched.progress(cell.key, Rounds(list(value.rounds)))
        return bool(records) and records[-1].round >= learn_spec(cell).learning.rounds


class LearningGroups:
    """Which ready learning cells start as one group on one learner: those that differ only in
    their seed and are labelled from the pool, at most `seeds_per_fit` (0: no cap) at once."""

    def __init__(self, cells: dict[str, Cell], sched: Scheduler, seeds_per_fit: int) -> None:
        self.cells, self.sched, self.seeds_per_fit = cells, sched, seeds_per_fit
        self._fuse: dict[str, str | None] = {}  # cell key -> what its learning group shares (`fuse_key`)

    def fuse_key(self, key: str) -> str | None:
        """What the learning cells that may run as one group share (their config but the seed),
        or None for a cell that runs alone: not learning, labelled live (a simulator or robot
        labelling for one cell is that cell's own fault), or when groups are off (seeds_per_fit: 1)."""
        if key not in self._fuse:
            spec = self.cells[key].spec
            alone = not isinstance(spec, LearnSpec) or not spec.from_pool or self.seeds_per_fit == 1
            self._fuse[key] = None if alone else config_hash(spec.model_dump(mode="json", exclude={"seed"}))
        return self._fuse[key]

    def of(self, key: str, exclude: set[str] | frozenset[str] = frozenset()) -> list[str]:
        """`key` and the ready cells that learn as one group with it (up to `seeds_per_fit`),
        none of `exclude` (cells already in another group)."""
        fuse = self.fuse_key(key)
        if fuse is None:
            return [key]
        limit = self.seeds_per_fit or len(self.cells)
        mates = [k for k in self.sched.ready() if k != key and k not in exclude
                 and self.sched.state(k) != CellState.RUNNING and self.fuse_key(k) == fuse]
        return [key, *mates][:limit]


class CpuWait:
    """Waiting for a CPU when ready cells found none and none of ours runs (`wait`); `why` says,
    once it has looked, why such cells found no worker."""

    def __init__(self) -> None:
        self.since: float | None = None  # since when ready cells found no CPU with none of ours running
        self.why = "no worker could start for it"

    def wait(self, pool: WorkerPool, rt: Runtime) -> bool:
        """Cells are ready, none of ours runs, and none could start: the cluster counts no CPU for
        a worker now. After a node is lost Ray counts its CPUs, and our actors on it stay alive to
        us, until it notices the node gone; a node may also join. So wait for a CPU, up to the
        restart policy's `capacity_wait_s` (saying so once), our idle actors stopped to free what
        they hold (they start again when needed). False once that time is up: the cells fail."""
        now = pool.retries.clock()
        limit = pool.policy.capacity_wait_s
        held = sum(a.num_cpus for a in rt.actors if a.alive)
        cpus = f"the cluster has {rt.num_cpus} CPUs, this sweep's actors hold {held:g}"
        self.why = f"no CPU for a worker within {limit:.0f} s ({cpus})"
        if self.since is None:
            self.since = now
            pool.notify(f"no CPU for a worker ({cpus}): waiting up to {limit:.0f} s for one")
        if now - self.since >= limit:
            return False
        pool.release_idle(needed=())
        pool.retries.wait_until(now + CPU_POLL_S)
        return True
