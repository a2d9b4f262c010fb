"""The RL baseline as sweep cells (the `hacman` block), in this process: which cells a sweep
makes and what their hash covers, the dry run's list and cost, and a cell's folder across
drivers — a cell given more interactions trains on from its checkpoint and ends as the longer
training run whole; a changed setting starts it again from nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from mlflow.tracking import MlflowClient

from components.config import flatten
from components.planning.tasks import load_task
from components.rl.config import load_hacman_config
from components.rl.training import CHECKPOINT, LocalExecutor, Trainer
from orchestration.store import tracking as tr
from orchestration.store.runs import CellKind
from orchestration.sweep.cells import RLSpec, expand
from orchestration.sweep.config import PAPER_INTERACTIONS, load_sweep
from orchestration.sweep.driver import run_sweep
from orchestration.sweep.rl_runner import STAMP, UPDATES_PER_S, keep_training, read_curve, rl_cost

# a training of a few seconds: small networks, 2 evaluation problems of at most 3 pushes
TINY = {"hidden": [16], "encoder": [8, 16], "batch_size": 8, "eval_problems": 2, "eval_every": 20, "max_pushes": 3,
        "checkpoint_every": 4, "learning_starts": 8, "updates_per_interaction": 1}
TINY_SET = "hacman.set={" + ", ".join(f"{k}: {v}" for k, v in TINY.items()) + "}"
KEY = "rl/push_to_region/hacman/seed0"


def _tiny(interactions: int, *extra: str):
    return load_sweep("hacman", ["hacman.tasks=[push_to_region]", f"hacman.interactions={interactions}", TINY_SET,
                                 *extra])


def test_the_hacman_sweep_is_both_tasks_at_the_papers_budget_and_other_sweeps_have_no_rl_cell() -> None:
    cells = expand(load_sweep("hacman"))
    assert [c.key for c in cells] == ["rl/push_to_region/hacman/seed0", "rl/push_to_edge/hacman/seed0"]
    for c in cells:
        spec = c.spec
        assert c.kind == CellKind.RL and c.deps == () and isinstance(spec, RLSpec)
        assert spec.interactions == PAPER_INTERACTIONS and spec.hacman == load_hacman_config()
        assert spec.task_config == load_task(spec.task).cfg
    for name in ("smoke", "quick", "reproduce"):
        cfg = load_sweep(name)
        assert cfg.hacman is None and not any(k.startswith("hacman") for k in flatten(cfg))  # nor in its params
        assert not [c for c in expand(cfg) if c.kind == CellKind.RL]


def test_a_cells_hash_covers_its_settings_but_not_its_workers() -> None:
    base = {c.key: c.config_hash for c in expand(_tiny(60))}
    assert base[KEY] == {c.key: c.config_hash for c in expand(_tiny(60, "hacman.workers=1"))}[KEY]
    for change in ("hacman.interactions=62", "hacman.set.gamma=0.9", "data.simulation.timestep=0.001"):
        assert {c.key: c.config_hash for c in expand(_tiny(60, change))}[KEY] != base[KEY], change
    two = [c.key for c in expand(_tiny(60, "hacman.seeds=[0,3]"))]
    assert two == [KEY, "rl/push_to_region/hacman/seed3"]
    # the block beside learning and planning: the other cells keep their keys and hashes
    smoke = {c.key: c.config_hash for c in expand(load_sweep("smoke", ["data.dir=/tmp/samedata"]))}
    both = {c.key: c.config_hash for c in expand(load_sweep("smoke", ["data.dir=/tmp/samedata",
                                                                      "hacman.tasks=[push_to_edge]"]))}
    assert {k: v for k, v in both.items() if not k.startswith("rl/")} == smoke
    assert [k for k in both if k.startswith("rl/")] == ["rl/push_to_edge/hacman/seed0"]


def test_the_dry_run_lists_the_rl_cells_and_what_they_cost(tmp_path: Path, capsys) -> None:
    run_sweep(load_sweep("hacman"), backend="local", dry_run=True, results_dir=tmp_path)
    out = capsys.readouterr().out
    assert "2 cells (2 rl)" in out
    for c in expand(load_sweep("hacman")):
        assert f"  {c.key}  [{c.config_hash}]" in out
    cfg = load_hacman_config()
    cost = rl_cost([(PAPER_INTERACTIONS, cfg)] * 2)
    # the paper's budget: every interaction after the random ones makes updates_per_interaction updates
    assert cost.updates == 2 * int((PAPER_INTERACTIONS - cfg.learning_starts) * cfg.updates_per_interaction)
    assert cost.seconds > cost.updates / UPDATES_PER_S
    assert cost.describe() in out and "200,000 interactions" in out


def _reference(interactions: int, folder: Path) -> Trainer:
    """The same training run whole, uninterrupted, with pushes in this process."""
    task = load_task("push_to_region")
    trainer = Trainer(task, load_hacman_config([f"{k}={v}" for k, v in TINY.items()]), 0, LocalExecutor(task), folder)
    trainer.run(interactions)
    return trainer


def test_more_interactions_train_on_from_the_checkpoint_and_a_changed_setting_starts_again(tmp_path: Path) -> None:
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    folder = tmp_path / "sweeps" / "hacman" / KEY.replace("/", "__")

    def sweep(cfg, done: int = 1):
        s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False)
        assert (s.done, s.failed, s.skipped) == (done, 0, 1 - done), s.describe()
        assert (s.timing["time_rl_training_s"] > 0) == bool(done)  # the driver's training, not its scheduling
        return torch.load(folder / CHECKPOINT, weights_only=False)

    sweep(_tiny(20))
    assert [r["interactions"] for r in read_curve(folder / "curve.csv")] == ["0", "20"]
    longer = sweep(_tiny(40))  # another hash, the same training: it goes on from 20
    ref = _reference(40, tmp_path / "ref")
    n = ref.buffer.size()
    assert longer["interactions"] == 40 and longer["buffer"].size() == n
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(getattr(longer["buffer"], name)[:n], getattr(ref.buffer, name)[:n])
    assert longer["agent"]["updates"] == ref.agent.updates > 0
    for key, value in longer["agent"]["actor"].items():
        torch.testing.assert_close(value, ref.agent.actor.state_dict()[key], rtol=0, atol=0)
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name("hacman").experiment_id
    runs = client.search_runs([exp], filter_string=f"tags.`{tr.TAG_CELL_KEY}` = '{KEY}'")
    live = [r for r in runs if not r.data.tags.get(tr.TAG_SUPERSEDED)]
    assert len(runs) == 2 and len(live) == 1 and live[0].info.status == "FINISHED"
    history = sorted(client.get_metric_history(live[0].info.run_id, "success"), key=lambda m: m.step)
    # the first driver's points logged again to the new run, once each, then its own
    assert [(m.step, m.value) for m in history] == [(p.interactions, p.success) for p in ref.curve]
    assert [p.interactions for p in ref.curve] == [0, 20, 40]
    assert live[0].data.metrics["interactions_trained"] == 40
    assert {"networks.pt", "curve.csv", "result.json"} <= {a.path for a in client.list_artifacts(live[0].info.run_id)}
    sweep(_tiny(40), done=0)  # finished: skipped like any cell

    # another setting is another training: its folder is emptied for it (the trainer would refuse it)
    cell = next(c for c in expand(_tiny(40, "hacman.set.gamma=0.9")) if c.key == KEY)
    spec = cell.spec
    assert isinstance(spec, RLSpec)
    settings = spec.model_dump(mode="json", exclude={"interactions"})
    assert not keep_training(folder, settings, 40)
    assert [p.name for p in folder.iterdir()] == [STAMP]
    assert keep_training(folder, settings, 40)  # and kept for it from then on
