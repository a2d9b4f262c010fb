"""Where a learning run's labels come from, as one protocol: `Labeller.label(rows)` gives the
effects of pool pushes by their row in the pool. The pool's own effects (the paper's protocol),
live simulators and a robot server all keep it, so `components.learning.rounds` asks each the
same way and never needs to know which one it has.

Rows, not pushes: the run knows which pool rows it chose, and a live labeller needs the row to
find what goes with the push (its recorded start pose, its push id). `LiveLabeller` is what the
live ones share: the pool's pushes, start poses and push ids, the count of what they delivered
(which the driver checks so that no label is lost or counted twice), and pushes → rows for a
caller that holds pushes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, Literal, Protocol, get_args, runtime_checkable

import numpy as np

# Where a run's labels come from, by the name a sweep's `learning.labels` and `learn --labels` use:
# the pool's stored effects, live simulators replaying the recorded start, or a robot server.
LabelsName = Literal["pool", "simulator", "remote"]
LABEL_SOURCES: tuple[LabelsName, ...] = get_args(LabelsName)


@runtime_checkable
class Labeller(Protocol):
    """Labels pool pushes: `label(rows)` → effects ΔT (len(rows), 3), float64, in the order asked; a
    row of NaN for a push that did not end well (recorded by the run, not trained on)."""

    def label(self, rows: np.ndarray) -> np.ndarray: ...


class PoolLabeller:
    """Labels from the pool dataset itself (the paper's protocol): the effect stored for a push."""

    def __init__(self, effects: Any, n_pool: int) -> None:
        from components.learning.models import check_effects  # torch, only where a pool is labelled

        self.effects = check_effects(effects, n_pool, "pool effects")

    def label(self, rows: np.ndarray) -> np.ndarray:
        return self.effects[rows]


class PushLabeller:
    """Any callable mapping pushes (B, 3) to effects (B, 3) (a notebook's simulator), as a Labeller
    of the pool `pool_u`: it is handed a copy of the chosen rows, and a reply of another shape is an error."""

    def __init__(self, fn: Callable[[np.ndarray], Any], pool_u: np.ndarray) -> None:
        self.fn, self.pool_u = fn, pool_u

    def label(self, rows: np.ndarray) -> np.ndarray:
        out = np.asarray(self.fn(self.pool_u[rows].copy()), dtype=np.float64)
        if out.shape != (len(rows), 3):
            raise ValueError(f"the labeller returned shape {out.shape} for {len(rows)} pushes; expected ({len(rows)}, 3)")
        return out


def as_labeller(labeller: np.ndarray | Labeller | Callable[[np.ndarray], Any], pool_u: np.ndarray) -> Labeller:
    """A run's labeller as given: a Labeller as it is, an array as the pool's effects, a callable on pushes wrapped."""
    if isinstance(labeller, Labeller):
        return labeller
    if callable(labeller):
        return PushLabeller(labeller, pool_u)
    return PoolLabeller(labeller, len(pool_u))


class LiveLabeller:
    """A labeller that executes pool pushes again (simulators, a robot), each from the start pose
    the dataset recorded for it. Subclasses define `label`; `labelled` and `statuses` count the
    labels delivered (by status), and calling it on pushes (pool rows) labels their rows."""

    what = "live labelling"  # how its errors name it

    def __init__(self, pool_u: Any, pool_start: Any, pool_push_id: Any) -> None:
        self.pool_u = np.asarray(pool_u, dtype=np.float64)
        self.pool_start = np.asarray(pool_start, dtype=np.float64)
        self.pool_push_id = np.asarray(pool_push_id, dtype=np.int64)
        self._row = {row.tobytes(): i for i, row in enumerate(np.ascontiguousarray(self.pool_u))}
        self.labelled = 0
        self.statuses: dict[str, int] = {}

    def label(self, rows: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def __call__(self, u: np.ndarray) -> np.ndarray:
        return self.label(self.rows_of(u))

    def rows_of(self, u: np.ndarray) -> np.ndarray:
        """The pool rows of pushes u (B, 3); ValueError for a push that is not a pool row."""
        try:
            return np.array([self._row[r.tobytes()] for r in np.ascontiguousarray(u, dtype=np.float64)], dtype=np.int64)
        except KeyError:
            raise ValueError(f"{self.what} got a push that is not a pool row") from None

    def delivered(self, statuses: Iterable[str]) -> None:
        """Count labels handed to the run, one per status."""
        for s in statuses:
            self.statuses[s] = self.statuses.get(s, 0) + 1
            self.labelled += 1
