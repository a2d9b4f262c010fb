"""The pool of planners: worker actors that plan one cell's problems with SST and execute the
plans in MuJoCo (`components.evaluation.plan_and_evaluate`), returning per-problem records and
figures as plain data to the driver.

Planning and execution happen in the same worker on purpose: a plan is a handful of pushes,
cheaper to simulate where it was planned than to ship to a simulator actor and back, and the
worker already holds the task's scene. The driver keeps as many planners busy as there are free
CPU slots once learners have what they need.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")


class PlannerActor:
    def __init__(self, torch_threads: int = 1):
        import torch

        torch.set_num_threads(max(1, int(torch_threads)))

    def pid(self) -> int:
        return os.getpid()

    def run_plan(self, cfg: dict[str, Any], checkpoint: bytes, train_u: np.ndarray,
                 dataset_meta: dict[str, Any] | None = None, figures: int = 4) -> dict[str, Any]:
        """Plan and execute `cfg['problems']` problems; figures for the first `figures` of them.
        The plans run under the physics the model's dataset was collected with
        (`dataset_meta`), checked first against the sweep's `data.simulation`."""
        from components.evaluation import check_model_object, plan_and_evaluate
        from components.models import model_from_payload
        from orchestration.learners import payload_from_bytes
        from orchestration.sweep_config import task_from_cell

        task = task_from_cell(cfg)
        model, meta = model_from_payload(payload_from_bytes(checkpoint))
        check_model_object(task, meta, model)
        physics = check_physics(cfg, dataset_meta, task)
        files: dict[str, bytes] = {}
        with tempfile.TemporaryDirectory() as tmp:
            n = int(cfg["problems"])
            k = min(n, figures)
            starts = task.problems(n, int(cfg["problem_seed"]))
            # the first k problems with figures, the rest without (plan_and_evaluate seeds problem i by (seed, i)
            # only through its index, so split runs would reseed: run them all at once, then drop surplus figures)
            records = plan_and_evaluate(task, model, np.asarray(train_u), cfg["sampler"], starts,
                                        seed=int(cfg["problem_seed"]), closed_loop=bool(cfg["closed_loop"]),
                                        world="sim", figures_dir=tmp if k else None, physics=physics)
            for rec in records:
                fig = rec.pop("figure", None)
                if fig and rec["problem"] < k:
                    files[f"figures/{Path(fig).name}"] = Path(fig).read_bytes()
        return {"records": records, "files": files}


def check_physics(cfg: dict[str, Any], dataset_meta: dict[str, Any] | None, task: Any):
    """The physics to execute under: the dataset's (object and SimConfig), which must equal the
    sweep's resolved `data.simulation`; a ConfigError when they differ or the dataset has none."""
    from components.config import ConfigError
    from components.evaluation import dataset_physics
    from orchestration.sweep_config import simulation_config

    physics = dataset_physics(dataset_meta or {}, task, source=f"the dataset of {cfg.get('learn_cell', 'this cell')}")
    want = simulation_config(cfg.get("simulation") or {})
    if physics.sim != want:
        diff = sorted(k for k, v in want.model_dump().items() if physics.sim.model_dump()[k] != v)
        raise ConfigError(f"the dataset of {cfg.get('learn_cell')} was collected with other simulator settings than "
                          f"the sweep's data.simulation (differs in: {', '.join(diff)}): executions would run under "
                          "other physics than the model learned")
    return physics


# why a problem failed: no exact plan in the budget, or an execution failure
PLAN_FAILURE = "plan_failed"
EXECUTION_FAILURES = ("short_of_goal", "push_budget", "replan_start_invalid", "hit_obstacle", "fell_off", "tipped",
                      "unstable", "rejected")


def plan_metrics(records: list[dict[str, Any]]) -> dict[str, float]:
    """One planning cell's scores over its problems (the paper's metrics). Solved means SST's
    exact status (`plan_solved`): approximate plans are never solved and their lengths never
    enter `path_length`. Failures are split into plan failures and execution failures (per
    reason as `failed_REASON_rate`)."""

    def mean(key: str, where: Any = None) -> float:
        vals = [float(r[key]) for r in records if (where is None or where(r)) and r.get(key) is not None]
        vals = [v for v in vals if math.isfinite(v)]
        return float(np.mean(vals)) if vals else math.nan

    def rate(pred: Any) -> float:
        return float(np.mean([bool(pred(r)) for r in records])) if records else math.nan

    solved = lambda r: bool(r.get("plan_solved"))  # noqa: E731
    out = {
        "problems": float(len(records)),
        "success_rate": mean("success"),
        "invalid_rate": mean("invalid"),
        "solved_rate": rate(solved),
        "plan_failure_rate": rate(lambda r: not r["success"] and r["failure"] == PLAN_FAILURE),
        "execution_failure_rate": rate(lambda r: not r["success"] and r["failure"] != PLAN_FAILURE),
        "tracking_error_state": mean("tracking_error_state"),
        "tracking_error_push": mean("tracking_error_push"),
        "path_length": mean("path_length", solved),
        "planning_time": mean("planning_time"),
        "plan_attempts": mean("plan_attempts"),
        "pushes": mean("pushes_used"),
        "replans": mean("replans"),
    }
    for reason in EXECUTION_FAILURES:
        out[f"failed_{reason}_rate"] = rate(lambda r, why=reason: not r["success"] and r["failure"] == why)
    return out
