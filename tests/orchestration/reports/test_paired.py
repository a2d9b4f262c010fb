"""The paired statistics against hand-worked cases, the verdict rules at their boundaries, and
the planning claims computed from a per-problem table alone (and again after a CSV round trip)."""

from __future__ import annotations

import io
import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from components.config import ConfigError
from orchestration.reports import paired, paper, reproduction
from tests.orchestration.reports import synthetic

Z = 1.959963984540054


# ---- McNemar ------------------------------------------------------------------------------------

def test_exact_mcnemar_on_hand_worked_tables() -> None:
    assert paired.mcnemar_exact(0, 5) == pytest.approx(2 * 0.5**5)  # all discordant pairs one way
    assert paired.mcnemar_exact(5, 0) == paired.mcnemar_exact(0, 5)  # two-sided
    assert paired.mcnemar_exact(1, 9) == pytest.approx(2 * (1 + 10) / 2**10)  # 2 P(X ≤ 1 | 10, ½)
    assert paired.mcnemar_exact(4, 1) == pytest.approx(2 * (1 + 5) / 32)
    assert paired.mcnemar_exact(3, 3) == 1.0
    assert paired.mcnemar_exact(0, 0) == 1.0  # no discordant pairs: nothing against equality


# ---- intervals ----------------------------------------------------------------------------------

def test_newcombe_paired_all_ties_is_symmetric_about_zero() -> None:
    # 10 both succeed, 10 both fail: p1 = p2 = ½; Wilson half-width for 10/20 by hand, φ = (100 − 10)/100
    w = Z * math.sqrt(0.25 / 20 + Z**2 / (4 * 400)) / (1 + Z**2 / 20)
    lo, hi = paired.newcombe_paired(10, 0, 0, 10)
    assert hi == pytest.approx(w * math.sqrt(2 - 2 * 0.9)) and lo == pytest.approx(-hi)
    assert hi == pytest.approx(0.08976, abs=1e-5)


def test_newcombe_paired_when_everything_succeeds() -> None:
    # no discordant pairs, all 20 successes: both margins' Wilson lower limit n / (n + z²), φ = 0
    lo, hi = paired.newcombe_paired(20, 0, 0, 0)
    assert hi == pytest.approx(1 - 20 / (20 + Z**2)) and lo == pytest.approx(-hi)


def test_newcombe_paired_one_sided_table() -> None:
    # every pair discordant the same way: p1 = 1, p2 = 0
    lo, hi = paired.newcombe_paired(0, 10, 0, 0)
    assert hi == 1.0 and lo == pytest.approx(1 - math.sqrt(2) * Z**2 / (10 + Z**2))
    assert paired.verdict(lo, hi) == paired.SUPPORTED


def test_clopper_pearson_matches_scipy_and_the_closed_form_at_the_ends() -> None:
    for k, n in ((0, 10), (3, 17), (7, 20), (80, 80)):
        ci = stats.binomtest(k, n).proportion_ci(method="exact")
        assert paired.clopper_pearson(k, n) == pytest.approx((ci.low, ci.high))
    assert paired.clopper_pearson(80, 80) == pytest.approx((0.025 ** (1 / 80), 1.0))
    assert paired.clopper_pearson(0, 80) == pytest.approx((0.0, 1 - 0.025 ** (1 / 80)))


def test_newcombe_independent_is_the_square_and_add_of_wilson_limits() -> None:
    lo, hi = paired.newcombe_independent(10, 10, 5, 10)
    l1, _ = paired.wilson(10, 10)
    l2, u2 = paired.wilson(5, 10)
    assert lo == pytest.approx(0.5 - math.hypot(1 - l1, u2 - 0.5)) and hi == pytest.approx(0.5 + (0.5 - l2))


# ---- bootstrap ----------------------------------------------------------------------------------

def test_bootstrap_of_two_pairs_spans_both_values() -> None:
    # resampling 2 pairs: mean 1 (¼), 2 (½), 3 (¼): the 2.5 % and 97.5 % quantiles are 1 and 3
    v = np.array([1.0, 3.0])
    assert paired.bootstrap(lambda i: v[i].mean(axis=1), 2) == (1.0, 3.0)


def test_bootstrap_of_identical_pairs_is_a_point_and_ties_give_zero_change() -> None:
    u = np.array([4.0, 5.0, 6.0])
    assert paired.relative_change(u, u * 1.1) == pytest.approx((10.0, 10.0, 10.0))  # every pair +10 %
    assert paired.relative_change(u, u) == (0.0, 0.0, 0.0)  # all ties


def test_bootstrap_is_seeded() -> None:
    rng = np.random.default_rng(3)
    u, a = rng.uniform(1, 2, 50), rng.uniform(1, 2.5, 50)
    first = paired.relative_change(u, a)
    assert paired.relative_change(u, a) == first  # reruns give the same numbers
    assert paired.relative_change(u, a, seed=1) != first  # the seed is what fixes them
    assert first[1] < first[0] < first[2]


def test_n_for_two_points_inverts_the_interval() -> None:
    def half(m: float) -> float:
        lo, hi = paired.clopper_pearson(m, m)
        return (hi - lo) / 2

    # all successes: width 1 − 0.025^(1/n) ≤ 0.04 first at n ≥ ln 0.025 / ln 0.96 = 90.4
    assert paired.n_for_half_width(half, 80) == 91


# ---- verdicts at their boundaries ---------------------------------------------------------------

@pytest.mark.parametrize(("lo", "hi", "claimed", "want"), [
    (1e-9, 1.0, "greater", paired.SUPPORTED),
    (0.0, 1.0, "greater", paired.NOT_RESOLVED),  # touching 0 is not on the claimed side
    (-1.0, -1e-9, "greater", paired.CONTRADICTED),
    (-1.0, 0.0, "greater", paired.NOT_RESOLVED),
    (-1.0, -1e-9, "less", paired.SUPPORTED),
    (1e-9, 1.0, "less", paired.CONTRADICTED),
    (math.nan, math.nan, "greater", paired.NO_PAIRS),
])
def test_verdict_boundaries(lo: float, hi: float, claimed: str, want: str) -> None:
    assert paired.verdict(lo, hi, claimed) == want


@pytest.mark.parametrize(("lo", "hi", "want"), [
    (9.0, 13.0, paired.SUPPORTED),  # the band's own ends are inside it
    (8.99, 13.0, paired.BAND_UNRESOLVED),
    (5.7, 31.1, paired.BAND_UNRESOLVED),  # the issue's authors' protocol figure
    (13.01, 20.0, paired.CONTRADICTED),
    (2.0, 8.99, paired.CONTRADICTED),
    (-3.0, -1.0, paired.CONTRADICTED),
    (0.0, 20.0, paired.NOT_RESOLVED),
    (-1.0, 10.0, paired.NOT_RESOLVED),
])
def test_band_verdict_boundaries(lo: float, hi: float, want: str) -> None:
    assert paired.band_verdict(lo, hi) == want


def test_the_papers_band_has_one_home(monkeypatch: pytest.MonkeyPatch) -> None:
    """Both the mean-based row and the interval's verdict read `paper.PATH_BAND`: moved, both move."""
    plc = pd.DataFrame([{"loop": "open", "protocol": "authors", "length": "se2", "change_pct": 11.0}])
    row = reproduction.path_length_claim(plc, "authors", "se2")
    assert row["verdict"] == "holds" and row["claim"].startswith("active paths +9–13 % longer")
    assert paired.band_verdict(10.0, 12.0) == paired.SUPPORTED
    monkeypatch.setattr(paper, "PATH_BAND", (20.0, 30.0))
    row = reproduction.path_length_claim(plc, "authors", "se2")
    assert row["verdict"] == "does not hold" and "within [+20, +30] %" in row["criterion"]
    assert paired.band_verdict(10.0, 12.0) == paired.CONTRADICTED


def test_floor_verdict_boundaries() -> None:
    assert paired.floor_verdict(0.964, 1.0, 0.964) == paired.SUPPORTED
    assert paired.floor_verdict(0.95, 1.0, 0.964) == paired.NOT_RESOLVED
    assert paired.floor_verdict(0.5, 0.9639, 0.964) == paired.CONTRADICTED


# ---- claims from a table ------------------------------------------------------------------------

def _pair_rows(outcomes: list[tuple[bool, bool]], goal: tuple[int, ...] = (), **extra) -> pd.DataFrame:
    """Open-loop rows: one (uniform, active) success pair per problem."""
    rows = []
    for i, (u, a) in enumerate(outcomes):
        for sampler, s in (("uniform", u), ("active", a)):
            rows.append({"task": "push_to_region", "protocol": "authors", "model": "residual-bait", "model_seed": 0,
                         "data_size": 100, "closed_loop_policy": "", "closed_loop": False, "problem": i,
                         "repetition": 0, "sampler": sampler, "success": s or i in goal, "start_in_goal": i in goal,
                         "plan_solved": True, "planned_pushes": 4.0, "path_length": 0.4,
                         "tracking_error_push": 0.02, "tracking_error_state": 0.03, **extra})
    return pd.DataFrame(rows)


def test_success_difference_counts_discordant_pairs_and_leaves_starts_in_the_goal_out() -> None:
    # 4 active-only, 1 uniform-only, 3 both, 2 neither, plus 2 starts in the goal
    outcomes = [(False, True)] * 4 + [(True, False)] + [(True, True)] * 3 + [(False, False)] * 2 + [(False, False)] * 2
    r = paired.success_difference(_pair_rows(outcomes, goal=(10, 11)))
    assert r.n == 10 and r.estimate == pytest.approx(0.3)
    assert (r.lo, r.hi) == pytest.approx(paired.newcombe_paired(3, 4, 1, 2))
    assert "McNemar p = 0.375" in r.detail and "2 starts in the goal left out" in r.detail
    assert "with them: active 9/12" in r.detail and "uniform 6/12" in r.detail


def test_all_ties_resolve_nothing() -> None:
    r = paired.success_difference(_pair_rows([(True, True)] * 15 + [(False, False)] * 15))
    assert r.estimate == 0.0 and r.verdict == paired.NOT_RESOLVED and "McNemar p = 1" in r.detail
    assert r.n_for_2pts > r.n


def test_path_length_pairs_only_problems_both_solved_exactly() -> None:
    df = _pair_rows([(True, True)] * 4)
    df.loc[df["sampler"] == "active", "planned_pushes"] = 5.0  # +25 %
    unsolved = (df["problem"] == 3) & (df["sampler"] == "active")
    df.loc[unsolved, ["plan_solved", "planned_pushes"]] = [False, 100.0]  # an approximate plan's length
    r = paired.length_change(df, "planned_pushes")
    assert r.n == 3 and (r.estimate, r.lo, r.hi) == pytest.approx((25.0, 25.0, 25.0))
    assert r.verdict == paired.CONTRADICTED  # +25 % lies beyond the paper's band


def test_a_key_with_two_rows_per_sampler_is_refused() -> None:
    df = _pair_rows([(True, False)] * 2)
    with pytest.raises(ConfigError, match="more than one row for task=push_to_region.*problem=0"):
        paired.pairs(pd.concat([df, df.iloc[[0]]]), "success")


def test_closed_loop_rate_against_what_the_papers_100_of_100_supports() -> None:
    df = synthetic.problems_table(seeds=4, problems=25)
    authors = paired.normalised(df[df["protocol"] == "authors"])
    r = paired.closed_loop_region(authors)
    assert r.n == 4 * 23 and r.estimate == 1.0  # residual-BAIT/active, region: all succeed; 2 × 4 starts in the goal
    assert r.lo == pytest.approx(0.025 ** (1 / r.n)) and r.verdict == paired.NOT_RESOLVED  # 0.960 < 0.964
    assert "8 starts in the goal left out (with them 100/100" in r.detail


def test_claims_from_the_table_and_again_from_its_csv() -> None:
    df = synthetic.problems_table(seeds=2, problems=15)
    claims = paired.planning_claims(df)
    again = paired.planning_claims(pd.read_csv(io.StringIO(df.to_csv(index=False))))
    pd.testing.assert_frame_equal(claims, again)  # a reader holding the CSV redoes every verdict
    pooled = claims[claims["scope"] == "all"].set_index(["protocol", "key"])["verdict"]
    assert pooled[("authors", "success")] == paired.SUPPORTED  # active +0.15 built in
    assert pooled[("simulation", "tracking:tracking_error_push")] == paired.SUPPORTED
    assert pooled[("simulation", "length:path_length")] == paired.SUPPORTED  # +11 %, inside the band
    scopes = set(claims["scope"])
    assert {"task=push_to_edge", "data_size=10", "model_seed=1", "model=residual-bait"} <= scopes


def test_a_claim_not_supported_says_which_part_carries_it() -> None:
    df = synthetic.problems_table(seeds=2, problems=15, active_gain=0.0)
    edge = (df["task"] == "push_to_edge") & (df["sampler"] == "active") & ~df["closed_loop"]
    df.loc[edge, "success"] = True  # active better on the edge task only
    claims = paired.planning_claims(df)
    why = paired.carried_by(claims, "authors", "success")
    assert "supported in task=push_to_edge" in why and "task=push_to_region" not in why.split(";")[0]


def test_a_table_without_the_pairing_columns_gives_no_claims() -> None:
    df = synthetic.problems_table(seeds=1, problems=3).drop(columns=["model_seed", "closed_loop_policy"])
    assert not paired.has_pairing(df) and paired.planning_claims(df).empty
