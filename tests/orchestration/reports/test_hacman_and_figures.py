"""The HACMan claims against ActivePusher's closed loop (and without HACMan's curves), and the
planning figures drawn from a small synthetic per-problem table."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.image as mpimg
import pandas as pd
import pytest

from components.config import ConfigError
from orchestration.reports import analysis, figures, hacman, paired
from tests.orchestration.reports import synthetic


@pytest.fixture(scope="module")
def authors() -> pd.DataFrame:
    df = synthetic.problems_table(seeds=2, problems=20)
    return df[df["protocol"] == "authors"]


def test_no_curves_says_so(authors: pd.DataFrame) -> None:
    for task in hacman.TASK_CLAIMS:
        r = hacman.claim(None, authors, task)
        assert r.verdict == hacman.NO_CURVES and r.n == 0
    assert hacman.claim(synthetic.hacman_curves(), authors[~authors["closed_loop"]], "push_to_edge").verdict == \
        hacman.NO_REFERENCE


def _curve(task: str, points: dict[int, int], n: int = 100, seed: int = 0) -> pd.DataFrame:
    return pd.DataFrame([{"task": task, "seed": seed, "interactions": x, "success": k / n, "n_problems": n}
                         for x, k in points.items()])


def test_region_ratio_is_bracketed_by_the_evaluations_around_the_crossing(authors: pd.DataFrame) -> None:
    # ActivePusher: 36/36 outside the goal (4 more in it) at 100 pushes; HACMan (2 seeds × 20 problems) 18/40 at
    # 10,000 interactions, credibly below, then 40/40 at 20,000: it reaches it after 100×, by 200×
    r = hacman.claim(synthetic.hacman_curves(region_at=20_000), authors, "push_to_region")
    assert r.verdict == paired.SUPPORTED and r.n == 36  # its starts in the goal left out
    assert (r.lo, r.hi) == (100, 200)
    assert "credibly below up to 18/40 at 10,000 interactions" in r.detail and "reaches it at 40/40 at 20,000" in r.detail
    assert "4 starts in the goal left out" in r.detail and "HACMan 2 seeds, evaluated up to 100,000 interactions" in r.detail


@pytest.mark.parametrize("points, bracket, want", [
    ({500: 10, 1_000: 20, 1_500: 100}, (10, 15), paired.SUPPORTED),  # below at 10×: the ratio is over 10
    ({500: 10, 1_000: 100, 1_500: 100}, (5, 10), paired.NOT_RESOLVED),  # reaches it by 10×, not shown above it
    ({1_000: 100}, (0, 10), paired.NOT_RESOLVED),  # at its first evaluation: nothing below it
    ({5_000: 8, 10_000: 8}, (100, math.inf), paired.SUPPORTED),  # never reaches it in its budget so far
])
def test_region_verdict_follows_where_hacman_reaches_activepusher(authors: pd.DataFrame, points: dict[int, int],
                                                                  bracket: tuple[float, float], want: str) -> None:
    r = hacman.claim(_curve("push_to_region", points), authors, "push_to_region")
    assert (r.lo, r.hi) == bracket and r.verdict == want
    if math.isinf(bracket[1]):
        assert "never reaching it" in r.detail


def test_region_hacman_above_activepusher_with_fewer_than_ten_times_contradicts(authors: pd.DataFrame) -> None:
    weak = authors.copy()
    region = (weak["task"] == "push_to_region") & weak["closed_loop"] & ~weak["start_in_goal"]
    weak.loc[region, "success"] = [i % 4 == 0 for i in range(int(region.sum()))]  # ActivePusher 9/36
    curves = _curve("push_to_region", {500: 40}, n=40)
    r = hacman.claim(curves, weak, "push_to_region")
    assert r.verdict == paired.CONTRADICTED and "credibly above with under 10× at 40/40 at 500" in r.detail
    assert hacman.claim(curves, authors, "push_to_region").verdict == paired.NOT_RESOLVED  # against 36/36: a tie


def test_edge_verdict_at_hacmans_largest_budget(authors: pd.DataFrame) -> None:
    # ActivePusher's edge closed loop: 28/40 here; HACMan at 100,000 interactions 12/40, 30/40, 40/40
    edge = authors[authors["task"] == "push_to_edge"]
    ap = paired.closed_loop_cells(paired.normalised(edge), "push_to_edge")
    assert (int(ap["success"].sum()), len(ap)) == (28, 40)
    below = hacman.claim(synthetic.hacman_curves(edge_best=0.3), authors, "push_to_edge")
    assert below.verdict == paired.SUPPORTED and below.hi < 0 and "HACMan 12/40 at 100,000 interactions" in below.detail
    close = hacman.claim(synthetic.hacman_curves(edge_best=0.75), authors, "push_to_edge")
    assert close.verdict == paired.NOT_RESOLVED and close.lo < 0 < close.hi
    above = hacman.claim(synthetic.hacman_curves(edge_best=1.0), authors, "push_to_edge")
    assert above.verdict == paired.CONTRADICTED and above.lo > 0
    assert (above.lo, above.hi) == pytest.approx(paired.newcombe_independent(40, 40, 28, 40))
    assert "may still rise" not in above.detail  # the paper's budget reached


def test_a_partial_one_seed_curve_says_so_and_whether_the_starts_are_hacmans(authors: pd.DataFrame) -> None:
    curves = _curve("push_to_edge", {25_000: 34, 30_000: 83})  # one seed, 30,000 interactions, 100 problems
    drawn = hacman.pooled(curves)  # what the figure draws: exact intervals
    assert (drawn["lo"].iloc[1], drawn["hi"].iloc[1]) == pytest.approx(paired.clopper_pearson(83, 100))
    r = hacman.claim(curves, authors, "push_to_edge")
    assert "HACMan 1 seed, evaluated up to 30,000 of the paper's 100,000 interactions (its curve may still rise)" \
        in r.detail and "83/100 at 30,000" in r.detail
    assert "not recorded" in r.detail  # this table has no start seed
    # HACMan evaluates problems 0–99 of start seed 0 (configs/rl/hacman.yaml); these are problems 0–19
    same = hacman.claim(curves, authors.assign(seed=0), "push_to_edge")
    assert "the same starts: all 20 of ActivePusher's are among HACMan's 100" in same.detail
    assert "its 40 problems are 20 starts × 2 (model seeds or repetitions)" in same.detail
    own = hacman.claim(curves, authors.assign(seed=authors["model_seed"]), "push_to_edge")  # a set per model seed
    assert "20 of ActivePusher's 40 starts are among HACMan's 100 (start seed 0)" in own.detail
    other = hacman.claim(_curve("push_to_edge", {30_000: 17}, n=20), authors.assign(seed=0), "push_to_edge")
    assert "not those of configs/rl/hacman.yaml" in other.detail


def test_curves_with_a_missing_column_or_a_bad_rate_are_refused(tmp_path: Path) -> None:
    assert hacman.read_curves(tmp_path / "absent.csv") is None
    bad = tmp_path / "curves.csv"
    synthetic.hacman_curves().drop(columns="n_problems").to_csv(bad, index=False)
    with pytest.raises(ConfigError, match="missing n_problems"):
        hacman.read_curves(bad)
    synthetic.hacman_curves().assign(success=3).to_csv(bad, index=False)
    with pytest.raises(ConfigError, match="row 2: success must be a rate"):
        hacman.read_curves(bad)
    bad.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ConfigError, match="not a CSV of HACMan curves"):
        hacman.read_curves(bad)


def test_planning_curves_per_configuration() -> None:
    df = synthetic.problems_table(seeds=2, problems=10)
    curves = analysis.planning_curves(df, "success")
    assert set(curves["config"]) == {"mlp-random/uniform", "residual-bait/uniform", "residual-bait/active"}
    one = curves[(curves["task"] == "push_to_edge") & (curves["protocol"] == "simulation")
                 & (curves["config"] == "residual-bait/active") & (curves["data_size"] == 50)
                 & (curves["loop"] == "open loop")].iloc[0]
    rows = df[(df["task"] == "push_to_edge") & (df["protocol"] == "simulation") & (df["model"] == "residual-bait")
              & (df["sampler"] == "active") & (df["data_size"] == 50) & ~df["closed_loop"]]
    assert one["n"] == len(rows) == 20 and one["mean"] == pytest.approx(rows["success"].mean())
    assert (one["lo"], one["hi"]) == pytest.approx(paired.clopper_pearson(rows["success"].sum(), 20))
    lengths = analysis.planning_curves(df, "planned_pushes")
    assert lengths["n"].max() <= len(rows)  # exact plans only
    assert set(curves["loop"]) == {"open loop", analysis.loop_label("every_push"), analysis.loop_label("authors_once")}


def test_figures_from_a_synthetic_table(tmp_path: Path) -> None:
    df = synthetic.problems_table(seeds=2, problems=10)
    made = [p for m in figures.PLANNING_FIGURES for p in figures.plot_planning(analysis.planning_curves(df, m), m,
                                                                                  tmp_path)]
    assert [p.name for p in made] == [f"planning_{m}.png" for m in figures.PLANNING_FIGURES]
    h, w, _ = mpimg.imread(made[0]).shape
    assert w > 1.5 * h  # two tasks × four panels (two protocols × open loop, and a narrow closed loop)
    success = analysis.planning_curves(df, "success")
    with_hacman = figures.plot_closed_loop(success, hacman.pooled(synthetic.hacman_curves()), tmp_path)
    assert [p.name for p in with_hacman] == ["closed_loop.png"]
    h, w, _ = mpimg.imread(with_hacman[0]).shape
    assert w > 2 * h  # the paper's layout: a panel per task, every closed loop and HACMan in it
    (tmp_path / "bare").mkdir()
    assert figures.plot_closed_loop(success, None, tmp_path / "bare")[0].is_file()  # without HACMan, still drawn
    assert figures.plot_closed_loop(success[success["loop"] == "open loop"], None, tmp_path) == []


def test_each_configuration_keeps_its_colour() -> None:
    colours = figures.config_colours(["residual-bait/active", "mlp-random/uniform", "physics/uniform",
                                      "residual-bait/uniform", "mlp-random/active"])
    assert colours["residual-bait/active"] == figures.CONFIG_COLOURS["residual-bait/active"]
    assert len(set(colours.values())) == len(colours) == 5
    assert list(colours)[:3] == list(figures.CONFIG_COLOURS)
