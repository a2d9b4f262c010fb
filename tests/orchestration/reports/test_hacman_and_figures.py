"""The HACMan claims against ActivePusher's closed loop (and without HACMan's curves), and the
planning figures drawn from a small synthetic per-problem table."""

from __future__ import annotations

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


def test_region_hacman_below_activepusher_up_to_ten_times_supports_the_claim(authors: pd.DataFrame) -> None:
    # ActivePusher: 36/36 outside the goal (4 more in it) at 100 pushes; HACMan 0.2 at 1,000 interactions (40 problems)
    r = hacman.claim(synthetic.hacman_curves(region_at=20_000), authors, "push_to_region")
    assert r.verdict == paired.SUPPORTED and r.hi < 0 and r.n == 36  # its starts in the goal left out
    assert "HACMan closest 8/40 at 1000 interactions" in r.detail
    assert "first at or above it at 20000 interactions (200×)" in r.detail


def test_region_hacman_matching_activepusher_at_ten_times_is_not_resolved(authors: pd.DataFrame) -> None:
    # HACMan at 100 % from 1,000 interactions: not below ActivePusher at 10×, and it cannot be above 100 %
    r = hacman.claim(synthetic.hacman_curves(region_at=1_000), authors, "push_to_region")
    assert r.verdict == paired.NOT_RESOLVED and r.lo < 0 < r.hi


def test_region_hacman_above_activepusher_with_fewer_than_ten_times_contradicts(authors: pd.DataFrame) -> None:
    weak = authors.copy()
    region = (weak["task"] == "push_to_region") & weak["closed_loop"] & ~weak["start_in_goal"]
    weak.loc[region, "success"] = [i % 4 == 0 for i in range(int(region.sum()))]  # ActivePusher ~ 30 %
    curves = pd.DataFrame([{"task": "push_to_region", "seed": s, "interactions": 500, "success": 1.0, "n_problems": 40}
                           for s in range(2)])
    r = hacman.claim(curves, weak, "push_to_region")
    assert r.verdict == paired.CONTRADICTED and r.lo > 0


def test_edge_hacman_staying_below_supports_and_reaching_it_does_not(authors: pd.DataFrame) -> None:
    assert hacman.claim(synthetic.hacman_curves(edge_best=0.3), authors, "push_to_edge").verdict == paired.SUPPORTED
    r = hacman.claim(synthetic.hacman_curves(edge_best=0.75), authors, "push_to_edge")
    assert r.verdict == paired.NOT_RESOLVED and "HACMan closest 30/40 at 100000" in r.detail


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
    assert (one["lo"], one["hi"]) == pytest.approx(paired.wilson(rows["success"].sum(), 20))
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
    (tmp_path / "bare").mkdir()
    assert figures.plot_closed_loop(success, None, tmp_path / "bare")[0].is_file()  # without HACMan, still drawn
    assert figures.plot_closed_loop(success[success["loop"] == "open loop"], None, tmp_path) == []


def test_each_configuration_keeps_its_colour() -> None:
    colours = figures.config_colours(["residual-bait/active", "mlp-random/uniform", "physics/uniform",
                                      "residual-bait/uniform", "mlp-random/active"])
    assert colours["residual-bait/active"] == figures.CONFIG_COLOURS["residual-bait/active"]
    assert len(set(colours.values())) == len(colours) == 5
    assert list(colours)[:3] == list(figures.CONFIG_COLOURS)
