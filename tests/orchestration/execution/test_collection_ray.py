"""On real Ray with 2 CPUs, killing a simulator actor's process mid-run loses nothing and
doubles nothing: every push id appears exactly once, with the same data as a local run."""

import os
import signal

import pandas as pd
import pytest

from components import dataset
from components.objects import load_object
from orchestration.execution.collection import CollectJob, collect
from orchestration.execution.runtime import LocalRuntime, make_runtime

pytestmark = pytest.mark.ray


def test_killing_an_actor_mid_run_keeps_every_push_id_exactly_once(tmp_path):
    obj = load_object("cracker_box")
    n = 40
    ray_job = CollectJob(obj=obj, n=n, seed=1, out=tmp_path / "ray.parquet", shard_size=4)
    killed = []

    def kill_the_other_worker(info):
        if killed:
            return
        victim = next(pid for aid, pid in info["actor_pids"].items() if aid != info["actor"].id)
        os.kill(victim, signal.SIGKILL)  # it is in the middle of its own shard
        killed.append(victim)

    with make_runtime("ray", num_cpus=2) as rt:
        report = collect(ray_job, rt, workers=2, progress=False, on_shard=kill_the_other_worker)
    assert killed and report.restarts >= 1
    df = dataset.read(ray_job.out)
    assert sorted(df["push_id"].tolist()) == list(range(n))  # exactly once each (read() rejects repeats)
    local = collect(CollectJob(obj=obj, n=n, seed=1, out=tmp_path / "local.parquet", shard_size=8),
                    LocalRuntime(), progress=False)
    pd.testing.assert_frame_equal(df, dataset.read(local.path))
