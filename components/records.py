"""Typed records that cross layers, each serializing itself.

`ProblemRecord` is one planning problem's outcome: built by `components.planning.evaluation`, shipped
from a planner worker to the driver, written as a row of `problems.csv` and scored by
`components.metrics.plan_metrics`. It is a frozen dataclass that also reads as a mapping
(`rec["success"]`, `dict(rec)`), so tables and older callers that index by column name keep
working while the fields are typed and named in one place; its field order is the column order.

`RoundRecord` is one active-learning round (learner → driver → disk, MLflow and resume);
`CellResult` is what a finished sweep cell leaves: its metrics (to MLflow), its files, and its
`result.json` (to disk first, so nothing computed is lost if the store then fails).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from components.outcomes import Failure


class _Record(Mapping[str, Any]):
    """A dataclass record that reads as a read-only mapping of its fields, in field order, and
    serializes itself. Fields in `_omit_if_none` appear only when set; fields in `_hidden`
    (bulky payloads such as a checkpoint) never appear in the mapping or its JSON."""

    _omit_if_none: tuple[str, ...] = ()
    _hidden: tuple[str, ...] = ()

    def _names(self) -> list[str]:
        return [f.name for f in dataclasses.fields(self)  # type: ignore[arg-type]
                if f.name not in self._hidden and (f.name not in self._omit_if_none or getattr(self, f.name) is not None)]

    def __getitem__(self, key: str) -> Any:
        if key not in self._names():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._names())

    def __len__(self) -> int:
        return len(self._names())

    def to_dict(self) -> dict[str, Any]:
        """Plain values (enums as their strings), in field order: a CSV/parquet row or JSON."""
        return {k: (v.value if isinstance(v, Failure) else v) for k, v in ((k, getattr(self, k)) for k in self._names())}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), default=jsonable)


@dataclass(frozen=True)
class ProblemRecord(_Record):
    """One planning problem: who planned it (filled by `components.planning.evaluation.run_job`), where it started,
    how it ended, and the planner's figures (see `components.planning.evaluation` for their meaning)."""

    # identity of the problem (empty for a bare `evaluate_problem`)
    task: str = ""
    object: str = ""
    model: str = ""
    strategy: str = ""  # how the model's pushes were chosen (random, bait, ...), '' when not known
    sampler: str = ""
    protocol: str = ""  # the planning protocol it ran under (`components.planning.protocol`)
    closed_loop: bool = False
    seed: int = 0  # the seed its start was drawn with
    problem: int = 0
    # with `problem`, task, protocol, model, strategy, sampler and closed-loop policy: the row's
    # identity, on which the samplers (and models) pair, problem by problem
    repetition: int = 0  # the planning repetition (0-based)
    data_size: int = 0  # labelled pushes the model was trained on
    model_seed: int = 0  # the learning seed of the model
    closed_loop_policy: str = ""  # '' open loop; 'every_push' (ours) or 'authors_once' (theirs)
    # the outcome
    start_x: float = math.nan
    start_y: float = math.nan
    start_theta: float = math.nan
    start_in_goal: bool = False  # the start already meets the success goal: a success with no push
    success: bool = False
    invalid: bool = False
    failure: Failure = Failure.NONE
    plan_solved: bool = False  # SST's exact status: approximate plans are never solved
    plan_attempts: int = 0
    plan_capped: bool = False  # re-solving reached its safety cap (`resolve_attempts`) without an exact plan
    tracking_error_state: float = math.nan
    tracking_error_push: float = math.nan
    path_length: float = math.nan
    planned_pushes: int = 0
    pushes_used: int = 0
    planning_time: float = 0.0
    first_planning_time: float = 0.0
    planner_status: str = ""
    plan_goal_distance: float = math.nan
    plan_target_distance: float = math.nan
    final_goal_distance: float = math.nan
    replans: int = 0
    pusher_hits: int = 0  # pushes whose rod path crossed an obstacle (the planner ignores the rod)
    propagations: int = 0
    plan_mean_variance: float = math.nan
    # the same first plan run open loop in the other world (`planner.rescore`); None: not rescored
    rescored_success: bool | None = None
    rescored_failure: str = ""
    figure: str | None = None  # the problem's figure, when one was drawn

    _omit_if_none = ("figure",)

    @classmethod
    def from_dict(cls, row: Mapping[str, Any]) -> ProblemRecord:
        """A record from a row written by `to_dict` (unknown columns are ignored)."""
        names = {f.name for f in dataclasses.fields(cls)}
        vals = {k: v for k, v in row.items() if k in names}
        if "failure" in vals:
            vals["failure"] = Failure(vals["failure"] if isinstance(vals["failure"], str) else "")
        return cls(**vals)

    def with_figure(self, path: str | None) -> ProblemRecord:
        return dataclasses.replace(self, figure=path)


@dataclass(frozen=True)
class RoundRecord(_Record):
    """One round of an active-learning run, what `components.learning.rounds.run` returns per round
    and replays on resume, and what travels from a learner to the driver, disk and MLflow: the
    round's test errors, the pool indices labelled just before its fit (`chosen`, with their
    effects), all labelled so far, and the fit's figures. The model checkpoint rides along as
    bytes (`checkpoint`: a pickled payload stays small and crosses processes as it is), kept
    out of the mapping and of the JSON (`rounds/roundNNN.json`), since it is written to its
    own file."""

    round: int
    n_labelled: int  # usable labels so far (failed pushes are recorded but not trained on)
    n_failed: int
    test_se2: float
    test_position: float
    test_rotation: float
    chosen: list[int]
    chosen_effects: list[list[float]]
    labelled: list[int]
    train_loss: float | None = None
    fit_seconds: float = 0.0  # this run's share of its fit (`learning.run_seeds` fits seeds together)
    fitted_together: int = 1  # runs fitted as one batched network with it, itself included
    select_seconds: float = 0.0
    checkpoint: bytes | None = dataclasses.field(default=None, repr=False, compare=False)

    _hidden = ("checkpoint",)

    @classmethod
    def from_dict(cls, row: Mapping[str, Any], checkpoint: bytes | None = None) -> RoundRecord:
        """A round read back from its JSON (`to_dict`; the bytes of its checkpoint file as `checkpoint`)."""
        names = {f.name for f in dataclasses.fields(cls)} - {"checkpoint"}
        return cls(**{k: v for k, v in row.items() if k in names}, checkpoint=checkpoint)

    def with_checkpoint(self, checkpoint: bytes | None) -> RoundRecord:
        return dataclasses.replace(self, checkpoint=checkpoint)


@dataclass
class CellResult:
    """What one finished sweep cell leaves behind: summary metrics logged at `step` (for learning
    and planning cells, the number of labelled pushes), files for its folder and its MLflow
    artifacts, and any other facts worth keeping (`extra`, e.g. the dataset path of a data cell).

    `to_json` is the cell's `result.json`: written before anything is logged, so a driver that
    loses its tracking store records the cell later (`from_json`) without computing it again."""

    metrics: dict[str, float]
    step: int = 0
    files: dict[str, bytes] = dataclasses.field(default_factory=dict, repr=False)
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def mlflow_metrics(self) -> list[tuple[str, float, int]]:
        """The metrics as (name, value, step), what `Tracker.log` takes."""
        return [(k, float(v), self.step) for k, v in self.metrics.items()]

    def to_json(self, **identity: Any) -> str:
        """JSON of `identity` (the cell's key, config hash and config), metrics, step and extras;
        the files are written beside it, not into it."""
        return json.dumps({**identity, "metrics": self.metrics, "step": self.step, **self.extra},
                          default=jsonable, indent=1)

    @classmethod
    def from_json(cls, data: Mapping[str, Any], identity: tuple[str, ...] = ("key", "config_hash", "config")
                  ) -> CellResult:
        """A result read back from `to_json` (the identity keys dropped; files are on disk)."""
        rest = {k: v for k, v in data.items() if k not in identity and k not in ("metrics", "step")}
        return cls(metrics=dict(data.get("metrics", {})), step=int(data.get("step", 0)), extra=rest)


def jsonable(o: Any) -> Any:
    """numpy values as plain JSON numbers and lists; anything else as its string (`json.dumps`'s
    `default=` for records holding arrays)."""
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    return str(o)
