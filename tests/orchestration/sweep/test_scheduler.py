"""The sweep's scheduler on its own: states, dependencies, retries and what listeners hear,
with a clock the test moves (no Ray, no MLflow, no sleeping)."""

from __future__ import annotations

from typing import Any

import pytest

from components.records import CellResult, RoundRecord
from orchestration.store.listener import Rounds, SweepEnd, SweepListener
from orchestration.store.runs import RunStatus
from orchestration.sweep.scheduler import CellState, Scheduler, SchedulerError

DEPS = {"data/a": [], "learn/a/1": ["data/a"], "learn/a/2": ["data/a"], "plan/a/1": ["learn/a/1"],
        "baseline/a": ["data/a"]}


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class Heard(SweepListener):
    """A listener that keeps what it was told, in order."""

    def __init__(self) -> None:
        self.events: list[tuple[Any, ...]] = []

    def on_started(self, key: str, attempt: int) -> None:
        self.events.append(("start", key, attempt))

    def on_round(self, key: str, rounds: Rounds) -> None:
        self.events.append(("round", key, rounds))

    def on_retried(self, key: str, attempt: int, why: str) -> None:
        self.events.append(("retry", key, attempt, why))

    def on_finished(self, key: str, result: CellResult) -> None:
        self.events.append(("done", key, result))

    def on_failed(self, key: str, why: str) -> None:
        self.events.append(("failed", key, why))

    def on_not_run(self, key: str, why: str) -> None:
        self.events.append(("not run", key, why))

    def on_sweep_end(self, end: SweepEnd) -> None:
        self.events.append(("end", end.status))


def result(n: int = 0) -> CellResult:
    return CellResult({"n": float(n)}, step=n)


def a_round(r: int) -> RoundRecord:
    return RoundRecord(round=r, n_labelled=r, n_failed=0, test_se2=0.1, test_position=0.1, test_rotation=0.1,
                       chosen=[r], chosen_effects=[[0.0, 0.0, 0.0]], labelled=list(range(r + 1)))


def make(clock: Clock | None = None) -> tuple[Scheduler, Heard]:
    heard = Heard()
    sched = Scheduler(DEPS, priority=lambda k: 1 if k.startswith("plan/") else 0, clock=clock or Clock(),
                      listeners=[heard])
    return sched, heard


def run(sched: Scheduler, key: str, payload: CellResult | None = None) -> None:
    sched.start(key)
    sched.finish(key, payload or result())


def test_cells_become_ready_when_what_they_need_is_done():
    sched, heard = make()
    assert sched.ready() == ["data/a"]
    assert sched.state("learn/a/1") == CellState.PENDING
    dataset = result(92)
    run(sched, "data/a", dataset)
    assert sched.ready() == ["learn/a/1", "learn/a/2", "baseline/a"]
    run(sched, "learn/a/1")
    assert sched.ready() == ["learn/a/2", "baseline/a", "plan/a/1"]  # planning after learning
    for k in ("learn/a/2", "baseline/a", "plan/a/1"):
        run(sched, k)
    assert sched.finished and sched.count(CellState.DONE) == 5
    assert heard.events[:2] == [("start", "data/a", 0), ("done", "data/a", dataset)]


def test_a_failed_cell_fails_what_needs_it_naming_it():
    sched, heard = make()
    run(sched, "data/a")
    sched.ready()
    sched.start("learn/a/1")
    sched.fail("learn/a/1", "boom")
    assert sched.state("plan/a/1") == CellState.FAILED
    assert sched.error("plan/a/1") == "not run: the cell it needs failed (learn/a/1)"
    assert [e for e in heard.events if e[0] in ("failed", "not run")] == [
        ("failed", "learn/a/1", "boom"), ("not run", "plan/a/1", "not run: the cell it needs failed (learn/a/1)")]
    assert sched.ready() == ["learn/a/2", "baseline/a"]  # the others go on
    with pytest.raises(SchedulerError):
        sched.finish("learn/a/1", result())


def test_a_listener_that_keeps_only_outcomes_hears_a_cell_not_run_as_failed():
    class Outcomes(SweepListener):
        def __init__(self) -> None:
            self.failed: list[str] = []

        def on_failed(self, key: str, why: str) -> None:
            self.failed.append(key)

    outcomes = Outcomes()
    sched, _ = make()
    sched.subscribe(outcomes)
    sched.start("data/a")
    sched.fail("data/a", "collection crashed")
    assert sorted(outcomes.failed) == sorted(DEPS)


def test_a_failed_dataset_fails_everything_downstream():
    sched, _ = make()
    sched.start("data/a")
    sched.fail("data/a", "collection crashed")
    assert sched.finished
    assert sched.keys(CellState.FAILED) == list(DEPS)


def test_a_retry_waits_for_its_pause_on_the_clock_and_goes_first():
    clock = Clock()
    sched, heard = make(clock)
    run(sched, "data/a")
    sched.ready()
    sched.start("learn/a/2")
    sched.retry("learn/a/2", "worker died", delay_s=5.0)
    assert sched.state("learn/a/2") == CellState.RETRY
    assert sched.ready() == ["learn/a/1", "baseline/a"]
    assert sched.next_retry_at() == 105.0
    clock.t = 105.0
    assert sched.ready() == ["learn/a/2", "learn/a/1", "baseline/a"]
    sched.start("learn/a/2")
    assert heard.events[-2:] == [("retry", "learn/a/2", 1, "worker died"), ("start", "learn/a/2", 1)]
    assert sched.started_at("learn/a/2") == 105.0  # when it started again


def test_rounds_are_told_while_running_only():
    sched, heard = make()
    run(sched, "data/a")
    sched.ready()
    sched.start("learn/a/1")
    rounds = Rounds([a_round(0), a_round(1)])
    sched.progress("learn/a/1", rounds)
    assert heard.events[-1] == ("round", "learn/a/1", rounds)
    sched.finish("learn/a/1", result(2))
    with pytest.raises(SchedulerError):
        sched.progress("learn/a/1", Rounds([a_round(2)]))


def test_a_deferred_cell_starts_again_with_the_same_attempt():
    sched, heard = make()
    sched.start("data/a")
    sched.defer("data/a")  # no free worker after all
    assert sched.ready() == ["data/a"]
    sched.start("data/a")
    assert [e for e in heard.events if e[0] == "start"] == [("start", "data/a", 0), ("start", "data/a", 0)]


def test_a_listener_that_raises_on_finished_leaves_the_cell_running():
    class Broken(SweepListener):
        def on_finished(self, key: str, result: CellResult) -> None:
            raise OSError("store gone")

    sched, _ = make()
    sched.subscribe(Broken())
    sched.start("data/a")
    with pytest.raises(OSError):
        sched.finish("data/a", result())
    assert sched.state("data/a") == CellState.RUNNING
    sched.fail("data/a", "store gone")
    assert sched.finished


def test_resumed_cells_are_done_without_being_told_and_unreachable_ones_fail_saying_why():
    sched, heard = make()
    sched.resumed("data/a")
    sched.resumed("learn/a/1")
    assert heard.events == []
    assert sched.ready() == ["learn/a/2", "baseline/a", "plan/a/1"]
    sched.start("learn/a/2")
    sched.fail("learn/a/2", "raised")
    stuck = sched.fail_unreachable("no CPU for it")
    assert stuck == ["plan/a/1", "baseline/a"]
    assert sched.error("plan/a/1") == "not run: no CPU for it"  # ready: the worker never came
    assert sched.error("learn/a/2") == "raised"
    assert ("not run", "baseline/a", "not run: no CPU for it") in heard.events


def test_the_end_of_the_sweep_reaches_every_listener_even_past_one_that_raises():
    class Broken(SweepListener):
        def on_sweep_end(self, end: SweepEnd) -> None:
            raise OSError("store gone")

    first, last = Heard(), Heard()
    sched = Scheduler(DEPS, listeners=[first, Broken(), last])
    with pytest.raises(OSError, match="store gone"):
        sched.end(SweepEnd(RunStatus.KILLED, {}))
    assert first.events == last.events == [("end", RunStatus.KILLED)]


def test_unknown_dependencies_are_refused():
    with pytest.raises(SchedulerError, match="unknown"):
        Scheduler({"plan/x": ["learn/missing"]})
