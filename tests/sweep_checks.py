"""Shared checks for the sweep tests: read a sweep back from the MLflow store and assert it is
complete and consistent (one finished run per cell, params, stepped metrics, artifacts).
Imported only by conftest.py: tests get these as fixtures."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mlflow.tracking import MlflowClient

from orchestration.store import tracking as tr
from orchestration.sweep.cells import expand
from orchestration.sweep.config import SweepConfig


def live_runs(client: MlflowClient, exp_id: str) -> list[Any]:
    runs = client.search_runs([exp_id], filter_string=f"tags.`{tr.TAG_ROLE}` = 'cell'", max_results=1000)
    return [r for r in runs if not r.data.tags.get(tr.TAG_SUPERSEDED)]


def check_recorded_sweep(uri: str, cfg: SweepConfig) -> dict[str, Any]:
    """Assert the store holds the whole sweep; return {cell key: run} of the finished runs."""
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(cfg.name)
    assert exp is not None
    # MLflow 3 opens an untagged experiment in its GenAI view; tagged, the UI shows runs and charts
    assert exp.tags[tr.TAG_EXPERIMENT_KIND] == "custom_model_development"
    parents = client.search_runs([exp.experiment_id], filter_string=f"tags.`{tr.TAG_ROLE}` = 'sweep'")
    assert len(parents) == 1
    parent = parents[0]
    assert parent.info.status == "FINISHED"
    assert parent.data.params["learning.rounds"] == str(cfg.learning.rounds)
    cells = expand(cfg)
    runs = live_runs(client, exp.experiment_id)
    finished = [r for r in runs if r.info.status == "FINISHED"]
    keys = [r.data.tags[tr.TAG_CELL_KEY] for r in finished]
    assert sorted(keys) == sorted(c.key for c in cells), "exactly one finished run per cell"
    by_key = {r.data.tags[tr.TAG_CELL_KEY]: r for r in finished}
    for c in cells:
        r = by_key[c.key]
        assert r.data.tags[tr.TAG_PARENT] == parent.info.run_id
        assert r.data.tags[tr.TAG_CONFIG_HASH] == c.config_hash
        assert r.data.tags[tr.TAG_GIT_COMMIT]
        assert r.data.tags[tr.TAG_SOURCE_NAME] == f"activepusher sweep {cfg.name}"
        if r.data.tags[tr.TAG_GIT_COMMIT] != "unknown":
            assert r.data.tags[tr.TAG_SOURCE_COMMIT] == r.data.tags[tr.TAG_GIT_COMMIT].removesuffix("-dirty")
        assert r.info.run_name == c.key  # e.g. learn/cracker_box/residual-bait/seed0
        assert r.data.params["cell.key"] == c.key
        inputs = {(d.dataset.name, d.dataset.digest, next(t.value for t in d.tags if t.key == tr.DATASET_CONTEXT))
                  for d in r.inputs.dataset_inputs}
        if c.kind in ("learn", "baseline", "data"):
            path = Path(c.config["dataset" if c.kind != "data" else "path"])
            digest = tr.file_digest(path)
            want = ({(path.stem, digest, "collected")} if c.kind == "data" else
                    {(f"{path.stem}/pool", digest, "train"), (f"{path.stem}/test", digest, "test")})
            assert inputs == want, (c.key, inputs)
            assert all(json.loads(d.dataset.source)["uri"].endswith(path.name) for d in r.inputs.dataset_inputs)
        arts = {f.path for f in client.list_artifacts(r.info.run_id)}
        if c.kind == "data":
            assert Path(c.config["path"]).name in arts
            assert r.data.metrics["pushes_ok"] >= cfg.data.n_pool + cfg.data.n_test
        elif c.kind == "learn":
            assert r.data.params["object"] == c.config["object"] and r.data.params["strategy"] == c.config["strategy"]
            assert r.data.params["learning.training.epochs"] == str(cfg.learning.training.epochs)
            hist = client.get_metric_history(r.info.run_id, "test_se2")
            assert sorted(m.step for m in hist) == cfg.learning.sizes()
            assert all(m.value > 0 for m in hist)
            assert {"checkpoints", "chosen_indices.json", "train_indices.json", "learning_curve.png"} <= arts
            ck = {f.path for f in client.list_artifacts(r.info.run_id, "checkpoints")}
            assert ck == {f"checkpoints/n{n}.pt" for n in cfg.learning.sizes()} | {"checkpoints/spec.json"}
        elif c.kind == "plan":
            for m in ("success_rate", "invalid_rate", "planning_time"):
                assert m in r.data.metrics
            assert 0.0 <= r.data.metrics["success_rate"] <= 1.0
            assert "problems.csv" in arts and "figures" in arts
        elif c.kind == "baseline":
            assert r.data.metrics["test_se2"] > 0
    report = {f.path for f in client.list_artifacts(parent.info.run_id, "report")}
    assert "report/REPORT.md" in report
    # every figure in the report names the MLflow run that holds it, and that run does hold it
    import re
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        md = Path(client.download_artifacts(parent.info.run_id, "report/REPORT.md", tmp)).read_text()
    figures = re.findall(r"!\[[^]]*\]\(([^)]+)\)\s*\*MLflow run `([0-9a-f]+)`, artifact `([^`]+)`\*", md)
    assert figures and len(figures) == md.count("!["), md
    for name, run_id, artifact in figures:
        assert run_id == parent.info.run_id and artifact == f"report/{name}" and artifact in report
    assert "sweep.yaml" in {f.path for f in client.list_artifacts(parent.info.run_id)}
    return by_key


def check_recorded_sweep_without_report(uri: str, cfg: SweepConfig) -> dict[str, Any]:
    """Exactly one finished run per cell (a sweep run with report=False); {cell key: run}."""
    client = MlflowClient(uri)
    exp = client.get_experiment_by_name(cfg.name).experiment_id
    fin = [r for r in live_runs(client, exp) if r.info.status == "FINISHED"]
    keys = [r.data.tags[tr.TAG_CELL_KEY] for r in fin]
    assert sorted(keys) == sorted(c.key for c in expand(cfg))
    return {r.data.tags[tr.TAG_CELL_KEY]: r for r in fin}


def labelled_indices(results_dir: Path, cfg: SweepConfig) -> dict[str, list[int]]:
    """Per learning cell, the pool indices it labelled, in order (from the driver's results)."""
    out = {}
    for c in expand(cfg):
        if c.kind == "learn":
            out[c.key] = json.loads((results_dir / "sweeps" / cfg.name / c.slug / "train_indices.json").read_text())
    return out


def reference_learning(cfg: SweepConfig) -> dict[str, list[Any]]:
    """Every learning cell of the sweep run again in this process, labels from the pool, nothing
    disturbed: {cell key: its rounds}, what a sweep on any backend must reproduce."""
    from components import dataset as ds
    from components.learning import rounds as learning
    from components.objects import load_object

    data = next(c for c in expand(cfg) if c.kind == "data").config
    pool, test = ds.split_pool_test(ds.read(data["path"]), cfg.data.n_pool, cfg.data.n_test)
    (pu, py), (tu, ty) = ds.arrays(pool), ds.arrays(test)
    out = {}
    for c in expand(cfg):
        if c.kind == "learn":
            spec = learning.RunSpec(object_name=c.config["object"], size_xy=load_object(c.config["object"]).size_xy,
                                    kind=c.config["model"], strategy=c.config["strategy"],
                                    config=c.spec.learning)
            out[c.key] = learning.run(learning.LearningData(pu, tu, ty), py, spec, seed=c.config["seed"])
    return out
