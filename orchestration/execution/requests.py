"""What crosses between the driver and its worker actors: one typed request per kind of work
and one typed reply, plain picklable data (dataclasses of numpy arrays, the owners' pydantic
configs and `components.records` records), so they travel unchanged in-process and over Ray.

The sweep builds each request from its cell's typed spec (`orchestration.sweep.cells`); the
actors read attributes, never string keys, so a renamed field fails where it is read, and mypy
sees every use. An object's arrays (`ObjectData`) travel beside a request as its own argument,
not inside it: Ray resolves an object-store reference only when it is a call's argument, and
the pool puts each object's arrays there once for all its learners.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from components.dataset import DatasetMeta, Row
from components.learning.models import ModelConfig
from components.learning.rounds import LearningConfig
from components.method import Method
from components.planning.sampling import Sampler
from components.planning.tasks import TaskConfig
from components.records import ProblemRecord, RoundRecord
from components.simulation.config import SimConfig
from orchestration.execution.remote_labels_config import RemoteLabelsConfig

if TYPE_CHECKING:
    from orchestration.execution.runtime import Actor

DatasetRow = Row  # one row of a dataset, as a simulator returns it (`components.dataset.Row`)


@dataclass(frozen=True)
class ObjectData:
    """One object's pool and test sets as arrays (what learners and live labelling need)."""

    object: str
    size_xy: tuple[float, float]
    pool_u: np.ndarray  # (N, 3) pushes
    pool_y: np.ndarray  # (N, 3) their effects
    test_u: np.ndarray
    test_y: np.ndarray
    pool_start: np.ndarray  # (N, 3) start pose of each pool push, for relabelling it live
    pool_push_id: np.ndarray  # (N,) its push id in the dataset


@dataclass(frozen=True)
class PushBatch:
    """Pushes to simulate, each from its own start pose, labelled by push id."""

    push_ids: list[int]
    pushes: np.ndarray  # (K, 3)
    starts: np.ndarray  # (K, 3)

    def __len__(self) -> int:
        return len(self.push_ids)


@dataclass(frozen=True)
class BaselineRequest:
    """Score the analytical model on an object's test set."""

    object: str
    physics: ModelConfig


@dataclass(frozen=True)
class BaselineReply:
    metrics: dict[str, float]


def identity_text(identity: Mapping[str, Any]) -> str:
    """A run's identity as the digest of its name on a robot server reads it (`remote_labeller.run_name`):
    JSON with sorted keys, so the same run has the same name wherever the text is made."""
    return json.dumps(identity, sort_keys=True, default=str)


@dataclass(frozen=True)
class RemoteCell:
    """A sweep's learning cell labelled by a robot server (`labels: remote`): how its learner
    reaches the server (`settings`), and who the run is there. The run's name digests `identity`,
    the cell's config less its `remote` section (how the robot is reached changes no label) as
    `identity_text`; it travels as that text, not as the config, so the learner reads no dict
    and a resumed cell finds its labels under the name they were stored under."""

    settings: RemoteLabelsConfig
    object: str
    method: Method
    seed: int
    identity: str


@dataclass(frozen=True)
class LearnRequest:
    """The next round of one active-learning run: `resume` holds the rounds already recorded
    (only the last with its checkpoint, the model to continue from); the learner runs rounds
    len(resume) … `upto` (one round per call by default, so a death costs one round).
    With `live`, labels come from `simulators` (actors of the driver's runtime, called through
    the `backend` runtime the learner attaches to)."""

    object: str
    model: str
    strategy: str
    seed: int
    learning: LearningConfig
    live: bool = False
    resume: tuple[RoundRecord, ...] = ()
    simulators: tuple[Actor[Any], ...] = ()
    backend: str = "local"
    upto: int | None = None
    # labels: remote: the robot server and the run's identity there, from which the learner opens its
    # robot labeller (`remote_labeller.for_cell`); None otherwise
    remote_cell: RemoteCell | None = None

    @property
    def last_round(self) -> int:
        """The last round this call runs."""
        upto = len(self.resume) if self.upto is None else self.upto
        return min(upto, self.learning.rounds)


@dataclass(frozen=True)
class LearnReply:
    rounds: list[RoundRecord]  # the new rounds, each with its checkpoint as bytes
    seconds: float
    live_labels: int = 0  # labels the simulators delivered in this call
    live_statuses: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class LearnGroupRequest:
    """The next round of learning runs that differ only in their seed, run in lockstep on one
    learner so that their fits are one batched network (`components.learning.rounds.run_seeds`). Only
    runs labelled from the pool group: nothing of theirs can fail alone but the worker itself,
    while a simulator or robot labelling for one run is that run's own fault."""

    members: tuple[LearnRequest, ...]

    def __post_init__(self) -> None:
        if not self.members:
            raise ValueError("a learning group needs at least one run")
        first = self.members[0]
        for m in self.members:
            if m.live or m.remote_cell is not None:
                raise ValueError(f"{m.object} seed {m.seed}: only runs labelled from the pool learn as a group")
            if (m.object, m.model, m.strategy, m.learning) != (first.object, first.model, first.strategy, first.learning):
                raise ValueError(f"a learning group's runs differ only in their seed; seed {m.seed} differs from "
                                 f"seed {first.seed} in more")

    @property
    def object(self) -> str:
        return self.members[0].object


@dataclass(frozen=True)
class LearnGroupReply:
    members: tuple[LearnReply, ...]  # one per run of the request, in its order


@dataclass(frozen=True)
class PlanRequest:
    """Plan and execute `problems` problems of a task with one learned model (its checkpoint
    and training pushes), under the physics its dataset was collected with (`dataset_meta`),
    which must equal `simulation`."""

    task_config: TaskConfig
    sampler: Sampler  # uniform | active
    problems: int
    problem_seed: int
    closed_loop: bool
    learn_cell: str  # where the model comes from, for messages
    simulation: SimConfig
    checkpoint: bytes = field(repr=False)
    train_u: np.ndarray = field(repr=False)
    dataset_meta: DatasetMeta | None = None
    figures: int = 4  # figures for the first `figures` problems
    plan_seed: int | None = None  # seeds SST (default: problem_seed)
    # the dataset's pool (pushes, recorded effects) for `planner.controls: pool` / `execution: lookup`
    pool: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    # who the records are of, so rows of other cells pair with them (`ProblemRecord`)
    data_size: int = 0
    model_seed: int = 0
    repetition: int = 0
    strategy: str = ""


@dataclass(frozen=True)
class PlanReply:
    records: list[ProblemRecord]  # figure paths dropped: the figures are in `files`
    files: dict[str, bytes] = field(default_factory=dict)


WorkRequest = BaselineRequest | LearnRequest | LearnGroupRequest | PlanRequest
