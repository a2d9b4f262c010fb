"""Figures, the compare-physics report and the simulator benchmark, on tiny inputs."""

import json

import numpy as np

from components.objects import load_object
from components.scene import ObstacleConfig
from components.simulation import PushSimulator
from components.simulation.config import SimConfig
from components.simulation.figures import outlines, plot_push, plot_sequence
from orchestration.cli.main import main
from orchestration.execution.collection import CollectJob, collect
from orchestration.execution.runtime import LocalRuntime


def test_footprint_outlines_span_the_object_extents():
    for name in ("banana", "mug", "mustard_bottle", "cracker_box"):
        for geometry in ("mesh", "primitives"):
            obj = load_object(name, [f"geometry={geometry}"])
            pts = np.concatenate(outlines(obj))
            np.testing.assert_allclose(pts.max(0) - pts.min(0), obj.size_xy, atol=2e-3)


def test_push_and_sequence_figures_are_written(tmp_path):
    obj = load_object("mug")
    obstacles = [ObstacleConfig(x=-0.2, y=0.0)]
    sim = PushSimulator(obj, obstacles=obstacles)
    r = sim.push(np.zeros(3), np.array([0, 0.1, 0.1]))
    fig = plot_push(r, obj, sim.table, obstacles)
    assert len(fig.axes[0].patches) >= 1 + 1 + 2 * len(outlines(obj))  # table, obstacle, footprints
    fig.savefig(tmp_path / "push.png")
    seq = sim.execute_sequence(np.zeros(3), np.array([[0, 0.0, 0.05], [1, 0.0, 0.05]]))
    plot_sequence(seq, obj, sim.table, obstacles).savefig(tmp_path / "seq.png")
    assert (tmp_path / "push.png").stat().st_size > 1000 and (tmp_path / "seq.png").stat().st_size > 1000


def test_compare_physics_reports_per_side_errors(tmp_path, capsys):
    job = CollectJob(obj=load_object("cracker_box"), n=16, seed=0, out=tmp_path / "d.parquet", shard_size=8)
    collect(job, LocalRuntime(), progress=False)
    assert main(["compare-physics", "--data", str(job.out), "--json"]) == 0
    (res,) = json.loads(capsys.readouterr().out)
    assert res["object"] == "cracker_box" and res["all"]["n"] == sum(s["n"] for s in res["per_side"].values())
    # the analytical model explains most of the motion: far better than predicting no motion
    assert res["all"]["se2_mean"] < 0.7 * res["all"]["no_motion_se2_mean"]
    assert main(["compare-physics", "--data", str(tmp_path / "missing.parquet")]) == 2


def test_compare_physics_between_mesh_and_primitive_datasets_of_the_same_pushes(tmp_path, capsys):
    paths = {}
    for geometry, seed in (("mesh", 0), ("primitives", 0), ("other", 1)):
        obj = load_object("cracker_box", [f"geometry={'mesh' if geometry == 'other' else geometry}"])
        job = CollectJob(obj=obj, n=8, seed=seed, out=tmp_path / f"{geometry}.parquet", shard_size=8)
        collect(job, LocalRuntime(), progress=False)
        paths[geometry] = str(job.out)
    assert main(["compare-physics", "--data", paths["mesh"], "--data", paths["primitives"], "--between", "--json"]) == 0
    mesh, _, pair = json.loads(capsys.readouterr().out)
    assert pair["n"] == 8 and len(pair["per_side"]) >= 1
    # the two shapes do not move identically, but far more alike than no motion at all
    assert 0 < pair["se2_mean"] < 0.5 * mesh["all"]["no_motion_se2_mean"]
    assert main(["compare-physics", "--data", paths["mesh"], "--data", paths["other"], "--between"]) == 2
    assert "do not share pushes" in capsys.readouterr().err


def test_sim_benchmark_reports_rates_and_ratios(capsys):
    assert main(["bench", "sim", "--pushes", "2", "--no-ray", "--alt-timestep", "0.004", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    sim = SimConfig()
    assert out["steps_per_push"] >= sim.steps(sim.push_time) and out["raw_mj_step_per_s"] > 0  # at least the push itself
    # the limit is raw mj_step over the same pushes' steps: the rollout path cannot beat it by much (seen 1.05)
    assert out["one_core_pushes_per_s"] > 0 and 0 < out["one_core_vs_limit"] < 1.5
    assert out["alt_timestep"]["timestep"] == 0.004
    assert out["geometry"] == "mesh" and out["alt_geometry"]["geometry"] == "primitives"
    assert out["alt_geometry"]["se2_difference_max"] >= out["alt_geometry"]["se2_difference_mean"] >= 0


def test_the_two_worker_bench_gives_each_shard_to_an_idle_worker(monkeypatch):
    """`bench sim`'s two-worker measurement hands shards out as `collect` does: each to the worker
    that finished first, every push once (here in process, where calls run as they are asked for)."""
    from orchestration.cli.benchmarks.sim import _plan, _to_idle_actors
    from orchestration.execution.actors import SimulatorActor

    obj = load_object("cracker_box")
    pushes, starts = _plan(obj, 5)
    ran: list[tuple[int, list[int]]] = []
    real = SimulatorActor.run_pushes

    def run_pushes(self, batch):
        ran.append((id(self), batch.push_ids))
        return real(self, batch)

    monkeypatch.setattr(SimulatorActor, "run_pushes", run_pushes)
    with LocalRuntime() as rt:
        actors = [rt.start_actor(SimulatorActor, obj) for _ in range(2)]
        chunks = [np.array([0, 1]), np.array([2]), np.array([3, 4])]
        assert _to_idle_actors(rt, actors, chunks, pushes, starts) == 5
    assert sorted(i for _, ids in ran for i in ids) == [0, 1, 2, 3, 4]
    # the first two shards went one to each worker; the third to the one whose shard finished first
    assert [ids for _, ids in ran] == [[0, 1], [2], [3, 4]] and ran[2][0] == ran[0][0] != ran[1][0]


def test_collect_logged_to_a_pipe_writes_plain_progress_lines(tmp_path):
    """`collect` whose stderr is not a terminal (a job's log, `collect … > log 2>&1`): a plain
    progress line per interval (0 here: one per shard), never tqdm's carriage-return frames."""
    import os
    import subprocess
    import sys

    from orchestration.sweep.progress import LOG_EVERY_ENV

    out = tmp_path / "d.parquet"
    log = subprocess.run([sys.executable, "-m", "orchestration.cli.main", "collect", "--object", "cracker_box",
                          "--n", "12", "--shard-size", "4", "--out", str(out)], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, env={**os.environ, LOG_EVERY_ENV: "0"}, timeout=300)
    text = log.stdout.decode()
    assert log.returncode == 0, text[-3000:]
    assert "\r" not in text and "\x1b" not in text, text
    progress = [ln for ln in text.splitlines() if " collect cracker_box: " in ln]
    assert [ln.split(": ", 1)[1].split(",")[0] for ln in progress] == [f"{k} new pushes of --n 12" for k in (4, 8, 12)]
    assert text.splitlines()[-1].startswith(f"{out}: 12 pushes (12 new"), text
