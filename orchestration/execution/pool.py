"""The one worker pool: actors within the cluster's CPUs, and the one restart policy for the
work they hold. Collection (simulators), learning and baselines (learners), planning (planners)
and live labelling (simulators reserved for learners) all run through it: `ActorPool` holds
actors of any registered kind (collection's and RL's simulators), `WorkerPool` is the sweep's,
with its learners, planners, live simulators and typed requests.

Every worker actor holds one logical CPU. Ray would queue an actor that finds no free CPU
behind idle actors forever, so the pool keeps the number of live actors within the cluster's
CPUs itself (read live: a lost node shrinks the pool, an added one grows it): simulators for
live labelling are reserved first (learners block on them), the remaining slots go to the
other kinds, and an idle actor of one kind is released when another kind needs its CPU. The
actors the ready work will take are launched together (`prestart`), so they load in parallel.

A worker that dies is forgotten (`lost`), and the work it held is a fault of that unit of work
under the pool's `RestartPolicy` (`fault`, through the pool's one `restart.Retries`): retried
after a pause, failed only after its own repeated faults. The pool runs what it is given and
decides nothing about cells: the caller (collection, the sweep driver) says which work runs next
and reads the replies.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Hashable, Iterable, Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Concatenate, ParamSpec, TypeVar

from components.simulation.config import SimConfig
from orchestration.execution import restart
from orchestration.execution.actors import SimulatorActor
from orchestration.execution.learners import LearnerActor
from orchestration.execution.planners import PlannerActor
from orchestration.execution.requests import (
    BaselineReply,
    BaselineRequest,
    LearnGroupReply,
    LearnGroupRequest,
    LearnReply,
    LearnRequest,
    ObjectData,
    PlanReply,
    PlanRequest,
    WorkRequest,
)
from orchestration.execution.restart import Cause, Faults, RestartPolicy, Retries, Retry
from orchestration.execution.runtime import Actor, ActorDiedError, Call, Done, Launch, NoCapacityError, Runtime


def _say(line: str) -> None:
    """A fault line on stderr, above any progress bar."""
    from tqdm import tqdm

    tqdm.write(line, file=sys.stderr)


def _died(error: BaseException) -> bool:
    """A worker that died: a fault of the work it held, not the work's own error."""
    return isinstance(error, ActorDiedError)


T = TypeVar("T")
R = TypeVar("R")
P = ParamSpec("P")

class Role(StrEnum):
    """The roles of worker actors, by the name a pool keys them by (and says them in its lines)."""

    LEARNER = "learner"  # learning rounds and the physics baseline
    PLANNER = "planner"
    SIMULATOR = "simulator"  # a dataset's collection, or live labels
    RL_SIMULATOR = "rl_simulator"  # HACMan's rollouts


LEARNER, PLANNER, SIMULATOR = Role.LEARNER, Role.PLANNER, Role.SIMULATOR


@dataclass(frozen=True)
class WorkerKind:
    """A kind of worker: its class and constructor arguments, and how many may live at once
    (0: as many as there are slots)."""

    name: Role
    cls: type
    args: tuple[Any, ...] = ()
    limit: int = 0


def kind_of(request: WorkRequest | type[WorkRequest]) -> Role:
    """The worker kind that runs a request (learners run baselines too)."""
    t = request if isinstance(request, type) else type(request)
    return PLANNER if t is PlanRequest else LEARNER


class LiveSimulators:
    """The simulators reserved for live labelling: `n` CPUs, serving one object at a time (the
    pool moves them to another object once no learner uses them)."""

    def __init__(self, rt: Runtime, n: int, simulation: SimConfig, retries: Retries) -> None:
        self.rt, self.n, self.simulation, self.retries = rt, n, simulation, retries
        self._of: dict[str, list[Actor[SimulatorActor]]] = {}  # object -> its simulators

    def objects(self) -> list[str]:
        """The objects that have simulators now."""
        return list(self._of)

    def of(self, obj: str) -> list[Actor[SimulatorActor]]:
        """The object's simulators: started on first use, topped up to `n` after losses
        (ActorDiedError if one cannot start: a fault of the work)."""
        sims = self._of.setdefault(obj, [])
        if len(sims) < self.n:
            from components.objects import load_object

            ctor = (load_object(obj), None, (), self.simulation)
            while len(sims) < self.n:
                sims.append(self.rt.start_running(SimulatorActor, *ctor, num_cpus=1, retries=self.retries))
        return list(sims)

    def restart(self, obj: str) -> None:
        """After a simulator died mid-label: forget the dead ones; the next `of(obj)` (the round
        redone) starts their replacements."""
        kept = []
        for a in self._of.get(obj, []):
            alive = a.alive
            if alive:
                try:
                    self.rt.call(a, SimulatorActor.pid)
                except Exception:  # noqa: BLE001 - any failure means it is gone
                    alive = False
            if alive:
                kept.append(a)
            else:
                self.rt.kill(a)
        self._of[obj] = kept

    def stop(self, obj: str) -> None:
        for a in self._of.pop(obj, []):
            self.rt.kill(a)


class ActorPool:
    """Worker actors of registered kinds within the cluster's CPUs (less `reserved` of them), and
    the one restart policy for the work they hold (`fault`, `retries`)."""

    reserved = 0  # CPUs held outside the slots (the sweep pool's live-labelling simulators)

    def __init__(self, rt: Runtime, policy: RestartPolicy | None = None, *, notify: Callable[[str], None] = _say,
                 clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep) -> None:
        self.rt = rt
        self.policy = policy or restart.DEFAULT_POLICY  # read when the pool is made: the one default
        self.notify = notify  # where the one line per fault goes
        # every redo of the pool's work and every pause: one loop on one clock (the scheduler's, in a sweep)
        self.retries = Retries(self.policy, notify, clock, sleep)
        self.kinds: dict[Role, WorkerKind] = {}
        self.idle: dict[Role, list[Actor[Any]]] = {}
        self.busy: dict[Actor[Any], Role] = {}
        self.starting: dict[Role, list[Launch[Any]]] = {}  # kind -> launched ahead (`prestart`), not yet taken

    def add_kind(self, kind: WorkerKind) -> None:
        self.kinds[kind.name] = kind
        self.idle.setdefault(kind.name, [])
        self.starting.setdefault(kind.name, [])

    # ---- slots (all pure: asking never starts or stops an actor) ---------------------------
    @property
    def slots(self) -> int:
        """Worker slots the cluster has now, besides the `reserved` CPUs."""
        return max(1, int(self.rt.num_cpus) - self.reserved)

    def count(self, kind: Role) -> int:
        return len(self.idle[kind]) + len(self.starting[kind]) + sum(1 for k in self.busy.values() if k == kind)

    def total(self) -> int:
        """Worker actors held now, of every kind (busy, idle and starting), besides live simulators."""
        return sum(self.count(k) for k in self.kinds)

    def live(self, kind: Role) -> list[Actor[Any]]:
        return [a for a in self.idle[kind] if a.alive] + [a for a, k in self.busy.items() if k == kind and a.alive]

    def has_slot(self, kind: Role) -> bool:
        """Whether work of `kind` can start now."""
        slots = self.slots
        if len(self.busy) >= slots:
            return False
        if self.idle[kind] or self.starting[kind]:
            return True
        limit = self.kinds[kind].limit
        return self.count(kind) < min(slots, limit or slots)

    # ---- actors --------------------------------------------------------------------------
    def acquire(self, kind: Role) -> Actor[Any]:
        """An idle actor of `kind`, one launched ahead (`prestart`) once it runs, or a new running
        one (idle or starting actors of other kinds are stopped to give it their CPU).
        NoCapacityError when the cluster has no CPU left for it."""
        if self.idle[kind]:
            actor = self.idle[kind].pop()
        elif self.starting[kind]:
            actor = self.rt.running(self.starting[kind].pop(0), self.retries)
        else:
            total = self.total()
            for other in [k for k in self.kinds if k != kind]:  # idle ones first, then ones still starting
                while total >= self.slots and (self.idle[other] or self.starting[other]):
                    self._kill(self.idle[other].pop() if self.idle[other] else self.starting[other].pop().actor)
                    total -= 1
            k = self.kinds[kind]
            actor = self.rt.start_running(k.cls, *k.args, num_cpus=1, retries=self.retries)
        self.busy[actor] = kind
        return actor

    def prestart(self, wanted: dict[Role, int]) -> None:
        """Launch at once the actors that work of these kinds (kind -> units of work ready now)
        will take, within the free slots and each kind's cap; idle and starting ones count. They
        load in parallel (a worker's imports take seconds), where `acquire` alone would start them
        one after another while the replies of the running work wait. Launches only when that
        makes at least two load together: one actor is no faster started ahead."""
        free = self.slots - self.total()
        plan: dict[Role, int] = {}
        for kind, n in wanted.items():
            cap = self.kinds[kind].limit or self.slots
            new = max(0, min(n - len(self.idle[kind]) - len(self.starting[kind]), free, cap - self.count(kind)))
            if new:
                plan[kind], free = new, free - new
        if sum(plan.values()) + sum(map(len, self.starting.values())) < 2:
            return
        for kind, n in plan.items():
            k = self.kinds[kind]
            self.starting[kind].extend(self.rt.launch(k.cls, *k.args, num_cpus=1) for _ in range(n))

    def start(self, kind: Role, n: int) -> list[Actor[Any]]:
        """Start `n` actors of `kind` at once (they load in parallel) and wait until they run;
        they are idle, ready for `acquire`. Those that die as they start leave the work to the
        others; when every one died (memory another program holds as we start, a lost node), the
        start is a fault under the policy: tried again after its pause (the memory one when Ray
        killed them for memory), said in one line, ActorDiedError after too many."""
        return self.retries.redo((kind, "start"), lambda: self._start_once(kind, n), _died,
                                 what=f"the start of {n} {kind}{'s' * (n > 1)}")

    def _start_once(self, kind: Role, n: int) -> list[Actor[Any]]:
        """The actors of one try of `start` that run; the error of one that did not when none does."""
        k = self.kinds[kind]
        launches: list[Launch[Any]] = [self.rt.launch(k.cls, *k.args, num_cpus=1) for _ in range(n)]
        calls = {la.call: la.actor for la in launches}
        errors = []
        for done in self.rt.as_completed(list(calls)):
            a = calls[done.call]
            if done.error is None:
                a.pid = done.value
                self.idle[kind].append(a)
            else:  # died as it started: the others do the work
                errors.append(done.error)
                self.rt.kill(a)
        started = [a for a in calls.values() if a.alive]
        if started and errors:
            self.notify(f"{Cause.of(errors[0]).describe()}: {len(errors)} of {n} {kind}s did not start; "
                        f"the {len(started)} started do the work")
        if self.idle[kind] or not errors:
            return started
        # a start's own error (the class itself fails to start) first: no retry mends that
        raise next((e for e in errors if not _died(e)), errors[0])

    def run(self, actor: Actor[T], method: Callable[Concatenate[T, P], R], *args: P.args,
            **kwargs: P.kwargs) -> Call[R]:
        """Call a method of an actor this pool holds (busy until `release`)."""
        if actor not in self.busy:
            for kind, idle in self.idle.items():
                if actor in idle:
                    idle.remove(actor)
                    self.busy[actor] = kind
                    break
        return self.rt.submit(actor, method, *args, **kwargs)

    def release(self, actor: Actor[Any]) -> None:
        """The actor's work is done: it is idle again (or forgotten if it died)."""
        kind = self.busy.pop(actor, None)
        if kind is not None and actor.alive:
            self.idle[kind].append(actor)

    def lost(self, actor: Actor[Any]) -> None:
        """A dead (or unwanted) actor: stopped and forgotten; a fresh one is made when needed."""
        self.busy.pop(actor, None)
        for idle in self.idle.values():
            if actor in idle:
                idle.remove(actor)
        self._kill(actor)

    def fault(self, key: Hashable, error: BaseException | None, actor: Actor[Any] | None = None,
              what: str = "") -> Retry | None:
        """The worker of unit `key` (`what`, for the message) died with `error`: forget `actor`
        and count the fault under the policy, saying in one line what happened. The Retry says
        when to redo the unit; None means the unit had too many faults of its own and fails."""
        if actor is not None:
            self.lost(actor)
        return self.retries.fault(key, error, what)

    @property
    def faults(self) -> Faults:
        return self.retries.faults

    @property
    def restarts(self) -> int:
        """Faults recorded so far (each one a redo of a unit of work)."""
        return self.retries.total

    def wait(self, calls: Iterable[Call[R]], timeout: float | None = None) -> Done[R]:
        """The first of `calls` to finish (TimeoutError after `timeout` s)."""
        return next(iter(self.rt.as_completed(list(calls), timeout=timeout)))

    def _kill(self, actor: Actor[Any]) -> None:
        self.rt.kill(actor)

    def release_idle(self, needed: Iterable[Role]) -> None:
        """Stop the idle (and still starting) actors of kinds no pending work needs."""
        needed = set(needed)
        for kind in self.kinds:
            if kind not in needed:
                self._stop_idle(kind)

    def _stop_idle(self, kind: Role) -> None:
        while self.idle[kind]:
            self._kill(self.idle[kind].pop())
        while self.starting[kind]:
            self._kill(self.starting[kind].pop().actor)

    def shutdown(self) -> None:
        for kind in self.kinds:
            self._stop_idle(kind)
        for a in list(self.busy):
            self._kill(a)
        self.busy.clear()


class WorkerPool(ActorPool):
    """The sweep's pool: learners (which run baselines too) and planners, typed requests onto
    them, and `live_simulators` CPUs reserved for the live-labelling simulators of one object at a
    time (`sims`, started with `simulation`); `limits` caps learners and planners (absent or 0: no cap)."""

    def __init__(self, rt: Runtime, policy: RestartPolicy | None = None, *, torch_threads: int = 1,
                 limits: Mapping[Role, int] | None = None, live_simulators: int = 0,
                 simulation: SimConfig | None = None, notify: Callable[[str], None] = _say,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__(rt, policy, notify=notify, clock=clock)
        self.reserved = live_simulators
        self.sims = LiveSimulators(rt, live_simulators, simulation or SimConfig(), self.retries)
        self.data_refs: dict[str, Any] = {}  # object -> its arrays in the runtime's object store
        self.on_object: dict[int, str] = {}  # learner actor id -> object of the work it runs
        limits = limits or {}
        self.add_kind(WorkerKind(LEARNER, LearnerActor, (torch_threads,), limits.get(LEARNER, 0)))
        self.add_kind(WorkerKind(PLANNER, PlannerActor, (torch_threads,), limits.get(PLANNER, 0)))

    def has_slot(self, kind: Role, obj: str = "", live: bool = False) -> bool:
        """Whether work of `kind` (on object `obj`, with live labels) can start now. With live
        labels, the simulators serve one object at a time: work on another object waits until no
        learner uses them (the switch itself happens in `submit`)."""
        if live and any(self._learning_on(o) for o in self.sims.objects() if o != obj):
            return False
        return super().has_slot(kind)

    def release_idle(self, needed: Iterable[Role], learning_on: Iterable[str] = ()) -> None:
        """Stop idle actors of kinds no pending work needs, and the live simulators of objects
        no pending or running learning uses."""
        super().release_idle(needed)
        learning_on = set(learning_on)
        for obj in [o for o in self.sims.objects() if o not in learning_on and not self._learning_on(o)]:
            self.sims.stop(obj)

    def _learning_on(self, obj: str) -> bool:
        return any(k == LEARNER and self.on_object.get(a.id) == obj for a, k in self.busy.items())

    def _kill(self, actor: Actor[Any]) -> None:
        self.on_object.pop(actor.id, None)
        super()._kill(actor)

    def shutdown(self) -> None:
        super().shutdown()
        for obj in self.sims.objects():
            self.sims.stop(obj)
        self.data_refs.clear()  # lets the object store free the arrays

    # ---- the sweep's work -------------------------------------------------------------------
    def submit(self, request: WorkRequest, data: ObjectData | None = None,
               actor: Actor[Any] | None = None) -> tuple[Call[Any], Actor[Any]]:
        """Start a request on a free actor of its kind (or on `actor`, which keeps running the
        same learning cell). Learning and baseline requests need their object's `data`: it goes
        into the runtime's object store once, and every call gets the reference."""
        kind = kind_of(request)
        if isinstance(request, LearnRequest) and request.live:  # (a group is never live)
            for other in [o for o in self.sims.objects() if o != request.object]:
                self.sims.stop(other)  # the live simulators move to this object (has_slot said they are free)
        if actor is None or not actor.alive:
            actor = self.acquire(kind)
        else:
            self.busy[actor] = kind
        try:
            return self._submit(request, data, actor), actor
        except BaseException:
            self.release(actor)  # nothing was sent: the actor is free for the next request
            raise

    def _submit(self, request: WorkRequest, data: ObjectData | None, actor: Actor[Any]) -> Call[Any]:
        if isinstance(request, PlanRequest):
            return self.run(actor, PlannerActor.run_plan, request)
        if data is None:
            raise ValueError(f"{type(request).__name__} for {request.object} needs the object's data")
        if request.object not in self.data_refs:
            self.data_refs[request.object] = self.rt.put(data)
        ref = self.data_refs[request.object]
        self.on_object[actor.id] = request.object
        if isinstance(request, BaselineRequest):
            return self.run(actor, LearnerActor.run_baseline, request, ref)
        if isinstance(request, LearnGroupRequest):
            group = LearnGroupRequest(tuple(self._learn_request(m) for m in request.members))
            return self.run(actor, LearnerActor.run_learning_group, group, ref)
        return self.run(actor, LearnerActor.run_learning, self._learn_request(request), ref)

    def _learn_request(self, request: LearnRequest) -> LearnRequest:
        """The request as it travels: the rounds so far are replayed, and only the last one's
        checkpoint goes along (the model to continue from); live labels get the object's simulators."""
        resume = tuple(r.with_checkpoint(None) for r in request.resume[:-1]) + request.resume[-1:]
        sims = tuple(self.sims.of(request.object)) if request.live else ()
        return dataclasses.replace(request, resume=resume, simulators=sims, backend=self.rt.name)


Reply = BaselineReply | LearnReply | LearnGroupReply | PlanReply

__all__ = ["LEARNER", "PLANNER", "SIMULATOR", "ActorPool", "NoCapacityError", "Reply", "WorkerKind", "WorkerPool",
           "kind_of"]
