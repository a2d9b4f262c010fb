"""The planning grid's options: which cells a sweep plans (learning.methods, planning.combinations,
the closed-loop cells' own protocol and pairs, model seeds per repetition), that the existing
sweeps keep their keys and hashes, and what `planning_cost` says a grid costs."""

import os

import pytest

from components.config import ConfigError, config_hash
from components.planning.tasks import PlannerConfig
from orchestration.sweep.cells import expand
from orchestration.sweep.config import load_sweep
from orchestration.sweep.summary import SECONDS_PER_PROBLEM, planning_cost


def _cells(name, *overrides):
    return {c.key: c for c in expand(load_sweep(name, list(overrides)))}


@pytest.mark.parametrize("name", ["smoke", "quick", "reproduce"])
def test_the_new_options_spelled_out_at_their_defaults_change_no_key_and_no_hash(name):
    base = _cells(name)
    cfg = load_sweep(name)
    pg, lg = cfg.planning, cfg.learning
    every = [f"{m}/{s}" for m in pg.models for s in pg.samplers]
    methods = [f"{m}-{s}" for m in lg.models for s in lg.strategies]
    spelled = [f"planning.combinations=[{','.join(every)}]", f"learning.methods=[{','.join(methods)}]"]
    if pg.closed_loop_data_sizes:
        spelled += [f"planning.closed_loop_protocol={pg.protocol}", f"planning.closed_loop_combinations=[{','.join(every)}]"]
    same = _cells(name, *spelled)
    assert {k: c.config_hash for k, c in same.items()} == {k: c.config_hash for k, c in base.items()}


def test_a_cells_hash_is_what_it_was_before_the_planner_fields_added_today_at_their_defaults():
    for cell in _cells("quick").values():
        if cell.kind != "plan":
            continue
        planner = cell.config["task_config"]["planner"]
        before = {**cell.config, "task_config": {**cell.config["task_config"], "planner": {
            k: v for k, v in planner.items() if k not in PlannerConfig.ADDED_FIELDS}}}
        assert cell.config_hash == config_hash(before)
        assert set(PlannerConfig.ADDED_FIELDS) <= set(planner)  # every value still in the config (MLflow params)
    # a value that changes what runs changes the hash
    key = "plan/push_to_edge/uniform/residual-bait/n12/rep0"
    base = _cells("smoke")[key].config_hash
    assert _cells("smoke", "planning.planner.stop_at_goal=false")[key].config_hash != base
    assert _cells("smoke", "planning.planner.closed_loop_policy=authors_once")[key].config_hash != base


def test_combinations_plan_only_the_pairs_named_each_with_the_hash_it_has_in_the_full_grid():
    full = _cells("quick")
    three = _cells("quick", "planning.combinations=[residual-bait/uniform,residual-bait/active,mlp-random/uniform]",
                   "learning.methods=[mlp-random,residual-bait]")
    plans = {k for k, c in three.items() if c.kind == "plan"}
    assert plans and all("/active/mlp-random/" not in k for k in plans)
    assert len(plans) == 3 * len({k for k, c in full.items() if c.kind == "plan"}) // 4
    assert {k.split("/")[2] for k, c in three.items() if c.kind == "learn"} == {"mlp-random", "residual-bait"}
    for k, c in three.items():
        assert c.config_hash == full[k].config_hash, k


def test_reproduce_planning_pairs_samplers_over_every_model_seed_and_closes_the_loop_under_both_protocols():
    cells = _cells("reproduce-planning")
    plans = [c for c in cells.values() if c.kind == "plan"]
    opened = [c for c in plans if not c.config["closed_loop"]]
    closed = [c for c in plans if c.config["closed_loop"]]
    assert {c.config["protocol"] for c in opened} == {"authors"}
    assert {c.config["protocol"] for c in closed} == {"authors", "simulation"}
    assert {(c.config["model"], c.config["strategy"], c.config["sampler"]) for c in closed} == {("residual", "bait", "active")}
    assert {c.config["task_config"]["planner"]["closed_loop_policy"] for c in closed} == {"every_push", "authors_once"}
    for c in plans:  # repetition r: learning seed r's model on problem set r
        r = c.config["repetition"]
        assert c.config["learn_seed"] == c.config["problem_seed"] == r and c.deps[0].endswith(f"seed{r}")
    uniform = {(c.config["task"], c.config["data_size"], c.config["repetition"]) for c in opened
               if c.config["sampler"] == "uniform" and c.config["strategy"] == "bait"}
    active = {(c.config["task"], c.config["data_size"], c.config["repetition"]) for c in opened
              if c.config["sampler"] == "active"}
    assert uniform == active and len(uniform) * load_sweep("reproduce-planning").planning.problems >= 500
    assert not any(c.kind == "baseline" for c in cells.values())


@pytest.mark.parametrize("override, message", [
    ("planning.combinations=[residual-bait/greedy]", "not a MODEL-STRATEGY/SAMPLER"),
    ("planning.combinations=[]", "planning.combinations is empty"),
    ("learning.methods=[mlp-bait]", "'mlp-random' is not learned by this sweep"),
    ("learning.methods=[mlp-greedy]", "learning.methods: 'mlp-greedy'"),
    ("planning.closed_loop_data_sizes=[]", "closed_loop_data_sizes, which is empty"),
])
def test_bad_grid_options_are_one_message_naming_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        load_sweep("reproduce-planning", [override])


def test_the_planning_cost_counts_every_problem_at_its_measured_seconds_and_scales_with_the_budget():
    cells = list(_cells("paper-planning").values())
    cost = planning_cost(cells)
    plans = [c for c in cells if c.kind == "plan"]
    assert cost.cells == len(plans) and cost.problems == 100 * len(plans) and not cost.unmeasured
    assert min(SECONDS_PER_PROBLEM.values()) * cost.problems <= cost.seconds <= max(SECONDS_PER_PROBLEM.values()) * cost.problems
    assert cost.wall_seconds(1) == cost.seconds and cost.wall_seconds(10**6) == cost.longest_cell
    assert cost.wall_seconds(64) == pytest.approx(cost.seconds / 64)
    half = planning_cost(expand(load_sweep("paper-planning", ["planning.planner.time_limit=1.5"])))
    assert half.seconds == pytest.approx(cost.seconds / 2)
    text = cost.describe((64,))
    assert f"{cost.core_hours:,.1f} core-hours" in text and "on 64 cores" in text


def test_a_dry_run_prints_the_planning_cost_on_the_given_cores_and_a_cluster(capsys, tmp_path):
    """`sweep --dry-run` says what the planning cells will cost before anything runs; a sweep
    without planning prints no such line."""
    from orchestration.cli.main import main

    base = ["--backend", "local", "--dry-run", "--results-dir", str(tmp_path / "r"), "--set", f"data.dir={tmp_path}/d"]
    assert main(["sweep", "reproduce-planning", *base]) == 0
    cores = (os.cpu_count() or 1, 64, 256)
    expected = planning_cost(expand(load_sweep("reproduce-planning", [f"data.dir={tmp_path}/d"]))).describe(cores)
    assert expected in capsys.readouterr().out.splitlines()
    assert main(["sweep", "smoke", *base, "--set", "planning.enabled=false"]) == 0
    assert "core-hours" not in capsys.readouterr().out


def test_a_planning_cells_request_carries_who_its_records_are_of():
    import numpy as np

    from orchestration.sweep.work import plan_request

    cell = _cells("reproduce-planning")["plan/push_to_edge/active/residual-bait/n50/authors/rep3"]
    req = plan_request(cell.spec, b"", np.zeros((50, 3)), None)
    assert (req.data_size, req.model_seed, req.repetition, req.strategy) == (50, 3, 3, "bait")
