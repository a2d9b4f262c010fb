"""Where a sweep's time goes, for its summary line and its MLflow parent run.

Two kinds of seconds, kept apart because they do not add up to each other:
  driver wall seconds   what the driver process spent its time on: collecting datasets (it waits
                        on the simulator actors), training HACMan (its networks train in the
                        driver, its rollouts on simulator actors), MLflow calls, waiting for a
                        worker's result, and the rest — its own scheduling and bookkeeping;
  worker seconds        summed over the workers, which run in parallel: training (`fit`),
                        acquisition (choosing the next batch), SST planning, and the remainder of
                        a planning cell (executing plans in MuJoCo, figures).
cells/s is cells run now over the driver's wall time. Time comes from an injected clock
(`time.perf_counter` unless told), so the accounting is tested without waiting.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any, TypeVar, cast

from components.records import ProblemRecord, RoundRecord

DRIVER = ("collection", "rl_training", "mlflow", "waiting")
WORKER = ("training", "acquisition", "planning", "plan_execution")

T = TypeVar("T")


class SweepTiming:
    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self.clock = clock
        self.seconds: dict[str, float] = defaultdict(float)
        self.cells = 0

    @contextmanager
    def measure(self, bucket: str) -> Iterator[None]:
        t = self.clock()
        try:
            yield
        finally:
            self.seconds[bucket] += self.clock() - t

    def timed(self, obj: T, bucket: str) -> T:
        """`obj` with every method call timed into `bucket` (the tracker: all its MLflow calls),
        typed as `obj`'s own class, so its callers stay type-checked.

        The cast is sound for what a caller does with the object: every attribute read goes to
        `obj` (`_Timed.__getattr__`), and a method comes back as a function taking the same
        arguments and returning what the method returns; only the seconds it took are counted.
        What the proxy is not: an instance of the class for `isinstance`, nor a place to assign
        attributes to (a write would land on the proxy) — neither is done with the tracker."""
        return cast(T, _Timed(obj, self, bucket))

    def learn_rounds(self, rounds: Sequence[RoundRecord]) -> None:
        for r in rounds:
            self.seconds["training"] += r.fit_seconds
            self.seconds["acquisition"] += r.select_seconds

    def planning_cell(self, records: Sequence[ProblemRecord], in_flight_seconds: float) -> None:
        """A planning cell's SST time (per problem) and the rest of its time in the worker."""
        sst = sum(r.planning_time for r in records)
        self.seconds["planning"] += sst
        self.seconds["plan_execution"] += max(0.0, in_flight_seconds - sst)

    def summary(self, wall: float, cells: int) -> dict[str, float]:
        out = {f"time_{k}_s": round(self.seconds[k], 3) for k in DRIVER + WORKER}
        out["time_scheduling_s"] = round(max(0.0, wall - sum(self.seconds[k] for k in DRIVER)), 3)
        out["cells_per_s"] = round(cells / wall, 4) if wall > 0 else 0.0
        return out

    @staticmethod
    def describe(s: dict[str, float]) -> str:
        rl = f"HACMan training {s['time_rl_training_s']:.0f} s, " if s.get("time_rl_training_s") else ""
        return (f"time: {s['cells_per_s']:.3f} cells/s; driver: collection {s['time_collection_s']:.0f} s, {rl}"
                f"MLflow {s['time_mlflow_s']:.1f} s, waiting on workers {s['time_waiting_s']:.0f} s, "
                f"scheduling {s['time_scheduling_s']:.1f} s; worker-seconds: training {s['time_training_s']:.0f}, "
                f"acquisition {s['time_acquisition_s']:.0f}, SST planning {s['time_planning_s']:.0f}, "
                f"plan execution and figures {s['time_plan_execution_s']:.0f}")


class _Timed:
    """Stands in for the object it wraps (`SweepTiming.timed`): its methods timed, the rest as is."""

    def __init__(self, obj: object, timing: SweepTiming, bucket: str) -> None:
        self._obj, self._timing, self._bucket = obj, timing, bucket

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._obj, name)
        if not callable(attr) or isinstance(attr, type):
            return attr

        def call(*a: Any, **k: Any) -> Any:
            with self._timing.measure(self._bucket):
                return attr(*a, **k)

        return call
