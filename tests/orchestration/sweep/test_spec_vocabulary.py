"""What a cell's spec says in the sweep's vocabulary: where its labels come from (one reading of
`learning.labels`), and a planning cell's protocol and plan-failure rule, derived from its
planner so the top-level params the report groups by cannot disagree with what the cell runs."""

import pytest
from pydantic import ValidationError

from orchestration.sweep.cells import PlanSpec, expand
from orchestration.sweep.config import load_sweep


def _cells(name: str, *overrides: str) -> dict:
    return {c.key: c for c in expand(load_sweep(name, list(overrides)))}


def test_a_planning_cells_protocol_and_plan_failures_are_its_planners():
    cells = [c for c in _cells("reproduce").values() if c.kind == "plan"]
    assert {c.spec.protocol for c in cells} == {"simulation", "authors"}
    for c in cells:
        planner = c.spec.task_config.planner
        assert (c.config["protocol"], c.config["plan_failures"]) == (planner.protocol, planner.plan_failures)
        assert ("/authors/" in c.key) == (c.spec.protocol == "authors")
    resolved = [c for c in _cells("smoke", "planning.planner.plan_failures=resolve").values() if c.kind == "plan"]
    assert resolved and {c.config["plan_failures"] for c in resolved} == {"resolve"}


def test_a_planning_spec_takes_no_protocol_of_its_own():
    (cell, *_) = [c for c in _cells("smoke").values() if c.kind == "plan"]
    fields = cell.spec.model_dump(exclude={"plan_failures", "protocol"})
    fields["task_config"] = cell.spec.task_config
    for name, value in (("protocol", "authors"), ("plan_failures", "resolve")):
        with pytest.raises(ValidationError, match=name):
            PlanSpec(**fields, **{name: value})
    assert PlanSpec(**fields) == cell.spec  # the rest rebuilds the same cell


@pytest.mark.parametrize("labels", ["pool", "simulator"])
def test_robot_settings_without_remote_labels_change_no_cell(labels):
    base = _cells("smoke", f"learning.labels={labels}")
    moved = _cells("smoke", f"learning.labels={labels}", "learning.remote.url=http://10.0.0.9:1234",
                   "learning.remote.attempts=9")
    assert {k: c.config_hash for k, c in moved.items()} == {k: c.config_hash for k, c in base.items()}
    assert load_sweep("smoke", [f"learning.labels={labels}"]).learning.remote_labels is None


def test_each_learning_cell_names_the_settings_of_its_labels_source():
    for labels in ("pool", "simulator", "remote"):
        cfg = load_sweep("smoke", [f"learning.labels={labels}"], check=False)
        for c in (c for c in expand(cfg) if c.kind == "learn"):
            spec = c.spec
            assert (spec.from_pool, spec.live, spec.remote is not None) == (
                labels == "pool", labels == "simulator", labels == "remote")
            assert spec.remote == cfg.learning.remote_labels
            assert (spec.simulation is not None) is spec.live
            if spec.live:
                assert spec.simulation == cfg.data.simulation
