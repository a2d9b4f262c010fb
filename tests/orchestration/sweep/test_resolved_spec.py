"""Cells are identified by their fully resolved configs: a code default that no YAML mentions
changes a cell's hash, so a finished cell reruns on resume, and its new value is among that
cell's MLflow params and in the spec saved beside its checkpoints."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from mlflow.tracking import MlflowClient

from components.config import StrictModel, read_yaml
from components.learning.models import TrainingConfig
from orchestration.store import tracking as tr
from orchestration.sweep.cells import expand
from orchestration.sweep.config import SWEEPS_DIR, load_sweep
from orchestration.sweep.driver import run_sweep


def finished_runs(uri: str, sweep: str) -> dict[str, Any]:
    """{cell key: its finished, not superseded MLflow run}, read through the driver's own Tracker."""
    t = tr.Tracker(uri)
    recs = t.cell_runs(t.client.get_experiment_by_name(sweep).experiment_id)
    return {k: t.client.get_run(r.run_id) for k, rs in recs.items() for r in rs if r.status == "FINISHED"}


def _all_models(cls: type = StrictModel) -> Iterator[type]:
    for sub in cls.__subclasses__():
        yield sub
        yield from _all_models(sub)


def _rebuild_all() -> None:
    """Pydantic copies a nested model's schema into its parents: rebuild them all."""
    for m in _all_models():
        m.model_rebuild(force=True)


@pytest.fixture
def code_default():
    """Change a pydantic field's default in code (as an edit of the source would), restored after."""
    changed: list[tuple[Any, str, Any]] = []

    def set_default(model: type, name: str, value: Any) -> None:
        field = model.model_fields[name]
        changed.append((model, name, field.default))
        field.default = value
        _rebuild_all()

    yield set_default
    for model, name, old in reversed(changed):
        model.model_fields[name].default = old
    _rebuild_all()


def test_no_yaml_names_the_learning_rate() -> None:
    """The premise of the tests below: the default is the code's, not a YAML's."""
    for p in SWEEPS_DIR.glob("*.yaml"):
        assert "lr" not in (read_yaml(p).get("learning", {}).get("training") or {}), p


def test_a_changed_code_default_changes_the_cells_it_reaches(code_default) -> None:
    before = {c.key: c for c in expand(load_sweep("smoke"))}
    code_default(TrainingConfig, "lr", 2e-3)
    after = {c.key: c for c in expand(load_sweep("smoke"))}
    changed = {k for k in before if before[k].config_hash != after[k].config_hash}
    assert changed == {k for k in before if k.startswith(("learn/", "plan/"))}
    for k, c in after.items():
        if k.startswith("learn/"):
            assert c.config["learning"]["training"]["lr"] == 2e-3
            assert before[k].config["learning"]["training"]["lr"] == 1e-3


def test_a_changed_code_default_reruns_finished_cells_and_reaches_mlflow(tmp_path: Path, code_default) -> None:
    sets = [f"data.dir={tmp_path / 'data'}", "planning.enabled=false", "learning.strategies=[random]"]
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    cfg = load_sweep("smoke", sets)
    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
    assert s.failed == 0 and s.done == s.total == 3  # data, baseline, one learning cell
    key = "learn/cracker_box/residual-random/seed0"
    client = MlflowClient(uri)
    first = finished_runs(uri, "smoke")
    assert first[key].data.params["learning.training.lr"] == "0.001"  # a default, logged all the same

    code_default(TrainingConfig, "lr", 2e-3)
    cfg2 = load_sweep("smoke", sets)
    s2 = run_sweep(cfg2, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
    assert (s2.skipped, s2.done, s2.failed) == (2, 1, 0)  # only the learning cell reran
    now = finished_runs(uri, "smoke")
    assert now[key].info.run_id != first[key].info.run_id
    assert now[key].data.params["learning.training.lr"] == "0.002"
    assert client.get_run(first[key].info.run_id).data.tags.get(tr.TAG_SUPERSEDED) == now[key].info.run_id
    for k in ("data/cracker_box", "baseline/cracker_box"):
        assert now[k].info.run_id == first[k].info.run_id

    # the resolved spec is saved with the result and beside the checkpoints
    cell_dir = tmp_path / "sweeps" / "smoke" / key.replace("/", "__")
    result = json.loads((cell_dir / "result.json").read_text())
    spec = json.loads((cell_dir / "checkpoints" / "spec.json").read_text())
    assert result["config"] == spec["config"] and spec["config"]["learning"]["training"]["lr"] == 2e-3
    assert spec["config_hash"] == now[key].data.tags[tr.TAG_CONFIG_HASH]
    assert len(sorted((cell_dir / "checkpoints").glob("n*.pt"))) == len(cfg2.learning.sizes())


def test_every_resolved_value_is_a_param_within_mlflows_limits() -> None:
    """A plan cell nests the whole task (goal, obstacles, planner): long values are cut to
    MLflow's limit, never dropped, and log_batch gets at most 100 params per call."""
    from components.config import flatten

    cells = expand(load_sweep("quick"))
    plan = next(c for c in cells if c.kind == "plan")
    params = flatten(plan.config)
    for name in ("task_config.planner.time_limit", "task_config.planner.metric_rotation_weight",
                 "simulation.timestep", "task_config.goal.kind", "task_config.planner.pusher_radius"):
        assert name in params, name
    assert params["task_config.planner.time_limit"] == 1.0  # quick.yaml's setting over the task's 3 s
    assert tr._param_value("x" * 7000).endswith("...") and len(tr._param_value("x" * 7000)) == 6000


def test_config_cell_shows_the_resolved_spec_and_hash_a_cell_runs_with(capsys) -> None:
    import yaml

    from orchestration.cli.main import main

    key = "learn/cracker_box/residual-bait/seed0"
    assert main(["config", "cell", "smoke", key, "--set", "learning.training.lr=0.002"]) == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    cell = {c.key: c for c in expand(load_sweep("smoke", ["learning.training.lr=0.002"]))}[key]
    assert shown == {"key": key, "kind": "learn", "config_hash": cell.config_hash, "config": cell.config}
    assert shown["config"]["learning"]["training"]["lr"] == 0.002
    assert shown["config"]["learning"]["training"]["epochs"] == 30  # smoke.yaml's, beside the code's defaults
    assert main(["config", "cell", "smoke"]) == 0
    assert f"{key}  [" in capsys.readouterr().out
    assert main(["config", "cell", "smoke", "learn/nope"]) == 2
    assert "no cell 'learn/nope'" in capsys.readouterr().err


def test_values_shared_by_learning_simulation_and_planning_are_set_once() -> None:
    """The planner's rod is the simulated rod and its σ the learning's, unless set on purpose."""
    def planners(*sets: str) -> list:
        return [c.config["task_config"]["planner"] for c in expand(load_sweep("smoke", list(sets))) if c.kind == "plan"]

    for p in planners("data.simulation.pusher_radius=0.012", "data.simulation.clearance=0.03",
                      "learning.options.sigma=0.002"):
        assert (p["pusher_radius"], p["pusher_clearance"], p["sigma"]) == (0.012, 0.03, 0.002)
    for p in planners("data.simulation.pusher_radius=0.012", "planning.planner.pusher_radius=0.015"):
        assert p["pusher_radius"] == 0.015  # the planner's own setting wins
    from components.learning.rounds import LearningConfig
    from components.planning.tasks import PlannerConfig
    from components.simulation.config import SimConfig

    p = PlannerConfig()
    assert (p.pusher_radius, p.pusher_clearance, p.sigma) == (SimConfig().pusher_radius, SimConfig().clearance,
                                                             LearningConfig().sigma)


def test_a_cells_config_is_its_typed_spec() -> None:
    from orchestration.sweep.cells import SPECS

    for c in expand(load_sweep("quick", ["learning.labels=simulator"])):
        spec = c.spec
        assert isinstance(spec, SPECS[c.kind])
        assert spec.model_dump(mode="json", by_alias=True) == {k: v for k, v in c.config.items() if k != "upstream"}
    learn = next(c for c in expand(load_sweep("quick")) if c.kind == "learn")
    assert learn.spec.learning.training.epochs == 500 and learn.spec.simulation is None  # pool labels
