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

import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class RestartPolicy:
    """How often, and after how long, a unit of work whose worker died is tried again."""

    max_faults: int = 3  # the unit fails at its (max_faults + 1)-th fault
    backoff_s: float = 1.0  # pause before the first retry; doubled for each further fault of the unit
    max_backoff_s: float = 30.0

    def delay(self, faults: int) -> float:
        """Seconds to wait before retrying a unit that has had `faults` (≥ 1) faults."""
        return min(self.max_backoff_s, self.backoff_s * 2.0 ** max(0, faults - 1))

    def gives_up(self, faults: int) -> bool:
        return faults > self.max_faults


DEFAULT_POLICY = RestartPolicy()


@dataclass(frozen=True)
class Retry:
    """A decision to redo a unit: its fault count so far and when it may start again."""

    key: Hashable
    faults: int
    delay_s: float
    not_before: float  # on `Faults.clock`


@dataclass
class Faults:
    """Fault counts per unit of work under one policy. `record(key)` returns the Retry, or None
    when the unit has had too many faults and fails."""

    policy: RestartPolicy = DEFAULT_POLICY
    clock: Callable[[], float] = time.monotonic
    counts: dict[Hashable, int] = field(default_factory=dict)

    def record(self, key: Hashable) -> Retry | None:
        n = self.counts[key] = self.counts.get(key, 0) + 1
        if self.policy.gives_up(n):
            return None
        delay = self.policy.delay(n)
        return Retry(key, n, delay, self.clock() + delay)

    def of(self, key: Hashable) -> int:
        return self.counts.get(key, 0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())
