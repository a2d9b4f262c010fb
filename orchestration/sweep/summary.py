"""What a sweep did, for the line `activepusher sweep` prints at the end: counted by listening to
the scheduler (a cell done, a cell failed), plus what the driver adds (restarts, store, timing)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from components.records import CellResult
from orchestration.sweep.cells import Cell, PlanSpec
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
    def on_done(self, key: str, result: CellResult) -> None:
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


# ---- what a sweep's planning costs, before it runs (`sweep --dry-run`) ------------------------

# Worker-seconds per planning problem at the paper's budget (3 s anytime SST per plan; replans
# 1 s under ours, 3 s under the authors'), planning and executing together, measured on this
# project's 2-core development machine (one worker per core), by (protocol, closed-loop policy —
# '' for open loop —, task). One place: the dry run's cost and the sweeps' sizing read them here.
SECONDS_PER_PROBLEM_MEASURED = "2026-12-17/18"
SECONDS_PER_PROBLEM: dict[tuple[str, str, str], float] = {
    # `reproduce` at bd4cf33 (2026-12-17, docs/reproduction/planning.csv: planning_time per problem,
    # plus 0.17 s of execution and figures): 1 SST call on the edge, 1.25-1.95 re-solves on the region
    ("authors", "", "push_to_edge"): 3.2,
    ("authors", "", "push_to_region"): 4.9,
    ("simulation", "", "push_to_edge"): 3.2,
    ("simulation", "", "push_to_region"): 3.2,
    # ours: 6-7 replans of 1 s after a 3 s plan (reproduce, closed loop at 100 pushes)
    ("simulation", "every_push", "push_to_edge"): 9.6,
    ("simulation", "every_push", "push_to_region"): 6.3,
    # the authors' closed loop: their open-loop figure above plus one replan (3 s, re-solved) for
    # the plans that end valid and short of the goal, up to ~35 % at 100 pushes (reproduce), rounded
    # up. Beside it, a slice of reproduce-planning (2026-12-18, 10-push models, load 5-7): 3.0 s on
    # the edge (every plan ended invalid, no replan), 10.8 s on the region (one problem re-solved 8
    # times); ours there: 9.3 s and 6.4 s, as above
    ("authors", "authors_once", "push_to_edge"): 4.5,
    ("authors", "authors_once", "push_to_region"): 6.5,
}
MEASURED_TIME_LIMIT = 3.0  # s: the SST budget the figures above were measured at


@dataclass(frozen=True)
class PlanningCost:
    """The planning cells of a sweep: how many problems, the worker-seconds they take (from
    `SECONDS_PER_PROBLEM`, scaled by each cell's SST budget against the measured 3 s) and the
    longest cell's (a cell's problems run one after another on one worker)."""

    cells: int
    problems: int
    seconds: float
    longest_cell: float
    unmeasured: tuple[str, ...] = ()  # (protocol, policy, task) groups with no measured figure

    @property
    def core_hours(self) -> float:
        return self.seconds / 3600

    def wall_seconds(self, cores: int) -> float:
        """A lower bound on the wall time on `cores` workers: the work spread evenly, but never
        shorter than the longest cell (learning before it not counted)."""
        return max(self.seconds / max(cores, 1), self.longest_cell)

    def describe(self, cores: tuple[int, ...]) -> str:
        walls = ", ".join(f"{_hours(self.wall_seconds(n))} on {n} cores" for n in cores)
        line = (f"planning: {self.cells} cells, {self.problems:,} problems, {self.core_hours:,.1f} core-hours "
                f"(seconds per problem measured {SECONDS_PER_PROBLEM_MEASURED}, orchestration/sweep/summary.py); "
                f"wall time at least {walls} (the longest cell: {_hours(self.longest_cell)})")
        if self.unmeasured:
            line += f"; no measured figure for {', '.join(self.unmeasured)}: counted at the time limit"
        return line


def planning_cost(cells: Iterable[Cell]) -> PlanningCost:
    """The cost of the planning cells among `cells`."""
    n_cells = n_problems = 0
    total = longest = 0.0
    missing: set[str] = set()
    for spec in (c.spec for c in cells):
        if not isinstance(spec, PlanSpec):
            continue
        planner = spec.task_config.planner
        key = (spec.protocol, planner.closed_loop_policy if spec.closed_loop else "", spec.task)
        per = SECONDS_PER_PROBLEM.get(key)
        if per is None:
            missing.add("/".join(k or "open" for k in key))
            per = float(planner.time_limit)
        else:
            per *= float(planner.time_limit) / MEASURED_TIME_LIMIT
        seconds = per * spec.problems
        n_cells, n_problems = n_cells + 1, n_problems + spec.problems
        total, longest = total + seconds, max(longest, seconds)
    return PlanningCost(n_cells, n_problems, total, longest, tuple(sorted(missing)))


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 5400 else f"{seconds / 60:.0f} min"
