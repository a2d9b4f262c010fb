"""The sweep's parent run as a listener, against a real sqlite MLflow store: the scheduler's end
of the sweep closes it with the sweep's status and figures, a resumed sweep reopens the same
run, and a lost store leaves it as it was."""

from __future__ import annotations

from pathlib import Path

from components.records import CellResult
from orchestration.store import tracking as tr
from orchestration.store.listener import SweepEnd
from orchestration.store.recorder import ParentRun
from orchestration.store.runs import RunStatus
from orchestration.sweep.scheduler import Scheduler


def _open(tracker: tr.Tracker, tmp_path: Path) -> ParentRun:
    config = tmp_path / "sweep.yaml"
    config.write_text("name: s1\n")
    return ParentRun(tracker, "s1", {"objects": "['mug']"}, {"activepusher.backend": "local"}, config)


def test_the_end_of_the_sweep_closes_the_parent_run_with_its_status_and_figures(tracker: tr.Tracker,
                                                                               tmp_path: Path) -> None:
    parent = _open(tracker, tmp_path)
    sched = Scheduler({"data/mug": []}, listeners=[parent])
    sched.start("data/mug")
    sched.finish("data/mug", CellResult({"pushes": 10.0}))
    sched.end(SweepEnd(RunStatus.FAILED, {"cells_done": 1, "sweep_seconds": 2.5}))

    run = tracker.client.get_run(parent.run_id)
    assert run.info.status == RunStatus.FAILED
    assert run.data.metrics == {"cells_done": 1.0, "sweep_seconds": 2.5}
    assert run.data.params["objects"] == "['mug']"
    assert run.data.tags["activepusher.backend"] == "local"
    assert [a.path for a in tracker.client.list_artifacts(parent.run_id)] == ["sweep.yaml"]

    again = _open(tracker, tmp_path)  # the same command again: the same parent, running again
    assert (again.experiment_id, again.run_id) == (parent.experiment_id, parent.run_id)
    assert tracker.client.get_run(parent.run_id).info.status == RunStatus.RUNNING


def test_a_lost_store_records_nothing_more_on_the_parent_run(tracker: tr.Tracker, tmp_path: Path) -> None:
    parent = _open(tracker, tmp_path)
    parent.on_sweep_end(SweepEnd(RunStatus.KILLED, {"cells_done": 0}, store_lost=True))
    run = tracker.client.get_run(parent.run_id)
    assert run.info.status == RunStatus.RUNNING and run.data.metrics == {}
