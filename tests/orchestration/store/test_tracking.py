"""The MLflow layer against a real sqlite store: experiments, nested runs, batched stepped
metrics, params, failure records, resume bookkeeping, and clear errors for unusable stores."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from components import paths
from orchestration.store import tracking as tr


def test_parent_and_child_runs_roundtrip(tracker: tr.Tracker, tmp_path: Path) -> None:
    exp = tracker.experiment("s1")
    assert tracker.experiment("s1") == exp  # idempotent
    parent = tracker.parent_run(exp, "s1", {"objects": "['mug']"})
    assert tracker.parent_run(exp, "s1", {}) == parent  # resume reopens the same parent
    run = tracker.start_cell(exp, parent, "learn/mug/mlp-random/seed0", "learn", "abc123",
                             {f"p{i}": i for i in range(250)})  # more params than one log_batch takes
    tracker.log(run, [("test_se2", 0.1 / n, n) for n in (10, 20, 30)] +
                [(f"m{i}", float(i), 0) for i in range(1500)])  # more metrics than one log_batch takes
    art = tmp_path / "a.txt"
    art.write_text("hello")
    tracker.log_artifacts(run, art, "files")
    tracker.finish(run)

    c = tracker.client
    r = c.get_run(run)
    assert r.info.status == "FINISHED"
    assert r.data.tags[tr.TAG_PARENT] == parent
    assert r.data.tags[tr.TAG_CELL_KEY] == "learn/mug/mlp-random/seed0"
    assert r.data.tags[tr.TAG_CONFIG_HASH] == "abc123"
    assert len(r.data.params) == 250 and r.data.params["p249"] == "249"
    assert tracker.metric_history(run, "test_se2") == [(10, 0.01), (20, 0.005), (30, 0.1 / 30)]
    assert len(r.data.metrics) == 1501
    assert [f.path for f in c.list_artifacts(run, "files")] == ["files/a.txt"]
    # artifacts live under the store's folder, never relative to the current directory
    loc = Path(c.get_experiment(exp).artifact_location.removeprefix("file://"))
    assert loc == (tmp_path / "mlartifacts" / "s1")
    assert (loc / run / "artifacts" / "files" / "a.txt").read_text() == "hello"


def test_failed_cell_keeps_error_and_resume_sees_it(tracker: tr.Tracker) -> None:
    exp = tracker.experiment("s2")
    parent = tracker.parent_run(exp, "s2", {})
    a = tracker.start_cell(exp, parent, "k/a", "learn", "h1", {})
    tracker.finish(a, "FAILED", error="Traceback ...\nValueError: boom")
    b = tracker.start_cell(exp, parent, "k/a", "learn", "h1", {})
    tracker.finish(b)
    other = tracker.start_cell(exp, parent, "k/b", "plan", "h2", {})  # left RUNNING, as after a crash
    runs = tracker.cell_runs(exp, parent)
    assert [x.status for x in runs["k/a"]] == ["FAILED", "FINISHED"]
    assert [x.run_id for x in runs["k/b"]] == [other] and runs["k/b"][0].status == "RUNNING"
    assert "ValueError: boom" in tracker.client.get_run(a).data.tags[tr.TAG_ERROR]
    tracker.mark_superseded(a, b)
    assert [x.run_id for x in tracker.cell_runs(exp, parent)["k/a"]] == [b]


def test_unreachable_server_is_a_clear_error_before_work(free_port) -> None:
    t = tr.Tracker(f"http://127.0.0.1:{free_port()}")
    with pytest.raises(tr.TrackingError, match="cannot be reached"):
        t.check(timeout_s=2)


def test_unwritable_store_folder_is_a_clear_error(tmp_path: Path) -> None:
    # a regular file where the store's folder should be: no folder can be made there, even as root
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    with pytest.raises(tr.TrackingError, match="not writable"):
        tr.Tracker(f"sqlite:///{blocker / 'sub' / 'mlflow.db'}").check()


def test_default_store_is_under_results() -> None:
    env = os.environ.pop("MLFLOW_TRACKING_URI", None)
    try:
        t = tr.Tracker()
        assert t.uri == f"sqlite:///{paths.MLFLOW_DB}" and paths.MLFLOW_DB.parent == paths.RESULTS_DIR
        assert t.artifact_root == paths.MLFLOW_ARTIFACTS
    finally:
        if env is not None:
            os.environ["MLFLOW_TRACKING_URI"] = env


def test_ui_command_serves_the_projects_store_on_localhost_only() -> None:
    from orchestration.cli.commands.ui import command

    cmd = command(None, 5123)
    assert cmd[cmd.index("--host") + 1] == "127.0.0.1" and cmd[cmd.index("--port") + 1] == "5123"
    assert cmd[cmd.index("--backend-store-uri") + 1] == tr.Tracker().uri
    assert cmd[cmd.index("--artifacts-destination") + 1] == str(paths.MLFLOW_ARTIFACTS)


def test_ui_serves_the_store_on_localhost(tmp_path: Path, alive_in_group, free_port, port_is_free, server_group,
                                          wait_healthy) -> None:
    """`activepusher ui` serves the project's store on 127.0.0.1; the Tracker can use it as a server;
    SIGTERM to the command stops the whole server (every process of its group): the port is free."""
    import subprocess
    import sys

    store = tr.Tracker(f"sqlite:///{tmp_path / 'mlflow.db'}")
    store.check()
    exp = store.experiment("served")
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "orchestration.cli.main", "ui", "--port", str(port),
                             "--tracking-uri", store.uri], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    stopped = False
    try:
        url = f"http://127.0.0.1:{port}"
        wait_healthy(url, proc)
        remote = tr.Tracker(url)
        remote.check()
        assert remote.client.get_experiment_by_name("served").experiment_id == exp
        server = server_group(proc.pid)
        assert server, "the MLflow server runs in a process group of its own"
        proc.terminate()  # SIGTERM to `activepusher ui` only, as a service manager would send it
        assert proc.wait(timeout=30) == 0
        stopped = True
        assert port_is_free(port), f"port {port} still held after `activepusher ui` got SIGTERM"
        assert not alive_in_group(server), "server processes left running"
    finally:
        if not stopped:
            server = server_group(proc.pid)
            for g in {proc.pid, server} - {None}:
                os.killpg(g, 9)
            proc.wait(timeout=30)


def test_the_ui_server_dies_with_the_command_even_on_sigkill(tmp_path: Path, alive_in_group, free_port, port_is_free,
                                                            server_group, wait_healthy) -> None:
    """SIGKILL of `activepusher ui` (which it cannot pass on): the MLflow server it started still
    goes, every process of its group, within seconds; the port is free again."""
    import signal
    import subprocess
    import sys
    import time

    tr.Tracker(f"sqlite:///{tmp_path / 'mlflow.db'}").check()
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "orchestration.cli.main", "ui", "--port", str(port),
                             "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    server = None
    try:
        wait_healthy(f"http://127.0.0.1:{port}", proc)
        server = server_group(proc.pid)
        assert server, "the MLflow server runs in a process group of its own"
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=30) == -signal.SIGKILL
        deadline = time.monotonic() + 30
        while alive_in_group(server) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not alive_in_group(server), "server processes outlived `activepusher ui`"
        assert port_is_free(port), f"port {port} still held after `activepusher ui` was killed"
    finally:
        for g in {proc.pid, server} - {None}:
            try:
                os.killpg(g, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait(timeout=30)


def test_artifact_downloads_draw_no_progress_bar(tracker: tr.Tracker, tmp_path: Path, capfd) -> None:
    """A resumed sweep and the report download artifacts; MLflow's tqdm bar for each would put
    carriage-return frames into a sweep's log."""
    exp = tracker.experiment("s1")
    run = tracker.start_cell(exp, tracker.parent_run(exp, "s1", {}), "data/mug", "data", "abc123", {})
    art = tmp_path / "a.txt"
    art.write_text("hello")
    tracker.log_artifacts(run, art, "files")
    capfd.readouterr()
    got = tracker.download_artifact(run, "files/a.txt", tmp_path)
    assert got.read_text() == "hello"
    err = capfd.readouterr().err
    assert "Downloading artifacts" not in err and "\r" not in err, err


def test_the_tracker_finds_experiments_sweep_runs_and_artifacts_without_creating_any(tracker: tr.Tracker,
                                                                                     tmp_path: Path) -> None:
    """What the report and a resumed sweep ask of the store, through the Tracker: an experiment
    by name (a missing one is not made), the sweep's parent run, a run's artifacts listed and
    downloaded into a folder that does not exist yet."""
    assert tracker.find_experiment("s1") is None
    assert tracker.experiment_names() == ["Default"]  # looking did not create it
    exp = tracker.experiment("s1")
    assert tracker.find_experiment("s1") == exp and "s1" in tracker.experiment_names()
    assert tracker.sweep_run(exp) is None
    parent = tracker.parent_run(exp, "s1", {})
    run = tracker.start_cell(exp, parent, "data/mug", "data", "abc123", {})
    assert tracker.sweep_run(exp) == parent  # the parent, never a cell's run
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "problems.csv").write_text("problem\n0\n")
    (tmp_path / "out" / "figs").mkdir()
    (tmp_path / "out" / "figs" / "f.png").write_bytes(b"png")
    tracker.log_artifacts(run, tmp_path / "out")
    assert sorted(tracker.list_artifacts(run)) == ["figs", "problems.csv"]
    assert tracker.list_artifacts(run, "figs") == ["figs/f.png"]
    got = tracker.download_artifact(run, "figs/f.png", tmp_path / "new" / "folder")
    assert got.is_relative_to(tmp_path / "new" / "folder") and got.read_bytes() == b"png"
