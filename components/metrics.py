"""The only metric functions: every score the project reports is computed here and nowhere else.

- learning: a model's test errors (`test_errors`, the paper's mean SE(2) / position / rotation
  errors as `test_se2`, `test_position`, `test_rotation`), one round's stepped metrics
  (`round_metrics`) and a finished run's summary (`learning_metrics`);
- planning: an execution's two tracking errors (`tracking_error_state`, `tracking_error_push`)
  and one planning cell's scores over its problems (`plan_metrics`), path length both in the
  planner's SE(2) metric (`path_length`) and in pushes (`planned_pushes`).
The names of the metrics (`LEARN_METRICS`, `PLAN_METRICS`, `FAILURE_METRICS`) are the MLflow
metric names and the report's column names, so the report reads back exactly what was logged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np

from components import se2
from components.outcomes import EXECUTION_FAILURES, Failure, SequenceResult
from components.records import RoundRecord

# ---- learning -------------------------------------------------------------------------------

LEARN_METRICS = ("test_se2", "test_position", "test_rotation")
ROUND_EXTRAS = ("fit_seconds", "select_seconds", "train_loss", "n_failed")  # logged when finite


def test_errors(pred: Any, obs: Any, w_o: float = se2.W_ORIENTATION) -> dict[str, float]:
    """A model's errors on a test set: mean SE(2) (weight `w_o`), position (m) and rotation (rad)."""
    from components.learning.models import errors  # torch; imported only when scoring a model

    err = errors(pred, obs, w_o)
    return {"test_se2": err["se2"], "test_position": err["position"], "test_rotation": err["rotation"]}


def labelled_count(rnd: RoundRecord) -> int:
    """Pushes labelled so far in a round, including any that failed: the schedule's size (initial + r·batch)."""
    return len(rnd.labelled)


def round_metrics(rnd: RoundRecord) -> list[tuple[str, float, int]]:
    """One round's stepped metrics (name, value, step), at step = pushes labelled."""
    n = labelled_count(rnd)
    out = [(k, float(rnd[k]), n) for k in LEARN_METRICS]
    for k in ROUND_EXTRAS:
        v = rnd[k]
        if v is not None and math.isfinite(float(v)):
            out.append((k, float(v), n))
    return out


def learning_metrics(rounds: Sequence[RoundRecord], live_labels: int) -> dict[str, float]:
    """A finished learning run's summary: the last round's test errors, labels asked and usable,
    live labels delivered, and the worker seconds spent fitting and choosing."""
    last = rounds[-1]
    return {"final_test_se2": float(last.test_se2), "final_test_position": float(last.test_position),
            "final_test_rotation": float(last.test_rotation), "labels": float(labelled_count(last)),
            "labels_ok": float(last.n_labelled), "live_labels": float(live_labels),
            "seconds": float(sum(r.fit_seconds + r.select_seconds for r in rounds))}


# ---- planning -------------------------------------------------------------------------------

PLAN_METRICS = ("success_rate", "invalid_rate", "solved_rate", "plan_failure_rate", "execution_failure_rate",
                "tracking_error_state", "tracking_error_push", "path_length", "planned_pushes", "planning_time",
                "plan_attempts", "plan_capped_rate", "pushes", "replans", "rescored_success_rate")
FAILURE_METRICS = tuple(f"failed_{why}_rate" for why in EXECUTION_FAILURES)  # per reason


def tracking_error_state(seq: SequenceResult, w_o: float = se2.W_ORIENTATION) -> float:
    """Mean SE(2) deviation of the executed states from the states the plans expected (ours;
    it accumulates drift along the path). NaN before any push."""
    if seq.n_pushes == 0:
        return math.nan
    ex, pl = np.array(seq.executed[1:]), np.array(seq.planned)
    ok = np.isfinite(ex).all(axis=1)
    return float(se2.se2_error(ex[ok], pl[ok], w_o).mean()) if ok.any() else math.nan


def tracking_error_push(seq: SequenceResult, w_o: float = se2.W_ORIENTATION) -> float:
    """Mean SE(2) error between each push's predicted ΔT and its executed ΔT (the executed pose
    change in the push's start frame): the authors' tracking error."""
    if seq.n_pushes == 0 or len(seq.predicted) != seq.n_pushes:
        return math.nan
    ex = np.array(seq.executed)
    done = se2.relative(ex[:-1], ex[1:])
    ok = np.isfinite(done).all(axis=1)
    return float(se2.se2_error(np.array(seq.predicted)[ok], done[ok], w_o).mean()) if ok.any() else math.nan


def plan_metrics(problems: Iterable[Mapping[str, Any]]) -> dict[str, float]:
    """One planning cell's scores over its problems (the paper's metrics). Solved means SST's
    exact status (`plan_solved`): approximate plans are never solved and their lengths never
    enter `path_length`. Failures are split into plan failures and execution failures (per
    reason as `failed_REASON_rate`). `problems`: per-problem records (mappings, or
    `ProblemRecord.to_dict()`)."""
    records = [dict(r) for r in problems]

    def mean(key: str, where: Callable[[Mapping[str, Any]], bool] | None = None) -> float:
        vals = [float(r[key]) for r in records if (where is None or where(r)) and r.get(key) is not None]
        vals = [v for v in vals if math.isfinite(v)]
        return float(np.mean(vals)) if vals else math.nan

    def rate(pred: Callable[[Mapping[str, Any]], bool]) -> float:
        return float(np.mean([bool(pred(r)) for r in records])) if records else math.nan

    def solved(r: Mapping[str, Any]) -> bool:
        return bool(r.get("plan_solved"))

    out = {
        "problems": float(len(records)),
        "success_rate": mean("success"),
        "invalid_rate": mean("invalid"),
        "solved_rate": rate(solved),
        "plan_failure_rate": rate(lambda r: not r["success"] and r["failure"] == Failure.PLAN_FAILED),
        "execution_failure_rate": rate(lambda r: not r["success"] and r["failure"] != Failure.PLAN_FAILED),
        "tracking_error_state": mean("tracking_error_state"),
        "tracking_error_push": mean("tracking_error_push"),
        "path_length": mean("path_length", solved),  # SE(2), the planner's metric
        "planned_pushes": mean("planned_pushes", solved),  # the same plans' length in pushes (the authors')
        "planning_time": mean("planning_time"),
        "plan_attempts": mean("plan_attempts"),
        "plan_capped_rate": rate(lambda r: bool(r.get("plan_capped"))),
        "pushes": mean("pushes_used"),
        "replans": mean("replans"),
        # the same exact first plans scored in the other world (`planner.rescore`), over those rescored
        "rescored_success_rate": mean("rescored_success"),
    }
    for reason in EXECUTION_FAILURES:
        out[f"failed_{reason}_rate"] = rate(partial(_failed_because, why=reason))
    return out


def _failed_because(r: Mapping[str, Any], why: Failure) -> bool:
    return not r["success"] and r["failure"] == why
