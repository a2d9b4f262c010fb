"""The one restart policy for work whose worker died: collection shards, learning rounds,
baseline and planning cells, and the start of any actor.

A worker killed from outside (Ray's memory monitor, the kernel's OOM killer, a `kill`, a lost
node) says nothing about the work it held: the same work on a fresh worker succeeds once the
machine has recovered. So a death is a transient fault of that unit of work: it is redone from
what was last kept (a shard whole, a learning round from the rounds already recorded), after a
growing pause, and the unit fails only after `max_faults` faults of its own — another unit's
faults never count against it. An exception the work itself raised is not a fault: it is the
unit's result (a FAILED cell), never retried.
"""

from __future__ import annotations

import dataclasses
import os
import re
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

T = TypeVar("T")
U = TypeVar("U")


@dataclass(frozen=True)
class RestartPolicy:
    """How often, and after how long, a unit of work whose worker died is tried again."""

    max_faults: int = 3  # the unit fails at its (max_faults + 1)-th fault
    backoff_s: float = 1.0  # pause before the first retry; doubled for each further fault of the unit
    max_backoff_s: float = 120.0
    # a worker killed for the node's memory: the pressure (often another program's) lasts longer
    # than a crash, so the first retry waits this long (doubled after, like backoff_s)
    memory_backoff_s: float = 30.0
    # ready work that finds no CPU while none of its own work runs waits this long for one before
    # it fails: a lost node's CPUs stay counted until Ray notices the node gone (and its actors'
    # deaths), and a node that joins brings new ones
    capacity_wait_s: float = 300.0

    def delay(self, faults: int, memory: bool = False) -> float:
        """Seconds to wait before retrying a unit that has had `faults` (≥ 1) faults."""
        base = self.memory_backoff_s if memory else self.backoff_s
        return min(self.max_backoff_s, base * 2.0 ** max(0, faults - 1))

    def gives_up(self, faults: int) -> bool:
        return faults > self.max_faults


DEFAULT_POLICY = RestartPolicy()


MEMORY_KILL = "worker killed by Ray"  # how `Cause.describe` says a memory kill (and recognises it said again)
_RAY_MEMORY = re.compile(r"Memory on the node \(IP: ([^,]+), ID: [^)]*\) was ([\d.]+)GB used / ([\d.]+)GB limit \(([\d.]+)\)")
# the threshold Ray killed at, as a fraction ("threshold of 0.95") or a percentage ("(17.7% of ...B limit)")
_RAY_THRESHOLD = re.compile(r"threshold of (?:([\d.]+)\b(?!B)|\d+B \(([\d.]+)% of)")


@dataclass(frozen=True)
class Cause:
    """What killed a worker, as far as the error says: Ray's memory monitor (with the node's
    memory then) or anything else (a kill, the kernel's OOM killer, a lost node).

    `describe` is the one line said for it everywhere (the fault line, a retried or failed cell,
    its MLflow error tag): Ray's own text is a paragraph of advice and object-store counters."""

    memory: bool
    used_gb: float = 0.0
    limit_gb: float = 0.0
    node_ip: str = ""
    threshold: float = 0.0  # the fraction of the node's memory Ray kills above (0: not said)

    @classmethod
    def of(cls, error: BaseException | str | None) -> Cause:
        """The cause an error carries (`runtime.ActorDiedError.cause`), else read from its text."""
        carried = getattr(error, "cause", None)  # ours, or the error a worker raised (Ray's RayTaskError.cause)
        if isinstance(carried, Cause):
            return carried
        if isinstance(carried, BaseException) and carried is not error:
            return cls.of(carried)
        text = str(error or "")
        m = _RAY_MEMORY.search(text)
        if m is None:  # Ray's words, or ours once said (`describe`), e.g. in a worker's error about its simulator
            return cls(memory=any(w in text for w in ("NODE_OUT_OF_MEMORY", "OutOfMemoryError", "running low on memory",
                                                      MEMORY_KILL)))
        t = _RAY_THRESHOLD.search(text)
        threshold = 0.0 if t is None else float(t.group(1)) if t.group(1) else float(t.group(2)) / 100
        return cls(True, float(m.group(2)), float(m.group(3)), m.group(1), threshold)

    def describe(self) -> str:
        if not self.memory:
            return "worker died (killed, crashed or its node lost)"
        if not self.limit_gb:
            return f"{MEMORY_KILL} for the node's memory"
        said = [f"Ray kills above {100 * self.threshold:.0f} %"] if self.threshold else []
        other = _other_processes_gb(self.used_gb)
        if other is not None:
            said.append(f"other processes {other:.1f} GB")
        held = f" ({'; '.join(said)})" if said else ""
        return f"node memory at {100 * self.used_gb / self.limit_gb:.0f} %{held}: {MEMORY_KILL}"


def _other_processes_gb(used_gb: float) -> float | None:
    """Of the node's used memory, what processes outside this one's tree (the driver, the Ray it
    started and its workers) hold: the program that pressed on the memory. None when the node is
    another machine's or psutil cannot tell."""
    try:
        import psutil

        me = psutil.Process(os.getpid())
        ours = me.memory_info().rss
        for child in me.children(recursive=True):
            try:
                ours += child.memory_info().rss
            except psutil.Error:
                continue
    except Exception:  # noqa: BLE001 - a message detail must never break the retry
        return None
    return max(0.0, used_gb - ours / 2**30)  # Ray's "GB" are 2**30 bytes


@dataclass(frozen=True)
class Retry:
    """A decision to redo a unit: its fault count so far, when it may start again, and why."""

    key: Hashable
    faults: int
    delay_s: float
    not_before: float  # on `Faults.clock`
    cause: Cause = Cause(memory=False)

    def describe(self, what: str = "") -> str:
        """One line for the user: what happened and what is done about it."""
        unit = f" {what}" if what else ""
        return f"{self.cause.describe()}: retrying{unit} in {self.delay_s:.0f} s (fault {self.faults})"


@dataclass
class Faults:
    """Fault counts per unit of work under one policy. `record(key)` returns the Retry, or None
    when the unit has had too many faults and fails."""

    policy: RestartPolicy = DEFAULT_POLICY
    clock: Callable[[], float] = time.monotonic
    counts: dict[Hashable, int] = field(default_factory=dict)

    def record(self, key: Hashable, error: BaseException | str | None = None) -> Retry | None:
        """Count a fault of `key` (its worker died with `error`)."""
        n = self.counts[key] = self.counts.get(key, 0) + 1
        if self.policy.gives_up(n):
            return None
        cause = Cause.of(error)
        delay = self.policy.delay(n, cause.memory)
        return Retry(key, n, delay, self.clock() + delay, cause)

    def of(self, key: Hashable) -> int:
        return self.counts.get(key, 0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _silent(line: str) -> None:
    """Where the fault lines of a retry nobody needs to hear about go."""


@dataclass
class Retries:
    """The one wait-and-retry loop under one injected policy: each fault of a unit of work is
    counted, said in one line (`notify`), and its redo waits out the policy's pause; the unit
    fails after `max_faults` faults of its own. The pool, the collection of shards and the start
    of an actor all redo their work through one of these."""

    policy: RestartPolicy
    notify: Callable[[str], None] = _silent
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep
    faults: Faults = field(init=False)

    def __post_init__(self) -> None:
        self.faults = Faults(self.policy, self.clock)

    def fault(self, key: Hashable, error: BaseException | str | None, what: str = "") -> Retry | None:
        """The worker of unit `key` (`what`, for the message) died with `error`: count the fault
        and say it. The Retry says when to redo the unit; None: it had too many and fails."""
        retry = self.faults.record(key, error)
        name = what or str(key)
        if retry is None:
            self.notify(f"{Cause.of(error).describe()}: {name} fails after {self.faults.of(key)} faults of its own")
        else:
            self.notify(retry.describe(name))
        return retry

    def pause(self, retry: Retry) -> None:
        """Wait until the unit may be redone."""
        self.wait_until(retry.not_before)

    def wait_until(self, t: float) -> None:
        """Wait until `t` on this loop's clock (at once if it has passed): every pause of the
        pool's work, a cell's or a shard's, waits here, so one injected clock and sleep govern them."""
        self.sleep(max(0.0, t - self.clock()))

    def starts(self, attempts: int) -> Retries:
        """The retries of one actor's start (`attempts` tries in all): its own unit, whose faults
        are not the work's and which nobody needs to hear about, paused on this loop's clock."""
        return Retries(dataclasses.replace(self.policy, max_faults=max(0, attempts - 1)), clock=self.clock,
                       sleep=self.sleep)

    def redo(self, key: Hashable, attempt: Callable[[], T], redo_if: Callable[[BaseException], bool],
             what: str = "") -> T:
        """`attempt()`, done again after each error `redo_if` calls a fault of unit `key` (a worker
        that died) once its pause is over; any other error, or the fault one too many, is raised."""
        while True:
            try:
                return attempt()
            except Exception as e:
                if not redo_if(e):
                    raise
                retry = self.fault(key, e, what)
                if retry is None:
                    raise
                self.pause(retry)

    @property
    def total(self) -> int:
        """Faults recorded so far (each one a redo of a unit of work)."""
        return self.faults.total


class Waiting(Generic[U]):
    """Units of work whose worker died, each waiting out its pause before it is redone (on a
    free worker, while other work goes on): the unit faulted last is redone first."""

    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._units: list[tuple[Retry, U]] = []

    def put(self, retry: Retry, unit: U) -> None:
        """Unit `retry.key` waits until `retry.not_before` (a unit already waiting waits anew)."""
        self._units = [(retry, unit)] + [(r, u) for r, u in self._units if r.key != retry.key]

    def take(self) -> U | None:
        """A unit whose pause is over (taken out), or None."""
        now = self.clock()
        for i, (retry, unit) in enumerate(self._units):
            if retry.not_before <= now:
                del self._units[i]
                return unit
        return None

    def due_in(self) -> float | None:
        """Seconds until the next unit may be redone (0: one may now), None when none waits."""
        if not self._units:
            return None
        return max(0.0, min(r.not_before for r, _ in self._units) - self.clock())

    def __len__(self) -> int:
        return len(self._units)
