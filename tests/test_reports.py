"""Reports are computed from what the MLflow store holds: a sweep recorded with known curves
gives the learning curves, the data-efficiency share, planning tables and path-length change
that those curves imply, and the files are logged to the sweep's parent run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestration import reports
from orchestration import tracking as tr

NS = [10, 20, 30, 40]
# per method: error per n, one row per seed
CURVES = {
    ("mlp", "random"): [[0.10, 0.08, 0.06, 0.05], [0.12, 0.10, 0.07, 0.05]],
    ("residual", "bait"): [[0.07, 0.05, 0.04, 0.03], [0.07, 0.05, 0.04, 0.03]],
}


def _record_sweep(t: tr.Tracker) -> str:
    exp = t.experiment("rep")
    parent = t.parent_run(exp, "rep", {})
    for (model, strategy), seeds in CURVES.items():
        for seed, errs in enumerate(seeds):
            key = f"learn/mug/{model}-{strategy}/seed{seed}"
            r = t.start_cell(exp, parent, key, "learn", "h",
                             {"object": "mug", "model": model, "strategy": strategy, "seed": seed})
            t.log(r, [(m, e * s, n) for n, e in zip(NS, errs)
                      for m, s in (("test_se2", 1.0), ("test_position", 0.8), ("test_rotation", 1.0))])
            t.finish(r)
    b = t.start_cell(exp, parent, "baseline/mug", "baseline", "h", {"object": "mug", "model": "physics"})
    t.log(b, [("test_se2", 0.09, 0), ("test_position", 0.07, 0), ("test_rotation", 0.1, 0)])
    t.finish(b)
    for sampler, length, succ in (("uniform", 0.50, 0.4), ("active", 0.55, 0.6)):
        for rep in range(2):
            r = t.start_cell(exp, parent, f"plan/push_to_region/{sampler}/residual-bait/n20/rep{rep}", "plan", "h",
                             {"task": "push_to_region", "sampler": sampler, "model": "residual", "strategy": "bait",
                              "data_size": 20, "repetition": rep})
            t.log(r, [("success_rate", succ + 0.1 * rep, 20), ("invalid_rate", 0.1, 20), ("tracking_error", 0.02, 20),
                      ("path_length", length, 20), ("planning_time", 0.3, 20), ("pushes", 3.0, 20)])
            t.finish(r)
    f = t.start_cell(exp, parent, "learn/mug/mlp-bait/seed0", "learn", "h", {"object": "mug"})
    t.finish(f, "FAILED", error="RuntimeError: simulated failure")
    return parent


@pytest.fixture()
def tracker(tmp_path: Path) -> tr.Tracker:
    return tr.Tracker(f"sqlite:///{tmp_path / 'mlflow.db'}")


def test_budget_to_reach_interpolates() -> None:
    assert reports.budget_to_reach(np.array([10, 20, 30]), np.array([0.1, 0.06, 0.04]), 0.08) == pytest.approx(15.0)
    assert reports.budget_to_reach(np.array([10, 20]), np.array([0.05, 0.04]), 0.06) == 10.0
    assert math.isnan(reports.budget_to_reach(np.array([10, 20]), np.array([0.1, 0.09]), 0.05))


def test_report_from_recorded_sweep(tracker: tr.Tracker, tmp_path: Path) -> None:
    parent = _record_sweep(tracker)
    out = tmp_path / "report"
    files = reports.write_report(tracker, "rep", out)
    names = {p.name for p in files}
    assert {"learning_curve_mug.png", "data_efficiency.png", "planning_push_to_region.png", "REPORT.md"} <= names
    for p in files:
        assert p.stat().st_size > 0

    curves = pd.read_csv(out / "learning_curves.csv")
    mr = curves[(curves.method == "mlp-random") & (curves.n_labelled == 10)].iloc[0]
    assert mr["mean"] == pytest.approx(0.11) and mr["std"] == pytest.approx(np.std([0.10, 0.12], ddof=1))
    # MLP-random ends at 0.05 after 40 pushes; residual-BAIT reaches 0.05 at 20 pushes → 50 %
    eff = pd.read_csv(out / "data_efficiency.csv").iloc[0]
    assert eff["pushes_needed"] == pytest.approx(20.0) and eff["share"] == pytest.approx(0.5)
    plan = pd.read_csv(out / "planning.csv")
    act = plan[plan.sampler == "active"].iloc[0]
    assert act["success_rate"] == pytest.approx(0.65) and act["reps"] == 2
    plc = pd.read_csv(out / "path_length_change.csv").iloc[0]
    assert plc["change_pct"] == pytest.approx(10.0)

    md = (out / "REPORT.md").read_text()
    assert "learn/mug/mlp-bait/seed0" in md and "simulated failure" in md  # failed cells listed
    assert "0.0900" in md  # the physics baseline's error
    assert "![learning_curve_mug](learning_curve_mug.png)" in md
    logged = {f.path for f in tracker.client.list_artifacts(parent, "report")}
    assert "report/REPORT.md" in logged and "report/learning_curve_mug.png" in logged


def test_report_for_unknown_sweep_names_the_known_ones(tracker: tr.Tracker) -> None:
    _record_sweep(tracker)
    with pytest.raises(reports.ConfigError, match="no sweep 'nope'.*rep"):
        reports.collect(tracker, "nope")
