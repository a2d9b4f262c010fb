"""A sweep's cells on disk: what each finished cell left, and a learning cell's rounds as they
arrive, under results/sweeps/SWEEP/CELL/ (CELL is the key with / as __).

Disk comes before MLflow: a cell's result is written here first, so nothing computed is lost if
the store then fails, and a later driver records it (`stored_result`) without computing it again.
A learning cell's rounds and checkpoints are written as each arrives, so a killed driver resumes
mid-cell. The layout of one cell folder:

    result.json                  identity (key, config hash, config), metrics, step, extras
    <files of the result>        e.g. problems.csv and figures, chosen_indices.json, learning_curve.png
    rounds/config_hash           the config the rounds below belong to (others are removed)
    rounds/roundNNN.json         one learning round (`components.records.RoundRecord`)
    checkpoints/nN.pt            the model after N labelled pushes (`components.learning.models` payload)
    checkpoints/spec.json        the cell's identity beside its checkpoints
    train_indices.json           the labelled pool indices, in labelling order

As a scheduler listener it keeps rounds on `on_round` and results on `on_finished`; subscribe it
before the MLflow recorder, which logs this folder as the run's artifacts.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Protocol

from components.metrics import labelled_count
from components.records import CellResult, RoundRecord
from orchestration.store.listener import Rounds, SweepListener


class RecordedCell(Protocol):
    """What the store needs of a sweep cell (`orchestration.sweep.cells.Cell` has it)."""

    @property
    def key(self) -> str: ...
    @property
    def kind(self) -> str: ...
    @property
    def config(self) -> dict[str, Any]: ...
    @property
    def config_hash(self) -> str: ...
    @property
    def slug(self) -> str: ...


class CellRecords(SweepListener):
    """The folder of one sweep (`components.paths.sweep_dir`) and its cells' records."""

    def __init__(self, root: Path, cells: Mapping[str, RecordedCell]) -> None:
        self.root = root
        self.cells = cells

    def dir(self, cell: RecordedCell) -> Path:
        return self.root / cell.slug

    def clear(self, cell: RecordedCell) -> None:
        """No files of an earlier attempt or config end up in this run."""
        shutil.rmtree(self.dir(cell), ignore_errors=True)

    def keep_copy(self, cell: RecordedCell, path: Path) -> Path:
        """A copy of a file the cell made elsewhere (a data cell's dataset), logged with its folder."""
        d = self.dir(cell)
        d.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, d / path.name)
        return d / path.name

    # ---- results ------------------------------------------------------------------------
    def stored_result(self, cell: RecordedCell) -> CellResult | None:
        """The result an earlier driver wrote for this very config, if any."""
        f = self.dir(cell) / "result.json"
        if not f.is_file():
            return None
        try:
            data = json.loads(f.read_text())
        except ValueError:
            return None
        if data.get("config_hash") != cell.config_hash:
            return None
        return CellResult.from_json(data)

    def write_result(self, cell: RecordedCell, result: CellResult) -> Path:
        d = self.dir(cell)
        d.mkdir(parents=True, exist_ok=True)
        for name, blob in result.files.items():
            p = d / name
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(blob)
        (d / "result.json").write_text(result.to_json(key=cell.key, config_hash=cell.config_hash, config=cell.config))
        return d

    # ---- learning rounds ----------------------------------------------------------------
    def checkpoint(self, cell: RecordedCell, n: int) -> Path:
        return self.dir(cell) / "checkpoints" / f"n{n}.pt"

    def train_indices(self, cell: RecordedCell) -> Path:
        return self.dir(cell) / "train_indices.json"

    def load_rounds(self, cell: RecordedCell, rounds: int) -> list[RoundRecord]:
        """Rounds 0 … `rounds` an earlier driver finished for this very config (hash-checked),
        with their checkpoints, up to the first missing one; another config's leftovers go."""
        d = self.dir(cell) / "rounds"
        stamp = d / "config_hash"
        if not stamp.is_file() or stamp.read_text() != cell.config_hash:
            self.clear(cell)
            return []
        records = []
        for r in range(rounds + 1):
            f = d / f"round{r:03d}.json"
            if not f.is_file():
                break
            rec = RoundRecord.from_dict(json.loads(f.read_text()))
            ck = self.checkpoint(cell, labelled_count(rec))
            if not ck.is_file():
                break
            records.append(rec.with_checkpoint(ck.read_bytes()))
        return records

    def write_rounds(self, cell: RecordedCell, records: list[RoundRecord]) -> None:
        d = self.dir(cell) / "rounds"
        d.mkdir(parents=True, exist_ok=True)
        (d / "config_hash").write_text(cell.config_hash)
        spec = self.dir(cell) / "checkpoints" / "spec.json"  # the resolved spec beside its checkpoints
        spec.parent.mkdir(parents=True, exist_ok=True)
        spec.write_text(json.dumps({"key": cell.key, "config_hash": cell.config_hash, "config": cell.config}, indent=1))
        for rec in records:
            if rec.checkpoint is None:
                raise ValueError(f"{cell.key}: round {rec.round} came without its checkpoint")
            ck = self.checkpoint(cell, labelled_count(rec))
            ck.write_bytes(rec.checkpoint)
            (d / f"round{rec.round:03d}.json").write_text(rec.to_json())

    # ---- scheduler listener -------------------------------------------------------------
    def on_round(self, key: str, rounds: Rounds) -> None:
        if not rounds.replayed:
            self.write_rounds(self.cells[key], rounds.records)

    def on_finished(self, key: str, result: CellResult) -> None:
        self.write_result(self.cells[key], result)
