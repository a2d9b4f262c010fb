"""The paper's planning grid (`paper-planning`) on a real two-node Ray cluster on this machine, as
the README's cluster recipe runs it (`--address`, an `mlflow server`), on a tiny slice: every cell
is recorded once, and every planning cell's problems.csv holds one row per problem with the
columns the reports pair on, under both protocols and both closed-loop policies."""

from __future__ import annotations

import os
import subprocess
import sys

import pandas as pd
import pytest
from test_cluster import LOOPBACK, _start_cluster

from components.config import REPO_ROOT
from orchestration.sweep.config import load_sweep

pytestmark = pytest.mark.ray

# one task, one seed, the smallest learning that reaches a planning size, 1 problem a cell
SLICE = ["objects=[cracker_box]", "planning.tasks=[push_to_edge]", "data.n_pool=60", "data.n_test=20",
         "learning.initial=4", "learning.rounds=2", "learning.batch=4", "learning.seeds=[0]",
         "learning.training.epochs=30", "planning.data_sizes=[12]", "planning.closed_loop_data_sizes=[12]",
         "planning.problems=1", "planning.repetitions=1", "planning.planner.time_limit=0.5",
         "planning.planner.replan_time=0.5", "planning.planner.resolve_attempts=2", "planning.planner.batch_size=500"]
PAIRED_ON = ["problem", "repetition", "task", "protocol", "model", "model_seed", "data_size", "closed_loop_policy"]


@pytest.fixture
def cluster(free_port):
    c = _start_cluster(free_port, LOOPBACK)
    try:
        yield c
    finally:
        c.shutdown()


def test_a_slice_of_the_paper_planning_grid_runs_on_a_two_node_cluster(cluster, tmp_path, mlflow_server,
                                                                       check_recorded_sweep_without_report):
    overrides = [*SLICE, f"data.dir={tmp_path / 'datasets'}"]
    cfg = load_sweep("paper-planning", overrides)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")])}
    env.pop("RAY_ADDRESS", None)
    results = tmp_path / "results"
    with mlflow_server(tmp_path / "server") as server:
        cmd = [sys.executable, "-m", "orchestration.cli.main", "sweep", "paper-planning", "--address", cluster.address,
               "--tracking-uri", server.url, "--results-dir", str(results), "--no-report",
               *[a for o in overrides for a in ("--set", o)]]
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=500)
        assert out.returncode == 0 and "0 failed" in out.stdout, out.stdout[-3000:] + out.stderr[-3000:]
        runs = check_recorded_sweep_without_report(server.url, cfg)
    plans = [k for k in runs if k.startswith("plan/")]
    assert len(plans) == 10  # 2 protocols x (3 open-loop pairs + 2 closed-loop pairs)
    rows = pd.concat([pd.read_csv(results / "sweeps" / "paper-planning" / k.replace("/", "__") / "problems.csv",
                                  keep_default_na=False) for k in plans])
    assert len(rows) == len(plans) and set(PAIRED_ON + ["start_in_goal", "success", "failure"]) <= set(rows.columns)
    assert not rows.duplicated(PAIRED_ON + ["sampler"]).any()
    assert set(rows["closed_loop_policy"]) == {"", "every_push", "authors_once"}
    assert set(rows["protocol"]) == {"simulation", "authors"} and set(rows["data_size"]) == {12}
