"""Records that cross layers: statuses and failure reasons as shared enums that keep their
strings, one push-outcome type, typed problem, round and cell records and dataset metadata, the
dataset's format version checked, narrow catches (a model error in a closed-loop replan is not an
invalid start), the live labeller through the Runtime, and one push budget for both loops."""

import json
import math

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from components import dataset as ds
from components.config import ConfigError
from components.errors import UserError
from components.metrics import FAILURE_METRICS, plan_metrics
from components.outcomes import (
    EXECUTION_FAILURES,
    Failure,
    PushResult,
    SequenceResult,
    Status,
)
from components.planning import load_task
from components.planning.evaluation import ModelWorld, evaluate_problem
from components.planning.planner import Plan
from components.planning.predictors import PlanningModelError, physics_predictor
from components.planning.tasks import StartNotPlannableError
from components.records import ProblemRecord
from orchestration.cli.main import main


def _frame(n: int = 3) -> pd.DataFrame:
    return pd.DataFrame({"push_id": np.arange(n), "side": np.zeros(n, dtype=np.int8), "offset": 0.0, "distance": 0.1,
                         "start_x": 0.0, "start_y": 0.0, "start_theta": 0.0, "dx": 0.05, "dy": 0.0, "dtheta": 0.0,
                         "status": [Status.OK.value] * n})


# --- enums keep their strings ------------------------------------------------------------------


def test_statuses_and_failures_are_the_strings_stored_and_logged():
    assert ds.STATUSES == ("ok", "fell_off", "tipped", "unstable", "not_settled")
    assert all(type(s) is str for s in ds.STATUSES)  # the column holds plain strings, not enum reprs
    assert Status("fell_off") is Status.FELL_OFF and Status.FELL_OFF == "fell_off" and f"{Status.TIPPED}" == "tipped"
    assert {Status.OK: 1}["ok"] == 1 and json.dumps([Failure.PUSH_BUDGET, Failure.NONE]) == '["push_budget", ""]'
    # the per-reason MLflow metric names are unchanged
    assert FAILURE_METRICS == ("failed_short_of_goal_rate", "failed_push_budget_rate", "failed_replan_start_invalid_rate",
                               "failed_hit_obstacle_rate", "failed_fell_off_rate", "failed_tipped_rate",
                               "failed_unstable_rate", "failed_rejected_rate")
    # every invalid push status has the failure of the same name
    assert all(Failure(s.value) in EXECUTION_FAILURES for s in (Status.FELL_OFF, Status.TIPPED, Status.UNSTABLE,
                                                              Status.REJECTED))


def test_a_problem_record_serializes_to_plain_columns_and_back():
    rec = ProblemRecord(task="t", problem=3, success=False, failure=Failure.HIT_OBSTACLE, pushes_used=2,
                        tracking_error_state=0.25)
    row = rec.to_dict()
    assert row["failure"] == "hit_obstacle" and type(row["failure"]) is str and "figure" not in row
    assert list(row)[:9] == ["task", "object", "model", "strategy", "sampler", "protocol", "closed_loop", "seed", "problem"]
    assert rec["pushes_used"] == 2 and dict(rec) == {k: getattr(rec, k) for k in row}  # it reads as a mapping
    assert ProblemRecord.from_dict(json.loads(rec.to_json())).to_json() == rec.to_json()  # (NaN ≠ NaN, so by text)
    back = ProblemRecord.from_dict(pd.read_csv(pd.io.common.StringIO(pd.DataFrame([row]).to_csv(index=False)))
                                   .fillna({"failure": ""}).iloc[0].to_dict())
    assert back.failure is Failure.HIT_OBSTACLE and back.pushes_used == 2
    assert "figure" in rec.with_figure("f.png").to_dict()
    m = plan_metrics([rec, ProblemRecord(success=True, plan_solved=True, path_length=1.0, planned_pushes=4)])
    assert m["failed_hit_obstacle_rate"] == 0.5 and m["success_rate"] == 0.5 and m["path_length"] == 1.0
    assert m["planned_pushes"] == 4.0  # the same exact plans' length in pushes
    capped = ProblemRecord(plan_capped=True, failure=Failure.PLAN_FAILED)
    assert plan_metrics([capped, rec])["plan_capped_rate"] == 0.5


def test_a_sequence_pads_the_pushes_never_run():
    start = np.zeros(3)
    ran = PushResult(u=np.array([0, 0.0, 0.1]), start_pose=start, end_pose=np.array([0.1, 0, 0]), delta=np.zeros(3),
                     status=Status.FELL_OFF, hit_obstacle=False)
    seq = SequenceResult(start=start, results=[ran], skipped=2)
    assert seq.statuses == ["fell_off", "skipped", "skipped"] and seq.stopped_early and not seq.ok
    assert seq.poses.shape == (4, 3) and np.isnan(seq.poses[2:]).all() and np.allclose(seq.pose, [0.1, 0, 0])


# --- dataset metadata and its format version ---------------------------------------------------


def test_dataset_metadata_is_typed_and_round_trips(tmp_path):
    p = ds.write(_frame(), tmp_path / "d.parquet", ds.DatasetMeta(object="mug", seed=3, n=3, future_key=[1, 2]))
    meta = ds.read_meta(p)
    assert meta is not None and meta.object == "mug" and meta.seed == 3 and meta.format_version == ds.FORMAT_VERSION
    assert ds.read_metadata(p)["future_key"] == [1, 2]  # keys this version does not know are kept


def _write_version(path, version):
    table = pa.Table.from_pandas(_frame(), preserve_index=False)
    table = table.replace_schema_metadata({ds.METADATA_KEY: json.dumps({"format_version": version,
                                                                         "object": "cracker_box"}).encode()})
    pq.write_table(table, path)
    return path


def test_an_unknown_dataset_format_version_is_refused(tmp_path):
    p = _write_version(tmp_path / "future.parquet", 99)
    for read in (ds.read, ds.read_metadata, ds.read_meta):
        with pytest.raises(ds.DatasetVersionError, match="format version 99 .* reads version 1"):
            read(p)
    assert issubclass(ds.DatasetVersionError, UserError)
    with pytest.raises(ds.DatasetVersionError, match="format version None"):
        ds.read(_write_version(tmp_path / "none.parquet", None))


def test_the_cli_refuses_an_unknown_dataset_version_in_one_line(tmp_path, capsys):
    p = _write_version(tmp_path / "future.parquet", 2)
    assert main(["learn", "--data", str(p), "--model", "mlp", "--strategy", "random", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "format version 2" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()  # refused before any work


# --- narrow catches -------------------------------------------------------------------------------


class _ReplanningPlanner:
    """A first plan that ends valid but short of the goal (so closed loop replans), then a replan
    that raises `error`."""

    def __init__(self, task, error):
        self.task, self.error, self.replans = task, error, 0

    def solve(self, start, seed, time_limit=None, mode=None, horizon="task", obstacle_margin=None):
        step = np.array([0.02, 0.0, 0.0])
        states = np.array([start + i * step for i in range(3)])
        return Plan(start=start, states=states, pushes=np.tile([2.0, 0.0, 0.02], (2, 1)), effects=np.tile(step, (2, 1)),
                    solved=True, status="exact", goal_distance=0.1, planning_time=0.0, propagations=2,
                    path_length=0.04)

    def plan(self, start, seed, time_limit=None, mode=None, horizon="task", obstacle_margin=None):
        self.replans += 1
        raise self.error


class _StepWorld:
    def push(self, pose, u):
        end = np.asarray(pose) + [0.02, 0.0, 0.0]
        return PushResult(u=np.asarray(u), start_pose=np.asarray(pose), end_pose=end, delta=np.zeros(3),
                          status=Status.OK, hit_obstacle=False)


def test_a_model_error_in_a_replan_is_raised_not_recorded_as_an_invalid_start():
    task = load_task("push_to_region", ["planner.mode=first"])
    start = np.array([-0.35, 0.0, 0.0])
    assert not task.in_goal(start + [0.04, 0.0, 0.0])  # the first plan ends short of the goal
    model_fault = _ReplanningPlanner(task, PlanningModelError("the model has no posterior variance"))
    with pytest.raises(PlanningModelError, match="no posterior variance"):
        evaluate_problem(task, model_fault, _StepWorld(), start, seed=0, closed_loop=True)
    assert model_fault.replans == 1
    assert not issubclass(PlanningModelError, ConfigError) and issubclass(PlanningModelError, UserError)
    # an unplannable measured pose is what `replan_start_invalid` means
    bad_start = _ReplanningPlanner(task, StartNotPlannableError("start overlaps obstacle 0"))
    out = evaluate_problem(task, bad_start, _StepWorld(), start, seed=0, closed_loop=True)
    assert bad_start.replans == 1 and out.record.failure is Failure.REPLAN_START_INVALID
    # the closed loop replans after every push: the first replan follows the first push
    assert out.record.pushes_used == 1 and not out.record.success and not math.isnan(out.record.final_goal_distance)


def test_the_model_world_returns_the_one_push_outcome_type():
    task = load_task("push_to_region")
    out = ModelWorld(task, physics_predictor(task.size_xy)).push(np.array([-0.3, 0.0, 0.0]), np.array([2.0, 0.0, 0.05]))
    assert isinstance(out, PushResult) and out.status is Status.OK and out.end_pose[0] > -0.3
    assert np.allclose(out.object_path[-1], out.end_pose)


# --- rounds and cell results cross the driver as typed records --------------------------------


def test_a_learning_round_record_round_trips_without_its_checkpoint():
    from components.records import RoundRecord

    raw = {"round": 1, "n_labelled": 19, "n_failed": 1, "test_se2": 0.02, "test_position": 0.01, "test_rotation": 0.05,
           "chosen": [4, 7], "chosen_effects": [[0.1, 0.0, 0.0], [math.nan] * 3], "labelled": list(range(20)),
           "train_loss": None, "fit_seconds": 0.5, "select_seconds": 0.25, "checkpoint": {"state": "payload"}}
    rec = RoundRecord.from_dict(raw, checkpoint=b"ckpt")
    assert "checkpoint" not in rec and "checkpoint" not in json.loads(rec.to_json())
    assert rec.checkpoint == b"ckpt" and rec["labelled"] == list(range(20)) and rec.get("train_loss") is None
    back = RoundRecord.from_dict(json.loads(rec.to_json()))
    assert back.to_json() == rec.to_json() and back.checkpoint is None
    assert list(rec)[:3] == ["round", "n_labelled", "n_failed"]  # the columns in field order
    lost = rec.with_checkpoint(None)  # a round whose checkpoint is gone is still the same round
    assert lost.checkpoint is None and lost.to_json() == rec.to_json()


def test_a_cell_result_is_its_result_json_and_its_mlflow_metrics():
    from components.records import CellResult

    res = CellResult({"success_rate": 0.5, "pushes": 3.0}, step=40, files={"problems.csv": b"x"})
    data = json.loads(res.to_json(key="plan/x", config_hash="abc", config={"a": 1}))
    assert data == {"key": "plan/x", "config_hash": "abc", "config": {"a": 1}, "metrics": res.metrics, "step": 40}
    back = CellResult.from_json(data)
    assert back.metrics == res.metrics and back.step == 40 and back.files == {}
    assert back.mlflow_metrics() == [("success_rate", 0.5, 40), ("pushes", 3.0, 40)]
    # a data cell's result as earlier drivers wrote it (no step) reads as step 0 with its extras
    old = CellResult.from_json({"key": "data/mug", "config_hash": "h", "config": {}, "metrics": {"pushes": 5},
                                "dataset": "d.parquet"})
    assert old.step == 0 and old.extra == {"dataset": "d.parquet"}


# --- the live labeller goes through the Runtime -----------------------------------------------------


def test_the_live_labeller_calls_simulators_through_the_runtime():
    from components.objects import load_object
    from orchestration.execution.actors import SimulatorActor
    from orchestration.execution.learners import LabellerLostError, SimulatorLabeller
    from orchestration.execution.requests import ObjectData, PushBatch
    from orchestration.execution.runtime import LocalRuntime

    pool_u = np.array([[0, 0.0, 0.05], [1, 0.1, 0.04], [2, -0.1, 0.03], [3, 0.0, 0.02]])
    data = ObjectData(object="cracker_box", size_xy=(0.2, 0.1), pool_u=pool_u, pool_y=np.zeros((4, 3)),
                      test_u=pool_u, test_y=np.zeros((4, 3)),
                      pool_start=np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.5], [-0.1, 0.1, 1.0], [0.0, -0.1, -1.0]]),
                      pool_push_id=np.arange(4))
    obj = load_object("cracker_box")
    with LocalRuntime() as rt:
        sims = [rt.start_actor(SimulatorActor, obj) for _ in range(2)]
        labeller = SimulatorLabeller(rt, sims, data)
        got = labeller(pool_u[[2, 0, 3]])  # in the order asked, whichever simulator ran which
        want = SimulatorActor(obj).run_pushes(PushBatch([2, 0, 3], pool_u[[2, 0, 3]], data.pool_start[[2, 0, 3]]))
        assert np.allclose(got, [[r["dx"], r["dy"], r["dtheta"]] for r in want], equal_nan=True)
        assert labeller.labelled == 3 and sum(labeller.statuses.values()) == 3
        rt.kill(sims[1])  # a simulator lost: the runtime reports it, the labeller raises it as such
        with pytest.raises(LabellerLostError, match="died while labelling"):
            labeller(pool_u[[0, 1]])
        assert labeller.labelled == 3  # nothing counted from the lost batch


# --- one push budget for both loops ----------------------------------------------------------------


class _LongPlanner(_ReplanningPlanner):
    """An exact plan of `k` small pushes that never reaches the goal; its replans find nothing
    (so a closed loop goes on with the plan in force)."""

    def __init__(self, task, k):
        super().__init__(task, AssertionError("unused"))
        self.k = k

    def plan(self, start, seed, time_limit=None, mode=None, horizon="task", obstacle_margin=None):
        self.replans += 1
        return Plan(start=start, states=np.asarray(start)[None], pushes=np.zeros((0, 3)), effects=np.zeros((0, 3)),
                    solved=False, status="none", goal_distance=0.1, planning_time=0.0, propagations=0,
                    path_length=0.0)

    def solve(self, start, seed, time_limit=None, mode=None, horizon="task", obstacle_margin=None):
        step = np.array([0.02, 0.0, 0.0])
        return Plan(start=start, states=np.array([start + i * step for i in range(self.k + 1)]),
                    pushes=np.tile([2.0, 0.0, 0.02], (self.k, 1)), effects=np.tile(step, (self.k, 1)), solved=True,
                    status="exact", goal_distance=0.1, planning_time=0.0, propagations=self.k, path_length=0.02 * self.k)


def test_the_push_budgets_of_open_and_closed_loop():
    """Open loop runs the whole plan (the paper's) unless `open_loop_pushes` cuts it; closed
    loop needs more than `max_pushes` pushes: irrecoverable, replanning after every push."""
    start = np.array([-0.5, 0.0, 0.0])
    whole = load_task("push_to_region", ["planner.mode=first", "planner.max_pushes=3"])
    out = evaluate_problem(whole, _LongPlanner(whole, 5), _StepWorld(), start, seed=0)
    assert out.record.pushes_used == 5 and out.record.failure is Failure.SHORT_OF_GOAL and out.record.replans == 0
    cut = load_task("push_to_region", ["planner.mode=first", "planner.open_loop_pushes=3"])
    out = evaluate_problem(cut, _LongPlanner(cut, 5), _StepWorld(), start, seed=0)
    assert out.record.pushes_used == 3 and out.record.failure is Failure.PUSH_BUDGET and out.record.replans == 0
    closed = evaluate_problem(whole, _LongPlanner(whole, 5), _StepWorld(), start, seed=0, closed_loop=True)
    r = closed.record
    assert r.pushes_used == 3 and r.failure is Failure.PUSH_BUDGET and r.replans == 2 and not r.invalid
