"""Collection in bounded memory whatever N is, one writer per output, and stale shards that never
block a later resume or extension; the sweep command's one-writer lock. Local backend, real MuJoCo."""

from __future__ import annotations

import signal
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pandas as pd
import pytest

from components import dataset
from components.objects import load_object
from orchestration.cli.main import main
from orchestration.execution import collection
from orchestration.execution.collection import CollectJob, collect
from orchestration.execution.runtime import LocalRuntime
from orchestration.store.lock import OutputLockedError, lock_path, output_lock

BOX = load_object("cracker_box")

HOLD = """
import sys, time
from orchestration.store.lock import output_lock
with output_lock(sys.argv[1], "it"):
    print("locked", flush=True)
    time.sleep(120)
"""


def job(tmp_path: Path, n: int, name: str = "d.parquet", shard_size: int = 4) -> CollectJob:
    return CollectJob(obj=BOX, n=n, seed=5, out=tmp_path / name, shard_size=shard_size)


def holder(path: Path) -> subprocess.Popen[str]:
    """Another process that holds the one-writer lock of `path` (as a running collect or sweep does)."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    return proc


def test_a_billion_pushes_stream_to_shards_in_bounded_memory_and_resume_smaller(tmp_path):
    """`collect --n 1000000000` used to build the list of every push id first (23 GB); now the
    ids are made a shard at a time. Interrupted after two shards, a smaller job on the same file
    reuses them."""
    huge = job(tmp_path, n=10**9)
    tracemalloc.start()
    try:
        rep = collect(huge, LocalRuntime(), progress=False, max_shards=2)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert rep.shards_written == 2 and peak < 64e6, peak  # bytes Python allocated at most
    assert sorted(p.name for p in huge.shard_dir.glob("shard-*.parquet")) == [
        "shard-0000000-0000003.parquet", "shard-0000004-0000007.parquet"]
    small = collect(job(tmp_path, n=10), LocalRuntime(), progress=False)
    assert small.n_new == 2 and dataset.read(small.path)["push_id"].tolist() == list(range(10))
    ref = collect(job(tmp_path, n=10, name="ref.parquet"), LocalRuntime(), progress=False)
    pd.testing.assert_frame_equal(dataset.read(small.path), dataset.read(ref.path))


def test_the_merge_streams_row_groups_and_gives_the_same_dataset(tmp_path, monkeypatch):
    whole = collect(job(tmp_path, n=11, name="whole.parquet"), LocalRuntime(), progress=False)
    monkeypatch.setattr(collection, "ROW_GROUP", 3)  # many row groups, each source split across them
    streamed = collect(job(tmp_path, n=11, name="streamed.parquet"), LocalRuntime(), progress=False)
    import pyarrow.parquet as pq

    assert pq.ParquetFile(streamed.path).num_row_groups == 4
    pd.testing.assert_frame_equal(dataset.read(whole.path), dataset.read(streamed.path))
    assert dataset.read_metadata(whole.path) == dataset.read_metadata(streamed.path)
    assert streamed.statuses == whole.statuses and sum(streamed.statuses.values()) == 11


def test_a_stale_or_unreadable_shard_never_blocks_a_resume_or_an_extension(tmp_path):
    j = job(tmp_path, n=8)
    collect(j, LocalRuntime(), progress=False)
    rows = dataset.read(j.out)
    # a run killed between its merge and its cleanup left its shards behind, and a broken one
    j.shard_dir.mkdir()
    dataset.write(rows[rows["push_id"] >= 4], j.shard_dir / "shard-0000004-0000007.parquet")
    (j.shard_dir / "shard-0000008-0000011.parquet").write_bytes(b"not parquet")
    collection.check_output(j)
    again = collect(j, LocalRuntime(), progress=False)  # resume: nothing new, no duplicate
    assert again.n_total == 8 and dataset.read(j.out)["push_id"].tolist() == list(range(8))
    j.shard_dir.mkdir()
    dataset.write(rows[rows["push_id"] >= 6], j.shard_dir / "shard-0000006-0000007.parquet")
    more = collect(job(tmp_path, n=12), LocalRuntime(), progress=False)  # extension
    assert more.n_new == 4 and dataset.read(j.out)["push_id"].tolist() == list(range(12))
    pd.testing.assert_frame_equal(dataset.read(j.out)[rows.columns].iloc[:8], rows)


def test_a_second_collect_on_the_same_output_is_refused_and_a_killed_one_leaves_no_lock(tmp_path, capsys):
    out = tmp_path / "d.parquet"
    running = holder(out)
    try:
        code = main(["collect", "--object", "cracker_box", "--n", "3", "--out", str(out), "--quiet"])
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and f"pid {running.pid}" in err and str(out) in err, err
        assert not out.exists() and not out.with_name(out.name + ".shards").exists()  # nothing written
        with pytest.raises(OutputLockedError, match="is being written by pid"), output_lock(out, "the dataset"):
            pass  # what the sweep's data cells take around their collection
    finally:
        running.send_signal(signal.SIGKILL)  # killed, not stopped: the kernel drops its lock
        running.wait()
    assert lock_path(out).exists()  # the name is left behind, the lock is not
    assert main(["collect", "--object", "cracker_box", "--n", "3", "--out", str(out), "--quiet"]) == 0
    assert dataset.read(out)["push_id"].tolist() == [0, 1, 2]
    with output_lock(out, "it"):  # and released after a run
        pass


def test_a_second_sweep_on_the_same_results_is_refused_in_one_line(tmp_path, capsys):
    from components.paths import sweep_dir

    running = holder(sweep_dir("smoke", tmp_path))
    try:
        code = main(["sweep", "smoke", "--backend", "local", "--results-dir", str(tmp_path),
                     "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}", "--set", f"data.dir={tmp_path / 'd'}"])
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1 and "sweep smoke" in err and f"pid {running.pid}" in err, err
        assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "d").exists()  # nothing written
    finally:
        running.kill()
        running.wait()
