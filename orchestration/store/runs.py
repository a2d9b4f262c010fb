"""The vocabulary of recorded runs: a run's status and the kind of cell it records.

Both are written to and read back from the store (a run's status is MLflow's, the kind is the
`activepusher.cell_kind` tag), so they live with the store, the lowest layer that needs them:
the sweep builds cells of a `CellKind`, the reports group runs by it, and nothing compares
against a spelled-out string. They are `StrEnum`s, so a member equals its string (`"FINISHED"`),
MLflow takes it as is, and a tag read back parses with `CellKind(text)`.
"""

from __future__ import annotations

from enum import StrEnum


class RunStatus(StrEnum):
    """MLflow's run statuses (`mlflow.entities.RunStatus`, whose members are ints)."""

    RUNNING = "RUNNING"
    SCHEDULED = "SCHEDULED"
    FINISHED = "FINISHED"
    FAILED = "FAILED"
    KILLED = "KILLED"


class CellKind(StrEnum):
    """What a sweep cell does; also the first part of its key (`learn/mug/residual-bait/seed0`)."""

    DATA = "data"  # collect (or reuse) an object's dataset
    BASELINE = "baseline"  # score the analytical model on the object's test set
    LEARN = "learn"  # one active-learning run
    PLAN = "plan"  # plan and execute a task's problems with one learned model
    RL = "rl"  # train the RL baseline (HACMan) on a task, evaluated on its planning problems

    @property
    def on_learner(self) -> bool:
        """Whether a learner worker runs it (learning and the baseline read an object's arrays)."""
        return self in (CellKind.LEARN, CellKind.BASELINE)
