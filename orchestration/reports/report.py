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
- REPORT.md with the tables. `write_report` returns the files it wrote;
- the README's reproduction table (`with_reproduction_table`): whole, or its learning claims
  from one sweep and its planning claims from another, a block per marker (`README_ROWS`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from components import paths
from orchestration.reports import hacman, paired, paper, reproduction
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
from orchestration.reports.reproduction import PARTS, reproduction_table
from orchestration.reports.runs import SweepRecords, collect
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
                cells.append(str(v).replace("|", "\\|"))  # a cell's own bar would split it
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


def _hacman_verdicts(repro: pd.DataFrame) -> str:
    """The RL baseline's rows of the reproduction table, one line per claim and protocol that
    measured it (the table's cells, easier read as text)."""
    lines = []
    for _, row in repro[reproduction.parts(repro) == PARTS[2]].iterrows():
        for p in (c.removeprefix("ci_verdict_") for c in repro.columns if c.startswith("ci_verdict_")):
            if row[f"ci_verdict_{p}"] in MEASURED:
                lines.append(f"- **{row['claim']}** ({p} protocol): *{row[f'ci_verdict_{p}']}*. {row[f'ci_{p}']}\n")
    return "".join(lines) + ("\n" if lines else "")


README_TABLE_START = "<!-- reproduction table: `activepusher report {sweep} --readme` writes {rows} from the sweep's records -->"
README_TABLE_END = "<!-- end of the reproduction table -->"
# what a marker's block holds (its `{rows}`), as parts of the table (`reproduction.PARTS`): the
# whole table, or the learning claims from one sweep and the planning claims (with the RL
# baseline beside the closed loop) from another, each block saying which sweep it is from
README_ROWS = {"it": PARTS, "its learning claims": ("learning",), "its planning claims": ("planning", "rl")}
# verdicts that say a protocol's column measured something (a column with none is left out of a block)
MEASURED = ("holds", "does not hold", paired.SUPPORTED, paired.CONTRADICTED, paired.NOT_RESOLVED,
            paired.BAND_UNRESOLVED)


def check_readme_markers(readme: str, sweep: str) -> list[str]:
    """The sweep's reproduction-table start markers in `readme`, in the order they stand;
    ValueError, naming them, when it has none followed by the end marker: the table is never
    appended somewhere else."""
    starts = [m for m in (README_TABLE_START.format(sweep=sweep, rows=rows) for rows in README_ROWS)
              if m in readme and README_TABLE_END in readme.split(m, 1)[1]]
    if not starts:
        rows = "|".join(README_ROWS)
        raise ValueError(f"README has no line {README_TABLE_START.format(sweep=sweep, rows=rows)!r} "
                         f"followed by {README_TABLE_END!r}")
    return sorted(starts, key=readme.index)


def readme_block(table: pd.DataFrame, sweep: str, parts: tuple[str, ...]) -> str:
    """What a README block shows of the report's table (`reproduction.csv`, read as text): all of
    it, or its rows of `parts` under a line naming the sweep they come from; the learning rows
    once (they are the same under every protocol), the planning rows with the protocols that
    measured any of them."""
    if parts == PARTS:
        return _table(table)
    rows = table[reproduction.parts(table).isin(parts)]
    protocols = [c.removeprefix("verdict_") for c in table.columns if c.startswith("verdict_")]
    where = f"_Rows from the sweep `{sweep}` (`activepusher report {sweep}`)._\n\n"
    if parts == README_ROWS["its learning claims"]:
        first = protocols[0]
        shown = rows[["claim", "paper", "criterion", f"ours_{first}", f"n_{first}", f"verdict_{first}"]]
        return where + _table(shown.set_axis(["claim", "paper", "criterion", "ours", "n", "verdict"], axis=1))
    kept = [p for p in protocols
            if rows[[c for c in (f"verdict_{p}", f"ci_verdict_{p}") if c in rows]].isin(MEASURED).any(axis=None)]
    cols = ["claim", "paper", "criterion",
            *[c for c in table.columns if any(c.endswith(f"_{p}") for p in kept) and c not in ("claim", "paper")]]
    return where + _table(rows[cols])


def with_reproduction_table(readme: str, sweep: str, report_dir: Path) -> str:
    """`readme` with the text between each of the sweep's reproduction-table markers replaced by
    the table of the report in `report_dir` (its reproduction.csv, as REPORT.md shows it), or
    the part of it the marker names."""
    table = pd.read_csv(report_dir / "reproduction.csv", dtype=str, keep_default_na=False)
    for start in check_readme_markers(readme, sweep):
        rows = next(r for r in README_ROWS if README_TABLE_START.format(sweep=sweep, rows=r) == start)
        head, rest = readme.split(start, 1)
        end = README_TABLE_END
        readme = f"{head}{start}\n{readme_block(table, sweep, README_ROWS[rows])}{end}{rest.split(end, 1)[1]}"
    return readme


PROBLEMS_FILE = "planning_problems.csv"
CLAIMS_FILE = "paired_claims.csv"


def planning_figures(problems: pd.DataFrame, psum: pd.DataFrame, curves: pd.DataFrame | None, out: Path
                     ) -> list[Path]:
    """The planning figures: from the per-problem table (bands over problems) when the sweep
    recorded one, else from the cells' summaries (bands ± std over repetitions)."""
    per_problem = not problems.empty and set(paired.RECORD_COLUMNS) <= set(problems.columns)
    files: list[Path] = []
    exact = "exact (Clopper-Pearson) 95 % CI over problems" if per_problem else "± std over repetitions"
    for metric in PLANNING_FIGURES:
        drawn = planning_curves(problems, metric) if per_problem else cell_curves(psum, metric)
        band = exact if metric == "success" or not per_problem else "95 % CI over problems"
        files += plot_planning(drawn, metric, out, band=band)
    success = planning_curves(problems, "success") if per_problem else cell_curves(psum, "success")
    files += plot_closed_loop(success, hacman.pooled(curves) if curves is not None else None, out, band=exact)
    return files


def _curves(hacman_curves: pd.DataFrame | str | Path | None, out: Path) -> pd.DataFrame | None:
    """The RL baseline's curves as given, else read from the file named, else from the output folder."""
    if isinstance(hacman_curves, pd.DataFrame):
        return hacman_curves
    return hacman.read_curves(Path(hacman_curves) if hacman_curves is not None else out / hacman.CURVES_FILE)


def _write_tables(tables: list[tuple[str, pd.DataFrame]], out: Path) -> list[Path]:
    for name, df in tables:
        df.to_csv(out / name, index=False)
    return [out / name for name, _ in tables]


def _head(sweep: str, uri: str, rec: SweepRecords) -> str:
    learned = len(rec.learning.groupby(["object", "model", "strategy", "seed"])) if not rec.learning.empty else 0
    return (f"# Sweep `{sweep}`\n"
            f"Tracking store: `{uri}`; parent run `{rec.parent_run_id}`.\n"
            f"Finished cells: {learned} learning, {len(rec.baseline)} physics baseline, {len(rec.planning)} "
            f"planning; failed cells: {len(rec.failed)}.\n")


def _figures(files: list[Path], prefix: str, held: str | None) -> str:
    """The figures among `files` whose names start with `prefix`, in the order they were drawn."""
    return "".join(_figure(p.stem, p.name, held) for p in files if p.name.startswith(prefix) and p.suffix == ".png")


def _learning_section(lsum: pd.DataFrame, baseline: pd.DataFrame, files: list[Path], held: str | None) -> str:
    text = "\n## Learning: test SE(2) error (mean ± std over seeds)\n"
    if not lsum.empty:
        wide = lsum.assign(cell=lsum.apply(lambda r: f"{r['mean']:.4f} ± {r['std']:.4f}", axis=1))
        wide = wide.pivot_table(index=["object", "n_labelled"], columns="method", values="cell", aggfunc="first")
        text += _table(wide.reset_index())
    else:
        text += _table(lsum)
    return text + "\nPure-physics baseline:\n\n" + _table(baseline) + _figures(files, "learning_curve_", held)


def _efficiency_section(eff: pd.DataFrame, out: Path, held: str | None) -> str:
    text = ("\n## Data efficiency\n\nShare of MLP-random's final budget that residual-BAIT needs to reach "
            f"MLP-random's final test error (the paper: {100 * paper.DATA_SHARE:.0f} % on average): `share` at the "
            "first measured size that reaches it (as the paper reads its plots), `share_interpolated` between "
            "measured sizes.\n\n")
    if not eff.empty:
        shown = eff.assign(share=eff["share"].map(share_label),
                           share_interpolated=eff["share_interpolated"].map(share_label))
        text += _table(shown, ".3f")
        m, _, n, missing = mean_share(eff)
        mi, _, _, _ = mean_share(eff, "share_interpolated")
        bound = "≥ " if missing else ""
        text += (f"\nMean share (first measured): **{bound}{100 * m:.0f} %** over {n} objects ({missing} not "
                 f"reached, counted as 100 %); interpolated: {bound}{100 * mi:.0f} %.\n")
    else:
        text += _table(eff)
    if (out / "data_efficiency.png").exists():
        text += _figure("data efficiency", "data_efficiency.png", held)
    return text


def _planning_section(psum: pd.DataFrame, plc: pd.DataFrame, files: list[Path], held: str | None) -> str:
    lo, hi = paper.PATH_BAND
    return ("\n## Planning (mean over repetitions)\n\nSolved = SST's exact status (approximate plans never "
            "count, nor their lengths); `plan_failure_rate`: no exact plan in the budget; "
            "`execution_failure_rate`: an exact plan whose execution failed (invalid, short of the goal, push "
            "budget). Tracking errors: `tracking_error_push` the authors' (each push's predicted vs executed ΔT), "
            "`tracking_error_state` ours (executed vs planned states). Path length in the planner's SE(2) "
            "metric (rotation weight `planner.metric_rotation_weight`, default 0.5).\n\n" + _table(psum, ".3f")
            + _figures(files, "planning_", held)
            + f"\n## Path length: active against uniform sampling (the paper: +{lo:g}–{hi:g} %)\n\n"
            + _table(plc, ".3f"))


def _closed_loop_section(repro: pd.DataFrame, curves: pd.DataFrame | None, out: Path, held: str | None) -> str:
    text = "\n## Closed loop beside HACMan\n\n" + (
        _hacman_verdicts(repro) if curves is not None
        else f"_{hacman.NO_CURVES}_ (no `{hacman.CURVES_FILE}` beside this report).\n")
    if (out / "closed_loop.png").exists():
        text += _figure("closed-loop success against data (log axis)", "closed_loop.png", held)
    return text


def write_report(tracker: tr.Tracker, sweep: str, out_dir: str | Path | None = None,
                 log_to_parent: bool = True, hacman_curves: pd.DataFrame | str | Path | None = None) -> list[Path]:
    """Write results/reports/SWEEP/ (figures, CSV tables, REPORT.md); log them to the parent run.
    `hacman_curves`: the RL baseline's curves, a file or as `hacman.read_curves` read it
    (default: `hacman_curves.csv` in the output folder, where the reproduction keeps it; the
    HACMan rows say "no HACMan curves" without)."""
    out = Path(out_dir) if out_dir is not None else paths.report_dir(sweep)
    curves = _curves(hacman_curves, out)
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
    if not rec.problems.empty:  # no per-problem tables for a sweep that recorded no problems
        tables += [(PROBLEMS_FILE, rec.problems), (CLAIMS_FILE, claims)]
    files += _write_tables(tables, out)
    held = rec.parent_run_id if log_to_parent else None
    md = [_head(sweep, tracker.uri, rec),
          "\n## Reproduction of the paper's claims\n\nComputed from this sweep's records (`activepusher "
          f"report {sweep}`); n counts what each mean ± std is over.\n\n" + _table(repro),
          _learning_section(lsum, rec.baseline, files, held), _efficiency_section(eff, out, held),
          _planning_section(psum, plc, files, held), _paired_section(rec.problems, claims),
          _closed_loop_section(repro, curves, out, held)]
    if not rec.failed.empty:
        md.append("\n## Failed cells\n\n" + _table(rec.failed))
    report = out / "REPORT.md"
    report.write_text("".join(md))
    files.append(report)
    if log_to_parent and rec.parent_run_id:
        tracker.log_artifacts(rec.parent_run_id, out, "report")
    return files
