"""The paper's comparison with the RL baseline HACMan, from its closed-loop success curves
(`hacman_curves.csv`: task, seed, interactions, success as a rate over n_problems) beside
ActivePusher's closed-loop problems (the per-problem table, `orchestration.reports.paired`).

ActivePusher's side is its paper method (residual-BAIT, active sampling) closed loop at its
largest closed-loop data size (100 pushes in the reproduction), over its problems that do not
start in the goal (free successes, which would flatter it; HACMan's curves carry rates only, so
any of its own cannot be taken out). HACMan's seeds are pooled per interaction count. The curves
carry no per-problem outcome, so every comparison is two-sample (Newcombe's hybrid score
interval of HACMan − ActivePusher), and each row says how many of ActivePusher's starts are
HACMan's own (its evaluation draws `Task.problems(eval_problems, problem_seed)` of
configs/rl/hacman.yaml; problem i comes from its own stream, so the same (seed, problem) is the
same start).

The two claims of the paper's closed-loop figure (`paper.HACMAN_RATIO`):
- region, "HACMan reaches the same success only with ≥ 10× more interactions": the ratio of the
  first evaluation at which HACMan is no longer credibly below ActivePusher (the interval of
  the difference reaches 0) to ActivePusher's pushes. The evaluations are discrete, so the
  crossing lies after the evaluation before it (where HACMan still was credibly below) and at
  or before that one: the ratio is stated as that bracket. Supported when the bracket lies at
  or above 10× (HACMan credibly below at an evaluation at ≥ 10× and at every one before);
  contradicted when HACMan is credibly above ActivePusher at an evaluation under 10×; else not
  resolved (at a ceiling of 100 % the interval cannot show HACMan above, only not below);
- edge, "HACMan stays below ActivePusher": HACMan at its largest budget against ActivePusher:
  supported when the interval lies below 0, contradicted above it.
A curve short of the paper's budget (`paper.HACMAN_INTERACTIONS`) or from one seed says so in
its row. No plotting here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from components.config import ConfigError
from orchestration.reports import paired, paper

CURVES_FILE = "hacman_curves.csv"
CURVE_COLUMNS = ("task", "seed", "interactions", "success", "n_problems")
NO_CURVES = "no HACMan curves"
NO_REFERENCE = "no ActivePusher closed loop"
TASK_CLAIMS = {"push_to_region": "region", "push_to_edge": "edge"}
METHOD = "Newcombe's hybrid score interval of HACMan − ActivePusher (two independent samples)"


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
    its exact (Clopper-Pearson) interval (what the figure draws), in order of interactions."""
    df = curves.assign(k=np.rint(curves["success"] * curves["n_problems"]).astype(int))
    g = df.groupby(["task", "interactions"], as_index=False).agg(k=("k", "sum"), n=("n_problems", "sum"),
                                                                 seeds=("seed", "nunique"))
    ci = [paired.clopper_pearson(k, n) for k, n in zip(g["k"], g["n"])]
    g = g.assign(rate=g["k"] / g["n"], lo=[c[0] for c in ci], hi=[c[1] for c in ci])
    return g.sort_values(["task", "interactions"]).reset_index(drop=True)


# ---- ActivePusher's side ----------------------------------------------------------------------

@dataclass(frozen=True)
class Reference:
    """ActivePusher's closed-loop successes that HACMan is compared with, and what they are over."""

    k: int
    n: int
    size: int  # labelled pushes of its model
    rows: pd.DataFrame  # its problems, starts in the goal left out
    in_goal: int  # starts in the goal left out

    @property
    def rate(self) -> float:
        return self.k / self.n

    def text(self) -> str:
        configs = ", ".join(sorted(set(self.rows["model"] + "/" + self.rows["sampler"])))
        policies = ", ".join(sorted(set(self.rows["closed_loop_policy"]) - {""})) or "closed loop"
        seeds = self.rows["model_seed"].nunique() if "model_seed" in self.rows else 1
        return (f"ActivePusher {self.k}/{self.n} ({configs}, {policies}, {self.size} pushes, {seeds} model "
                f"seed{'s' if seeds != 1 else ''}; {self.in_goal} starts in the goal left out)")


def reference(problems: pd.DataFrame, task: str) -> Reference | None:
    """ActivePusher's closed loop on `task` (see the module docstring); None when none ran."""
    if problems.empty or not set(paired.RECORD_COLUMNS) <= set(problems.columns):
        return None
    df = paired.closed_loop_cells(paired.normalised(problems), task)
    if "closed_loop_policy" not in df:
        df = df.assign(closed_loop_policy="")
    goal = df["start_in_goal"] if "start_in_goal" in df else pd.Series(False, index=df.index)
    kept = df[~goal]
    if kept.empty:
        return None
    return Reference(int(kept["success"].sum()), len(kept), int(kept["data_size"].max()), kept, int(goal.sum()))


def _hacman_starts(n_problems: int) -> tuple[int, int] | None:
    """(start seed, problems) of HACMan's evaluation as configs/rl/hacman.yaml sets it, when the
    curves' n_problems agrees with it; None when they do not (the starts are then not known)."""
    from components.rl.config import load_hacman_config

    cfg = load_hacman_config()
    return (cfg.problem_seed, cfg.eval_problems) if cfg.eval_problems == n_problems else None


def same_starts(ref: Reference, n_problems: int) -> str:
    """Whether ActivePusher's starts are HACMan's, from the records' start seed and problem id."""
    if not {"seed", "problem"} <= set(ref.rows.columns):
        return "whether they are HACMan's starts is not recorded (no start seed in the problems)"
    starts = ref.rows[["seed", "problem"]].drop_duplicates()
    per_start = len(ref.rows) / len(starts)
    repeated = (f"; its {len(ref.rows)} problems are {len(starts)} starts × {per_start:.3g} (model seeds or "
                "repetitions), counted as independent") if per_start > 1 else ""
    hac = _hacman_starts(n_problems)
    if hac is None:
        return f"HACMan's {n_problems} evaluation starts are not those of configs/rl/hacman.yaml: not known{repeated}"
    seed, count = hac
    shared = int(((starts["seed"] == seed) & (starts["problem"] < count)).sum())
    if shared == len(starts):
        said = f"the same starts: all {shared} of ActivePusher's are among HACMan's {count}"
    else:
        said = (f"{shared} of ActivePusher's {len(starts)} starts are among HACMan's {count} (start seed {seed}), "
                "the rest other draws of the same start region")
    return said + repeated


# ---- the claims ---------------------------------------------------------------------------------

def _budget(hac: pd.DataFrame) -> str:
    """How far HACMan's curve goes, and over how many seeds: said in every row."""
    top, seeds = int(hac["interactions"].max()), int(hac["seeds"].max())
    partial = f"{top:,} of the paper's {paper.HACMAN_INTERACTIONS:,} interactions" \
        if top < paper.HACMAN_INTERACTIONS else f"{top:,} interactions"
    return f"HACMan {seeds} seed{'s' if seeds != 1 else ''}, evaluated up to {partial}"


def _compared(hac: pd.DataFrame, ref: Reference) -> pd.DataFrame:
    ci = [paired.newcombe_independent(kh, nh, ref.k, ref.n) for kh, nh in zip(hac["k"], hac["n"])]
    return hac.assign(d=hac["rate"] - ref.rate, d_lo=[c[0] for c in ci], d_hi=[c[1] for c in ci])


def _n_for_2pts(kh: int, nh: int, ref: Reference) -> int:
    p_h = kh / nh

    def half(m: float) -> float:
        lo, hi = paired.newcombe_independent(p_h * m, m, ref.rate * m, m)
        return (hi - lo) / 2

    return paired.n_for_half_width(half, ref.n)


def _at(row: pd.Series) -> str:
    return (f"{int(row['k'])}/{int(row['n'])} at {int(row['interactions']):,} interactions "
            f"(HACMan − ActivePusher {row['d']:+.3f} [{row['d_lo']:+.3f}, {row['d_hi']:+.3f}])")


def region_claim(hac: pd.DataFrame, ref: Reference) -> paired.Result:
    """Region: the interactions ratio at which HACMan reaches ActivePusher, as a bracket."""
    name = "HACMan region"
    c = _compared(hac, ref)
    reached = np.flatnonzero(~(c["d_hi"] < 0))
    first = int(reached[0]) if len(reached) else None
    prev = c.iloc[first - 1] if first else (c.iloc[-1] if first is None else None)
    lo = float(prev["interactions"]) / ref.size if prev is not None else 0.0
    hi = float(c.iloc[first]["interactions"]) / ref.size if first is not None else math.inf
    early = c[(c["interactions"] < paper.HACMAN_RATIO * ref.size) & (c["d_lo"] > 0)]
    if not early.empty:
        v = paired.CONTRADICTED
    elif lo >= paper.HACMAN_RATIO:
        v = paired.SUPPORTED
    else:
        v = paired.NOT_RESOLVED
    at = c.iloc[first] if first is not None else c.iloc[-1]
    if first is None:
        crossing = f"HACMan credibly below at every evaluation, never reaching it: last {_at(at)}"
    else:
        before = f"credibly below up to {_at(prev)}; " if prev is not None else "not credibly below at its first evaluation; "
        crossing = f"HACMan {before}reaches it at {_at(at)}"
    if not early.empty:
        crossing += f"; credibly above with under {paper.HACMAN_RATIO}× at {_at(early.iloc[0])}"
    detail = f"{ref.text()}; {crossing}; {_budget(hac)}; {same_starts(ref, int(at['n'] / at['seeds']))}"
    return paired.Result(name, "all", hi, lo, hi, ref.n, _n_for_2pts(int(at["k"]), int(at["n"]), ref), METHOD, v,
                         detail)


def edge_claim(hac: pd.DataFrame, ref: Reference) -> paired.Result:
    """Edge: HACMan at its largest budget against ActivePusher."""
    last = _compared(hac, ref).iloc[-1]
    v = paired.verdict(float(last["d_lo"]), float(last["d_hi"]), "less")
    detail = (f"{ref.text()}; HACMan {_at(last)}, its largest budget; {_budget(hac)}"
              f"{'' if last['interactions'] >= paper.HACMAN_INTERACTIONS else ' (its curve may still rise)'}; "
              f"{same_starts(ref, int(last['n'] / last['seeds']))}")
    return paired.Result("HACMan edge", "all", float(last["d"]), float(last["d_lo"]), float(last["d_hi"]), ref.n,
                         _n_for_2pts(int(last["k"]), int(last["n"]), ref), METHOD, v, detail)


CLAIMS: dict[str, Callable[[pd.DataFrame, Reference], paired.Result]] = {
    "push_to_region": region_claim, "push_to_edge": edge_claim}


def claim(curves: pd.DataFrame | None, problems: pd.DataFrame, task: str) -> paired.Result:
    """One HACMan claim on `task` (see the module docstring) under the protocol `problems` ran."""
    def empty(why: str) -> paired.Result:
        return paired.Result(f"HACMan {TASK_CLAIMS[task]}", "all", math.nan, math.nan, math.nan, 0, 0, METHOD, why,
                             why)

    if curves is None:
        return empty(NO_CURVES)
    ref = reference(problems, task)
    if ref is None:
        return empty(NO_REFERENCE)
    hac = pooled(curves[curves["task"] == task])
    if hac.empty:
        return empty(f"{NO_CURVES} for {task}")
    return CLAIMS[task](hac, ref)
