"""Workers' replies → what the driver records for a cell (`components.records.CellResult`):
summary metrics, the step they are logged at, the cell's files."""

from __future__ import annotations

import io
import json

import numpy as np
import pandas as pd

from components.metrics import labelled_count, learning_metrics, plan_metrics
from components.records import CellResult, RoundRecord
from orchestration.execution.requests import BaselineReply, PlanReply


def baseline_result(reply: BaselineReply) -> CellResult:
    return CellResult(reply.metrics)


def plan_result(reply: PlanReply, data_size: int) -> CellResult:
    """A planning cell: its scores at `data_size` labelled pushes, and problems.csv beside its figures."""
    files = dict(reply.files)
    files["problems.csv"] = pd.DataFrame([r.to_dict() for r in reply.records]).to_csv(index=False).encode()
    return CellResult(plan_metrics(reply.records), int(data_size), files)


def learn_result(records: list[RoundRecord], live_labels: int) -> CellResult:
    """The finished learning cell: summary metrics and its files (chosen indices, curve)."""
    chosen = [{"round": r.round, "n_labelled": labelled_count(r), "pool_indices": [int(x) for x in r.chosen]}
              for r in records]
    last = records[-1]
    files = {"chosen_indices.json": json.dumps(chosen, indent=1).encode(),
             "train_indices.json": json.dumps([int(x) for x in last.labelled]).encode(),
             "learning_curve.png": _curve_png(records)}
    return CellResult(learning_metrics(records, live_labels), labelled_count(last), files)


def train_indices_at(train_indices: list[int], n: int) -> np.ndarray:
    """The first n labelled pool indices (labelling order), i.e. the training set at size n."""
    if n > len(train_indices):
        raise ValueError(f"asked for the training set at {n} pushes, but only {len(train_indices)} were labelled")
    return np.asarray(train_indices[:n], dtype=np.int64)


def _curve_png(rounds: list[RoundRecord]) -> bytes:
    """This cell's test errors against labelled pushes, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = [labelled_count(r) for r in rounds]
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.plot(n, [r.test_se2 for r in rounds], "o-", label="SE(2)")
    ax.plot(n, [r.test_position for r in rounds], "s--", ms=3, label="position (m)")
    ax.plot(n, [r.test_rotation for r in rounds], "^--", ms=3, label="rotation (rad)")
    ax.set(xlabel="labelled pushes", ylabel="test error")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()

