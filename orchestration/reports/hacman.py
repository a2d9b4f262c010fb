"""The paper's comparison with the RL baseline HACMan, from its closed-loop success curves
(`hacman_curves.csv`: task, seed, interactions, success as a rate over n_problems) beside
ActivePusher's closed-loop problems (the per-problem table, `orchestration.reports.paired`).

Two claims (the paper's closed-loop figure):
- region: HACMan reaches ActivePusher's success only with ≥ 10× more interactions than
  ActivePusher's labelled pushes: every HACMan evaluation up to 10× is below ActivePusher
  (supported); one with fewer than 10× above it contradicts it;
- edge: HACMan stays below ActivePusher: every HACMan evaluation is below it (supported); one
  above it contradicts it.
"Below" is read from the 95 % interval of HACMan − ActivePusher (Newcombe's hybrid score
interval for independent proportions: the curves carry rates, not per-problem outcomes), at the
evaluation that comes closest to ActivePusher; ActivePusher's success is its paper method's
(residual-BAIT, active sampling) at its largest closed-loop data size, over its problems that
do not start in the goal (free successes, which would flatter it; HACMan's curves carry rates
only, so any of its own cannot be taken out). Seeds are pooled per interaction count. No
plotting here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from components.config import ConfigError
from orchestration.reports import paired

CURVES_FILE = "hacman_curves.csv"
CURVE_COLUMNS = ("task", "seed", "interactions", "success", "n_problems")
NO_CURVES = "no HACMan curves"
RATIO = 10  # "orders of magnitude": at least one
TASK_CLAIMS = {"push_to_region": "region", "push_to_edge": "edge"}


def read_curves(path: Path | None) -> pd.DataFrame | None:
    """The curves at `path`, or None when there is no such file; ConfigError naming what is wrong
    with one that is there but unreadable."""
    if path is None or not Path(path).is_file():
        return None
    try:
        df = pd.read_csv(path)
    except (ValueError, UnicodeDecodeError) as e:  # pandas' parser and empty-file errors are ValueErrors
        raise ConfigError(f"{path}: not a CSV of HACMan curves ({type(e).__name__}: {e})") from None
    missing = [c for c in CURVE_COLUMNS if c not in df]
    if missing:
        raise ConfigError(f"{path}: HACMan curves need the columns {', '.join(CURVE_COLUMNS)}; missing {', '.join(missing)}")
    for c in ("interactions", "success", "n_problems"):
        df[c] = pd.to_numeric(df[c], errors="coerce")
    bad = ~df["success"].between(0, 1) | ~(df["n_problems"] > 0) | ~(df["interactions"] > 0)
    if bad.any():
        raise ConfigError(f"{path}: row {int(np.flatnonzero(bad)[0]) + 2}: success must be a rate in [0, 1] "
                          "over n_problems > 0, after interactions > 0")
    return df


def pooled(curves: pd.DataFrame) -> pd.DataFrame:
    """Per task and interaction count: successes and problems summed over seeds, the rate and
    its Wilson interval (what the figure draws)."""
    df = curves.assign(k=np.rint(curves["success"] * curves["n_problems"]).astype(int))
    g = df.groupby(["task", "interactions"], as_index=False).agg(k=("k", "sum"), n=("n_problems", "sum"),
                                                                 seeds=("seed", "nunique"))
    ci = [paired.wilson(k, n) for k, n in zip(g["k"], g["n"])]
    return g.assign(rate=g["k"] / g["n"], lo=[c[0] for c in ci], hi=[c[1] for c in ci])


def _reference(problems: pd.DataFrame, task: str) -> tuple[int, int, int]:
    """ActivePusher's closed-loop (successes, problems, data size) on `task`; zeros when none ran."""
    if problems.empty or not set(paired.RECORD_COLUMNS) <= set(problems.columns):
        return 0, 0, 0
    df = paired.closed_loop_cells(paired.normalised(problems), task)
    if "start_in_goal" in df:
        df = df[~df["start_in_goal"]]
    if df.empty:
        return 0, 0, 0
    return int(df["success"].sum()), len(df), int(df["data_size"].max())


def claim(curves: pd.DataFrame | None, problems: pd.DataFrame, task: str) -> paired.Result:
    """One HACMan claim on `task` (see the module docstring) under the protocol `problems` ran."""
    name = f"HACMan {TASK_CLAIMS[task]}"
    method = "Newcombe's hybrid score interval of HACMan − ActivePusher (independent rates)"

    def empty(why: str) -> paired.Result:
        return paired.Result(name, "all", math.nan, math.nan, math.nan, 0, 0, method, why, why)

    if curves is None:
        return empty(NO_CURVES)
    k, n, size = _reference(problems, task)
    if not n:
        return empty("no ActivePusher closed loop")
    hac = pooled(curves[curves["task"] == task])
    # region: HACMan below ActivePusher up to 10× its pushes supports "only with ≥ 10×"; above it
    # with fewer than 10× contradicts it; edge: below at every evaluation, above at one
    contradicting = hac["interactions"] < RATIO * size if task == "push_to_region" else hac["interactions"] > 0
    if task == "push_to_region":
        hac, contradicting = hac[hac["interactions"] <= RATIO * size], contradicting[hac["interactions"] <= RATIO * size]
        if hac.empty:
            return empty(f"no HACMan evaluation at ≤ {RATIO}× ({RATIO * size} interactions)")
    elif hac.empty:
        return empty(f"{NO_CURVES} for {task}")
    ci = [paired.newcombe_independent(kh, nh, k, n) for kh, nh in zip(hac["k"], hac["n"])]
    hac = hac.assign(d=hac["rate"] - k / n, d_lo=[c[0] for c in ci], d_hi=[c[1] for c in ci])
    closest = hac.loc[hac["d_hi"].idxmax()]
    above = hac[contradicting & (hac["d_lo"] > 0)]
    if (hac["d_hi"] < 0).all():
        v = paired.SUPPORTED
    elif not above.empty:
        v = paired.CONTRADICTED
        closest = above.loc[above["d_lo"].idxmax()]
    else:
        v = paired.NOT_RESOLVED
    lo, hi = float(closest["d_lo"]), float(closest["d_hi"])
    kh, nh = int(closest["k"]), int(closest["n"])
    p_h, p_a = kh / nh, k / n

    def half(m: float) -> float:
        lo_, hi_ = paired.newcombe_independent(p_h * m, m, p_a * m, m)
        return (hi_ - lo_) / 2

    all_h = pooled(curves[curves["task"] == task])
    reach = all_h[all_h["rate"] >= p_a]
    first = (f"HACMan first at or above it at {int(reach['interactions'].iloc[0])} interactions "
             f"({reach['interactions'].iloc[0] / size:.0f}×)") if not reach.empty else \
        f"HACMan never at or above it up to {int(all_h['interactions'].max())} interactions"
    detail = (f"ActivePusher {k}/{n} at {size} pushes; HACMan closest {kh}/{nh} at {int(closest['interactions'])} "
              f"interactions ({int(closest['seeds'])} seeds); {len(hac)} evaluations compared; {first}")
    return paired.Result(name, "all", float(p_h - p_a), lo, hi, n, paired.n_for_half_width(half, n), method, v, detail)
