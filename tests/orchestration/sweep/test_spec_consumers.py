"""Every consumer reads one resolved value: a `--set` on the simulation reaches collection, live
labels and plan execution alike; a dataset whose stored object (or simulator settings) differ
from today's config is refused with one line naming the fields, exit 2, before any work."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from components import dataset as ds
from components.objects import load_object
from components.simulation.config import SimConfig
from orchestration.cli.main import main
from orchestration.store.tracking import Tracker
from orchestration.sweep.config import load_sweep
from orchestration.sweep.driver import run_sweep


def test_a_simulation_set_reaches_collection_live_labels_and_execution(tmp_path: Path, monkeypatch) -> None:
    from components.planning import evaluation
    from orchestration.execution import actors

    assert SimConfig().path_every != 5 and SimConfig().settle_max_time != 1.5  # the sets below change something
    seen: dict[str, list[SimConfig]] = {"actor": [], "execution": []}
    real_actor, real_world = actors.SimulatorActor.__init__, evaluation.SimulatorWorld.__init__

    def actor_init(self, obj, table=None, obstacles=(), sim=None):
        real_actor(self, obj, table, obstacles, sim)
        seen["actor"].append(self.sim.sim)  # the SimConfig its PushSimulator runs under

    def world_init(self, task, sim_config=None, obj=None):
        real_world(self, task, sim_config, obj)
        seen["execution"].append(sim_config)

    monkeypatch.setattr(actors.SimulatorActor, "__init__", actor_init)
    monkeypatch.setattr(evaluation.SimulatorWorld, "__init__", world_init)
    phase: list[str] = []
    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'data'}", "learning.labels=simulator",
                               "learning.strategies=[bait]", "planning.samplers=[uniform]",
                               "data.simulation.path_every=5", "data.simulation.settle_max_time=1.5"])
    counts: dict[str, int] = {}

    def hook(event, cell, rt, actor):  # how many simulator actors exist when each kind of cell starts
        if event == "start":
            phase.append(cell.kind)
            counts.setdefault(cell.kind, len(seen["actor"]))

    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = run_sweep(cfg, backend="local", tracking_uri=uri, results_dir=tmp_path, progress=False, report=False,
                  hook=hook)
    assert s.failed == 0, s.failures
    want = cfg.data.simulation
    assert want.path_every == 5 and want.settle_max_time == 1.5
    # collection: the simulators that collected, and the dataset's metadata
    meta = ds.read_metadata(cfg.data.path_for("cracker_box"))
    assert SimConfig.model_validate(meta["sim"]) == want
    assert counts["baseline"] >= 1  # collection started its simulator actors before any learning cell
    # live labels: simulator actors started after collection, and they labelled pushes
    assert len(seen["actor"]) > counts["baseline"]
    assert all(sim == want for sim in seen["actor"]), seen["actor"]
    t = Tracker(uri)
    recs = t.cell_runs(t.client.get_experiment_by_name("smoke").experiment_id)
    runs = {k: t.client.get_run(rs[-1].run_id) for k, rs in recs.items()}
    learn = runs["learn/cracker_box/residual-bait/seed0"]
    assert learn.data.metrics["live_labels"] == cfg.learning.sizes()[-1]
    assert learn.data.params["simulation.path_every"] == "5"
    # plan execution
    assert seen["execution"] and all(sim == want for sim in seen["execution"])
    assert runs["plan/push_to_edge/uniform/residual-bait/n12/rep0"].data.params["simulation.settle_max_time"] == "1.5"


def _dataset(path: Path, object_config: dict, n: int = 60, sim: dict | None = None) -> Path:
    rng = np.random.default_rng(0)
    df = pd.DataFrame({"push_id": np.arange(n), "side": np.arange(n) % 4, "offset": rng.uniform(-0.4, 0.4, n),
                       "distance": rng.uniform(0, 0.3, n), "start_x": 0.0, "start_y": 0.0, "start_theta": 0.0,
                       "dx": rng.normal(0, 0.01, n), "dy": rng.normal(0, 0.01, n), "dtheta": rng.normal(0, 0.1, n),
                       "status": "ok"})
    meta = {"object": object_config["name"], "object_config": object_config, "seed": 0}
    if sim is not None:
        meta["sim"] = sim
    return ds.write(df, path, meta)


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_learn_refuses_a_dataset_whose_stored_object_differs_from_today(tmp_path: Path, capsys) -> None:
    today = load_object("cracker_box").model_dump(mode="json")
    other = {**today, "mass": today["mass"] * 2, "friction": 0.5}
    data = _dataset(tmp_path / "other.parquet", other)
    out = tmp_path / "out"
    args = ["learn", "--data", str(data), "--model", "mlp", "--strategy", "random", "--pool", "40", "--test", "10",
            "--initial", "4", "--rounds", "0", "--epochs", "2", "--out", str(out)]
    assert main(args) == 2
    err = _one_line(capsys)
    assert str(data) in err and "differs in: mass, friction" in err, err
    assert not out.exists()  # refused before anything was written

    same = _dataset(tmp_path / "same.parquet", today)  # the same object as today: learned as before
    assert main([*args[:2], str(same), *args[3:]]) == 0
    assert (out / "checkpoints" / "n4.pt").is_file()


def test_a_sweep_refuses_a_stored_dataset_of_another_object_or_physics(tmp_path: Path, capsys) -> None:
    cfg = load_sweep("smoke", [f"data.dir={tmp_path / 'data'}"])
    path = cfg.data.path_for("cracker_box")
    today = load_object("cracker_box").model_dump(mode="json")
    cmd = ["sweep", "smoke", "--backend", "local", "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}",
           "--results-dir", str(tmp_path / "results"), "--no-report", "--set", f"data.dir={tmp_path / 'data'}"]

    _dataset(path, {**today, "torsional_friction": 0.005}, sim=SimConfig().model_dump(mode="json"))
    assert main(cmd) == 2
    err = _one_line(capsys)
    assert str(path) in err and "differs in: torsional_friction" in err, err

    _dataset(path, today, sim=SimConfig(timestep=0.001).model_dump(mode="json"))
    assert main(cmd) == 2
    err = _one_line(capsys)
    assert str(path) in err and "simulation.timestep" in err, err
    assert not (tmp_path / "mlflow.db").exists() and not (tmp_path / "results").exists()  # no work started


def test_push_bounds_set_once_reach_collection_and_the_planner(tmp_path: Path, capsys) -> None:
    """`data.push_bounds` is what a sweep collects and what its planner samples; `collect` takes
    them like any other setting and records them in the dataset."""
    from components.planning.planner import Planner
    from components.planning.predictors import physics_predictor
    from components.planning.tasks import Task, TaskConfig
    from orchestration.sweep.cells import expand

    cells = expand(load_sweep("smoke", ["data.push_bounds.distance_max=0.2", "planning.planner.pruning_radius=0.05"]))
    data = next(c for c in cells if c.kind == "data")
    assert data.config["push_bounds"] == {"offset_max": 0.4, "distance_max": 0.2}
    plan = next(c for c in cells if c.kind == "plan")
    assert plan.config["task_config"]["planner"]["push_bounds"] == data.config["push_bounds"]
    task = Task(TaskConfig.model_validate(plan.config["task_config"]))
    cache = Planner(task, physics_predictor(task.size_xy))._cache(np.random.default_rng(0))
    drawn = np.array([cache.draw()[:3] for _ in range(300)])
    assert drawn[:, 2].max() <= 0.2 and drawn[:, 2].max() > 0.15 and np.abs(drawn[:, 1]).max() <= 0.4

    out = tmp_path / "b.parquet"
    assert main(["collect", "--object", "banana", "--n", "4", "--out", str(out), "--quiet",
                 "--set", "push_bounds.distance_max=0.1"]) == 0
    assert ds.read_metadata(out)["bounds"] == {"offset_max": 0.4, "distance_max": 0.1}
    assert ds.read(out)["distance"].max() <= 0.1
    capsys.readouterr()
    assert main(["collect", "--object", "banana", "--n", "4", "--out", str(out), "--set", "push_bounds.distance_max=-1"]) == 2
    assert "distance_max" in capsys.readouterr().err


def test_plan_refuses_training_data_whose_stored_object_differs_from_today(tmp_path: Path, capsys) -> None:
    from components.learning import models

    today = load_object("mustard_bottle")
    ckpt = models.save_checkpoint(tmp_path / "m.pt", models.build_model("mlp", today.size_xy,
                                                                       models.ModelConfig(hidden=[8])),
                                  {"object": today.name})
    data = _dataset(tmp_path / "d.parquet", {**today.model_dump(mode="json"), "pusher_friction": 0.9},
                    sim=SimConfig().model_dump(mode="json"))
    out = tmp_path / "out"
    assert main(["plan", "--task", "push_to_region", "--model", str(ckpt), "--train-data", str(data),
                 "--sampler", "uniform", "--problems", "1", "--out", str(out)]) == 2
    err = _one_line(capsys)
    assert str(data) in err and "differs in: pusher_friction" in err, err
    assert not out.exists()
