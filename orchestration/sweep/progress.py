"""The sweep's one progress line (tqdm): cells finished of all, what runs and failed, and what
the running work is at (a learning cell's round, a dataset's collection). It listens to the
scheduler; the driver tells it about collection, which runs outside the scheduler's cells."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tqdm import tqdm

from orchestration.store.cell_records import Rounds
from orchestration.sweep.cells import Cell
from orchestration.sweep.scheduler import CellState, Scheduler


class ProgressLine:
    def __init__(self, sched: Scheduler, cells: Mapping[str, Cell], desc: str, enabled: bool = True):
        self.sched, self.cells = sched, cells
        self.bar = tqdm(total=len(cells), initial=sched.count(CellState.DONE), desc=desc, unit="cell",
                        disable=not enabled, smoothing=0.05)

    def show(self, detail: str = "") -> None:
        s = self.sched
        counts = (f"done {s.count(CellState.DONE)} running {s.count(CellState.RUNNING)} "
                  f"failed {s.count(CellState.FAILED)}")
        self.bar.set_postfix_str(f"{counts} | {detail}" if detail else counts)

    def collecting(self, obj: str, pushes: int, of: int, rate: float) -> None:
        self.show(f"collecting {obj}: {pushes}/{of} new pushes, {rate:.0f}/s")

    def close(self) -> None:
        self.bar.close()

    # ---- scheduler listener -------------------------------------------------------------
    def on_start(self, key: str, attempt: int) -> None:
        self.show()

    def on_progress(self, key: str, payload: Any) -> None:
        if isinstance(payload, Rounds) and payload.records:
            self.show(f"{key} round {payload.records[-1]['round']}/{self.cells[key].config['learning']['rounds']}")

    def on_done(self, key: str, payload: Any) -> None:
        self.bar.update(1)
        self.show()

    def on_failed(self, key: str, error: str) -> None:
        self.bar.update(1)
        self.show()
