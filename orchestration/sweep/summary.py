"""What a sweep did, for the line `activepusher sweep` prints at the end: counted by listening to
the scheduler (a cell done, a cell failed), plus what the driver adds (restarts, store, timing)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from orchestration.sweep.timing import SweepTiming


@dataclass
class SweepSummary:
    sweep: str
    total: int
    skipped: int = 0  # finished by an earlier run
    done: int = 0
    failed: int = 0
    seconds: float = 0.0
    restarts: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    experiment_id: str = ""
    parent_run_id: str = ""
    tracking_uri: str = ""
    report_dir: str | None = None
    timing: dict[str, float] = field(default_factory=dict)  # `SweepTiming.summary`: where the time went

    # ---- scheduler listener -------------------------------------------------------------
    def on_done(self, key: str, payload: Any) -> None:
        self.done += 1

    def on_failed(self, key: str, error: str) -> None:
        self.failed += 1
        self.failures.append((key, error))

    def describe(self) -> str:
        lines = [f"sweep {self.sweep}: {self.total} cells — {self.skipped} already finished, {self.done} run now, "
                 f"{self.failed} failed; {self.seconds:.0f} s; {self.restarts} worker restarts"]
        if self.parent_run_id:  # a dry run records nothing
            lines.append(f"MLflow: {self.tracking_uri}  experiment {self.experiment_id}  parent run {self.parent_run_id}")
        if self.timing:
            lines.append(SweepTiming.describe(self.timing))
        for key, err in self.failures:
            lines.append(f"  FAILED {key}: {err.strip().splitlines()[-1] if err.strip() else '?'}")
        if self.report_dir:
            lines.append(f"report: {self.report_dir}/REPORT.md")
        return "\n".join(lines)
