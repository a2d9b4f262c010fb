"""The one worker pool and its one restart policy, on the in-process backend with the real actor
classes: asking for a slot changes nothing; a dead worker's unit of work is retried after a
growing pause and fails only after its own faults; requests are typed and reach the actors."""

from __future__ import annotations

import os

import numpy as np
import pytest

from components.learning.models import ModelConfig
from components.learning.rounds import LearningConfig
from components.objects import load_object
from orchestration.execution.actors import SimulatorActor
from orchestration.execution.learners import LearnerActor
from orchestration.execution.pool import LEARNER, PLANNER, SIMULATOR, WorkerKind, WorkerPool, kind_of
from orchestration.execution.requests import (
    BaselineReply,
    BaselineRequest,
    LearnRequest,
    ObjectData,
    PlanRequest,
    PushBatch,
)
from orchestration.execution.restart import Faults, RestartPolicy, Retries, Retry, Waiting
from orchestration.execution.runtime import ActorDiedError, LocalRuntime


class TwoCpus(LocalRuntime):
    """In-process, but sized like a two-CPU machine (the pool's slot arithmetic)."""

    @property
    def num_cpus(self) -> int:
        return 2


def test_the_restart_policy_backs_off_and_counts_each_unit_on_its_own():
    p = RestartPolicy(max_faults=3, backoff_s=2.0, max_backoff_s=5.0)
    assert [p.delay(k) for k in (1, 2, 3, 4)] == [2.0, 4.0, 5.0, 5.0]
    clock = iter([10.0, 11.0, 12.0, 13.0, 14.0]).__next__
    f = Faults(p, clock=clock)
    first = f.record("a")
    assert first is not None and (first.faults, first.delay_s, first.not_before) == (1, 2.0, 12.0)
    assert f.record("b") is not None  # another unit's faults never count against "a"
    assert f.record("a") is not None and f.record("a") is not None
    assert f.record("a") is None  # the fourth fault of its own: "a" fails
    assert (f.of("a"), f.of("b"), f.total) == (4, 1, 5)


class Clock:
    """A clock that a sleep advances: the pauses the retry loop waits, without waiting them."""

    def __init__(self) -> None:
        self.now, self.slept = 0.0, []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.slept.append(s)
        self.now += s


def test_the_one_retry_loop_redoes_a_unit_after_its_pause_and_gives_up_after_its_own_faults():
    clock, lines = Clock(), []
    retries = Retries(RestartPolicy(max_faults=2, backoff_s=1.0), lines.append, clock=clock, sleep=clock.sleep)
    tries: list[float] = []

    def dies_twice() -> str:
        tries.append(clock.now)
        if len(tries) <= 2:
            raise ActorDiedError(f"actor {len(tries)} was killed")
        return "done"

    died = lambda e: isinstance(e, ActorDiedError)  # noqa: E731
    assert retries.redo("u", dies_twice, died, what="unit u") == "done"
    assert tries == [0.0, 1.0, 3.0] and clock.slept == [1.0, 2.0]  # each redo after its growing pause
    crash = "worker died (killed, crashed or its node lost)"
    assert lines == [f"{crash}: retrying unit u in 1 s (fault 1)", f"{crash}: retrying unit u in 2 s (fault 2)"]

    def always_dies() -> str:
        raise ActorDiedError("killed")

    with pytest.raises(ActorDiedError):  # its third fault of its own: given up, the error raised
        retries.redo("u", always_dies, died, what="unit u")
    assert lines[-1] == f"{crash}: unit u fails after 3 faults of its own" and retries.total == 3

    def own_error() -> str:
        raise ValueError("the work itself failed")

    with pytest.raises(ValueError):  # the work's own error: its result, never retried nor counted
        retries.redo("v", own_error, died)
    assert retries.faults.of("v") == 0 and len(lines) == 3


def test_units_wait_out_their_pause_and_the_last_faulted_goes_first():
    clock = Clock()
    waiting: Waiting[str] = Waiting(clock)
    assert waiting.due_in() is None and waiting.take() is None
    waiting.put(Retry("a", 1, 5.0, 5.0), "A")
    waiting.put(Retry("b", 1, 2.0, 2.0), "B")
    assert waiting.due_in() == 2.0 and waiting.take() is None  # nothing may start yet
    clock.now = 6.0
    assert waiting.due_in() == 0.0 and [waiting.take(), waiting.take(), waiting.take()] == ["B", "A", None]
    waiting.put(Retry("a", 1, 1.0, 7.0), "A")
    waiting.put(Retry("a", 2, 2.0, 9.0), "A")  # a unit already waiting waits anew, once
    assert len(waiting) == 1 and waiting.due_in() == 3.0


def test_has_slot_starts_and_stops_nothing(monkeypatch):
    """Asking whether live-labelling work on another object could start used to stop the first
    object's simulators as a side effect; now only `submit` moves them."""
    with TwoCpus() as rt:
        pool = WorkerPool(rt, live_simulators=1)
        sims = pool.sims.of("cracker_box")
        started = list(rt.actors)
        assert pool.has_slot(LEARNER, "mug", live=True)  # free: no learner uses the box's simulators
        assert pool.has_slot(PLANNER)
        assert pool.sims.of("cracker_box") == sims and all(a.alive for a in sims) and rt.actors == started
        pool.shutdown()
        assert not rt.actors


def test_a_role_capped_at_one_takes_no_second_slot_while_the_other_role_may():
    """`resources.learners: 1` on a two-CPU machine: the second CPU goes to a planner, never to a
    second learner; uncapped, it would be a learner's."""
    with TwoCpus() as rt:
        pool = WorkerPool(rt, limits={LEARNER: 1})
        first = pool.acquire(LEARNER)
        assert not pool.has_slot(LEARNER) and pool.has_slot(PLANNER)
        pool.release(first)
        assert pool.has_slot(LEARNER)  # the idle one may take the next learning work
        pool.shutdown()
    with TwoCpus() as rt:
        pool = WorkerPool(rt)
        pool.acquire(LEARNER)
        assert pool.has_slot(LEARNER)
        pool.shutdown()


def test_a_dead_worker_is_a_fault_of_its_work_and_is_replaced_within_the_slots():
    with TwoCpus() as rt:
        pool = WorkerPool(rt, RestartPolicy(max_faults=1, backoff_s=0.0))
        box = load_object("cracker_box")
        pool.add_kind(WorkerKind(SIMULATOR, SimulatorActor, (box,), limit=2))
        a, b = pool.start(SIMULATOR, 2)
        assert a.pid is not None and pool.count(SIMULATOR) == 2 and pool.has_slot(SIMULATOR)  # two idle
        batch = PushBatch([7], np.array([[0, 0.0, 0.05]]), np.zeros((1, 3)))
        call = pool.run(a, SimulatorActor.run_pushes, batch)
        assert pool.busy == {a: SIMULATOR} and pool.has_slot(SIMULATOR)
        assert pool.acquire(SIMULATOR) is b and not pool.has_slot(SIMULATOR)  # both CPUs busy
        pool.release(b)
        rt.kill(a)  # killed from outside while the call was in flight
        done = pool.wait([call])
        assert done.actor_died
        retry = pool.fault("shard 0", done.error, a)
        assert retry is not None and retry.faults == 1 and pool.count(SIMULATOR) == 1
        fresh = pool.acquire(SIMULATOR)  # a replacement within the two slots
        rows = rt.call(fresh, SimulatorActor.run_pushes, batch)
        assert [r["push_id"] for r in rows] == [7]
        pool.release(fresh)
        assert pool.restarts == 1
        call = pool.run(b, SimulatorActor.run_pushes, batch)
        rt.kill(b)
        assert pool.fault("shard 0", pool.wait([call]).error, b) is None  # its second fault: the unit fails
        pool.shutdown()


def test_the_workers_of_the_ready_work_are_launched_together_within_the_free_slots():
    """On Ray a worker's start takes seconds (its imports): the workers ready work will take are
    launched before any is waited for, so they load in parallel, and `acquire` then waits for one."""
    with TwoCpus() as rt:
        pool = WorkerPool(rt)
        pool.prestart({LEARNER: 1})
        assert not rt.actors  # one alone loads no faster ahead: `acquire` starts it, as before
        pool.prestart({LEARNER: 1, PLANNER: 5})  # two free slots: one of each
        assert (pool.count(LEARNER), pool.count(PLANNER), len(rt.actors)) == (1, 1, 2)
        assert all(a.pid is None for a in rt.actors)  # launched, not yet waited for
        assert pool.has_slot(PLANNER) and pool.has_slot(LEARNER)
        pool.prestart({LEARNER: 2, PLANNER: 2})  # no slot left
        assert len(rt.actors) == 2
        learner = pool.acquire(LEARNER)
        assert learner.cls is LearnerActor and learner.pid == os.getpid() and pool.busy == {learner: LEARNER}
        pool.release_idle(needed={LEARNER})  # no work needs the planner any more: stopped before it ran
        assert pool.count(PLANNER) == 0 and rt.actors == [learner]
        pool.shutdown()
        pool.prestart({LEARNER: 1, PLANNER: 1})
        planner = pool.starting[PLANNER][0].actor
        first = pool.acquire(LEARNER)
        second = pool.acquire(LEARNER)  # the slots are full: the planner still starting gives its CPU
        assert not planner.alive and pool.count(PLANNER) == 0 and pool.busy == {first: LEARNER, second: LEARNER}
        pool.shutdown()
        assert not rt.actors


def test_typed_requests_reach_the_learner():
    rng = np.random.default_rng(0)
    u = np.column_stack([rng.integers(0, 4, 30), rng.uniform(-0.4, 0.4, 30), rng.uniform(0, 0.3, 30)])
    data = ObjectData(object="cracker_box", size_xy=(0.16, 0.21), pool_u=u, pool_y=np.zeros((30, 3)), test_u=u,
                      test_y=np.zeros((30, 3)), pool_start=np.zeros((30, 3)), pool_push_id=np.arange(30))
    assert kind_of(BaselineRequest) == kind_of(LearnRequest) == LEARNER and kind_of(PlanRequest) == PLANNER
    with TwoCpus() as rt:
        pool = WorkerPool(rt)
        call, actor = pool.submit(BaselineRequest(object="cracker_box", physics=ModelConfig()), data)
        reply = pool.wait([call]).value
        assert isinstance(reply, BaselineReply) and reply.metrics["test_se2"] > 0
        assert actor.cls is LearnerActor and pool.busy[actor] == LEARNER
        pool.release(actor)
        with pytest.raises(ValueError, match="needs the object's data"):
            pool.submit(LearnRequest(object="cracker_box", model="residual", strategy="random", seed=0,
                                     learning=LearningConfig()))
        assert not pool.busy  # a refused request leaves its actor free
        pool.shutdown()


RAY_OOM = ("actor 3 (LearnerActor) died: The actor is dead because its worker process has died. Worker exit type: "
           "NODE_OUT_OF_MEMORY Worker exit detail: Task was killed due to the node running out of memory. Memory on "
           "the node (IP: 127.0.0.1, ID: 5f2a) was 22.90GB used / 24.10GB limit (0.950207), which exceeds the memory "
           "usage threshold of 0.95. Ray killed this worker (ID: 9c1) because it was the most recently scheduled task")


def test_a_memory_kill_is_said_in_one_line_and_waits_longer_than_a_crash():
    lines: list[str] = []
    with TwoCpus() as rt:
        pool = WorkerPool(rt, RestartPolicy(backoff_s=1.0, memory_backoff_s=30.0), notify=lines.append)
        oom = pool.fault("learn/mug", RuntimeError(RAY_OOM), what="learn/mug")
        crash = pool.fault("learn/box", RuntimeError("actor 4 died: SIGKILL"), what="learn/box")
    assert oom is not None and oom.delay_s == 30.0 and oom.cause.memory and oom.cause.used_gb == 22.9
    assert crash is not None and crash.delay_s == 1.0 and not crash.cause.memory
    assert len(lines) == 2 and all("\n" not in ln for ln in lines)
    assert lines[0].startswith("node memory at 95 % (Ray kills above 95 %; other processes ") and lines[0].endswith(
        "GB): worker killed by Ray: retrying learn/mug in 30 s (fault 1)")
    assert lines[1] == "worker died (killed, crashed or its node lost): retrying learn/box in 1 s (fault 1)"
