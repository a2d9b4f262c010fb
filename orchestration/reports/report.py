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
- the reproduction table: each claim of the paper, its figure, ours, and whether it holds
  (`orchestration.reports.reproduction`);
- REPORT.md with the tables. `write_report` returns the files it wrote.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from components import paths
from components.config import ConfigError
from components.metrics import FAILURE_METRICS, LEARN_METRICS, PLAN_METRICS  # the names logged, read back
from components.planning.protocol import PRESETS
from orchestration.store import tracking as tr

os.environ.setdefault("MPLBACKEND", "Agg")

PLAN_KEYS = ["task", "loop", "protocol", "sampler", "model", "strategy", "data_size", "repetition"]


@dataclass
class SweepRecords:
    """Everything the report needs, as tidy frames."""

    sweep: str
    learning: pd.DataFrame  # object, model, strategy, seed, n_labelled, test_se2, test_position, test_rotation
    baseline: pd.DataFrame  # object, test_se2, test_position, test_rotation
    planning: pd.DataFrame  # PLAN_KEYS + PLAN_METRICS
    failed: pd.DataFrame  # key, error
    parent_run_id: str | None


def protocol_label(params: Mapping[str, str]) -> str:
    """The planning protocol a cell ran under, as its report rows name it: the preset's name
    (`components.planning.protocol`), with the plan-failure protocol added when it is not the
    preset's own (e.g. 'simulation+resolve'). Runs recorded before protocols existed ran the
    simulation protocol, with the plan-failure protocol they record."""
    name = params.get("protocol") or "simulation"
    failures = params.get("plan_failures") or PRESETS.get(name, {}).get("plan_failures", "bounded")
    return name if failures == PRESETS.get(name, {}).get("plan_failures") else f"{name}+{failures}"


def collect(tracker: tr.Tracker, sweep: str) -> SweepRecords:
    """Read a sweep's finished child runs (the newest per cell key) from the store."""
    client = tracker.client
    exp = client.get_experiment_by_name(sweep)
    if exp is None:
        known = [e.name for e in client.search_experiments()]
        raise ConfigError(f"no sweep {sweep!r} in the tracking store {tracker.uri}; sweeps there: {', '.join(known) or '(none)'}")
    parents = client.search_runs([exp.experiment_id], filter_string=f"tags.`{tr.TAG_ROLE}` = 'sweep'")
    parent_id = parents[0].info.run_id if parents else None
    newest: dict[str, tr.RunRow] = {}
    failed_rows = []
    for r in tracker.runs(exp.experiment_id, f"tags.`{tr.TAG_ROLE}` = 'cell'"):
        if r.tags.get(tr.TAG_SUPERSEDED):
            continue
        key = r.tags.get(tr.TAG_CELL_KEY)
        if r.status == "FINISHED":
            newest[key] = r
        elif r.status == "FAILED":
            failed_rows.append({"key": key, "error": r.tags.get(tr.TAG_ERROR, "")[-300:]})
    learn_rows, base_rows, plan_rows = [], [], []
    for r in newest.values():
        kind = r.tags.get(tr.TAG_CELL_KIND)
        p = r.params
        if kind == "learn":
            hist = {m: dict(tracker.metric_history(r.run_id, m)) for m in LEARN_METRICS}
            for n in sorted(hist["test_se2"]):
                learn_rows.append({"object": p["object"], "model": p["model"], "strategy": p["strategy"],
                                   "seed": int(p["seed"]), "n_labelled": int(n),
                                   **{m: hist[m].get(n, math.nan) for m in LEARN_METRICS}})
        elif kind == "baseline":
            base_rows.append({"object": p["object"], **{m: r.metrics.get(m, math.nan) for m in LEARN_METRICS}})
        elif kind == "plan":
            plan_rows.append({"task": p["task"], "loop": "closed" if p.get("closed_loop") == "True" else "open",
                              "protocol": protocol_label(p), "sampler": p["sampler"],
                              "model": p["model"], "strategy": p["strategy"], "data_size": int(p["data_size"]),
                              "repetition": int(p["repetition"]),
                              **{m: r.metrics.get(m, math.nan) for m in PLAN_METRICS + FAILURE_METRICS}})
    failed = pd.DataFrame(failed_rows, columns=["key", "error"])
    failed = failed[~failed["key"].isin(newest.keys())] if len(failed) else failed
    return SweepRecords(sweep, pd.DataFrame(learn_rows, columns=["object", "model", "strategy", "seed", "n_labelled",
                                                                 *LEARN_METRICS]),
                        pd.DataFrame(base_rows, columns=["object", *LEARN_METRICS]),
                        pd.DataFrame(plan_rows, columns=[*PLAN_KEYS, *PLAN_METRICS, *FAILURE_METRICS]),
                        failed.drop_duplicates("key", keep="last"), parent_id)


# ---- analysis ---------------------------------------------------------------------------------

def learning_summary(learning: pd.DataFrame) -> pd.DataFrame:
    """Mean and std over seeds of the test SE(2) error per object, model × strategy, n labelled."""
    if learning.empty:
        return pd.DataFrame(columns=["object", "method", "n_labelled", "mean", "std", "seeds"])
    df = learning.assign(method=learning["model"] + "-" + learning["strategy"])
    g = df.groupby(["object", "method", "n_labelled"])["test_se2"]
    out = g.agg(["mean", "std", "count"]).reset_index().rename(columns={"count": "seeds"})
    out["std"] = out["std"].fillna(0.0)
    return out


def budget_to_reach(ns: np.ndarray, errs: np.ndarray, target: float) -> float:
    """The smallest number of labelled pushes at which a (mean) learning curve reaches `target`,
    interpolating linearly between measured sizes; NaN if it never does."""
    order = np.argsort(ns)
    ns, errs = np.asarray(ns, float)[order], np.asarray(errs, float)[order]
    if len(ns) == 0:
        return math.nan
    if errs[0] <= target:
        return float(ns[0])
    for i in range(1, len(ns)):
        if errs[i] <= target:
            e0, e1 = errs[i - 1], errs[i]
            frac = (e0 - target) / (e0 - e1) if e0 != e1 else 1.0
            return float(ns[i - 1] + frac * (ns[i] - ns[i - 1]))
    return math.nan


def first_size_reaching(ns: np.ndarray, errs: np.ndarray, target: float) -> float:
    """The first measured number of labelled pushes at which a (mean) learning curve is at or
    below `target` (how the paper reads its plots at 10, 20, …); NaN if it never is."""
    order = np.argsort(ns)
    ns, errs = np.asarray(ns, float)[order], np.asarray(errs, float)[order]
    hit = np.flatnonzero(errs <= target)
    return float(ns[hit[0]]) if len(hit) else math.nan


def data_efficiency(summary: pd.DataFrame, reference: str = "mlp-random", method: str = "residual-bait") -> pd.DataFrame:
    """Per object: the share of `reference`'s final budget that `method` needs to reach
    `reference`'s final error: `share` from the first measured size that reaches it
    (`reached` False and share NaN when none does: report it as > 100 %), and
    `share_interpolated` between measured sizes beside it."""
    rows = []
    for obj, g in summary.groupby("object"):
        ref = g[g["method"] == reference].sort_values("n_labelled")
        m = g[g["method"] == method].sort_values("n_labelled")
        if ref.empty or m.empty:
            continue
        budget = float(ref["n_labelled"].iloc[-1])
        target = float(ref["mean"].iloc[-1])
        ns, errs = m["n_labelled"].to_numpy(), m["mean"].to_numpy()
        first = first_size_reaching(ns, errs, target)
        interp = budget_to_reach(ns, errs, target)
        rows.append({"object": obj, "reference_budget": budget, "reference_final_se2": target,
                     "reached": not math.isnan(first), "pushes_needed": first, "share": first / budget,
                     "pushes_needed_interpolated": interp, "share_interpolated": interp / budget})
    return pd.DataFrame(rows, columns=EFFICIENCY_COLUMNS)


EFFICIENCY_COLUMNS = ["object", "reference_budget", "reference_final_se2", "reached", "pushes_needed", "share",
                      "pushes_needed_interpolated", "share_interpolated"]


def share_label(share: float) -> str:
    """A data-efficiency share for people: a percentage, or '> 100 %' when never reached."""
    return "> 100 % (not reached)" if math.isnan(share) else f"{100 * share:.0f} %"


def mean_share(eff: pd.DataFrame, column: str = "share") -> tuple[float, float, int, int]:
    """(mean, std, n objects, n not reached) over objects, with 'not reached' counted as 100 %:
    a lower bound on the true mean whenever any object did not reach it."""
    vals = eff[column].to_numpy(float)
    missing = int(np.isnan(vals).sum())
    vals = np.where(np.isnan(vals), 1.0, vals)
    if not len(vals):
        return math.nan, math.nan, 0, 0
    return float(vals.mean()), float(vals.std(ddof=1)) if len(vals) > 1 else 0.0, len(vals), missing


PLAN_GROUP = ["task", "loop", "protocol", "sampler", "method", "data_size"]


def planning_summary(planning: pd.DataFrame) -> pd.DataFrame:
    """Mean ± std over repetitions per task, loop, protocol, sampler, model, data size."""
    if planning.empty:
        return pd.DataFrame(columns=[*PLAN_GROUP, "reps"])
    df = planning.assign(method=planning["model"] + "-" + planning["strategy"])
    g = df.groupby(PLAN_GROUP)
    out = g[list(PLAN_METRICS)].mean()
    std = g[["success_rate", "tracking_error_state", "tracking_error_push"]].std().fillna(0.0).add_suffix("_std")
    reps = g.size().rename("reps")
    return pd.concat([out, std, reps], axis=1).reset_index()


# path length two ways: `length` names the measure in the path-length table
PATH_LENGTHS = {"se2": "path_length", "pushes": "planned_pushes"}


def path_length_change(psum: pd.DataFrame) -> pd.DataFrame:
    """Relative change of mean planned path length (exact plans only), active against uniform
    sampling, measured two ways (`length`): 'se2' in the planner's SE(2) metric and 'pushes' in
    the number of planned pushes (what the authors' code counts)."""
    idx = [c for c in PLAN_GROUP if c != "sampler"]
    cols = [*idx, "length", "uniform", "active", "change_pct"]
    if psum.empty or not {"uniform", "active"} <= set(psum["sampler"]):
        return pd.DataFrame(columns=cols)
    parts = []
    for length, metric in PATH_LENGTHS.items():
        if metric not in psum:
            continue
        u = psum[psum["sampler"] == "uniform"].set_index(idx)[metric]
        a = psum[psum["sampler"] == "active"].set_index(idx)[metric]
        df = pd.concat([u.rename("uniform"), a.rename("active")], axis=1).dropna().reset_index()
        parts.append(df.assign(length=length))
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)
    df["change_pct"] = 100.0 * (df["active"].astype(float) / df["uniform"].astype(float) - 1.0)
    return df[cols]


# ---- figures ------------------------------------------------------------------------------

def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_learning_curves(summary: pd.DataFrame, baseline: pd.DataFrame, out: Path) -> list[Path]:
    plt = _plt()
    paths = []
    for obj, g in summary.groupby("object"):
        fig, ax = plt.subplots(figsize=(5.5, 4))
        for method, gm in g.groupby("method"):
            gm = gm.sort_values("n_labelled")
            ax.plot(gm["n_labelled"], gm["mean"], marker="o", ms=3, label=method)
            ax.fill_between(gm["n_labelled"], gm["mean"] - gm["std"], gm["mean"] + gm["std"], alpha=0.2)
        b = baseline[baseline["object"] == obj]
        if not b.empty:
            ax.axhline(float(b["test_se2"].iloc[0]), color="k", ls="--", lw=1, label="pure physics")
        ax.set(xlabel="labelled pushes", ylabel="test SE(2) error", title=f"{obj}: learning curves (mean ± std)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        paths.append(_save(plt, fig, out / f"learning_curve_{obj}.png"))
    return paths


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_data_efficiency(eff: pd.DataFrame, out: Path) -> list[Path]:
    """Bars: the first measured share per object ('not reached' drawn at 100 %, hatched and
    labelled > 100 %); dots: the interpolated share."""
    if eff.empty:
        return []
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 3.5))
    shares = eff["share"].to_numpy(float)
    labels = list(eff["object"])
    vals = np.where(np.isnan(shares), 100.0, shares * 100)
    bars = ax.bar(labels, vals, color=["lightgray" if math.isnan(v) else "tab:green" for v in shares],
                  hatch=None, label="first measured size")
    for b, v in zip(bars, shares):
        if math.isnan(v):
            b.set_hatch("//")
        ax.text(b.get_x() + b.get_width() / 2, b.get_height() + 1, share_label(v).replace(" (not reached)", ""),
                ha="center", fontsize=8)
    ax.plot(labels, eff["share_interpolated"].to_numpy(float) * 100, "kD", ms=4, label="interpolated")
    m, _, _, missing = mean_share(eff)
    if math.isfinite(m):
        ax.axhline(100 * m, color="k", ls="--", lw=1, label=f"mean {'≥ ' if missing else ''}{100 * m:.0f}%")
    ax.legend(fontsize=7)
    ax.set(ylabel="% of MLP-random's budget", ylim=(0, 120),
           title="residual-BAIT pushes needed to reach\nMLP-random's final error")
    return [_save(plt, fig, out / "data_efficiency.png")]


def plot_planning(psum: pd.DataFrame, out: Path) -> list[Path]:
    if psum.empty:
        return []
    plt = _plt()
    paths = []
    panels = (("success_rate", "success rate"), ("tracking_error_push", "tracking error (authors': per-push ΔT)"),
              ("tracking_error_state", "tracking error (ours: state deviation)"))
    for task, g in psum.groupby("task"):
        fig, axes = plt.subplots(1, 3, figsize=(14, 4))
        for (loop, protocol, sampler, method), gm in g.groupby(["loop", "protocol", "sampler", "method"]):
            gm = gm.sort_values("data_size")
            ls = "-" if sampler == "active" else "--"
            for ax, (m, _) in zip(axes, panels):
                ax.errorbar(gm["data_size"], gm[m], yerr=gm[f"{m}_std"], ls=ls, marker="o" if loop == "open" else "s",
                            ms=3, capsize=2, label=f"{method} / {sampler} / {loop} / {protocol}")
        for ax, (_, label) in zip(axes, panels):
            ax.set(xlabel="training pushes", ylabel=label, title=f"{task}: {label}")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
        axes[0].set_ylim(-0.05, 1.05)
        paths.append(_save(plt, fig, out / f"planning_{task}.png"))
    return paths


# ---- report -------------------------------------------------------------------------------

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


def write_report(tracker: tr.Tracker, sweep: str, out_dir: str | Path | None = None,
                 log_to_parent: bool = True) -> list[Path]:
    """Write results/reports/SWEEP/ (figures, CSV tables, REPORT.md); log them to the parent run."""
    rec = collect(tracker, sweep)
    out = Path(out_dir) if out_dir is not None else paths.report_dir(sweep)
    out.mkdir(parents=True, exist_ok=True)
    lsum = learning_summary(rec.learning)
    eff = data_efficiency(lsum)
    psum = planning_summary(rec.planning)
    plc = path_length_change(psum)
    from orchestration.reports.reproduction import reproduction_table

    repro = reproduction_table(rec.learning, eff, rec.planning, plc)
    files: list[Path] = []
    files += plot_learning_curves(lsum, rec.baseline, out)
    files += plot_data_efficiency(eff, out)
    files += plot_planning(psum, out)
    for name, df in (("learning_curves.csv", lsum), ("learning_runs.csv", rec.learning),
                     ("physics_baseline.csv", rec.baseline), ("data_efficiency.csv", eff),
                     ("planning.csv", psum), ("planning_runs.csv", rec.planning),
                     ("path_length_change.csv", plc), ("reproduction.csv", repro)):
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
    if not rec.failed.empty:
        md.append("\n## Failed cells\n\n" + _table(rec.failed))
    report = out / "REPORT.md"
    report.write_text("".join(md))
    files.append(report)
    if log_to_parent and rec.parent_run_id:
        tracker.log_artifacts(rec.parent_run_id, out, "report")
    return files
