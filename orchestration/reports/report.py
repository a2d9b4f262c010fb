"""Tables and figures from a sweep's finished runs, read back from the MLflow store.

The report is built only from what the store holds (params, stepped metrics), so it can be
regenerated at any time, for any sweep in the store, without re-running anything:
- learning curves per object: mean ± std over seeds of the test SE(2) error against the
  number of labelled pushes, one line per model × strategy, the analytical model as a line;
- data efficiency: the share of MLP-random's final budget that residual-BAIT needs to reach
  MLP-random's final error (the paper reports 55 % on average), read as the paper reads its
  plots: the first measured size that reaches it; "not reached" is shown as > 100 %, never
  dropped; the figure interpolated between measured sizes is kept beside it, labelled;
- planning: success rate, plan failures (no exact plan) apart from execution failures, both
  tracking errors, per task, loop, plan-failure protocol, sampler, model and data size;
- path-length change of active against uniform sampling (the paper: +9–13 %); path length is
  measured in the planner's SE(2) metric (`PlannerConfig.metric_rotation_weight`, default 0.5);
- the per-problem table (`planning_problems.csv`: every planning run's problems, one row each)
  and the paired statistics computed from it alone (`paired_claims.csv`,
  `orchestration.reports.paired`), pooled and broken down by task, data size, model seed and
  model;
- planning figures per metric (success, both path lengths, both tracking errors): a panel per
  task × protocol × loop, the paper's three configurations as lines with 95 % bands over
  problems; the paper's closed-loop figure beside HACMan's curves (`hacman_curves.csv`);
- the reproduction table: each claim of the paper, its figure, ours, whether it holds, and the
  interval verdicts (`orchestration.reports.reproduction`);
- REPORT.md with the tables. `write_report` returns the files it wrote.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from components import paths
from orchestration.reports import hacman, paired
from orchestration.reports.analysis import (
    cell_curves,
    data_efficiency,
    learning_summary,
    mean_share,
    path_length_change,
    planning_curves,
    planning_summary,
    share_label,
)
from orchestration.reports.figures import (
    PLANNING_FIGURES,
    plot_closed_loop,
    plot_data_efficiency,
    plot_learning_curves,
    plot_planning,
)
from orchestration.reports.reproduction import reproduction_table
from orchestration.reports.runs import collect
from orchestration.store import tracking as tr


def _table(df: pd.DataFrame, floatfmt: str = ".4f") -> str:
    if df.empty:
        return "_(no finished runs)_\n"
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        cells = []
        for c in cols:
            v = row[c]
            if isinstance(v, (float, np.floating)):
                cells.append("—" if math.isnan(v) else format(v, floatfmt))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _figure(title: str, name: str, run_id: str | None) -> str:
    """A figure in REPORT.md, with the MLflow run (and artifact path) that holds it."""
    where = f"\n*MLflow run `{run_id}`, artifact `report/{name}`*\n" if run_id else ""
    return f"\n![{title}]({name})\n{where}"


def _paired_section(problems: pd.DataFrame, claims: pd.DataFrame) -> str:
    """REPORT.md's paired statistics: how to redo them, then each claim pooled and broken down."""
    head = "\n## Paired statistics, per problem\n\n"
    if problems.empty or claims.empty:
        return head + f"_{paired.NO_PAIRING}_: this sweep's planning runs recorded no problems that pair " \
                      "(task, protocol, model, model seed, data size, closed-loop policy, problem, repetition).\n"
    goal = problems[paired.normalised(problems)["start_in_goal"]] if "start_in_goal" in problems else problems[:0]
    text = (head + f"From `{PROBLEMS_FILE}` alone ({len(problems)} rows, one per problem planned by a configuration; "
            f"{len(goal)} of them start in the goal and are left out of the success verdicts, counted beside them): "
            "`paired.planning_claims(pd.read_csv("
            f"'{PROBLEMS_FILE}'))` gives this table again (`{CLAIMS_FILE}`; bootstrap seed "
            f"{paired.BOOTSTRAP_SEED}). Success: active − uniform; lengths and tracking errors: relative change "
            "of active against uniform in %; `n_for_2pts`: the problems a ±2-point interval would need.\n\n")
    shown = claims[["protocol", "claim", "scope", "estimate", "lo", "hi", "n", "n_for_2pts", "verdict", "detail"]]
    pooled = shown["scope"] == "all"
    return (text + "Pooled over tasks × sizes × seeds:\n\n" + _table(shown[pooled], ".3g")
            + "\nBroken down (each part on its own; where a claim is not supported, this is who carries it):\n\n"
            + _table(shown[~pooled].drop(columns="detail"), ".3g"))


README_TABLE_START = "<!-- reproduction table: `activepusher report {sweep} --readme` writes it from the sweep's records -->"
README_TABLE_END = "<!-- end of the reproduction table -->"


def check_readme_markers(readme: str, sweep: str) -> tuple[str, str]:
    """The sweep's reproduction-table markers; ValueError, naming them, when `readme` lacks them:
    the table is never appended somewhere else."""
    start, end = README_TABLE_START.format(sweep=sweep), README_TABLE_END
    if start not in readme or end not in readme.split(start, 1)[1]:
        raise ValueError(f"README has no line {start!r} followed by {end!r}")
    return start, end


def with_reproduction_table(readme: str, sweep: str, report_dir: Path) -> str:
    """`readme` with the text between its reproduction-table markers replaced by the table of the
    report in `report_dir` (its reproduction.csv, as REPORT.md shows it)."""
    start, end = check_readme_markers(readme, sweep)
    table = pd.read_csv(report_dir / "reproduction.csv", dtype=str, keep_default_na=False)
    head, rest = readme.split(start, 1)
    return f"{head}{start}\n{_table(table)}{end}{rest.split(end, 1)[1]}"


PROBLEMS_FILE = "planning_problems.csv"
CLAIMS_FILE = "paired_claims.csv"


def planning_figures(problems: pd.DataFrame, psum: pd.DataFrame, curves: pd.DataFrame | None, out: Path
                     ) -> list[Path]:
    """The planning figures: from the per-problem table (bands over problems) when the sweep
    recorded one, else from the cells' summaries (bands ± std over repetitions)."""
    per_problem = not problems.empty and set(paired.RECORD_COLUMNS) <= set(problems.columns)
    files: list[Path] = []
    band = "95 % CI over problems" if per_problem else "± std over repetitions"
    for metric in PLANNING_FIGURES:
        drawn = planning_curves(problems, metric) if per_problem else cell_curves(psum, metric)
        files += plot_planning(drawn, metric, out, band=band)
    success = planning_curves(problems, "success") if per_problem else cell_curves(psum, "success")
    files += plot_closed_loop(success, hacman.pooled(curves) if curves is not None else None, out, band=band)
    return files


def write_report(tracker: tr.Tracker, sweep: str, out_dir: str | Path | None = None,
                 log_to_parent: bool = True, hacman_curves: str | Path | None = None) -> list[Path]:
    """Write results/reports/SWEEP/ (figures, CSV tables, REPORT.md); log them to the parent run.
    `hacman_curves`: the RL baseline's curves (default: `hacman_curves.csv` in the output
    folder, where the reproduction keeps it; the HACMan rows say "no HACMan curves" without)."""
    out = Path(out_dir) if out_dir is not None else paths.report_dir(sweep)
    curves = hacman.read_curves(Path(hacman_curves) if hacman_curves is not None else out / hacman.CURVES_FILE)
    rec = collect(tracker, sweep)
    out.mkdir(parents=True, exist_ok=True)
    lsum = learning_summary(rec.learning)
    eff = data_efficiency(lsum)
    psum = planning_summary(rec.planning)
    plc = path_length_change(psum)
    claims = paired.planning_claims(rec.problems)
    repro = reproduction_table(rec.learning, eff, rec.planning, plc, rec.problems, curves, claims)
    files: list[Path] = []
    files += plot_learning_curves(lsum, rec.baseline, out)
    files += plot_data_efficiency(eff, out)
    files += planning_figures(rec.problems, psum, curves, out)
    tables = [("learning_curves.csv", lsum), ("learning_runs.csv", rec.learning),
              ("physics_baseline.csv", rec.baseline), ("data_efficiency.csv", eff),
              ("planning.csv", psum), ("planning_runs.csv", rec.planning),
              ("path_length_change.csv", plc), ("reproduction.csv", repro)]
    if not rec.problems.empty:
        tables += [(PROBLEMS_FILE, rec.problems), (CLAIMS_FILE, claims)]
    for name, df in tables:
        df.to_csv(out / name, index=False)
        files.append(out / name)
    md = [f"# Sweep `{sweep}`\n",
          f"Tracking store: `{tracker.uri}`; parent run `{rec.parent_run_id}`.\n",
          f"Finished cells: "
          f"{len(rec.learning.groupby(['object', 'model', 'strategy', 'seed'])) if not rec.learning.empty else 0} "
          f"learning, {len(rec.baseline)} physics baseline, {len(rec.planning)} planning; "
          f"failed cells: {len(rec.failed)}.\n"]
    md.append("\n## Reproduction of the paper's claims\n\nComputed from this sweep's records (`activepusher "
              f"report {sweep}`); n counts what each mean ± std is over.\n\n" + _table(repro))
    md.append("\n## Learning: test SE(2) error (mean ± std over seeds)\n")
    if not lsum.empty:
        wide = lsum.assign(cell=lsum.apply(lambda r: f"{r['mean']:.4f} ± {r['std']:.4f}", axis=1))
        wide = wide.pivot_table(index=["object", "n_labelled"], columns="method", values="cell", aggfunc="first")
        md.append(_table(wide.reset_index()))
    else:
        md.append(_table(lsum))
    md.append("\nPure-physics baseline:\n\n" + _table(rec.baseline))
    held = rec.parent_run_id if log_to_parent else None
    for p in files:
        if p.name.startswith("learning_curve_"):
            md.append(_figure(p.stem, p.name, held))
    md.append("\n## Data efficiency\n\nShare of MLP-random's final budget that residual-BAIT needs to reach "
              "MLP-random's final test error (the paper: 55 % on average): `share` at the first measured size "
              "that reaches it (as the paper reads its plots), `share_interpolated` between measured sizes.\n\n")
    if not eff.empty:
        shown = eff.assign(share=eff["share"].map(share_label),
                           share_interpolated=eff["share_interpolated"].map(share_label))
        md.append(_table(shown, ".3f"))
        m, sd, n, missing = mean_share(eff)
        mi, _, _, _ = mean_share(eff, "share_interpolated")
        bound = "≥ " if missing else ""
        md.append(f"\nMean share (first measured): **{bound}{100 * m:.0f} %** over {n} objects ({missing} not reached, "
                  f"counted as 100 %); interpolated: {bound}{100 * mi:.0f} %.\n")
    else:
        md.append(_table(eff))
    if (out / "data_efficiency.png").exists():
        md.append(_figure("data efficiency", "data_efficiency.png", held))
    md.append("\n## Planning (mean over repetitions)\n\nSolved = SST's exact status (approximate plans never "
              "count, nor their lengths); `plan_failure_rate`: no exact plan in the budget; "
              "`execution_failure_rate`: an exact plan whose execution failed (invalid, short of the goal, push "
              "budget). Tracking errors: `tracking_error_push` the authors' (each push's predicted vs executed ΔT), "
              "`tracking_error_state` ours (executed vs planned states). Path length in the planner's SE(2) "
              "metric (rotation weight `planner.metric_rotation_weight`, default 0.5).\n\n" + _table(psum, ".3f"))
    for p in files:
        if p.name.startswith("planning_") and p.suffix == ".png":
            md.append(_figure(p.stem, p.name, held))
    md.append("\n## Path length: active against uniform sampling (the paper: +9–13 %)\n\n" + _table(plc, ".3f"))
    md.append(_paired_section(rec.problems, claims))
    md.append("\n## Closed loop beside HACMan\n\n" + ("" if curves is not None else
              f"_{hacman.NO_CURVES}_ (no `{hacman.CURVES_FILE}` beside this report).\n"))
    if (out / "closed_loop.png").exists():
        md.append(_figure("closed-loop success against data (log axis)", "closed_loop.png", held))
    if not rec.failed.empty:
        md.append("\n## Failed cells\n\n" + _table(rec.failed))
    report = out / "REPORT.md"
    report.write_text("".join(md))
    files.append(report)
    if log_to_parent and rec.parent_run_id:
        tracker.log_artifacts(rec.parent_run_id, out, "report")
    return files
