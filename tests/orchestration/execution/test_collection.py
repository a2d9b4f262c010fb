"""The collect job on the local backend: reproducible, resumable, refuses bad input up front."""

import numpy as np
import pandas as pd
import pytest

from components import dataset
from components.objects import load_object
from orchestration.cli.main import main
from orchestration.execution.collection import CollectError, CollectJob, collect, push_plan
from orchestration.execution.restart import RestartPolicy
from orchestration.execution.runtime import LocalRuntime

BOX = load_object("cracker_box")


def job(tmp_path, n=12, seed=3, name="d.parquet", obj=BOX, **kw):
    return CollectJob(obj=obj, n=n, seed=seed, out=tmp_path / name, shard_size=kw.pop("shard_size", 4), **kw)


def test_push_i_does_not_depend_on_how_ids_are_split_or_on_n(tmp_path):
    a = job(tmp_path, n=20)
    b = job(tmp_path, n=7)
    pa, sa = push_plan(a, np.arange(20))
    pb, sb = push_plan(b, np.array([5, 6]))
    np.testing.assert_array_equal(pa[5:7], pb)
    np.testing.assert_array_equal(sa[5:7], sb)
    other, _ = push_plan(job(tmp_path, seed=4), np.arange(20))
    assert not np.allclose(other, pa)
    # spread over the table interior, any yaw
    _, s = push_plan(a, np.arange(400))
    assert s[:, 2].min() < -2.5 and s[:, 2].max() > 2.5
    assert np.abs(s[:, 0]).max() > 0.3 and np.abs(s[:, 0]).max() < 0.76


def test_same_seed_same_data_and_every_push_id_once(tmp_path):
    r1 = collect(job(tmp_path, name="a.parquet"), LocalRuntime(), progress=False)
    r2 = collect(job(tmp_path, name="b.parquet", shard_size=5), LocalRuntime(), progress=False)
    a, b = dataset.read(r1.path), dataset.read(r2.path)
    pd.testing.assert_frame_equal(a, b)
    assert a["push_id"].tolist() == list(range(12))
    assert r1.statuses["ok"] == (a["status"] == "ok").sum() > 0
    meta = dataset.read_metadata(r1.path)
    assert meta["object"] == "cracker_box" and meta["seed"] == 3 and meta["n"] == 12
    assert meta["sim"]["timestep"] > 0 and meta["table"]["size"] == [1.52, 0.8] and meta["package_version"]
    # the rows are real simulated pushes: the effect follows the push direction
    ok = a[a["status"] == "ok"]
    side0 = ok[(ok["side"] == 0) & (ok["offset"].abs() < 0.15) & (ok["distance"] > 0.05)]
    assert (side0["dx"] < 0).all()
    assert not (tmp_path / "a.parquet.shards").exists()


def test_resume_after_an_interruption_gives_the_same_file(tmp_path):
    whole = collect(job(tmp_path, name="whole.parquet"), LocalRuntime(), progress=False)
    j = job(tmp_path, name="part.parquet")
    partial = collect(j, LocalRuntime(), progress=False, max_shards=2)
    assert partial.shards_written == 2 and not j.out.exists()
    assert len(list(j.shard_dir.glob("shard-*.parquet"))) == 2
    resumed = collect(j, LocalRuntime(), progress=False)
    assert resumed.n_new == 12 - 8  # only the unfinished pushes were simulated
    pd.testing.assert_frame_equal(dataset.read(whole.path), dataset.read(j.out))
    assert dataset.read_metadata(whole.path) == dataset.read_metadata(j.out)
    assert j.out.read_bytes() == whole.path.read_bytes()
    # running it again does nothing; asking for more extends it without redoing the first 12
    assert collect(j, LocalRuntime(), progress=False).n_new == 0
    more = collect(job(tmp_path, name="part.parquet", n=14), LocalRuntime(), progress=False)
    assert more.n_new == 2 and dataset.read(j.out)["push_id"].tolist() == list(range(14))


def test_a_file_from_another_object_or_seed_is_not_appended_to(tmp_path):
    collect(job(tmp_path, n=4), LocalRuntime(), progress=False)
    before = (tmp_path / "d.parquet").read_bytes()
    with pytest.raises(CollectError, match="made with object 'cracker_box' and seed 3"):
        collect(job(tmp_path, n=4, seed=9), LocalRuntime(), progress=False)
    with pytest.raises(CollectError, match="object 'cracker_box'"):
        collect(job(tmp_path, n=4, obj=load_object("mug")), LocalRuntime(), progress=False)
    assert (tmp_path / "d.parquet").read_bytes() == before


def test_bad_sizes_and_paths_are_refused_before_any_simulation(tmp_path):
    with pytest.raises(CollectError, match="positive"):
        job(tmp_path, n=0)
    with pytest.raises(CollectError, match="no room"):
        job(tmp_path, margin=0.5)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(CollectError, match="cannot write"):
        collect(CollectJob(obj=BOX, n=2, seed=0, out=blocker / "d.parquet"), LocalRuntime(), progress=False)


def test_cli_collect_and_clear_errors(tmp_path, capsys):
    out = tmp_path / "cli.parquet"
    assert main(["collect", "--object", "banana", "--n", "3", "--out", str(out), "--quiet", "--set", "sim.clearance=0.03"]) == 0
    assert "3 pushes" in capsys.readouterr().out
    assert dataset.read_metadata(out)["sim"]["clearance"] == 0.03
    assert main(["collect", "--object", "teapot", "--n", "3", "--out", str(out)]) == 2
    assert "known objects: banana" in capsys.readouterr().err
    assert main(["collect", "--object", "banana", "--n", "-1", "--out", str(out)]) == 2
    assert "positive" in capsys.readouterr().err
    assert main(["collect", "--object", "banana", "--n", "3", "--out", str(out), "--set", "sim.timestep=-1"]) == 2
    assert "timestep" in capsys.readouterr().err
    assert main(["collect", "--object", "banana", "--n", "3", "--seed", "1", "--out", str(out)]) == 2
    assert "Not appending" in capsys.readouterr().err


def test_a_worker_that_died_is_replaced_and_its_shard_redone_whole(tmp_path):
    rt, killed = LocalRuntime(), []

    def kill_the_worker_once(info):
        if not killed:
            killed.append(info["actor"])
            rt.kill(info["actor"])  # its next shard finds it dead

    report = collect(job(tmp_path, name="k.parquet"), rt, progress=False, on_shard=kill_the_worker_once,
                     policy=RestartPolicy(backoff_s=0.0))
    assert killed and report.restarts == 1 and report.n_new == 12
    whole = collect(job(tmp_path, name="whole.parquet"), LocalRuntime(), progress=False)
    pd.testing.assert_frame_equal(dataset.read(report.path), dataset.read(whole.path))  # every push id once


class KillsEveryWorkerAtWork(LocalRuntime):
    """In-process, but every simulator dies as its pushes are sent (a machine that keeps killing them)."""

    def _submit(self, call):
        if call.name == "run_pushes":
            call.actor.alive = False
        return super()._submit(call)


def test_a_shard_whose_workers_keep_dying_fails_after_its_own_faults_and_nothing_is_written(tmp_path, capsys):
    j = job(tmp_path, n=4)
    with pytest.raises(RuntimeError, match="shard 0 lost its worker 3 times; giving up"):
        collect(j, KillsEveryWorkerAtWork(), progress=False, policy=RestartPolicy(max_faults=2, backoff_s=0.0))
    err = capsys.readouterr().err
    assert "retrying shard 0 of cracker_box in 0 s (fault 2)" in err and "shard 0 of cracker_box fails after 3" in err
    assert not j.out.exists() and not list(j.shard_dir.glob("shard-*.parquet"))
