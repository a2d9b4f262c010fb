"""Paired statistics of the planning claims, computed from the per-problem table alone
(`planning_problems.csv`, one row per planning problem), so that anyone holding that table can
redo every verdict:

    import pandas as pd
    from orchestration.reports import paired
    claims = paired.planning_claims(pd.read_csv("docs/reproduction/planning_problems.csv"))

The table needs, per row: the pairing key `PAIR_KEY` (model as MODEL-STRATEGY, e.g.
residual-bait; closed_loop_policy "" for open loop), `sampler`, `closed_loop`, `start_in_goal`,
`success`, `plan_solved`, and for the lengths and tracking errors `planned_pushes`,
`path_length`, `tracking_error_push`, `tracking_error_state` (`components.records.ProblemRecord`'s
columns, as the report gathers them). Uniform and active sampling are compared on the same
problem, planned with the same model: two rows pair when they agree on `PAIR_KEY`. Why
paired: the problems and the models are most of the variance, and a pair cancels both, so a
paired test sees a difference that the two samplers' means, compared as independent, would need
several times the problems to see.

- success: exact McNemar test on the discordant pairs, and the paired difference with Newcombe's
  hybrid score interval for paired proportions (Wilson limits per margin, the correlation term
  with its continuity correction);
- path length (planned pushes and SE(2) length): the relative change of the mean on the problems
  both samplers solved exactly, with a seeded percentile bootstrap over pairs;
- tracking errors: the relative change of the mean on the problems both executed, bootstrapped
  likewise;
- closed-loop success: the count with its exact (Clopper-Pearson) interval.

Verdicts are three-valued: supported (the 95 % interval lies on the claimed side), contradicted
(on the other side), not resolved (neither); the path-length band adds "longer, band
unresolved". Every row carries n and the n that the same interval, at the observed proportions
or spread, would need to be ±2 points wide. The intervals treat pairs as independent: pooled
over model seeds, a seed whose model is worse than the others weighs as its problems do; the
breakdown by `model_seed` is where that shows. Problems that start in the goal are free
successes: success is given with and without them, and the verdicts are taken without them.
No plotting here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from functools import partial

import numpy as np
import pandas as pd
from scipy import stats

from components.config import ConfigError
from components.planning.sampling import SAMPLERS
from orchestration.reports import paper

PAIR_KEY = ("task", "protocol", "model", "model_seed", "data_size", "closed_loop_policy", "problem", "repetition")
# the columns a sweep recorded before per-problem pairing lacks
PAIRING_COLUMNS = ("model_seed", "data_size", "repetition", "closed_loop_policy", "start_in_goal")
RECORD_COLUMNS = ("sampler", "closed_loop", "success", "plan_solved")  # every problems.csv has them
BOOLEAN_COLUMNS = ("success", "plan_solved", "start_in_goal", "closed_loop")
CONFIDENCE = 0.95
HALF_WIDTH = 0.02  # "±2 points": the precision each row says how many problems would reach
BOOTSTRAP_SEED = 0
BOOTSTRAP_RESAMPLES = 10_000
LENGTHS = {"planned_pushes": "planned pushes", "path_length": "SE(2) length"}
TRACKING = {"tracking_error_push": "the authors' per-push ΔT error", "tracking_error_state": "our state deviation"}
BREAKDOWN = ("task", "data_size", "model_seed", "model")
# a closed-loop claim is about one configuration: broken down by its policy, not by model
CLOSED_LOOP_BREAKDOWN = ("closed_loop_policy", "data_size", "model_seed")

SUPPORTED = "supported"
CONTRADICTED = "contradicted"
NOT_RESOLVED = "not resolved"
BAND_UNRESOLVED = "longer, band unresolved"
NO_PAIRING = "no per-problem pairing"
NO_PAIRS = "no pairs"
NO_DATA = "no data"

Z = float(stats.norm.ppf(0.5 + CONFIDENCE / 2))


# ---- the table ----------------------------------------------------------------------------

def has_pairing(problems: pd.DataFrame) -> bool:
    """Whether the table carries what pairing needs (sweeps recorded before it do not)."""
    return not problems.empty and set(PAIR_KEY) | set(PAIRING_COLUMNS) | set(RECORD_COLUMNS) <= set(problems.columns) \
        and bool(problems["model_seed"].notna().any())


def normalised(problems: pd.DataFrame) -> pd.DataFrame:
    """The table as read back from CSV made comparable: the open loop's empty policy (read as
    NaN) as "", flags as booleans."""
    df = problems.copy()
    if "closed_loop_policy" in df:
        df["closed_loop_policy"] = df["closed_loop_policy"].fillna("").astype(str)
    for c in BOOLEAN_COLUMNS:
        if c in df:
            df[c] = df[c].map(lambda v: str(v).strip().lower() in ("true", "1", "1.0")).astype(bool)
    return df


def pairs(problems: pd.DataFrame, metric: str, where: Callable[[pd.DataFrame], pd.Series] | None = None
          ) -> pd.DataFrame:
    """One row per pair (`PAIR_KEY`): `metric` of the uniform (`uniform`) and the active
    (`active`) row, `start_in_goal` of the problem; `where` (on the wide frame of both samplers'
    rows, columns `COL_uniform`, `COL_active`) keeps some pairs. A key with more than one row per
    sampler is an error in the table, not something to average (ConfigError naming it)."""
    key = list(PAIR_KEY)
    df = problems[problems["sampler"].isin(SAMPLERS)]
    dup = df.duplicated([*key, "sampler"])
    if dup.any():
        first = df[dup].iloc[0]
        raise ConfigError("planning problems: more than one row for " +
                          ", ".join(f"{k}={first[k]}" for k in [*key, "sampler"]) +
                          " (cells that differ only in a setting the pairing key does not name cannot be paired)")
    cols = sorted({metric, "success", "plan_solved", "start_in_goal", *TRACKING, *LENGTHS} & set(df.columns))
    side = {s: df.loc[df["sampler"] == s, [*key, *cols]].rename(columns={c: f"{c}_{s}" for c in cols})
            for s in SAMPLERS}
    wide = side["uniform"].merge(side["active"], on=key, how="inner")
    wide = wide.dropna(subset=[f"{metric}_uniform", f"{metric}_active"])
    if wide.empty:
        return pd.DataFrame(columns=[*key, "uniform", "active", "start_in_goal"])
    if where is not None:
        wide = wide[where(wide)]
    goal = wide["start_in_goal_uniform"].astype(bool) | wide["start_in_goal_active"].astype(bool)
    return wide.assign(uniform=wide[f"{metric}_uniform"], active=wide[f"{metric}_active"],
                       start_in_goal=goal).sort_values(key).reset_index(drop=True)


def open_loop(problems: pd.DataFrame) -> pd.DataFrame:
    return problems[~problems["closed_loop"].astype(bool)]


# ---- intervals ------------------------------------------------------------------------------

def mcnemar_exact(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value: the discordant pairs (b one way, c the other) against a
    fair coin; 1 when there are none (nothing contradicts equality)."""
    return 1.0 if b + c == 0 else float(stats.binomtest(int(b), int(b + c), 0.5).pvalue)


def wilson(k: float, n: float) -> tuple[float, float]:
    """Wilson's score interval for k successes in n (k may be fractional: used to size n)."""
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + Z * Z / (2 * n)) / (1 + Z * Z / n)
    half = Z * math.sqrt(p * (1 - p) / n + Z * Z / (4 * n * n)) / (1 + Z * Z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def clopper_pearson(k: float, n: float) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval for k successes in n, from the beta quantiles."""
    if n <= 0:
        return math.nan, math.nan
    a = (1 - CONFIDENCE) / 2
    lo = 0.0 if k <= 0 else float(stats.beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k >= n else float(stats.beta.ppf(1 - a, k + 1, n - k))
    return lo, hi


def newcombe_paired(both: float, first_only: float, second_only: float, neither: float) -> tuple[float, float]:
    """Newcombe's hybrid score interval for p1 − p2 from a paired 2×2 table (p1: the first's
    success rate, `both + first_only` of n): each margin's Wilson limits, combined with the
    pairs' correlation φ (continuity-corrected: |ad − bc| shrunk by n/2 when positive)."""
    n = both + first_only + second_only + neither
    if n <= 0:
        return math.nan, math.nan
    p1, p2 = (both + first_only) / n, (both + second_only) / n
    l1, u1 = wilson(both + first_only, n)
    l2, u2 = wilson(both + second_only, n)
    margins = (both + first_only) * (second_only + neither) * (both + second_only) * (first_only + neither)
    cross = both * neither - first_only * second_only
    cross = max(cross - n / 2, 0.0) if cross > 0 else cross
    phi = cross / math.sqrt(margins) if margins > 0 else 0.0
    d = p1 - p2
    lo = d - math.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    hi = d + math.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2))
    return max(-1.0, lo), min(1.0, hi)


def newcombe_independent(k1: float, n1: float, k2: float, n2: float) -> tuple[float, float]:
    """Newcombe's hybrid score interval for p1 − p2 from two independent samples."""
    if n1 <= 0 or n2 <= 0:
        return math.nan, math.nan
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson(k1, n1)
    l2, u2 = wilson(k2, n2)
    d = p1 - p2
    return max(-1.0, d - math.hypot(p1 - l1, u2 - p2)), min(1.0, d + math.hypot(u1 - p1, p2 - l2))


def bootstrap(stat: Callable[[np.ndarray], np.ndarray], n: int, seed: int = BOOTSTRAP_SEED,
              resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float]:
    """Percentile interval of `stat` over resamples of n pairs with replacement: `stat` takes an
    index array (resamples, n) and returns one value per resample. Seeded: the same pairs in the
    same order give the same interval."""
    if n == 0:
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    chunk = max(1, min(resamples, 2_000_000 // n))  # resamples drawn in chunks: bounded memory, same stream
    vals = np.concatenate([np.asarray(stat(rng.integers(0, n, size=(min(chunk, resamples - i), n))), dtype=float)
                           for i in range(0, resamples, chunk)])
    a = (1 - CONFIDENCE) / 2
    lo, hi = np.quantile(vals, [a, 1 - a])
    return float(lo), float(hi)


def relative_change(uniform: np.ndarray, active: np.ndarray, seed: int = BOOTSTRAP_SEED,
                    resamples: int = BOOTSTRAP_RESAMPLES) -> tuple[float, float, float]:
    """(estimate, lo, hi) of 100·(mean(active)/mean(uniform) − 1) %, bootstrapping the pairs."""
    u, a = np.asarray(uniform, float), np.asarray(active, float)
    if not len(u):
        return math.nan, math.nan, math.nan
    est = 100.0 * (a.mean() / u.mean() - 1.0)
    lo, hi = bootstrap(lambda i: 100.0 * (a[i].mean(axis=1) / u[i].mean(axis=1) - 1.0), len(u), seed, resamples)
    return float(est), lo, hi


def n_for_half_width(half_width_at: Callable[[float], float], n: int, target: float = HALF_WIDTH) -> int:
    """The smallest n' at which `half_width_at(n')` (an interval at the observed proportions,
    scaled to n' problems) is at most `target`; doubling, then bisecting."""
    if n <= 0:
        return 0
    hi = 1
    while half_width_at(hi) > target:
        hi *= 2
        if hi > 10**8:
            return hi
    lo = hi // 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if half_width_at(mid) <= target else (mid, hi)
    return hi


# ---- verdicts ---------------------------------------------------------------------------------

def verdict(lo: float, hi: float, claimed: str = "greater") -> str:
    """Three-valued: the interval strictly on the claimed side of 0 (`claimed` "greater" or
    "less") supports the claim, strictly on the other side contradicts it; touching or
    straddling 0 resolves nothing."""
    if math.isnan(lo) or math.isnan(hi):
        return NO_PAIRS
    above, below = lo > 0, hi < 0
    if claimed == "less":
        above, below = below, above
    return SUPPORTED if above else CONTRADICTED if below else NOT_RESOLVED


def band_verdict(lo: float, hi: float, band: tuple[float, float] | None = None) -> str:
    """The path-length band (default the paper's): the interval inside it supports it; disjoint
    from it contradicts it; overlapping it while excluding 0 says longer, with the band
    unresolved; else not resolved."""
    band = paper.PATH_BAND if band is None else band
    if math.isnan(lo) or math.isnan(hi):
        return NO_PAIRS
    if band[0] <= lo and hi <= band[1]:
        return SUPPORTED
    if hi < band[0] or lo > band[1]:
        return CONTRADICTED
    return BAND_UNRESOLVED if lo > 0 else NOT_RESOLVED


def floor_verdict(lo: float, hi: float, floor: float) -> str:
    """A rate claimed to be at least `floor`: our lower bound at or above it supports it, our
    upper bound below it contradicts it."""
    if math.isnan(lo):
        return NO_PAIRS
    return SUPPORTED if lo >= floor else CONTRADICTED if hi < floor else NOT_RESOLVED


# ---- the claims ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class Result:
    """One statistic with its interval: what a claim's verdict is read from."""

    claim: str
    scope: str  # "all", or the breakdown it is restricted to, e.g. "task=push_to_edge"
    estimate: float
    lo: float
    hi: float
    n: int
    n_for_2pts: int
    method: str
    verdict: str
    detail: str  # the counts behind it, for people

    def text(self, unit: str = "") -> str:
        if math.isnan(self.estimate):
            return self.detail or NO_PAIRS
        return f"{self.estimate:+.3g}{unit} [{self.lo:+.3g}, {self.hi:+.3g}]{unit}; {self.detail}"


def _pct(k: int, n: int) -> str:
    return f"{k}/{n} = {100 * k / n:.1f} %" if n else "0/0"


def success_difference(problems: pd.DataFrame, claim: str = "success", scope: str = "all") -> Result:
    """Active − uniform in open-loop success on the same problems, starts in the goal left out
    (they succeed under both samplers); the counts with them beside."""
    method = "exact McNemar on the discordant pairs; Newcombe's paired score interval"
    p = pairs(open_loop(problems), "success")
    if p.empty:
        return Result(claim, scope, math.nan, math.nan, math.nan, 0, 0, method, NO_PAIRS, NO_PAIRS)
    kept = p[~p["start_in_goal"]]
    u, a = kept["uniform"].astype(bool).to_numpy(), kept["active"].astype(bool).to_numpy()
    both, act, uni, neither = int((u & a).sum()), int((a & ~u).sum()), int((u & ~a).sum()), int((~u & ~a).sum())
    n = len(kept)
    lo, hi = newcombe_paired(both, act, uni, neither)
    est = (act - uni) / n if n else math.nan

    def half(m: float) -> float:
        s = m / n
        lo_, hi_ = newcombe_paired(both * s, act * s, uni * s, neither * s)
        return (hi_ - lo_) / 2

    goal = int(p["start_in_goal"].sum())
    detail = (f"active {_pct(int(a.sum()), n)} vs uniform {_pct(int(u.sum()), n)}; discordant {act} active-only, "
              f"{uni} uniform-only, McNemar p = {mcnemar_exact(act, uni):.3g}; {goal} starts in the goal left out "
              f"(with them: active {_pct(int(p['active'].astype(bool).sum()), len(p))}, uniform "
              f"{_pct(int(p['uniform'].astype(bool).sum()), len(p))})")
    return Result(claim, scope, est, lo, hi, n, n_for_half_width(half, n) if n else 0, method,
                  verdict(lo, hi, "greater") if n else NO_PAIRS, detail)


def _solved_by_both(w: pd.DataFrame) -> pd.Series:
    return w["plan_solved_uniform"].astype(bool) & w["plan_solved_active"].astype(bool)


def _change(problems: pd.DataFrame, metric: str, claim: str, scope: str,
            where: Callable[[pd.DataFrame], pd.Series] | None, claimed: str | None,
            what: str) -> Result:
    method = f"relative change of the mean, seeded percentile bootstrap over pairs ({BOOTSTRAP_RESAMPLES} resamples)"
    p = pairs(open_loop(problems), metric, where)
    p = p[np.isfinite(p["uniform"].astype(float)) & np.isfinite(p["active"].astype(float))]
    if p.empty:
        return Result(claim, scope, math.nan, math.nan, math.nan, 0, 0, method, NO_PAIRS, NO_PAIRS)
    u, a = p["uniform"].to_numpy(float), p["active"].to_numpy(float)
    est, lo, hi = relative_change(u, a)
    n = len(p)
    half = (hi - lo) / 2
    need = max(1, math.ceil(n * (half / (100 * HALF_WIDTH)) ** 2))  # a bootstrap interval narrows as 1/√n
    detail = f"{n} pairs {what}: mean {a.mean():.4g} active vs {u.mean():.4g} uniform"
    v = band_verdict(lo, hi) if claimed is None else verdict(lo, hi, claimed)
    return Result(claim, scope, est, lo, hi, n, need, method, v, detail)


def length_change(problems: pd.DataFrame, metric: str, claim: str = "", scope: str = "all") -> Result:
    """Active against uniform path length on the problems both solved exactly, against the band."""
    return _change(problems, metric, claim or f"path length ({LENGTHS[metric]})", scope, _solved_by_both, None,
                   "solved exactly by both")


def tracking_change(problems: pd.DataFrame, metric: str, claim: str = "", scope: str = "all") -> Result:
    """Active against uniform tracking error on the problems both executed (claimed: lower)."""
    return _change(problems, metric, claim or f"tracking error ({TRACKING[metric]})", scope, None, "less",
                   "executed by both")


def paper_floor() -> float:
    """The success rate that the paper's 100 % of its problems supports: its exact lower bound."""
    return clopper_pearson(paper.PROBLEMS, paper.PROBLEMS)[0]


def rate(problems: pd.DataFrame, claim: str, scope: str = "all", floor: float | None = None) -> Result:
    """A success count with its exact interval (starts in the goal left out; with them beside),
    against `floor` (default: what the paper's 100 of 100 supports, its exact lower bound)."""
    floor = paper_floor() if floor is None else floor
    method = f"exact (Clopper-Pearson) interval against ≥ {100 * floor:.1f} %"
    if problems.empty:
        return Result(claim, scope, math.nan, math.nan, math.nan, 0, 0, method, NO_DATA, NO_DATA)
    goal = problems["start_in_goal"].astype(bool) if "start_in_goal" in problems else \
        pd.Series(False, index=problems.index)
    kept = problems[~goal]
    n, k = len(kept), int(kept["success"].astype(bool).sum())
    lo, hi = clopper_pearson(k, n)
    p = k / n if n else math.nan

    def half(m: float) -> float:
        lo_, hi_ = clopper_pearson(p * m, m)
        return (hi_ - lo_) / 2

    detail = (f"{_pct(k, n)}, {int(goal.sum())} starts in the goal left out (with them "
              f"{_pct(int(problems['success'].astype(bool).sum()), len(problems))})")
    return Result(claim, scope, p, lo, hi, n, n_for_half_width(half, n) if n else 0, method,
                  floor_verdict(lo, hi, floor) if n else NO_PAIRS, detail)


def closed_loop_cells(problems: pd.DataFrame, task: str, model: str = "residual-bait", sampler: str = "active"
                      ) -> pd.DataFrame:
    """The closed-loop problems of `task` with the paper's method (`model`/`sampler`; any model
    when it did not run) at the largest data size that ran closed loop."""
    df = problems[problems["closed_loop"].astype(bool) & (problems["task"] == task)]
    ours = df[(df["model"] == model) & (df["sampler"] == sampler)]
    df = ours if not ours.empty else df
    return df[df["data_size"] == df["data_size"].max()] if not df.empty else df


# ---- all claims, and why ---------------------------------------------------------------------

def closed_loop_region(problems: pd.DataFrame, scope: str = "all") -> Result:
    """The paper's "closed-loop push-to-region reaches 100 %" on the paper method's problems."""
    return rate(closed_loop_cells(problems, "push_to_region"), "closed-loop region", scope)


# each claim's statistic, `fn(problems, scope)`; the keys name them in `planning_claims`
CLAIMS: dict[str, Callable[..., Result]] = {
    "success": partial(success_difference, claim="success"),
    **{f"tracking:{m}": partial(tracking_change, metric=m) for m in TRACKING},
    **{f"length:{m}": partial(length_change, metric=m) for m in LENGTHS},
    "closed_loop_region": closed_loop_region,
}


def planning_claims(problems: pd.DataFrame, by: Sequence[str] = BREAKDOWN) -> pd.DataFrame:
    """Every planning claim's statistic and verdict per protocol: pooled over tasks × sizes ×
    seeds (scope "all"), then restricted to each value of each column in `by` (e.g.
    "task=push_to_edge"; the closed-loop claim by `CLOSED_LOOP_BREAKDOWN`), which is where a
    claim that is not supported says who carries it.
    One row per claim × protocol × scope, the fields of `Result` plus `protocol`; empty when
    the table cannot be paired (`has_pairing`)."""
    cols = ["protocol", "key", *Result.__dataclass_fields__]
    if not has_pairing(problems):
        return pd.DataFrame(columns=cols)
    df = normalised(problems)
    rows = []
    for protocol, g in df.groupby("protocol", sort=True):
        for key, fn in CLAIMS.items():
            rows.append({"protocol": protocol, "key": key, **asdict(fn(g, scope="all"))})
            for col in (CLOSED_LOOP_BREAKDOWN if key.startswith("closed_loop") else by):
                for value in sorted(g[col].dropna().unique()):
                    r = fn(g[g[col] == value], scope=f"{col}={value}")
                    if r.n:
                        rows.append({"protocol": protocol, "key": key, **asdict(r)})
    return pd.DataFrame(rows, columns=cols)


def carried_by(claims: pd.DataFrame, protocol: str, key: str) -> str:
    """For a claim that is not supported: which parts of the breakdown are supported or
    contradicted on their own, e.g. "supported in task=push_to_region; contradicted in
    model_seed=0" (empty when no part resolves)."""
    part = claims[(claims["protocol"] == protocol) & (claims["key"] == key) & (claims["scope"] != "all")]
    said = []
    for v in (SUPPORTED, CONTRADICTED, BAND_UNRESOLVED):
        scopes = list(part.loc[part["verdict"] == v, "scope"])
        if scopes:
            said.append(f"{v} in {', '.join(scopes)}")
    return "; ".join(said) if said else "no part of the breakdown resolves on its own"
