"""Executing plans and scoring them: the noise-free model world reproduces plans exactly, the
MuJoCo pipeline runs end to end on a tiny problem set, success/invalid follow their
definitions, closed loop stays within its push budget, and the command reports and rejects."""

import math

import numpy as np
import pandas as pd
import pytest
import torch

from components import dataset
from components import push as push_mod
from components.config import ConfigError
from components.metrics import tracking_error_push, tracking_error_state
from components.outcomes import INVALID_STATUSES, PushResult
from components.physics import push_physics
from components.planning import load_task
from components.planning.evaluation import ModelWorld, check_model_object, evaluate_problem, execute, plan_and_evaluate
from components.planning.planner import Plan, Planner
from components.planning.predictors import Predictor, physics_predictor
from orchestration.cli.main import main

FIRST = ["planner.mode=first"]  # stop at the first solution: the tests need plans, not refined ones
# the authors' protocol: re-solve until exact (the tight region target is not always met in one call)
RESOLVE = FIRST + ["planner.plan_failures=resolve", "planner.resolve_attempts=5"]
RECORD_KEYS = {"success", "invalid", "failure", "tracking_error_state", "tracking_error_push", "plan_solved",
               "plan_attempts", "plan_target_distance", "path_length", "pushes_used", "planning_time",
               "planner_status", "planned_pushes", "final_goal_distance", "replans", "problem", "sampler"}


@pytest.mark.parametrize("name", ["push_to_region", "push_to_edge"])
def test_with_the_planning_model_as_the_world_the_executed_path_is_the_plan(name):
    task = load_task(name, RESOLVE + ["planner.max_pushes=50"])  # a budget that never cuts these plans short
    pred = physics_predictor(task.size_xy)
    planner = Planner(task, pred)
    for i, start in enumerate(task.problems(2, 1)):
        out = evaluate_problem(task, planner, ModelWorld(task, pred), start, seed=i)
        plan, log = out.plans[0], out.execution
        assert out.record["success"] and not out.record["invalid"] and out.record["plan_solved"]
        # the plan ends in the target inside the goal; execution stops once the goal is reached
        k = log.n_pushes
        assert 1 <= k <= plan.n_pushes and np.allclose(np.array(log.executed), plan.states[: k + 1], atol=1e-9)
        assert task.in_goal(log.pose) and task.in_target(plan.states[-1], start)
        assert out.record["tracking_error_state"] < 1e-9 and out.record["tracking_error_push"] < 1e-9


class _ScriptedWorld:
    """A world whose pushes move the object by fixed steps and can report a hit at one push."""

    def __init__(self, step, hit_at=None):
        self.step, self.hit_at, self.n = np.asarray(step), hit_at, 0

    def push(self, pose, u):
        self.n += 1
        end = np.asarray(pose) + self.step
        return PushResult(u=np.asarray(u), start_pose=np.asarray(pose), end_pose=end, delta=np.zeros(3), status="ok",
                          hit_obstacle=self.n == self.hit_at)


def _line_plan(start, step, k):
    states = np.array([start + i * np.asarray(step) for i in range(k + 1)])
    pushes = np.tile([0.0, 0.0, 0.1], (k, 1))
    return Plan(start=start, states=states, pushes=pushes, effects=np.tile(step, (k, 1)), solved=True,
                status="exact", goal_distance=0.0, planning_time=0.0, propagations=k, path_length=0.0)


def test_success_needs_the_goal_before_any_invalid_push():
    task = load_task("push_to_region")
    start, step = np.array([-0.3, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])
    ok = execute(task, _line_plan(start, step, 4), _ScriptedWorld(step))
    assert ok.reached_at == 3 and ok.invalid_at is None and ok.n_pushes == 3  # stops at the goal
    hit = execute(task, _line_plan(start, step, 4), _ScriptedWorld(step, hit_at=2))
    assert hit.invalid_at == 2 and hit.failure == "hit_obstacle" and hit.reached_at is None and hit.n_pushes == 2
    off = execute(task, _line_plan(np.array([0.6, 0.3, 0.0]), step, 2), _ScriptedWorld(step))
    assert off.invalid_at == 2 and off.failure == "fell_off"


def test_tracking_error_is_the_mean_se2_deviation_from_the_plan():
    task = load_task("push_to_region")
    start, step = np.array([-0.35, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])
    drift = np.array([0.1, 0.01, 0.05])  # each executed push drifts by 0.01 m and 0.05 rad more
    log = execute(task, _line_plan(start, step, 2), _ScriptedWorld(drift))
    assert tracking_error_state(log, 0.2) == pytest.approx(np.mean([0.01 + 0.2 * 0.05, 0.02 + 0.2 * 0.1]))


def test_the_authors_tracking_error_compares_each_pushs_predicted_and_executed_effect():
    task = load_task("push_to_region")
    start, step = np.array([-0.35, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])
    drift = np.array([0.1, 0.01, 0.05])  # executed in the table frame; the second push starts turned by 0.05
    log = execute(task, _line_plan(start, step, 2), _ScriptedWorld(drift))
    c, s = math.cos(0.05), math.sin(0.05)
    second = np.array([c * 0.1 + s * 0.01, -s * 0.1 + c * 0.01])  # executed ΔT in the second push's start frame
    errs = [0.01 + 0.2 * 0.05, math.hypot(second[0] - 0.1, second[1]) + 0.2 * 0.05]
    assert tracking_error_push(log, 0.2) == pytest.approx(np.mean(errs))
    assert tracking_error_push(log, 0.2) < tracking_error_state(log, 0.2)  # it does not accumulate drift


def test_mujoco_pipeline_runs_on_a_tiny_problem_set(tmp_path):
    task = load_task("push_to_region", RESOLVE)  # the tight region target is not always met in one call
    records = plan_and_evaluate(task, "physics", sampler="uniform", problems=2, seed=0, world="sim",
                                figures_dir=tmp_path)
    assert len(records) == 2
    for r in records:
        assert RECORD_KEYS <= set(r)
        assert r["planner_status"] == "exact" and 1 <= r["pushes_used"] <= r["planned_pushes"]
        assert r["success"] == (r["final_goal_distance"] == 0.0 and not r["invalid"])
        assert math.isfinite(r["tracking_error_state"]) and r["tracking_error_state"] >= 0
        assert math.isfinite(r["tracking_error_push"]) and r["tracking_error_push"] >= 0
        assert (tmp_path / r["figure"].split("/")[-1]).stat().st_size > 5000


def test_mujoco_runs_pushes_from_an_overhanging_but_supported_pose():
    from components.planning.evaluation import SimulatorWorld

    task = load_task("push_to_edge", FIRST)
    world = SimulatorWorld(task)
    hx, sx = task.table_half[0], task.size_xy[0]
    start = np.array([hx - sx / 2 + 0.02, 0.25, 0.0])  # 2 cm over the +x edge, centre well on the table
    out = world.push(start, np.array([2.0, 0.0, 0.02]))  # from the −x face: towards the edge
    assert out.status == "ok" and out.end_pose[0] > start[0] + 0.01
    assert task.goal_distance(out.end_pose) < task.goal_distance(start)
    gone = world.push(np.array([hx + 0.01, 0.25, 0.0]), np.array([2.0, 0.0, 0.02]))
    assert gone.status == "rejected"


def test_closed_loop_replans_within_the_push_budget():
    """A world whose object slides only half as far as the planning model predicts: every plan
    ends short of the goal, so closed loop must replan from the measured pose, and it gets there
    (or spends its whole budget) without ever exceeding it. Deterministic: no MuJoCo, no timing."""
    task = load_task("push_to_region", ["planner.max_pushes=8", *FIRST])
    pred = physics_predictor(task.size_xy)
    short = ModelWorld(task, Predictor(lambda u: 0.5 * pred.effects(u), name="half"))
    planner = Planner(task, pred)
    for i, start in enumerate(task.problems(2, 1)):
        out = evaluate_problem(task, planner, short, start, seed=i, closed_loop=True)
        r = out.record
        assert r["replans"] >= 1 and len(out.plans) == r["replans"] + 1, r
        assert r["pushes_used"] <= 8 and not r["invalid"]
        assert r["success"] or (r["failure"] == "push_budget" and r["pushes_used"] == 8), r
        # each replan starts where the executed pushes left the object, not where the last plan ended
        for plan in out.plans[1:]:
            assert any(np.allclose(plan.start, p) for p in out.execution.executed[1:])
            assert not any(np.allclose(plan.start, s) for s in out.plans[0].states[1:])
        assert r["final_goal_distance"] < task.goal_distance(start)
        # open loop on the same world stops at the plan's end, short of the goal
        assert not evaluate_problem(task, planner, short, start, seed=i).record["success"]


def test_closed_loop_in_mujoco_stays_within_the_push_budget():
    task = load_task("push_to_edge", ["planner.max_pushes=4", *FIRST])
    records = plan_and_evaluate(task, "physics", problems=2, seed=1, world="sim", closed_loop=True)
    for r in records:
        assert r["pushes_used"] <= 4 and r["replans"] <= r["pushes_used"]
        # a failure is what ended the run: an invalid push is recorded as invalid, a spent budget used it all
        if r["failure"] == "push_budget":
            assert r["pushes_used"] == 4 and not r["invalid"]
        elif r["failure"] in INVALID_STATUSES or r["failure"] == "hit_obstacle":
            assert r["invalid"] and r["pushes_used"] >= 1
        else:
            assert r["success"] or r["failure"] in ("plan_failed", "replan_start_invalid"), r


def test_unsolved_plans_are_recorded_not_executed():
    task = load_task("push_to_region", [*FIRST, "planner.time_limit=0.2"])
    tiny = np.array([[s, 0.0, 0.002] for s in range(4)])
    planner = Planner(task, physics_predictor(task.size_xy), controls=tiny)
    out = evaluate_problem(task, planner, ModelWorld(task, physics_predictor(task.size_xy)),
                           np.array([0.2, 0.2, 0.0]), seed=0)
    r = out.record
    assert not r["success"] and r["failure"] == "plan_failed" and r["pushes_used"] == 0
    assert r["planner_status"] != "exact" and r["plan_goal_distance"] > 0.1


# --- models and the command --------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory):
    from components.learning import models

    d = tmp_path_factory.mktemp("model")
    task = load_task("push_to_region")
    u = push_mod.sample(30, np.random.default_rng(0))
    y = push_physics(torch.as_tensor(u), task.size_xy).numpy()
    df = pd.DataFrame({"push_id": np.arange(30), "side": u[:, 0].astype(np.int8), "offset": u[:, 1],
                       "distance": u[:, 2], "start_x": 0.0, "start_y": 0.0, "start_theta": 0.0,
                       "dx": y[:, 0], "dy": y[:, 1], "dtheta": y[:, 2], "status": "ok"})
    df.to_parquet(d / "train.parquet")
    paths = {}
    for obj in ("mustard_bottle", "banana"):
        from components.objects import load_object

        m = models.build_model("residual", load_object(obj).size_xy, config=models.ModelConfig(hidden=[16, 16]))
        models.fit(m, u, y, models.TrainingConfig(epochs=30), seed=0)
        paths[obj] = models.save_checkpoint(d / f"{obj}.pt", m, {"object": obj})
    return paths, d / "train.parquet"


def test_a_checkpoint_of_another_object_is_rejected_before_planning(small_checkpoint):
    from components.learning.models import load_checkpoint

    paths, _ = small_checkpoint
    task = load_task("push_to_region")
    model, meta = load_checkpoint(paths["banana"])
    with pytest.raises(ConfigError, match="'banana'.*'mustard_bottle'"):
        check_model_object(task, meta, model)
    with pytest.raises(ConfigError, match="size"):
        plan_and_evaluate(task, model, problems=1, world="model")


def test_plan_command_active_with_a_checkpoint_writes_results(small_checkpoint, tmp_path, capsys):
    paths, train = small_checkpoint
    rc = main(["plan", "--task", "push_to_region", "--model", str(paths["mustard_bottle"]), "--train-data", str(train),
               "--sampler", "active", "--problems", "2", "--seed", "3", "--world", "model", "--out", str(tmp_path),
               "--mode", "first"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "success" in out and "sampler active" in out
    df = pd.read_csv(tmp_path / "results.csv")
    assert len(df) == 2 and (df["sampler"] == "active").all() and df["plan_mean_variance"].notna().all()
    assert len(list((tmp_path / "figures").glob("*.png"))) == 2


def test_plan_command_samples_from_a_control_list_without_the_training_rows(small_checkpoint, tmp_path, capsys):
    paths, train = small_checkpoint
    rc = main(["plan", "--task", "push_to_region", "--model", str(paths["mustard_bottle"]), "--train-data", str(train),
               "--train-size", "10", "--controls", str(train), "--sampler", "active", "--problems", "1",
               "--world", "model", "--mode", "first", "--time-limit", "0.5", "--no-figures", "--out", str(tmp_path)])
    assert rc == 0 and len(pd.read_csv(tmp_path / "results.csv")) == 1
    rc = main(["plan", "--task", "push_to_region", "--model", str(paths["mustard_bottle"]), "--train-data", str(train),
               "--controls", str(train), "--sampler", "active", "--problems", "1", "--world", "model"])
    assert rc == 2 and "no pushes left" in capsys.readouterr().err  # all of its rows are training rows


@pytest.mark.parametrize("argv, message", [
    (["--task", "push_to_moon", "--model", "physics"], "unknown task"),
    (["--task", "push_to_region", "--model", "physics", "--sampler", "active"], "needs a learned model"),
    (["--task", "push_to_region", "--model", "/nonexistent.pt", "--sampler", "uniform"], "checkpoint not found"),
    (["--task", "push_to_region", "--model", "physics", "--sampler", "uniform", "--problems", "0"], "--problems 0: must be"),
])
def test_plan_command_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(["plan", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_plan_command_rejects_a_checkpoint_of_another_object(small_checkpoint, capsys):
    paths, train = small_checkpoint
    rc = main(["plan", "--task", "push_to_region", "--model", str(paths["banana"]), "--train-data", str(train),
               "--problems", "1", "--world", "model", "--mode", "first"])
    assert rc == 2 and "banana" in capsys.readouterr().err


def test_active_plan_uses_the_training_pushes_stored_in_the_checkpoint(small_checkpoint, tmp_path, capsys):
    from components.learning import models

    paths, train = small_checkpoint
    model, meta = models.load_checkpoint(paths["mustard_bottle"])
    rc = main(["plan", "--task", "push_to_region", "--model", str(paths["mustard_bottle"]), "--sampler", "active",
               "--problems", "1", "--world", "model", "--mode", "first", "--no-figures", "--out", str(tmp_path / "a")])
    assert rc == 2 and "holds none, so give --train-data" in capsys.readouterr().err
    u, _ = dataset.arrays(dataset.read(train))
    with_pushes = models.save_checkpoint(tmp_path / "m.pt", model, {**meta, "train_pushes": u.tolist()})
    rc = main(["plan", "--task", "push_to_region", "--model", str(with_pushes), "--sampler", "active",
               "--problems", "1", "--world", "model", "--mode", "first", "--no-figures", "--out", str(tmp_path / "b")])
    assert rc == 0
    assert pd.read_csv(tmp_path / "b" / "results.csv")["plan_mean_variance"].notna().all()


# --- targets, exact plans, plan-failure protocols, execution physics (issue 9) ----------------


def test_success_is_judged_with_the_goal_not_the_tighter_planning_target():
    task = load_task("push_to_region")
    start, step = np.array([-0.3, 0.0, 1.0]), np.array([0.1, 0.0, 0.0])
    log = execute(task, _line_plan(start, step, 3), _ScriptedWorld(step))
    end = log.pose  # x = −0.0: inside the 0.1 m goal square, but yaw 1 rad is far outside the target's 0 ± π/12
    assert log.reached_at == 3 and task.in_goal(end) and not task.in_target(end, start)
    # the edge goal's corner overhang is configurable (the paper's 0.03 m, the authors' script's 0.025)
    paper, authors = load_task("push_to_edge"), load_task("push_to_edge", ["goal.overhang=0.025"])
    hx, sx = paper.table_half[0], paper.size_xy[0]
    pose = np.array([hx - sx / 2 + 0.027, 0.0, 0.0])  # a corner 0.027 m beyond the +x edge
    assert not paper.in_goal(pose) and authors.in_goal(pose)


def test_a_planning_target_outside_the_goal_is_refused():
    with pytest.raises(ConfigError, match="planning target .* not inside the goal"):
        load_task("push_to_region", ["target.centre=[0.2,0.0]"])


def _unsolvable(task):
    """Only straight pushes on the −x face: from STRAY the object moves along y = 0.15 and never
    enters the goal (|y| ≤ 0.05), so SST can only return an approximate path that gets closer."""
    straight = np.array([[2.0, 0.0, d] for d in (0.05, 0.1, 0.15)])
    return Planner(task, physics_predictor(task.size_xy), controls=straight)


STRAY = np.array([-0.35, 0.15, 0.0])


def test_an_approximate_plan_is_never_solved_and_its_length_never_enters_path_length():
    from components.metrics import plan_metrics

    task = load_task("push_to_region", FIRST)
    world = ModelWorld(task, physics_predictor(task.size_xy))
    short = load_task("push_to_region", [*FIRST, "planner.time_limit=0.2"])  # SST's budget is the task's
    bad = evaluate_problem(short, _unsolvable(short), world, STRAY, seed=0).record
    assert bad["planner_status"] == "approximate" and bad["planned_pushes"] > 0 and bad["path_length"] > 0
    assert not bad["plan_solved"] and bad["failure"] == "plan_failed"
    planner = Planner(task, physics_predictor(task.size_xy))
    good = evaluate_problem(task, planner, world, task.problems(1, 1)[0], seed=0).record
    assert good["plan_solved"]
    m = plan_metrics([bad, good])
    assert m["solved_rate"] == 0.5 and m["path_length"] == pytest.approx(good["path_length"])
    assert m["plan_failure_rate"] == 0.5 and m["execution_failure_rate"] == 0.0


def test_the_resolve_protocol_replans_a_bounded_number_of_times():
    start = STRAY
    bounded = load_task("push_to_region", FIRST)
    one = _unsolvable(bounded).solve(start, seed=0, time_limit=0.1)
    assert one.attempts == 1 and not one.solved
    resolve = load_task("push_to_region", FIRST + ["planner.plan_failures=resolve", "planner.resolve_attempts=3"])
    three = _unsolvable(resolve).solve(start, seed=0, time_limit=0.1)
    assert three.attempts == 3 and not three.solved and three.planning_time >= 3 * 0.1
    solvable = Planner(resolve, physics_predictor(resolve.size_xy)).solve(resolve.problems(1, 1)[0], seed=0)
    assert solvable.solved and solvable.attempts <= 3


def test_executions_run_under_the_datasets_physics_an_overridden_friction_reaches_them():
    from components.objects import load_object
    from components.planning.evaluation import SimulatorWorld, dataset_physics
    from components.simulation.config import SimConfig
    from orchestration.execution.planners import check_physics

    task = load_task("push_to_edge", FIRST)
    sim = SimConfig(settle_max_time=1.0)
    meta = {"object_config": load_object("cracker_box", ["friction=0.6"]).model_dump(mode="json"),
            "sim": sim.model_dump(mode="json")}
    physics = dataset_physics(meta, task)
    world = SimulatorWorld(task, physics.sim, physics.obj)
    assert world.sim.obj.friction == 0.6 and world.sim.sim == sim
    assert 0.6 in world.sim.model.pair_friction[:, 0]  # the compiled MuJoCo scene holds the dataset's friction
    start, u = np.array([0.1, 0.0, 0.0]), np.array([2.0, 0.3, 0.1])
    default = SimulatorWorld(task).push(start, u).end_pose
    assert not np.allclose(world.push(start, u).end_pose, default, atol=1e-4)  # and it changes what happens
    # the sweep's planners check the dataset's simulator settings against the sweep's before executing
    assert check_physics(SimConfig(settle_max_time=1.0), meta, task).obj.friction == 0.6
    with pytest.raises(ConfigError, match="other simulator settings"):
        check_physics(SimConfig(), meta, task)
    with pytest.raises(ConfigError, match="records no object/simulation config"):
        check_physics(SimConfig(), {}, task)


# --- the authors' protocol: pool controls and lookup execution (issue 17) -----------------------


def _pool(task, n=400, seed=0):
    """A synthetic pool: pushes and 'recorded' effects that are the physics' plus a fixed bias, so
    the lookup world is told apart from the planning model."""
    u = push_mod.sample(n, np.random.default_rng(seed))
    y = push_physics(torch.as_tensor(u), task.size_xy).numpy() + np.array([0.003, -0.002, 0.01])
    return u, y


def test_lookup_execution_equals_composing_the_recorded_effects_by_hand():
    from components import se2
    from components.planning.evaluation import LookupWorld

    task = load_task("push_to_region", ["planner.protocol=authors", *FIRST, "planner.resolve_attempts=3"])
    u, y = _pool(task)
    records = plan_and_evaluate(task, "physics", train_u=u[:50], problems=2, seed=3, pool=(u, y))
    world = LookupWorld(task, u, y)
    pred = physics_predictor(task.size_xy)
    planner = Planner(task, pred, controls=u[50:])
    for i, start in enumerate(task.problems(2, 3)):
        out = evaluate_problem(task, planner, world, start, seed=i)
        pose = np.asarray(start, dtype=np.float64)
        rows = {tuple(r): k for k, r in enumerate(u.tolist())}
        for r in out.execution.results:  # each push's recorded effect composed by hand from the start
            pose = se2.compose(pose, y[rows[tuple(r.u.tolist())]])
            assert np.allclose(r.end_pose, pose, atol=1e-12)
        assert np.allclose(out.execution.pose, pose)
    assert all(r["protocol"] == "authors" for r in records)


def test_pool_controls_never_hold_a_training_push():
    from components.planning.evaluation import untrained_pool

    task = load_task("push_to_region", ["planner.protocol=authors", *FIRST, "planner.resolve_attempts=2"])
    u, y = _pool(task)
    train = u[::3]
    left_u, left_y = untrained_pool(u, y, train)
    trained = {tuple(r) for r in train.tolist()}
    assert len(left_u) == len(u) - len(train) and not any(tuple(r) in trained for r in left_u.tolist())
    assert np.array_equal(left_y, y[[k for k in range(len(u)) if k % 3]])
    # the planner only ever draws, and executes, the pool pushes left
    pred = physics_predictor(task.size_xy)
    planner = Planner(task, pred, controls=left_u)
    plan = planner.plan(task.problems(1, 0)[0], seed=0, time_limit=0.3)
    drawn = plan.extra["drawn_pushes"]
    assert len(drawn) and not any(tuple(r) in trained for r in drawn.tolist())
    records = plan_and_evaluate(task, "physics", train_u=train, problems=1, seed=0, pool=(u, y))
    assert records[0]["protocol"] == "authors"
    with pytest.raises(ConfigError, match="needs the dataset's pool"):
        plan_and_evaluate(task, "physics", train_u=train, problems=1, seed=0)


def test_a_closed_loop_run_that_reaches_the_horizon_is_an_irrecoverable_failure():
    """A world where pushes barely move the object: the closed loop replans after every push and
    stops at the budget, with 'push_budget', never an 11th push."""
    task = load_task("push_to_region", FIRST + ["planner.replan_time=2.0", "planner.time_limit=3.0"])
    pred = physics_predictor(task.size_xy)
    stuck = ModelWorld(task, Predictor(lambda x: 0.01 * pred.effects(x), name="stuck"))
    out = evaluate_problem(task, Planner(task, pred), stuck, np.array([0.2, 0.2, 0.0]), seed=0, closed_loop=True)
    r = out.record
    assert not r["success"] and r["failure"] == "push_budget" and not r["invalid"]
    assert r["pushes_used"] == task.cfg.planner.max_pushes == 10
    assert r["replans"] == 9  # after every push but the last
    assert all(p.n_pushes <= 10 - k for k, p in enumerate(out.plans))  # each replan within what is left


def test_a_start_inside_the_goal_is_a_success_at_step_zero():
    task = load_task("push_to_region", ["planner.redraw_starts_in_goal=false", *FIRST])
    pred = physics_predictor(task.size_xy)
    out = evaluate_problem(task, Planner(task, pred), ModelWorld(task, pred), np.array([0.01, -0.01, 2.0]), seed=0)
    r = out.record
    assert r["success"] and r["pushes_used"] == 0 and r["planned_pushes"] == 0 and r["plan_solved"]


def test_end_state_validity_ignores_a_contact_on_the_way():
    swept = load_task("push_to_edge", FIRST)
    end = load_task("push_to_edge", [*FIRST, "planner.validity=end_state"])
    start = np.array([0.15, 0.0, 0.0])
    plan = Plan(start=start, states=np.array([start, start + [0.01, 0, 0]]), pushes=np.array([[2.0, 0.0, 0.01]]),
                effects=np.zeros((1, 3)), solved=True, status="exact", goal_distance=1.0, planning_time=0.0,
                propagations=0, path_length=0.01)
    grazing = _ScriptedWorld([0.01, 0.0, 0.0], hit_at=1)  # touched an obstacle, ends clear of it
    assert execute(swept, plan, grazing).failure == "hit_obstacle"
    assert execute(end, plan, _ScriptedWorld([0.01, 0.0, 0.0], hit_at=1)).invalid_at is None


def test_plan_command_refuses_lookup_execution_without_pool_controls(capsys):
    rc = main(["plan", "--task", "push_to_region", "--model", "physics", "--set", "planner.execution=lookup"])
    err = capsys.readouterr().err
    assert rc == 2 and "planner.controls = pool" in err and "Traceback" not in err


def test_the_same_plans_are_rescored_in_the_other_world_problem_by_problem():
    base = ["planner.protocol=authors", *FIRST, "planner.resolve_attempts=3"]
    same = load_task("push_to_region", [*base, "planner.rescore=lookup"])  # the same world twice: must agree
    u, y = _pool(same)
    for r in plan_and_evaluate(same, "physics", train_u=u[:50], problems=3, seed=3, pool=(u, y)):
        assert (r["rescored_success"] is None) == (not r["plan_solved"])
        if r["plan_solved"]:
            assert r["rescored_success"] == r["success"] and (r["rescored_failure"] == "") == r["success"]
    mujoco = load_task("push_to_region", base)  # the authors' preset rescores in MuJoCo
    assert mujoco.cfg.planner.rescore == "simulate"
    recs = plan_and_evaluate(mujoco, "physics", train_u=u[:50], problems=2, seed=3, pool=(u, y))
    assert any(r["rescored_success"] is not None for r in recs)
    with pytest.raises(ConfigError, match="planner.rescore = lookup"):
        load_task("push_to_region", ["planner.rescore=lookup"])
