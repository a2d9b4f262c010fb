"""Which cell of a sweep may run next: cell states, dependencies and retries, and nothing else.

Pure bookkeeping, so it can be read and tested on its own: no Ray, no MLflow, no files; time
comes from an injected clock. The driver asks it which cells are ready, tells it what happened
(started, a round came in, done, failed, its worker died), and the scheduler tells its listeners
(`SweepListener`s: the store's recorders, the progress line, the parent run) through their typed
hooks, as Ray Tune tells its logger callbacks.

A cell's states:

    pending ──(its dependencies are done)──▶ ready ──start──▶ running ──finish──▶ done
       │                                       ▲                 │ ╰──fail──▶ failed
       ╰──(a dependency failed)──▶ failed      ╰──defer──────────┤
                                        retry ◀──retry───────────╯
                                          ╰──(its pause is over)──▶ start again

`retry` is for a worker that died (the cell is redone, in the same recorded run, after the pause
the restart policy chose); a cell that raised is `fail`ed, and every cell needing it fails with
it, naming it (they are told as not run). `defer` puts a cell that could not be started (no
free CPU) back, uncounted. `end` tells the listeners the sweep is over.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from enum import StrEnum

from components.records import CellResult
from orchestration.store.listener import Rounds, SweepEnd, SweepListener


class CellState(StrEnum):
    PENDING = "pending"  # a dependency is not done yet
    READY = "ready"  # may start once a worker is free
    RUNNING = "running"
    RETRY = "retry"  # its worker died: starts again once its pause is over
    DONE = "done"
    FAILED = "failed"


TERMINAL = (CellState.DONE, CellState.FAILED)


@dataclass
class _Cell:
    key: str
    deps: tuple[str, ...]
    priority: int
    order: int
    state: CellState = CellState.PENDING
    attempt: int = 0
    not_before: float = 0.0  # a retry's start time, on the scheduler's clock
    started_at: float | None = None
    error: str = ""


class SchedulerError(RuntimeError):
    """A transition the state machine does not have (a bug in the caller)."""


class Scheduler:
    """The cells of one sweep, given as key → keys of the cells it needs (dependencies first or
    not; unknown dependencies are an error). Lower `priority` starts first (the driver puts
    learning before planning, which needs it), then retries, then the given order."""

    def __init__(self, deps: Mapping[str, Sequence[str]], priority: Callable[[str], int] = lambda key: 0,
                 clock: Callable[[], float] = time.monotonic, listeners: Iterable[SweepListener] = ()) -> None:
        self.clock = clock
        self._cells = {k: _Cell(k, tuple(d), priority(k), i) for i, (k, d) in enumerate(deps.items())}
        for c in self._cells.values():
            unknown = [d for d in c.deps if d not in self._cells]
            if unknown:
                raise SchedulerError(f"cell {c.key} needs unknown cells {unknown}")
        self._listeners = list(listeners)

    def subscribe(self, listener: SweepListener) -> None:
        """Told after those subscribed before it (the store's folder before its MLflow run)."""
        self._listeners.append(listener)

    # ---- reading -------------------------------------------------------------------------
    def state(self, key: str) -> CellState:
        return self._cells[key].state

    def attempt(self, key: str) -> int:
        return self._cells[key].attempt

    def error(self, key: str) -> str:
        return self._cells[key].error

    def started_at(self, key: str) -> float | None:
        """When the cell last started (a retry: when it started again), on the clock."""
        return self._cells[key].started_at

    def keys(self, *states: CellState) -> list[str]:
        return [c.key for c in self._cells.values() if c.state in states]

    def count(self, state: CellState) -> int:
        return sum(1 for c in self._cells.values() if c.state == state)

    @property
    def finished(self) -> bool:
        return all(c.state in TERMINAL for c in self._cells.values())

    def ready(self) -> list[str]:
        """The cells that may start now, in start order (pending ones whose dependencies are all
        done become ready; retries whose pause is over count)."""
        now = self.clock()
        self._promote()
        due = [c for c in self._cells.values()
               if c.state == CellState.READY or (c.state == CellState.RETRY and c.not_before <= now)]
        due.sort(key=lambda c: (c.priority, c.state != CellState.RETRY, c.order))
        return [c.key for c in due]

    def _promote(self) -> None:
        for c in self._cells.values():
            if c.state == CellState.PENDING and all(self._cells[d].state == CellState.DONE for d in c.deps):
                c.state = CellState.READY

    def next_retry_at(self) -> float | None:
        """The clock time the first waiting retry may start, if one waits."""
        times = [c.not_before for c in self._cells.values() if c.state == CellState.RETRY]
        return min(times) if times else None

    # ---- transitions -----------------------------------------------------------------------
    def _move(self, key: str, allowed: tuple[CellState, ...], to: CellState) -> _Cell:
        c = self._cells[key]
        if c.state not in allowed:
            raise SchedulerError(f"cell {key} is {c.state}, cannot become {to}")
        c.state = to
        return c

    def resumed(self, key: str) -> None:
        """An earlier run finished this cell: done, without running (and without telling)."""
        self._move(key, (CellState.PENDING, CellState.READY), CellState.DONE)
        self._promote()

    def start(self, key: str) -> None:
        self._promote()
        c = self._move(key, (CellState.READY, CellState.RETRY), CellState.RUNNING)
        c.started_at = self.clock()
        for listener in self._listeners:
            listener.on_started(key, c.attempt)

    def defer(self, key: str) -> None:
        """Could not start after all (no free worker): back to ready (or retry), nothing counted.
        Its next start is told again with the same attempt, so listeners keep one run per cell."""
        c = self._move(key, (CellState.RUNNING,), CellState.READY)
        if c.attempt:
            c.state = CellState.RETRY

    def progress(self, key: str, rounds: Rounds) -> None:
        """Part of a running cell's result came in (learning rounds): the listeners keep it."""
        if self._cells[key].state != CellState.RUNNING:
            raise SchedulerError(f"cell {key} is {self._cells[key].state}, not running")
        for listener in self._listeners:
            listener.on_round(key, rounds)

    def retry(self, key: str, error: str, delay_s: float = 0.0) -> None:
        """Its worker died: start it again after `delay_s` (the restart policy's pause)."""
        c = self._move(key, (CellState.RUNNING,), CellState.RETRY)
        c.attempt += 1
        c.not_before = self.clock() + delay_s
        for listener in self._listeners:
            listener.on_retried(key, c.attempt, error)

    def finish(self, key: str, result: CellResult) -> None:
        """Done: the listeners record `result` first; a listener that raises leaves it running
        (the caller then fails it, or stops)."""
        c = self._move(key, (CellState.RUNNING,), CellState.DONE)
        try:
            for listener in self._listeners:
                listener.on_finished(key, result)
        except BaseException:
            c.state = CellState.RUNNING
            raise

    def fail(self, key: str, error: str) -> None:
        """Failed (raised, or its worker died too often, or could not be prepared); every cell
        that needs it, directly or not, is not run, naming it."""
        self._fail(key, error, not_run=False)

    def _fail(self, key: str, error: str, not_run: bool) -> None:
        c = self._move(key, (CellState.PENDING, CellState.READY, CellState.RUNNING, CellState.RETRY),
                       CellState.FAILED)
        c.error = error
        for listener in self._listeners:
            (listener.on_not_run if not_run else listener.on_failed)(key, error)
        for d in self._cells.values():
            if d.state in (CellState.PENDING, CellState.READY) and key in d.deps:
                bad = [k for k in d.deps if self._cells[k].state == CellState.FAILED]
                self._fail(d.key, f"not run: the cell it needs failed ({', '.join(bad)})", not_run=True)

    def fail_unreachable(self, no_worker: str = "no worker could start for it") -> list[str]:
        """Nothing runs and nothing can start: the cells still waiting fail, a ready one with
        `no_worker` (why it found no worker), one waiting for a dependency saying so. Returns their keys."""
        stuck = self.keys(CellState.PENDING, CellState.READY, CellState.RETRY)
        for key in stuck:
            c = self._cells[key]
            if c.state != CellState.FAILED:  # not failed along with an earlier one
                self._fail(key, "not run: " + ("its dependencies did not finish" if c.state == CellState.PENDING
                                               else no_worker), not_run=True)
        return stuck

    def end(self, how: SweepEnd) -> None:
        """The sweep is over (however it stopped): every listener is told, even when one raises;
        the first error is raised after."""
        error: BaseException | None = None
        for listener in self._listeners:
            try:
                listener.on_sweep_end(how)
            except BaseException as e:  # noqa: BLE001 - the others still close; raised below
                error = error or e
        if error is not None:
            raise error

