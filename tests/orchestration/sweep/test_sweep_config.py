"""Sweep configs: the shipped ones load and expand into the cells the grid implies; bad ones fail
with an error naming the problem before any work (no store, no simulator touched)."""

from __future__ import annotations

import pytest

from components.config import ConfigError
from orchestration.sweep.cells import expand
from orchestration.sweep.config import load_sweep


@pytest.mark.parametrize("name", ["smoke", "quick", "paper", "reproduce"])
def test_shipped_sweeps_load_and_expand(name: str) -> None:
    cfg = load_sweep(name)
    cells = expand(cfg)
    keys = [c.key for c in cells]
    assert len(set(keys)) == len(keys)
    lg, pg = cfg.learning, cfg.planning
    n_learn = len(cfg.objects) * len(lg.models) * len(lg.strategies) * len(lg.seeds)
    sizes = len(pg.data_sizes) + len(pg.closed_loop_data_sizes)
    n_plan = len(pg.tasks) * len(pg.samplers) * len(pg.models) * sizes * pg.repetitions * len(pg.protocols)
    kinds = [c.kind for c in cells]
    assert kinds.count("data") == len(cfg.objects)
    assert kinds.count("learn") == n_learn and kinds.count("plan") == n_plan
    pos = {k: i for i, k in enumerate(keys)}
    for c in cells:  # dependencies come first and exist
        assert all(pos[d] < pos[c.key] for d in c.deps)


def test_paper_sweep_has_the_papers_scale() -> None:
    cfg = load_sweep("paper")
    assert cfg.data.n_pool == 9000 and cfg.data.n_test == 1000
    assert cfg.learning.seeds == [0, 1, 2, 3, 4] and cfg.learning.sizes()[-1] == 100
    assert cfg.planning.problems == 100 and cfg.planning.repetitions == 5


def test_reproduce_sweep_has_the_papers_learning_protocol_and_both_loops() -> None:
    cfg = load_sweep("reproduce")
    assert cfg.objects == load_sweep("paper").objects and cfg.data.n_pool == 9000 and cfg.data.n_test == 1000
    lg = cfg.learning
    assert lg.sizes() == list(range(10, 101, 10)) and lg.seeds == [0, 1, 2, 3, 4]
    assert lg.training.epochs == 1000 and lg.model.encoding == "raw"
    plan = [c for c in expand(cfg) if c.kind == "plan"]
    closed = [c for c in plan if c.config["closed_loop"]]
    assert {c.config["data_size"] for c in closed} == {100} and all("/closed/" in c.key for c in closed)
    assert len(closed) == 2 * 2 * 2 * 2 and len(plan) - len(closed) == 2 * 2 * 2 * 3 * 2  # × both protocols
    assert {c.config["protocol"] for c in plan} == {"simulation", "authors"}
    assert all(c.config["plan_failures"] == ("bounded" if c.config["protocol"] == "simulation" else "resolve")
               for c in plan)
    assert all(c.config["task_config"]["planner"]["time_limit"] == 3.0 for c in plan)  # the paper's budget


def test_closed_loop_sizes_only_add_to_an_open_loop_grid() -> None:
    with pytest.raises(ConfigError, match="closed_loop_data_sizes adds closed-loop cells"):
        load_sweep("smoke", ["planning.closed_loop=true", "planning.closed_loop_data_sizes=[12]"])
    with pytest.raises(ConfigError, match="13 is not a number of labelled pushes"):
        load_sweep("smoke", ["planning.closed_loop_data_sizes=[13]"])


def test_config_hash_changes_with_the_config_and_only_then() -> None:
    a = {c.key: c.config_hash for c in expand(load_sweep("smoke"))}
    b = {c.key: c.config_hash for c in expand(load_sweep("smoke"))}
    assert a == b
    c = {c.key: c.config_hash for c in expand(load_sweep("smoke", ["learning.training.epochs=31"]))}
    changed = {k for k in a if a[k] != c[k]}
    # the learning cells changed, and so did the planning that uses their models
    assert changed == {k for k in a if k.startswith(("learn/", "plan/"))}
    d = {c.key: c.config_hash for c in expand(load_sweep("smoke", ["planning.problems=2"]))}
    assert {k for k in a if a[k] != d[k]} == {k for k in a if k.startswith("plan/")}


def test_planning_reuses_learning_seeds_per_repetition() -> None:
    cfg = load_sweep("smoke", ["learning.seeds=[3,4]", "planning.repetitions=3"])
    plan = [c for c in expand(cfg) if c.kind == "plan"]
    assert sorted({(c.config["repetition"], c.config["learn_seed"]) for c in plan}) == [(0, 3), (1, 4), (2, 3)]
    assert all(c.deps[0].endswith(f"seed{c.config['learn_seed']}") for c in plan)


def test_both_protocols_expand_paired_cells_with_the_authors_repetitions() -> None:
    """`planning.protocol: both`: every simulation cell has an authors' twin on the same task,
    sampler, model and size; the authors' repetitions reuse the first seed's model and problem
    set 0, only SST's seed varying; ours pair repetition r with seed r."""
    cfg = load_sweep("smoke", ["learning.seeds=[3,4]", "planning.repetitions=2", "planning.protocol=both"])
    plan = [c for c in expand(cfg) if c.kind == "plan"]
    ours = {c.key for c in plan if c.config["protocol"] == "simulation"}
    theirs = {c.key for c in plan if c.config["protocol"] == "authors"}
    assert ours and {k.replace("/authors/", "/") for k in theirs} == ours and all("/authors/" in k for k in theirs)
    for c in plan:
        p = c.config["task_config"]["planner"]
        assert p["protocol"] == c.config["protocol"]
        if c.config["protocol"] == "authors":
            assert (p["controls"], p["execution"], p["horizon"]) == ("pool", "lookup", None)
            assert (c.config["learn_seed"], c.config["problem_seed"], c.config["plan_seed"]) == \
                (3, 0, c.config["repetition"])
        else:
            assert (p["controls"], p["execution"], p["horizon"]) == ("random", "simulate", 10)
            assert c.config["learn_seed"] == (3, 4)[c.config["repetition"]] and \
                c.config["problem_seed"] == c.config["plan_seed"] == c.config["repetition"]
    # an explicit planner setting wins over both presets
    cfg = load_sweep("smoke", ["planning.protocol=both", "planning.planner.horizon=5"])
    assert {c.config["task_config"]["planner"]["horizon"] for c in expand(cfg) if c.kind == "plan"} == {5}


@pytest.mark.parametrize("override, message", [
    ("planning.planner.execution=lookup", "needs planner.controls = pool"),
    ("planning.planner.protocol=authors", "set the planning protocol with planning.protocol"),
    ("objects=[cracker_box,teapot]", "unknown object 'teapot'; known objects: banana, cracker_box"),
    ("learning.strategies=[random,oracle]", "unknown strategy 'oracle'; known: "),
    ("planning.tasks=[push_to_moon]", "unknown task 'push_to_moon'; known tasks: push_to_edge, push_to_region"),
    ("learning.seeds=[]", "learning.seeds is empty"),
    ("planning.data_sizes=[500]", "500 is larger than the pool"),
    ("planning.data_sizes=[13]", "13 is not a number of labelled pushes"),
    ("learning.rounds=100", "but data.n_pool is only 60"),
    ("planning.tasks=[push_to_region]", "pushes 'mustard_bottle', which is not in objects"),
    ("planning.models=[mlp-random]", "'mlp-random' is not learned by this sweep"),
    ("learning.models=[transformer]", "learning.models.0 = 'transformer'"),
    ("learning.labels=robot", "learning.labels = 'robot'"),
    ("learning.training.epochz=3", "epochz: unknown key"),
    ("learning.options.bait_mode=sideways", "bait_mode = 'sideways'"),
    ("learning.options.rounds=3", "set learning.rounds instead"),
    ("planning.planner.time_limt=1", "planner.time_limt: unknown key"),
    ("data.simulation.timestep=1", "timestep = 1"),
    ("learning.seeds=[0,0]", "lists 0 twice"),
])
def test_bad_sweeps_fail_before_any_work(override: str, message: str, tmp_path, monkeypatch) -> None:
    # nothing may be created: point the default store somewhere we can watch
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    with pytest.raises(ConfigError) as e:
        load_sweep("smoke", [override])
    assert message in str(e.value)
    assert not (tmp_path / "mlflow.db").exists()


def test_bad_sweep_through_the_cli_is_one_line_and_exit_2(capsys) -> None:
    from orchestration.cli.main import main

    assert main(["sweep", "smoke", "--backend", "local", "--set", "learning.seeds=[]"]) == 2
    err = capsys.readouterr().err
    assert "activepusher sweep: error:" in err and "learning.seeds is empty" in err


def test_unknown_sweep_name_lists_the_known() -> None:
    known = "hacman, paper, paper-planning, quick, reproduce, reproduce-planning, smoke"
    with pytest.raises(ConfigError, match=f"known sweeps: {known}"):
        load_sweep("huge")


def test_dry_run_lists_the_cells_and_touches_nothing(tmp_path, capsys) -> None:
    from orchestration.cli.main import main

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    data = tmp_path / "datasets"  # not the repository's results/, whose datasets may be older
    assert main(["sweep", "smoke", "--backend", "local", "--dry-run", "--tracking-uri", uri,
                 "--set", f"data.dir={data}"]) == 0
    out = capsys.readouterr().out
    assert "6 cells (1 data, 1 baseline, 2 learn, 2 plan)" in out
    assert "learn/cracker_box/residual-bait/seed0" in out
    assert not (tmp_path / "mlflow.db").exists() and not data.exists()


def test_address_without_ray_backend_is_a_usage_error(capsys) -> None:
    from orchestration.cli.main import main

    assert main(["sweep", "smoke", "--backend", "local", "--address", "auto"]) == 2
    assert "--address (or RAY_ADDRESS) needs --backend ray" in capsys.readouterr().err
