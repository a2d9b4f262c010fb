"""The sweep's progress: cells finished of all, what runs and failed, and what the running work is
at (a learning cell's round, a dataset's collection). It listens to the scheduler; the driver
tells it about collection, which runs outside the scheduler's cells.

On a terminal it is one tqdm line, redrawn in place. Anywhere else (a job's log, `make run > log
2>&1`, `ray job submit`) redrawing in place piles every frame onto one line of carriage returns,
so there it writes plain lines instead: one per cell started, finished or failed (a retry is the
worker pool's own line), and the progress at most every `ACTIVEPUSHER_LOG_EVERY_S` seconds."""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Mapping
from typing import IO

from tqdm import tqdm

from components.errors import UserError
from components.records import CellResult
from orchestration.store.listener import Rounds, SweepEnd, SweepListener
from orchestration.sweep.cells import Cell
from orchestration.sweep.scheduler import CellState, Scheduler
from orchestration.sweep.work import learn_spec

LOG_EVERY_ENV = "ACTIVEPUSHER_LOG_EVERY_S"
LOG_EVERY_S = 30.0  # seconds between progress lines in a log (events are written as they happen)


class LogEveryError(UserError):
    """ACTIVEPUSHER_LOG_EVERY_S is not a number of seconds the progress line can wait."""


def log_every() -> float:
    """Seconds between progress lines in a log (the sweep's and the collect command's): the
    variable's value, 0 for every line; unset or empty (`VAR= cmd` in a shell or a job template
    that leaves it blank both mean "not set") the default. Anything else is refused rather than
    replaced by the default: a mistyped value would otherwise change the log without a word, and
    a negative, infinite or nan one would write every line or none."""
    text = os.environ.get(LOG_EVERY_ENV, "").strip()
    if not text:
        return LOG_EVERY_S
    try:
        seconds = float(text)
    except ValueError:
        seconds = math.nan
    if not (math.isfinite(seconds) and seconds >= 0):
        raise LogEveryError(f"{LOG_EVERY_ENV}={os.environ[LOG_EVERY_ENV]!r} is not a number of seconds "
                            "(a finite number >= 0; 0 writes every progress line)")
    return seconds


class ProgressLine(SweepListener):
    def __init__(self, sched: Scheduler, cells: Mapping[str, Cell], desc: str, enabled: bool = True,
                 stream: IO[str] | None = None) -> None:
        self.sched, self.cells, self.desc = sched, cells, desc
        self.stream = stream or sys.stderr
        terminal = enabled and self.stream.isatty()
        self.log = enabled and not terminal  # plain lines instead of a redrawn bar
        self.every, self.last = log_every(), time.monotonic()
        self.bar = tqdm(total=len(cells), initial=sched.count(CellState.DONE), desc=desc, unit="cell",
                        disable=not terminal, smoothing=0.05, file=self.stream)

    def _counts(self) -> str:
        s = self.sched
        return (f"done {s.count(CellState.DONE)} running {s.count(CellState.RUNNING)} "
                f"failed {s.count(CellState.FAILED)}")

    def _say(self, text: str) -> None:
        print(f"{time.strftime('%H:%M:%S')} {self.desc}: {text}", file=self.stream, flush=True)

    def show(self, detail: str = "") -> None:
        counts = self._counts()
        if not self.log:
            self.bar.set_postfix_str(f"{counts} | {detail}" if detail else counts)
        elif time.monotonic() - self.last >= self.every:
            self.last = time.monotonic()
            self._say(f"{counts} of {len(self.cells)}" + (f" | {detail}" if detail else ""))

    def collecting(self, obj: str, pushes: int, of: int, rate: float) -> None:
        self.show(f"collecting {obj}: {pushes}/{of} new pushes, {rate:.0f}/s")

    # ---- scheduler listener -------------------------------------------------------------
    def on_started(self, key: str, attempt: int) -> None:
        if self.log:
            self._say(f"started {key}" + (f" (attempt {attempt + 1})" if attempt else ""))
        self.show()

    def on_round(self, key: str, rounds: Rounds) -> None:
        if rounds.records:
            self.show(f"{key} round {rounds.records[-1].round}/{learn_spec(self.cells[key]).learning.rounds}")

    def on_finished(self, key: str, result: CellResult) -> None:
        self.bar.update(1)
        if self.log:
            self._say(f"finished {key} ({self._counts()} of {len(self.cells)})")
        self.show()

    def on_failed(self, key: str, why: str) -> None:
        self.bar.update(1)
        if self.log:
            lines = why.strip().splitlines()
            self._say(f"FAILED {key}: {lines[-1] if lines else '?'}")
        self.show()

    def on_sweep_end(self, end: SweepEnd) -> None:
        self.bar.close()
