"""The reproduction table: each claim of the paper, the paper's figure, the criterion applied,
and for each planning protocol (`components.planning.protocol`: the authors', as their scripts
ran it, and ours, `simulation`) our figure (mean ± std), what it is over (n) and whether the
claim holds — all computed from a sweep's records in the store
(`orchestration.reports.runs.collect`), never typed in. The learning claims do not depend on
the planning protocol: both columns show the same learning runs.

Claims (ICRA 2026, Experiments):
1. residual below MLP at low data (test SE(2) error at the smallest labelled size, random data);
2. BAIT below random (mean test error over the acquisition rounds, per object and model);
3. residual-BAIT reaches MLP-random's final error with ~55 % of the data (first measured size);
4. active ≥ regular planning in success (open loop);
5. active ≥ regular planning in tracking error (the authors' per-push definition; ours beside it);
6. active paths +9–13 % longer (exact plans), checked on both lengths: the SE(2) length in the
   planner's metric, and the number of planned pushes (what the authors' code counts);
7. closed-loop push-to-region reaches 100 % success.
8. (the RL baseline, `orchestration.reports.hacman`) on push-to-region HACMan reaches
   ActivePusher's closed-loop success only with ≥ 10× more interactions (the ratio, bracketed
   by HACMan's evaluations); on push-to-edge it stays below ActivePusher (at HACMan's largest
   budget).
A claim whose data the sweep did not produce is listed with "no data". The paper's figures
that the criteria use are `orchestration.reports.paper`'s. `part` names the part of the
reproduction a row belongs to (`PARTS`: learning, planning, the RL baseline), so that a README
can show the learning rows of one sweep and the planning rows of another
(`orchestration.reports.report.README_ROWS`).

Beside each protocol's mean-based verdict stand the interval columns (`ci_`, from the
per-problem table: `orchestration.reports.paired`): the statistic with its 95 % interval and
method, the pairs it is over (`ci_n`), how many a ±2-point interval would need (`n_for_2pts`),
and the three-valued verdict (`ci_verdict`); a sweep recorded before per-problem records says
"no per-problem pairing" there, and the HACMan rows say "no HACMan curves" without its curves.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from orchestration.reports import hacman, paired, paper
from orchestration.reports.analysis import mean_share, with_method

NO_DATA = paired.NO_DATA
PROTOCOL_COLUMNS = ("authors", "simulation")  # always shown, in this order; other labels after them
LENGTHS = {"se2": "SE(2) length, planner metric", "pushes": "number of planned pushes"}
SHARE_STEP = 0.10  # one measured size of the learning curves (10 of 100 pushes): the share's reading error
# which part of the reproduction a row belongs to (the `part` column): the learning claims, the
# planning claims, the RL baseline beside the planners' closed loop
PARTS = ("learning", "planning", "rl")


CI_FIELDS = ("ci", "ci_n", "n_for_2pts", "ci_verdict")
NOT_APPLICABLE = {"ci": "—", "ci_n": "", "n_for_2pts": "", "ci_verdict": "—"}


def columns(protocols: list[str]) -> list[str]:
    """The table's columns: the claim, the paper's figure, the criterion, then ours, n and the
    verdict per protocol, each followed by its interval columns (`CI_FIELDS`)."""
    return ["part", "claim", "paper", "criterion",
            *[f"{k}_{p}" for p in protocols for k in ("ours", "n", "verdict", *CI_FIELDS)]]


def _ms(values: ArrayLike) -> tuple[float, float, int]:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return math.nan, math.nan, 0
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0, len(v)


def _fmt(m: float, s: float, digits: int = 4, pct: bool = False) -> str:
    if math.isnan(m):
        return "—"
    if pct:
        return f"{m:+.1f} ± {s:.1f} %"
    return f"{m:.{digits}f} ± {s:.{digits}f}"


def _verdict(ok: bool | None) -> str:
    return NO_DATA if ok is None else ("holds" if ok else "does not hold")


def residual_below_mlp(learning: pd.DataFrame) -> dict:
    claim = "residual < MLP at low data (test SE(2) error, fewest labels)"
    row = {"claim": claim, "paper": "residual clearly lower when data is limited, every object",
           "criterion": "residual mean < MLP mean in every object, at the smallest size, same strategy"}
    if learning.empty or not {"mlp", "residual"} <= set(learning["model"]):
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    common = set(learning[learning["model"] == "mlp"]["strategy"]) & set(learning[learning["model"] == "residual"]["strategy"])
    if not common:
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    strategy = "random" if "random" in common else sorted(common)[0]
    df = learning[learning["strategy"] == strategy]
    n0 = int(df["n_labelled"].min())
    low = df[df["n_labelled"] == n0]
    per_obj = low.groupby(["object", "model"])["test_se2"].mean().unstack("model").dropna()
    res, mlp = _ms(low[low["model"] == "residual"]["test_se2"]), _ms(low[low["model"] == "mlp"]["test_se2"])
    wins = int((per_obj["residual"] < per_obj["mlp"]).sum())
    ours = (f"at {n0} pushes ({strategy}): residual {_fmt(*res[:2])} vs MLP {_fmt(*mlp[:2])}; "
            f"lower in {wins}/{len(per_obj)} objects")
    return {**row, "ours": ours, "n": res[2] + mlp[2], "verdict": _verdict(len(per_obj) > 0 and wins == len(per_obj))}


def bait_below_random(learning: pd.DataFrame) -> dict:
    row = {"claim": "BAIT < random (test SE(2) error over the rounds)",
           "paper": "active learning consistently better than random, every object",
           "criterion": "mean over seeds of (BAIT − random)/random < 0 for every object × model"}
    if learning.empty or not {"bait", "random"} <= set(learning["strategy"]):
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    n0 = int(learning["n_labelled"].min())
    rounds = learning[learning["n_labelled"] > n0]  # the initial batch is the same for both strategies
    if not {"bait", "random"} <= set(rounds["strategy"]):  # no rounds after the initial batch (rounds: 0)
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    curve = rounds.groupby(["object", "model", "strategy", "seed"])["test_se2"].mean().unstack("strategy")
    curve = curve.dropna(subset=["bait", "random"])
    if curve.empty:
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    rel = 100.0 * (curve["bait"] / curve["random"] - 1.0)
    groups = rel.groupby(["object", "model"]).mean()
    m, s, n = _ms(rel)
    wins = int((groups < 0).sum())
    ours = f"{_fmt(m, s, pct=True)} error change; lower in {wins}/{len(groups)} object × model"
    return {**row, "ours": ours, "n": n, "verdict": _verdict(len(groups) > 0 and wins == len(groups))}


def data_efficiency_claim(eff: pd.DataFrame) -> dict:
    share, most = round(100 * paper.DATA_SHARE), round(100 * (paper.DATA_SHARE + SHARE_STEP))
    row = {"claim": f"residual-BAIT reaches MLP-random's final error with ~{share} % of the data",
           "paper": f"{share} % on average",
           "criterion": f"every object reaches it and the mean first-measured share ≤ {most} % ({share} % + one "
                        f"{round(100 * SHARE_STEP)} % step)"}
    if eff.empty:
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    m, s, n, missing = mean_share(eff, "share")
    mi, si, _, _ = mean_share(eff, "share_interpolated")
    bound = "≥ " if missing else ""
    ours = (f"{bound}{100 * m:.0f} ± {100 * s:.0f} % (first measured size; {missing} of {n} objects not reached, "
            f"counted as 100 %); interpolated: {bound}{100 * mi:.0f} ± {100 * si:.0f} %")
    return {**row, "ours": ours, "n": n, "verdict": _verdict(missing == 0 and m <= paper.DATA_SHARE + SHARE_STEP)}


def _paired(planning: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Open-loop cells with both samplers, paired by task, protocol, method, size and repetition."""
    df = with_method(planning[planning["loop"] == "open"])
    idx = ["task", "protocol", "method", "data_size", "repetition"]
    wide = df.pivot_table(index=idx, columns="sampler", values=metric, aggfunc="mean")
    if not {"uniform", "active"} <= set(wide.columns):
        return pd.DataFrame(columns=["uniform", "active"])
    return wide[["uniform", "active"]].dropna().reset_index()


def active_vs_regular(planning: pd.DataFrame, metric: str, claim: str, higher_is_better: bool,
                      protocol: str) -> dict:
    sign = 1.0 if higher_is_better else -1.0
    what = "active − uniform" if higher_is_better else "uniform − active"
    row = {"claim": claim,
           "paper": "active planning consistently better than regular",
           "criterion": f"mean of ({what}) ≥ 0 over paired open-loop cells (task × model × size × repetition)"}
    pairs = _paired(planning[planning["protocol"] == protocol], metric) if not planning.empty else pd.DataFrame()
    if pairs.empty:
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    diff = sign * (pairs["active"] - pairs["uniform"])
    m, s, n = _ms(diff)
    better = int((diff >= 0).sum())
    ours = (f"{what}: {_fmt(m, s, 3)}; uniform {pairs['uniform'].mean():.3f}, active {pairs['active'].mean():.3f}; "
            f"active at least as good in {better}/{n}")
    return {**row, "ours": ours, "n": n, "verdict": _verdict(m >= 0)}


def path_length_claim(plc: pd.DataFrame, protocol: str, length: str) -> dict:
    lo, hi = paper.PATH_BAND
    row = {"claim": f"active paths +{lo:g}–{hi:g} % longer ({LENGTHS[length]})",
           "paper": f"+{lo:g}–{hi:g} % in average path length",
           "criterion": f"mean change over open-loop task × model × size within {paper.band_text()} (exact plans, "
                        f"{LENGTHS[length]})"}
    df = plc[(plc["loop"] == "open") & (plc["protocol"] == protocol) & (plc["length"] == length)] \
        if not plc.empty else plc
    if df.empty:
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    m, s, n = _ms(df["change_pct"])
    return {**row, "ours": _fmt(m, s, pct=True), "n": n, "verdict": _verdict(lo <= m <= hi)}


def closed_loop_region(planning: pd.DataFrame, protocol: str) -> dict:
    row = {"claim": "closed-loop push-to-region reaches 100 % success", "paper": "100 %",
           "criterion": "mean success ≥ 99.5 % (residual-BAIT, active sampling; else all closed-loop cells)"}
    df = planning[(planning["loop"] == "closed") & (planning["task"] == "push_to_region")
                  & (planning["protocol"] == protocol)] if not planning.empty else planning
    ours_cells = df[(df["model"] == "residual") & (df["strategy"] == "bait") & (df["sampler"] == "active")] \
        if not df.empty else df
    if not ours_cells.empty:
        df = ours_cells
    if df.empty:
        return {**row, "ours": "—", "n": 0, "verdict": NO_DATA}
    m, s, n = _ms(df["success_rate"])
    sizes = ", ".join(str(v) for v in sorted(df["data_size"].unique()))
    return {**row, "ours": f"{_fmt(m, s, 3)} success (data size {sizes})", "n": n, "verdict": _verdict(m >= 0.995)}


def hacman_claim(task: str) -> dict:
    """The RL baseline's claim on `task`: no mean-based verdict, only the interval's."""
    r = paper.HACMAN_RATIO
    if task == "push_to_region":
        row = {"claim": f"region: HACMan reaches ActivePusher's success only with ≥ {r}× more interactions",
               "paper": "HACMan can also reach 100 % but requires orders of magnitude more data",
               "criterion": f"CI: the ratio of the first HACMan evaluation not credibly below ActivePusher's "
                            f"closed-loop success (HACMan − ActivePusher reaching 0) to ActivePusher's pushes, "
                            f"bracketed by the evaluation before it: ≥ {r}× supports; HACMan credibly above with "
                            f"under {r}× contradicts"}
    else:
        row = {"claim": "edge: HACMan stays below ActivePusher",
               "paper": "HACMan struggles with distribution shift (obstacles placed differently)",
               "criterion": "CI: HACMan at its largest budget − ActivePusher's closed-loop success < 0 supports; "
                            "> 0 contradicts"}
    return {**row, "ours": "—", "n": "", "verdict": "—"}


def _band_rule() -> str:
    return f"paired bootstrap interval inside {paper.band_text()}; excluding 0 only: longer, band unresolved"


def parts(table: pd.DataFrame) -> pd.Series:
    """Each row's part of the reproduction (`PARTS`): its `part` column, or, in a table written
    before that column, read from its claim (the learning and RL claims are named as above)."""
    if "part" in table:
        return table["part"]
    empty = pd.DataFrame()
    learning = {f(empty)["claim"] for f in (residual_below_mlp, bait_below_random, data_efficiency_claim)}
    rl = {hacman_claim(task)["claim"] for task in hacman.TASK_CLAIMS}
    return table["claim"].map(lambda c: PARTS[0] if c in learning else PARTS[2] if c in rl else PARTS[1])


# the interval each planning row reads (`paired.CLAIMS`), how its estimate is shown, its rule
CI_ROWS = {
    "success": ("{:+.3f} [{:+.3f}, {:+.3f}] (active − uniform, open loop)", 1.0,
                "Newcombe's paired interval of active − uniform > 0, starts in the goal left out"),
    "tracking:tracking_error_push": ("{:+.1f} % [{:+.1f}, {:+.1f}] % (active vs uniform)", 1.0,
                                     "paired bootstrap of the relative change < 0"),
    "tracking:tracking_error_state": ("{:+.1f} % [{:+.1f}, {:+.1f}] % (active vs uniform)", 1.0,
                                      "paired bootstrap of the relative change < 0"),
    "length:path_length": ("{:+.1f} % [{:+.1f}, {:+.1f}] % (both solved)", 1.0, _band_rule()),
    "length:planned_pushes": ("{:+.1f} % [{:+.1f}, {:+.1f}] % (both solved)", 1.0, _band_rule()),
    "closed_loop_region": ("{:.1f} % [{:.1f}, {:.1f}] %", 100.0,
                           f"exact interval ≥ {100 * paired.paper_floor():.1f} % (what the paper's {paper.PROBLEMS} "
                           f"of {paper.PROBLEMS} supports), starts in the goal left out"),
}
# the HACMan rows' intervals: the region's is the ratio's bracket, the edge's a difference
HACMAN_FORMATS = {"push_to_region": "interactions ratio in ({1:.3g}×, {2:.3g}×]",
                  "push_to_edge": "{0:+.3f} [{1:+.3f}, {2:+.3f}] (HACMan − ActivePusher)"}


def ci_cells(r: paired.Result, shown: str, scale: float, why: str = "") -> dict:
    """The interval columns of one row from its `paired.Result`."""
    if math.isnan(r.estimate):
        return {"ci": r.detail, "ci_n": r.n, "n_for_2pts": r.n_for_2pts, "ci_verdict": r.verdict}
    text = f"{shown.format(scale * r.estimate, scale * r.lo, scale * r.hi)}; {r.detail}; {r.method}"
    if why:
        text += f"; breakdown: {why}"
    return {"ci": text, "ci_n": r.n, "n_for_2pts": r.n_for_2pts, "ci_verdict": r.verdict}


def _ci_for(claims: pd.DataFrame, protocol: str, key: str) -> dict:
    shown, scale, _ = CI_ROWS[key]
    if claims.empty:
        return {"ci": paired.NO_PAIRING, "ci_n": 0, "n_for_2pts": 0, "ci_verdict": paired.NO_PAIRING}
    row = claims[(claims["protocol"] == protocol) & (claims["key"] == key) & (claims["scope"] == "all")]
    if row.empty:
        return {"ci": paired.NO_PAIRS, "ci_n": 0, "n_for_2pts": 0, "ci_verdict": NO_DATA}
    r = paired.Result(**{k: row.iloc[0][k] for k in paired.Result.__dataclass_fields__})
    why = paired.carried_by(claims, protocol, key) if r.verdict != paired.SUPPORTED else ""
    return ci_cells(r, shown, scale, why)


def reproduction_table(learning: pd.DataFrame, eff: pd.DataFrame, planning: pd.DataFrame,
                       plc: pd.DataFrame, problems: pd.DataFrame | None = None,
                       curves: pd.DataFrame | None = None, claims: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per claim (see the module docstring), per protocol the columns ours / n / verdict
    and the interval columns: the authors' and ours always, any other protocol label the sweep
    recorded after them; `n` counts what the mean is over. `problems`: the per-problem table
    (the intervals come from `paired.planning_claims` of it, or `claims` when already computed);
    `curves`: HACMan's (`hacman.read_curves`), None when there are none."""
    problems = pd.DataFrame() if problems is None else problems
    claims = paired.planning_claims(problems) if claims is None else claims
    seen = sorted(set(planning["protocol"])) if not planning.empty else []
    protocols = [*PROTOCOL_COLUMNS, *[p for p in seen if p not in PROTOCOL_COLUMNS]]
    learning_rows = [residual_below_mlp(learning), bait_below_random(learning), data_efficiency_claim(eff)]
    keys = list(CI_ROWS)
    per_protocol = {p: [
        active_vs_regular(planning, "success_rate", "active ≥ regular planning in success", True, p),
        active_vs_regular(planning, "tracking_error_push",
                          "active ≥ regular in tracking error (authors' per-push ΔT error)", False, p),
        active_vs_regular(planning, "tracking_error_state",
                          "active ≥ regular in tracking error (our state deviation)", False, p),
        *[path_length_claim(plc, p, length) for length in LENGTHS],
        closed_loop_region(planning, p),
    ] for p in protocols}
    by_protocol = {p: problems[problems["protocol"] == p] if "protocol" in problems else problems
                   for p in protocols}
    rows = []
    for i, base in enumerate(learning_rows + per_protocol[protocols[0]]):
        planning_row = i >= len(learning_rows)
        criterion = base["criterion"]
        if planning_row:
            criterion += f" | CI: {CI_ROWS[keys[i - len(learning_rows)]][2]}"
        row = {"part": PARTS[1] if planning_row else PARTS[0], "claim": base["claim"], "paper": base["paper"],
               "criterion": criterion}
        for p in protocols:
            r = per_protocol[p][i - len(learning_rows)] if planning_row else base
            ci = _ci_for(claims, p, keys[i - len(learning_rows)]) if planning_row else NOT_APPLICABLE
            row.update({f"ours_{p}": r["ours"], f"n_{p}": r["n"], f"verdict_{p}": r["verdict"],
                        **{f"{k}_{p}": ci[k] for k in CI_FIELDS}})
        rows.append(row)
    for task in hacman.TASK_CLAIMS:
        base = hacman_claim(task)
        row = {"part": PARTS[2], **{k: base[k] for k in ("claim", "paper", "criterion")}}
        for p in protocols:
            ci = ci_cells(hacman.claim(curves, by_protocol[p], task), HACMAN_FORMATS[task], 1.0)
            row.update({f"ours_{p}": base["ours"], f"n_{p}": base["n"], f"verdict_{p}": base["verdict"],
                        **{f"{k}_{p}": ci[k] for k in CI_FIELDS}})
        rows.append(row)
    return pd.DataFrame(rows, columns=columns(protocols))
