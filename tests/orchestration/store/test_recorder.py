"""The cells' MLflow runs as the recorder keeps them, against a real sqlite store: a resumed
driver finds what an earlier one finished (and closes what it left running), and fetches a
finished cell's artifact when its folder is not on this machine."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from components.records import CellResult
from orchestration.store import tracking as tr
from orchestration.store.cell_records import CellRecords
from orchestration.store.recorder import MlflowRecorder, ParentRun
from orchestration.store.runs import RunStatus


@dataclass(frozen=True)
class _Cell:
    key: str
    kind: str = "data"
    config_hash: str = "abc123"

    @property
    def config(self) -> dict[str, Any]:
        return {"object": "mug"}

    @property
    def slug(self) -> str:
        return self.key.replace("/", "__")


def _recorder(tracker: tr.Tracker, root: Path, cells: dict[str, _Cell]) -> MlflowRecorder:
    root.mkdir(parents=True, exist_ok=True)
    (root / "sweep.yaml").write_text("name: s1\n")
    parent = ParentRun(tracker, "s1", {}, {}, root / "sweep.yaml")
    return MlflowRecorder(tracker, parent, cells, CellRecords(root, cells))


def test_a_resumed_driver_fetches_what_another_machine_recorded(tracker: tr.Tracker, tmp_path: Path) -> None:
    cells = {"data/mug": _Cell("data/mug"), "data/box": _Cell("data/box")}
    first = _recorder(tracker, tmp_path / "machine-a", cells)
    first.records.write_result(cells["data/mug"], CellResult({"pushes": 3.0}, files={"mug.parquet": b"rows"}))
    first.on_started("data/mug", 0)
    first.on_finished("data/mug", CellResult({"pushes": 3.0}))
    first.on_started("data/box", 0)  # the driver is killed here: its run stays RUNNING

    later = _recorder(tracker, tmp_path / "machine-b", cells)  # another folder: none of the first one's files
    assert later.resume() == {"data/mug": first.done["data/mug"]}
    box = tracker.cell_runs(later.experiment_id, later.parent_id)["data/box"]
    assert [r.status for r in box] == [RunStatus.KILLED]
    dest = tmp_path / "machine-b" / "data" / "mug.parquet"
    assert later.fetch("data/mug", "mug.parquet", dest) == dest and dest.read_bytes() == b"rows"
