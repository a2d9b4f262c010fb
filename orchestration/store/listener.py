"""What a sweep's scheduler tells those who keep its cells (Ray Tune's `Callback` in spirit): a
cell started, a round of it came in, it was retried, finished, failed or was not run, and the
sweep ended. `SweepListener`'s hooks do nothing, so a listener overrides only what it keeps.

It lives with the store, the lowest layer that listens (the cell folders, the MLflow runs): the
sweep's scheduler calls it and the store subclasses it, and the store never imports the sweep.
Cells are named by key, as the scheduler knows them; a listener that needs more of a cell keeps
the sweep's cells by key. Payloads are typed: a round is `Rounds`, a result `CellResult`, a
reason a string (a traceback, or why a cell could not run)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from components.records import CellResult, RoundRecord
from orchestration.store.runs import RunStatus


@dataclass(frozen=True)
class Rounds:
    """Learning rounds of a running cell: `replayed` when they are an earlier driver's, read back
    from disk (to be logged to the new run, not written again)."""

    records: list[RoundRecord]
    replayed: bool = False


@dataclass(frozen=True)
class SweepEnd:
    """How a sweep's driver stopped: its parent run's status and closing figures (cells done and
    failed, seconds, where the time went). `store_lost` when the tracking store stopped answering:
    nothing more can be recorded there, and the driver's error says why."""

    status: RunStatus
    metrics: Mapping[str, float]
    store_lost: bool = False


class SweepListener:
    """`attempt` counts the starts of a cell whose worker died (0 on its first start). A cell is
    told `on_started` once per start, then rounds, then one of finished, failed or not run; a
    retried cell starts again. A listener that raises in `on_finished` leaves its cell running
    (the scheduler's caller then fails it, or stops)."""

    def on_started(self, key: str, attempt: int) -> None:
        """The cell started (or started again after its worker died)."""

    def on_round(self, key: str, rounds: Rounds) -> None:
        """Learning rounds of the running cell came in."""

    def on_retried(self, key: str, attempt: int, why: str) -> None:
        """Its worker died: it starts again, as `attempt`, after the restart policy's pause."""

    def on_finished(self, key: str, result: CellResult) -> None:
        """The cell is done with `result`."""

    def on_failed(self, key: str, why: str) -> None:
        """The cell failed: it raised, or its worker died too often, or it could not be prepared."""

    def on_not_run(self, key: str, why: str) -> None:
        """The cell never ran and never will (a cell it needs failed, or no worker could start
        for it): a failure to those who keep only outcomes, hence the default."""
        self.on_failed(key, why)

    def on_sweep_end(self, end: SweepEnd) -> None:
        """The driver stopped (finished, failed, interrupted or lost its store)."""
