"""What a push, a sequence of pushes and a planning problem can end as: the one vocabulary
that the simulator, the evaluation, the dataset and the reports share.

`Status` is how one push ended (what the simulator measured, or what a world refused);
`Failure` is why a planning problem was not solved. Both are `StrEnum`s: a member equals, hashes
and prints as its string, so parquet columns, CSV files, JSON results and MLflow metric names
(`failed_<reason>_rate`) keep exactly the strings they always had, while code compares against
named members instead of bare strings.

`PushResult` is the one push-outcome type (the simulator's full measurement; a model world fills
what it knows), `SequenceResult` the one record of pushes run one after another from a start
(the simulator's `execute_sequence` and the evaluation's plan execution alike).
Pure numpy: no mujoco here, so a model world or a notebook can use these without the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np


class Status(StrEnum):
    """How one push ended."""

    OK = "ok"
    FELL_OFF = "fell_off"  # the object left the table top
    TIPPED = "tipped"  # it came to rest tilted past the tip angle
    UNSTABLE = "unstable"  # the simulation blew up (penetration, speed, non-finite state)
    NOT_SETTLED = "not_settled"  # still creeping at the settling cap (its pose is still usable)
    REJECTED = "rejected"  # a start the world refuses (its centre of mass off the table)
    SKIPPED = "skipped"  # never run: an earlier push of its sequence failed


# what a dataset row can record (a collected push always runs from a valid start)
DATASET_STATUSES = (Status.OK, Status.FELL_OFF, Status.TIPPED, Status.UNSTABLE, Status.NOT_SETTLED)
# pushes that end an execution; 'not_settled' does not: the next push starts from its measured pose
INVALID_STATUSES = (Status.FELL_OFF, Status.TIPPED, Status.UNSTABLE, Status.REJECTED)


class Failure(StrEnum):
    """Why a planning problem was not solved ('' when it was)."""

    NONE = ""
    PLAN_FAILED = "plan_failed"  # no exact plan in the budget (or no push that helps, closed loop)
    SHORT_OF_GOAL = "short_of_goal"  # the plan ran to its end outside the goal
    PUSH_BUDGET = "push_budget"  # the push budget ran out before the goal
    REPLAN_START_INVALID = "replan_start_invalid"  # the measured pose cannot be planned from
    HIT_OBSTACLE = "hit_obstacle"
    FELL_OFF = "fell_off"
    TIPPED = "tipped"
    UNSTABLE = "unstable"
    REJECTED = "rejected"


# failures of an execution (every reason but the plan failure), in the order of their metrics
EXECUTION_FAILURES = (Failure.SHORT_OF_GOAL, Failure.PUSH_BUDGET, Failure.REPLAN_START_INVALID,
                      Failure.HIT_OBSTACLE, Failure.FELL_OFF, Failure.TIPPED, Failure.UNSTABLE, Failure.REJECTED)


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


@dataclass
class PushResult:
    """The outcome of one push. Poses are (x, y, θ) in the table frame.

    The simulator fills every field; a world that only predicts (the model world) fills the
    first six and leaves the measurements of the episode at their defaults."""

    u: np.ndarray  # (side, offset, distance)
    start_pose: np.ndarray
    end_pose: np.ndarray  # measured at rest (NaN if the simulation blew up)
    delta: np.ndarray  # ΔT = se2.relative(start, end), in the start frame
    status: Status
    hit_obstacle: bool  # the object touched an obstacle at any step of the episode
    pusher_hit_obstacle: bool = False  # the rod's path came within its radius of an obstacle (it passes through them)
    pusher_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (M, 2) rod centre every `path_every` steps
    object_path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (M, 3) object pose at the same steps
    tracking_error: float = math.nan  # max distance of the rod from its reference during the push (m)
    max_tilt: float = math.nan  # largest roll/pitch angle seen (rad)
    min_distance: float = math.nan  # smallest contact distance seen (negative: penetration, m)
    settle_time: float = 0.0  # simulated time spent settling (s)
    steps: int = 0  # physics steps taken

    @property
    def ok(self) -> bool:
        return self.status == Status.OK


@dataclass
class SequenceResult:
    """Pushes run one after another from `start`, each from the measured pose after the previous one.

    `results` are the pushes actually run; `skipped` counts those asked for but never run after
    a failed push (their status 'skipped', their poses NaN in `poses`). An execution of plans also
    keeps, per executed push, the state the plan in force expected after it (`planned`) and the
    plan's predicted ΔT (`predicted`), and how it ended: `reached_at` / `invalid_at` (pushes run
    when the goal was reached / the execution became invalid) and the `failure`."""

    start: np.ndarray
    results: list[PushResult] = field(default_factory=list)
    skipped: int = 0
    planned: list[np.ndarray] = field(default_factory=list)
    predicted: list[np.ndarray] = field(default_factory=list)
    reached_at: int | None = None
    invalid_at: int | None = None
    failure: Failure = Failure.NONE

    # ---- what ran
    @property
    def n_executed(self) -> int:
        return len(self.results)

    n_pushes = n_executed

    @property
    def pushes(self) -> list[np.ndarray]:
        return [r.u for r in self.results]

    @property
    def executed(self) -> list[np.ndarray]:
        """The start and the measured pose after each executed push."""
        return [np.asarray(self.start, dtype=np.float64)] + [np.asarray(r.end_pose, dtype=np.float64)
                                                             for r in self.results]

    @property
    def pose(self) -> np.ndarray:
        """Where the object is now (the start before any push)."""
        return self.executed[-1]

    @property
    def poses(self) -> np.ndarray:
        """(K + 1, 3): the start, the pose after each push run, NaN rows for the skipped ones."""
        return np.array(self.executed + [_nan3() for _ in range(self.skipped)])

    @property
    def statuses(self) -> list[Status]:
        return [r.status for r in self.results] + [Status.SKIPPED] * self.skipped

    @property
    def stopped_early(self) -> bool:
        return self.skipped > 0

    @property
    def ok(self) -> bool:
        return all(s == Status.OK for s in self.statuses)

    @property
    def hit_obstacle(self) -> bool:
        return any(r.hit_obstacle for r in self.results)

    @property
    def pusher_hits(self) -> int:
        """Pushes whose rod path crossed an obstacle (the planner ignores the rod)."""
        return sum(int(r.pusher_hit_obstacle) for r in self.results)
