"""The sweep driver on the in-process backend: the smoke sweep end to end, read back from a
real MLflow store; resume after an interruption without duplicate finished runs; a failing
cell recorded as failed while the others finish; a finished sweep re-run does nothing."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from orchestration.store import tracking as tr
from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    """One dataset for the module: collection is exercised by the first sweep, reused after."""
    return tmp_path_factory.mktemp("datasets")


def _cfg(data_dir: Path, *extra: str):
    return load_sweep("smoke", [f"data.dir={data_dir}", *extra])


def test_smoke_sweep_local_end_to_end(tmp_path: Path, data_dir: Path, check_recorded_sweep, labelled_indices,
                                      live_runs) -> None:
    cfg = _cfg(data_dir)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False)
    assert s.failed == 0 and s.done == s.total
    runs = check_recorded_sweep(uri, cfg)
    # the active-learning cells labelled distinct pool pushes, as many as the schedule says
    for key, idx in labelled_indices(tmp_path, cfg).items():
        assert len(idx) == cfg.learning.sizes()[-1] and len(set(idx)) == len(idx), key
    # BAIT and random chose differently from the same initial batch
    lab = labelled_indices(tmp_path, cfg)
    r, b = lab["learn/cracker_box/residual-random/seed0"], lab["learn/cracker_box/residual-bait/seed0"]
    assert r[: cfg.learning.initial] == b[: cfg.learning.initial] and r != b
    assert (tmp_path / "reports" / "smoke" / "REPORT.md").is_file()
    assert (tmp_path / "reports" / "smoke" / "learning_curve_cracker_box.png").is_file()
    # where the time went: every bucket measured, in the summary line and on the parent run
    t = s.timing
    assert t["cells_per_s"] > 0 and t["time_training_s"] > 0 and t["time_acquisition_s"] > 0
    assert t["time_mlflow_s"] > 0 and t["time_collection_s"] > 0 and t["time_planning_s"] > 0
    assert t["time_collection_s"] + t["time_mlflow_s"] + t["time_waiting_s"] <= s.seconds + 1e-6
    assert "cells/s" in s.describe() and "MLflow" in s.describe()
    parent = MlflowClient(uri).get_run(runs["data/cracker_box"].data.tags["mlflow.parentRunId"])
    assert parent.data.metrics["cells_per_s"] == pytest.approx(t["cells_per_s"])

    # a second run of the finished sweep skips everything and adds no run
    before = len(live_runs(MlflowClient(uri), runs["data/cracker_box"].info.experiment_id))
    s2 = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
    assert (s2.skipped, s2.done, s2.failed) == (s.total, 0, 0)
    assert len(live_runs(MlflowClient(uri), runs["data/cracker_box"].info.experiment_id)) == before


class Interrupt(BaseException):
    """Stands for the driver being killed (Ctrl-C, SIGKILL) mid-sweep."""


def test_resume_after_interrupt_finishes_without_duplicates(tmp_path: Path, data_dir: Path, check_recorded_sweep,
                                                            live_runs) -> None:
    cfg = _cfg(data_dir)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    finished: list[str] = []

    def stop_after_three(event, cell, rt, actor):
        if event == "done":
            finished.append(cell.key)
        if event == "start" and len(finished) >= 3:
            raise Interrupt  # a cell has started (its run is RUNNING) when the driver dies

    with pytest.raises(Interrupt):
        run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, hook=stop_after_three)
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("smoke").experiment_id
    first = {r.data.tags[tr.TAG_CELL_KEY]: r for r in live_runs(client, exp)}
    assert sorted(k for k, r in first.items() if r.info.status == "FINISHED") == sorted(finished)
    assert [r.info.status for r in first.values()].count("RUNNING") == 1

    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False)
    assert s.skipped == 3 and s.done == s.total - 3 and s.failed == 0
    runs = check_recorded_sweep(uri, cfg)
    for key in finished:  # finished cells were not redone
        assert runs[key].info.run_id == first[key].info.run_id
    statuses = sorted(r.info.status for r in live_runs(client, exp))
    assert statuses.count("KILLED") == 1 and statuses.count("FINISHED") == s.total

    # a changed planning setting reruns only the planning cells; their old runs are superseded
    cfg2 = _cfg(data_dir, "planning.problems=2")
    s3 = run_sweep(cfg2, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
    assert (s3.skipped, s3.done, s3.failed) == (4, 2, 0)
    old = [runs[k] for k in runs if k.startswith("plan/")]
    assert all(client.get_run(r.info.run_id).data.tags.get(tr.TAG_SUPERSEDED) for r in old)
    new = {r.data.tags[tr.TAG_CELL_KEY]: r for r in live_runs(client, exp) if r.info.status == "FINISHED"}
    assert len(new) == s.total and all(new[k].data.metrics["problems"] == 2 for k in new if k.startswith("plan/"))


def test_a_failing_cell_is_recorded_and_the_others_finish(tmp_path: Path, data_dir: Path, monkeypatch,
                                                          check_recorded_sweep, live_runs) -> None:
    from orchestration.execution.planners import PlannerActor

    real = PlannerActor.run_plan

    def flaky(self, req):
        if req.sampler == "active":
            raise RuntimeError("planner crashed on purpose")
        return real(self, req)

    monkeypatch.setattr(PlannerActor, "run_plan", flaky)
    cfg = _cfg(data_dir)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False)
    bad = "plan/push_to_edge/active/residual-bait/n12/rep0"
    assert s.failed == 1 and [k for k, _ in s.failures] == [bad] and s.done == s.total - 1, s.failures
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("smoke").experiment_id
    runs = {r.data.tags[tr.TAG_CELL_KEY]: r for r in live_runs(client, exp)}
    assert runs[bad].info.status == "FAILED"
    assert "planner crashed on purpose" in runs[bad].data.tags[tr.TAG_ERROR]
    assert sum(r.info.status == "FINISHED" for r in runs.values()) == s.total - 1
    assert "planner crashed on purpose" in (tmp_path / "reports" / "smoke" / "REPORT.md").read_text()

    monkeypatch.setattr(PlannerActor, "run_plan", real)  # the fault is gone: a rerun redoes only that cell
    s2 = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False)
    assert (s2.skipped, s2.done, s2.failed) == (s.total - 1, 1, 0)
    check_recorded_sweep(uri, cfg)


def test_unreachable_store_fails_before_any_work(tmp_path: Path, data_dir: Path) -> None:
    cfg = _cfg(tmp_path / "never")
    with pytest.raises(tr.TrackingError, match="cannot be reached"):
        run_sweep(cfg, backend="local", tracking_uri="http://127.0.0.1:9", results_dir=tmp_path, progress=False)
    assert not (tmp_path / "never").exists() and not (tmp_path / "sweeps").exists()


def test_results_computed_before_a_store_failure_are_kept_and_recorded_on_rerun(
        tmp_path: Path, data_dir: Path, monkeypatch, check_recorded_sweep) -> None:
    from orchestration.execution.planners import PlannerActor

    cfg = _cfg(data_dir)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    real_log = tr.Tracker.log_artifacts

    def store_down_for_plans(self, run_id, path, artifact_path=None):
        if "plan__" in str(path):
            raise ConnectionError("tracking store went away")
        return real_log(self, run_id, path, artifact_path)

    monkeypatch.setattr(tr.Tracker, "log_artifacts", store_down_for_plans)
    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
    assert s.failed == 2 and all(k.startswith("plan/") for k, _ in s.failures)
    kept = sorted((tmp_path / "sweeps" / "smoke").glob("plan__*/problems.csv"))
    assert len(kept) == 2  # the plans were computed and are on disk

    monkeypatch.setattr(tr.Tracker, "log_artifacts", real_log)
    calls = []
    real_plan = PlannerActor.run_plan
    monkeypatch.setattr(PlannerActor, "run_plan", lambda self, req: calls.append(1) or real_plan(self, req))
    s2 = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False)
    assert (s2.done, s2.failed) == (2, 0) and calls == []  # recorded from disk, not planned again
    check_recorded_sweep(uri, cfg)


def test_driver_killed_mid_cell_resumes_from_its_last_round(tmp_path: Path, data_dir: Path,
                                                            check_recorded_sweep_without_report,
                                                            labelled_indices) -> None:
    """SIGKILL the `activepusher sweep` process once a learning cell has recorded a round on disk
    (and before MLflow has it); the same command then finishes the sweep, continuing that cell
    after its recorded rounds, and the labels equal those of an uninterrupted run."""
    import os
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    sets = ["learning.rounds=3", "planning.enabled=false", "learning.strategies=[bait]"]
    cfg = _cfg(data_dir, *sets)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    args = ["sweep", "smoke", "--backend", "local", "--tracking-uri", uri, "--results-dir", str(tmp_path),
            "--no-report", "--set", f"data.dir={data_dir}"]
    for x in sets:
        args += ["--set", x]
    cmd = [sys.executable, "-m", "orchestration.cli.main", *args]
    rounds = tmp_path / "sweeps" / "smoke" / "learn__cracker_box__residual-bait__seed0" / "rounds"
    # the same command, which stops (waits to be killed) right after round 1 is on disk: the test
    # kills it in that state, whatever the speed of the machine
    marker = tmp_path / "round1-recorded"
    stop_after_round_1 = textwrap.dedent(f"""
        import sys, time
        from pathlib import Path
        from orchestration.cli.main import main
        from orchestration.store.cell_records import CellRecords
        write = CellRecords.write_rounds
        def write_then_wait(self, cell, records):
            write(self, cell, records)
            if any(r.round == 1 for r in records):
                Path({str(marker)!r}).write_text("")
                time.sleep(600)
        CellRecords.write_rounds = write_then_wait
        sys.exit(main(sys.argv[1:]))
        """)
    proc = subprocess.Popen([sys.executable, "-c", stop_after_round_1, *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while not marker.exists():
        assert proc.poll() is None, "the sweep ended before it could be killed"
        assert time.time() < deadline
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert sorted(p.name for p in rounds.glob("round*.json")) == ["round000.json", "round001.json"]

    assert subprocess.run(cmd, capture_output=True, timeout=300).returncode == 0
    runs = check_recorded_sweep_without_report(uri, cfg)
    idx = labelled_indices(tmp_path, cfg)["learn/cracker_box/residual-bait/seed0"]
    # the uninterrupted reference, in this process
    ref_dir = tmp_path / "ref"
    s = run_sweep(cfg, backend="local", tracking_uri=f"sqlite:///{ref_dir / 'mlflow.db'}", results_dir=ref_dir,
                  progress=False, report=False)
    assert s.failed == 0
    assert idx == labelled_indices(ref_dir, cfg)["learn/cracker_box/residual-bait/seed0"]
    hist = MlflowClient(uri).get_metric_history(runs["learn/cracker_box/residual-bait/seed0"].info.run_id, "test_se2")
    assert sorted(m.step for m in hist) == cfg.learning.sizes()  # every round logged once to the finished run


def _rounds_on_disk(results: Path, cfg, key: str) -> list[dict]:
    from orchestration.sweep.cells import expand

    cell = next(c for c in expand(cfg) if c.key == key)
    return [json.loads(p.read_text()) for p in sorted((results / "sweeps" / cfg.name / cell.slug / "rounds").glob("round*.json"))]


def test_seeds_learn_as_one_group_and_its_lost_worker_is_a_fault_of_each(tmp_path: Path, data_dir: Path,
                                                                         reference_learning) -> None:
    """Learning cells that differ only in their seed run as one group on one learner, each round's
    fits one batched network: every cell's rounds are still its own run's (`learning.run` in this
    process) bit for bit, and each says how many were fitted together. The learner killed as the
    group starts costs each of its three cells one fault, and the group is redone."""
    cfg = _cfg(data_dir, "learning.seeds=[0,1,2]", "learning.strategies=[bait]", "planning.enabled=false")
    killed: list[str] = []

    def kill_the_first_learner(event, cell, rt, actor):
        if event == "start" and cell.kind == "learn" and not killed:
            rt.kill(actor)
            killed.append(cell.key)

    s = run_sweep(cfg, backend="local", tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}", results_dir=tmp_path,
                  progress=False, report=False, hook=kill_the_first_learner)
    assert s.failed == 0 and s.done == s.total and s.restarts == 3 and killed, s.describe()
    refs = reference_learning(cfg)
    for key, ref in refs.items():
        got = _rounds_on_disk(tmp_path, cfg, key)
        assert [r["labelled"] for r in got] == [r["labelled"] for r in ref], key
        assert [r["train_loss"] for r in got] == [r["train_loss"] for r in ref], key  # fits run on one thread
        # the test error is a prediction on this process's torch threads, the learner's on one
        assert [r["test_se2"] for r in got] == pytest.approx([r["test_se2"] for r in ref], rel=1e-6), key
        assert [r["fitted_together"] for r in got] == [3] * len(ref), key


def test_seeds_per_fit_caps_a_learning_group(tmp_path: Path, data_dir: Path, monkeypatch) -> None:
    from orchestration.execution.pool import LEARNER, WorkerPool

    cfg = _cfg(data_dir, "learning.seeds=[0,1,2,3,4]", "learning.strategies=[bait]", "planning.enabled=false",
               "resources.seeds_per_fit=2")
    wanted: list[dict[str, int]] = []
    real = WorkerPool.prestart
    monkeypatch.setattr(WorkerPool, "prestart", lambda pool, w: (wanted.append(dict(w)), real(pool, w))[1])
    s = run_sweep(cfg, backend="local", tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}", results_dir=tmp_path,
                  progress=False, report=False)
    assert s.failed == 0, s.describe()
    sizes = [_rounds_on_disk(tmp_path, cfg, f"learn/cracker_box/residual-bait/seed{i}")[-1]["fitted_together"]
             for i in range(5)]
    assert sorted(sizes) == [1, 2, 2, 2, 2]
    # the workers asked for ahead: the physics baseline's and one per group of two of the five seeds
    assert max(w[LEARNER] for w in wanted) == 1 + 3


def test_bench_learning_runs_the_learning_cells_alone_and_grouped_to_the_same_rounds(data_dir: Path, capsys) -> None:
    from orchestration.cli.main import main

    assert main(["bench", "learning", "smoke", "--backend", "local", "--json", "--set", f"data.dir={data_dir}",
                 "--set", "learning.seeds=[0,1]"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["cells"], res["rounds"], res["rounds_identical"]) == (4, 12, 12)
    assert res["alone_training_s"] > 0 and res["grouped_training_s"] > 0 and res["training_ratio"] > 0


def _no_cpu_yet(n: float):
    """`LocalRuntime.start_running` as on a cluster that still counts a lost node's CPUs: the first
    `n` starts find no CPU (NoCapacityError, as Ray's runtime raises it), the later ones run."""
    from orchestration.execution.runtime import LocalRuntime, NoCapacityError

    real, calls = LocalRuntime.start_running, [0]

    def start_running(rt, cls, *args, **kwargs):
        calls[0] += 1
        if calls[0] <= n:
            raise NoCapacityError(f"no CPU for a new {cls.__name__}")
        return real(rt, cls, *args, **kwargs)

    return start_running


def test_ready_cells_that_find_no_cpu_wait_for_one_instead_of_failing(tmp_path: Path, data_dir: Path, monkeypatch,
                                                                      capsys) -> None:
    """The cluster test's flake: after a node loss, the only ready cell found no CPU while none of
    the sweep's work ran, and the driver failed it (and its plans) at once."""
    from orchestration.execution.runtime import LocalRuntime
    from orchestration.sweep import dispatch

    monkeypatch.setattr(dispatch, "CPU_POLL_S", 0.01)
    monkeypatch.setattr(LocalRuntime, "start_running", _no_cpu_yet(3))
    cfg = _cfg(data_dir, "learning.seeds=[0]", "learning.strategies=[bait]")
    s = run_sweep(cfg, backend="local", tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}", results_dir=tmp_path,
                  progress=False, report=False)
    assert s.failed == 0 and s.done == s.total, s.describe()
    assert capsys.readouterr().err.count("no CPU for a worker") == 1  # said once, not per look


def test_ready_cells_fail_naming_the_missing_cpu_once_the_wait_is_over(tmp_path: Path, data_dir: Path,
                                                                       monkeypatch) -> None:
    from orchestration.execution import restart
    from orchestration.execution.runtime import LocalRuntime
    from orchestration.sweep import dispatch

    monkeypatch.setattr(dispatch, "CPU_POLL_S", 0.01)
    monkeypatch.setattr(restart, "DEFAULT_POLICY", restart.RestartPolicy(capacity_wait_s=0.2))
    monkeypatch.setattr(LocalRuntime, "start_running", _no_cpu_yet(float("inf")))
    cfg = _cfg(data_dir, "learning.seeds=[0]", "learning.strategies=[bait]")
    s = run_sweep(cfg, backend="local", tracking_uri=f"sqlite:///{tmp_path / 'mlflow.db'}", results_dir=tmp_path,
                  progress=False, report=False)
    errors = dict(s.failures)
    assert s.done == 1 and s.failed == s.total - 1, s.describe()  # the dataset; nothing else could start
    learn = "learn/cracker_box/residual-bait/seed0"
    assert errors[learn].startswith("not run: no CPU for a worker within 0 s (the cluster has 1 CPUs"), errors
    assert all(f"the cell it needs failed ({learn})" in e for k, e in errors.items() if k.startswith("plan/"))


def test_a_sweep_logged_to_a_pipe_reads_as_plain_lines(tmp_path: Path, data_dir: Path) -> None:
    """Output that is not a terminal (a job's log, `make run > log 2>&1`): one line per cell started
    and finished and a progress line now and then, never tqdm's carriage-return frames; MLflow's
    INFO lines about its new store are not there. The progress interval is 0 here (a progress line at
    every event): a sweep this small may end within any longer interval, on a quiet machine."""
    import os
    import subprocess
    import sys

    from orchestration.sweep.cells import expand
    from orchestration.sweep.progress import LOG_EVERY_ENV

    small = ["planning.enabled=false", "learning.strategies=[random]"]  # a data, a baseline and a learning cell
    cfg = _cfg(data_dir, *small)
    log = subprocess.run([sys.executable, "-m", "orchestration.cli.main", "sweep", "smoke", "--backend", "local",
                          "--set", f"data.dir={data_dir}", *(a for o in small for a in ("--set", o)),
                          "--results-dir", str(tmp_path), "--no-report"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env={**os.environ, LOG_EVERY_ENV: "0"},
                         timeout=500)
    text = log.stdout.decode()
    assert log.returncode == 0, text[-3000:]
    lines = text.splitlines()
    assert "\r" not in text and "\x1b" not in text, text[:3000]
    keys = [c.key for c in expand(cfg)]
    for key in keys:
        assert sum(ln.endswith(f"started {key}") for ln in lines) == 1, (key, text)
        assert sum(f"finished {key} (" in ln for ln in lines) == 1, (key, text)
    assert any(f" of {len(keys)}" in ln and "started" not in ln and "finished" not in ln for ln in lines), text
    assert "INFO mlflow" not in text and "database tables" not in text, text
    assert max(map(len, lines)) < 500 and len(text) < 400 * (2 * len(keys) + 10), text  # bounded, one event a line
