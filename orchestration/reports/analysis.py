"""The analyses of a sweep's records: learning curves summarised over seeds, data efficiency
(the share of a reference method's budget another needs to reach its final error), planning
summarised over repetitions, the path-length change of active against uniform sampling, and the
planning curves the figures draw (per configuration, with 95 % bands over problems). Pure
functions of frames (`orchestration.reports.runs`), shared by the report, the figures and the
reproduction table."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats

from components.method import Method
from components.metrics import PLAN_METRICS
from orchestration.reports import paired


def with_method(runs: pd.DataFrame) -> pd.DataFrame:
    """`runs` with a `method` column, MODEL-STRATEGY (`components.method`), from its model and strategy."""
    return runs.assign(method=[str(Method(m, s)) for m, s in zip(runs["model"], runs["strategy"])])


def learning_summary(learning: pd.DataFrame) -> pd.DataFrame:
    """Mean and std over seeds of the test SE(2) error per object, model × strategy, n labelled."""
    if learning.empty:
        return pd.DataFrame(columns=["object", "method", "n_labelled", "mean", "std", "seeds"])
    df = with_method(learning)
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
    df = with_method(planning)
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


# ---- planning curves, as the figures draw them ---------------------------------------------

CURVE_COLUMNS = ["task", "protocol", "loop", "config", "data_size", "mean", "lo", "hi", "n"]
LOOPS = {"": "open loop", "every_push": "closed, replan every push", "authors_once": "closed, authors' replan once"}
SOLVED_ONLY = ("path_length", "planned_pushes")  # lengths of exact plans only, as `plan_metrics` counts them


def loop_label(policy: str) -> str:
    return LOOPS.get(policy, f"closed, {policy}")


def planning_curves(problems: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Per task, protocol, loop, configuration (MODEL-STRATEGY/sampler) and data size: `metric`'s
    mean over problems (all seeds and repetitions) with its 95 % band: the exact
    (Clopper-Pearson) interval for success, Student's t for the rest (lengths over exact plans
    only)."""
    if problems.empty or metric not in problems:
        return pd.DataFrame(columns=CURVE_COLUMNS)
    df = paired.normalised(problems)
    policy = df["closed_loop_policy"] if "closed_loop_policy" in df else \
        df["closed_loop"].map(lambda c: "every_push" if c else "")
    df = df.assign(loop=policy.map(loop_label), config=df["model"] + "/" + df["sampler"])
    if metric in SOLVED_ONLY:
        df = df[df["plan_solved"]]
    rows = []
    for (task, protocol, loop, config, size), g in df.groupby(["task", "protocol", "loop", "config", "data_size"]):
        v = g[metric].astype(float).to_numpy()
        v = v[np.isfinite(v)]
        if not len(v):
            continue
        m = float(v.mean())
        if metric == "success":
            lo, hi = paired.clopper_pearson(float(v.sum()), len(v))
        elif len(v) > 1:
            half = float(stats.t.ppf(0.5 + paired.CONFIDENCE / 2, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
            lo, hi = m - half, m + half
        else:
            lo = hi = m
        rows.append({"task": task, "protocol": protocol, "loop": loop, "config": config, "data_size": int(size),
                     "mean": m, "lo": lo, "hi": hi, "n": len(v)})
    return pd.DataFrame(rows, columns=CURVE_COLUMNS)


def cell_curves(psum: pd.DataFrame, metric: str) -> pd.DataFrame:
    """The same curves from the planning cells' summaries (`planning_summary`), for sweeps
    recorded without per-problem records: the band is ± one std over repetitions where the
    summary has one."""
    col = {"success": "success_rate"}.get(metric, metric)
    if psum.empty or col not in psum:
        return pd.DataFrame(columns=CURVE_COLUMNS)
    std = psum[f"{col}_std"] if f"{col}_std" in psum else 0.0
    df = psum.assign(loop=psum["loop"].map({"open": loop_label(""), "closed": "closed"}),
                     config=psum["method"] + "/" + psum["sampler"], mean=psum[col],
                     lo=psum[col] - std, hi=psum[col] + std, n=psum["reps"])
    return df[np.isfinite(df["mean"].astype(float))][CURVE_COLUMNS].reset_index(drop=True)
