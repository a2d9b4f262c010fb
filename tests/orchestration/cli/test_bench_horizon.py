"""`activepusher bench horizon` runs both sides on the same problems and never lets the bounded
side exceed its horizon."""

from __future__ import annotations

import json

from orchestration.cli.main import main


def test_bench_horizon_compares_the_same_problems_with_and_without(capsys) -> None:
    rc = main(["bench", "horizon", "--task", "push_to_region", "--problems", "2", "--horizon", "3",
               "--time-limit", "0.2", "--mode", "first", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["bench"] == "horizon"
    rows = {r["horizon"]: r for r in out["rows"]}
    assert set(rows) == {3, None} and all(r["problems"] == 2 for r in rows.values())
    assert rows[3]["max_pushes"] <= 3 and rows[3]["solved_within_budget"] == rows[3]["solved"]


def test_bench_horizon_refuses_an_unknown_task(capsys) -> None:
    assert main(["bench", "horizon", "--task", "push_to_moon"]) == 2
    assert "unknown task 'push_to_moon'" in capsys.readouterr().err
