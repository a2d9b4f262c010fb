"""Executing plans and scoring them the way the paper does.

Open loop: the planned pushes run one after another, each from the object's measured pose
(MuJoCo with the finite table and the obstacles as real bodies). Closed loop: a plan that ends
valid but short of the goal is replanned from the measured pose within `replan_time`. Both loops
have the same budget of `max_pushes` pushes per problem (the paper's horizon of 10 control
steps): an open-loop plan longer than that is cut at the budget ('push_budget'), as a closed loop
stops replanning there. Execution stops at the goal (a robot would) or at the first invalid push
(hit an obstacle, fell off the table, or a push the simulator could not finish).

Plans end inside the task's planning target; success is judged with the success goal.
Per problem: success (the goal reached at some step, never invalid before), invalid, whether
SST found an exact plan (`plan_solved`; approximate plans never count as solved), the failure
reason, two path-tracking errors (below), planned path length (SST's metric, see
`PlannerConfig.metric_rotation_weight`), pushes used, planning time and the planner's status.

Tracking errors, both with the paper's error weight w_o (`components.se2.W_ORIENTATION`):
- `tracking_error_state`: mean SE(2) deviation of each executed state from the state the plan
  expected there (ours; it accumulates drift along the path);
- `tracking_error_push`: mean SE(2) error between each executed push's predicted effect ΔT and
  its executed effect, both in that push's start frame (the authors' definition).

`plan_and_evaluate` is the plain entry point used by the `plan` command and the sweep driver.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from components import metrics, se2
from components.config import ConfigError
from components.dataset import DatasetMeta
from components.outcomes import INVALID_STATUSES, Failure, PushResult, SequenceResult, Status
from components.planning import geometry as geo
from components.planning.planner import Plan, Planner
from components.planning.predictors import Predictor, learned_predictor, physics_predictor
from components.planning.sampling import SAMPLERS, Sampler
from components.planning.tasks import RegionGoal, StartNotPlannableError, Task, load_task
from components.records import ProblemRecord

# `INVALID_STATUSES` (components.outcomes): simulator outcomes that end an execution;
# 'not_settled' (still creeping at the settling cap) is not one of them: the measured pose is
# still on the table and the next push starts from it


# --------------------------------------------------------------------------------------------
# worlds: where plans are executed


class World(Protocol):
    """Where a push runs: returns its outcome (`components.outcomes.PushResult`; status 'ok',
    one of INVALID_STATUSES, or 'rejected' for a start the world refuses)."""

    def push(self, pose: np.ndarray, u: np.ndarray) -> PushResult: ...


class ModelWorld:
    """A deterministic world that moves the object exactly as a push model predicts; hits are
    judged geometrically along the predicted motion. With the planner's own model this is the
    noise-free check that an executed plan matches its plan."""

    def __init__(self, task: Task, predictor: Predictor, motion_checks: int = 12):
        self.task, self.predictor, self.motion_checks = task, predictor, motion_checks

    def push(self, pose: np.ndarray, u: np.ndarray) -> PushResult:
        u = np.asarray(u, dtype=np.float64)
        pose = np.asarray(pose, dtype=np.float64)
        delta = self.predictor.effects(u[None])[0]
        poses = se2.compose(pose, geo.motion_steps(delta, self.motion_checks))
        end = poses[-1]
        status = Status.OK if geo.centre_on_table(end, self.task.table_half) else Status.FELL_OFF
        return PushResult(u=u, start_pose=pose, end_pose=end, delta=delta, status=status,
                          hit_obstacle=bool(self.task.collides(poses).any()), object_path=poses)


class SimulatorWorld:
    """MuJoCo: the task's object on its finite table with its obstacles as real bodies. A start
    the simulator refuses (its centre of mass off the table: it would have fallen) is 'rejected'."""

    def __init__(self, task: Task, sim_config: Any = None, obj: Any = None):
        from components.simulation.simulator import PushSimulator, StartPoseError

        self._start_error = StartPoseError
        self.sim = PushSimulator(obj if obj is not None else task.object, task.cfg.table, list(task.cfg.obstacles),
                                 sim_config)

    def push(self, pose: np.ndarray, u: np.ndarray) -> PushResult:
        pose = np.asarray(pose, dtype=np.float64)
        u = np.asarray(u, dtype=np.float64)
        try:
            return self.sim.push(pose, u)
        except self._start_error:
            return PushResult(u=u, start_pose=pose, end_pose=pose, delta=np.zeros(3), status=Status.REJECTED,
                              hit_obstacle=False)


@dataclass(frozen=True)
class Physics:
    """What a simulated execution runs under: the object's physical config (friction, mass …)
    and the simulator's (SimConfig). Plans must run under the physics their model's data was
    collected with: `dataset_physics` reads it from the dataset."""

    obj: Any  # components.objects.ObjectConfig
    sim: Any  # components.simulation.config.SimConfig


def dataset_physics(meta: DatasetMeta | Mapping[str, Any] | None, task: Task, source: str = "dataset") -> Physics:
    """The physics a dataset was collected with (its metadata: a `DatasetMeta`, or its plain
    mapping), checked against the task's object: same name and extents, or a ConfigError. A
    dataset that records none is refused, since the execution could then only assume it."""
    from components.objects import ObjectConfig
    from components.simulation.config import SimConfig

    meta = meta if isinstance(meta, DatasetMeta) else DatasetMeta.model_validate(dict(meta or {}))
    if meta.object_config is None or meta.sim is None:
        raise ConfigError(f"{source}: its metadata records no object/simulation config, so plans cannot be executed "
                          "under the physics it was collected with")
    obj = ObjectConfig.model_validate(meta.object_config)
    sim = SimConfig.model_validate(meta.sim)
    if obj.name != task.cfg.object or not np.allclose(obj.size_xy, task.size_xy, atol=1e-6):
        raise ConfigError(f"{source} was collected with object {obj.name!r} of size {tuple(obj.size_xy)}, but task "
                          f"{task.name!r} pushes {task.cfg.object!r} of size {task.size_xy}")
    return Physics(obj, sim)


def make_world(kind: str | World, task: Task, predictor: Predictor | None = None,
               physics: Physics | None = None) -> World:
    """'sim' (MuJoCo under `physics`; None: the object's YAML and SimConfig()) or 'model'."""
    if not isinstance(kind, str):
        return kind
    if kind == "sim":
        return SimulatorWorld(task, physics.sim, physics.obj) if physics is not None else SimulatorWorld(task)
    if kind == "model":
        if predictor is None:
            raise ConfigError("the 'model' world needs a push model")
        return ModelWorld(task, predictor)
    raise ConfigError(f"unknown world {kind!r}; choose 'sim' (MuJoCo) or 'model' (the push model itself)")


# --------------------------------------------------------------------------------------------
# execution


def _invalid_reason(task: Task, out: PushResult) -> Failure:
    if out.hit_obstacle:
        return Failure.HIT_OBSTACLE
    if out.status in INVALID_STATUSES:
        return Failure(str(out.status))  # a Status, or its plain string from a world of ours or yours
    if not np.isfinite(out.end_pose).all() or not geo.centre_on_table(out.end_pose, task.table_half):
        return Failure.FELL_OFF
    if task.collides(out.end_pose):
        return Failure.HIT_OBSTACLE
    return Failure.NONE


def execute(task: Task, plan: Plan, world: World, log: SequenceResult | None = None,
            max_pushes: int | None = None) -> SequenceResult:
    """Run the plan's pushes from the current pose (the plan's start), each from the measured
    pose, until the goal, an invalid push, the plan's end or `max_pushes`. The execution is the
    simulator's sequence record (`components.outcomes.SequenceResult`) with the plans' expected
    states and ΔT per push; its tracking errors are computed by `components.metrics`."""
    log = log if log is not None else SequenceResult(start=np.asarray(plan.start, dtype=np.float64))
    pushes = plan.pushes if max_pushes is None else plan.pushes[:max_pushes]
    for k, u in enumerate(pushes):
        out = world.push(log.pose, u)
        log.results.append(dataclasses.replace(out, u=np.asarray(u, dtype=np.float64),
                                               end_pose=np.asarray(out.end_pose, dtype=np.float64)))
        log.planned.append(plan.states[k + 1])
        log.predicted.append(np.asarray(plan.effects[k], dtype=np.float64))
        reason = _invalid_reason(task, out)
        if reason:
            log.invalid_at, log.failure = log.n_pushes, reason
            return log
        if task.in_goal(log.pose):
            log.reached_at = log.n_pushes
            return log
    return log


# --------------------------------------------------------------------------------------------
# one problem


@dataclass
class ProblemOutcome:
    record: ProblemRecord
    plans: list[Plan]
    execution: SequenceResult


def evaluate_problem(
    task: Task, planner: Planner, world: World, start: np.ndarray, seed: int, closed_loop: bool = False,
    time_limit: float | None = None, mode: str | None = None,
) -> ProblemOutcome:
    """Plan from `start`, execute, and replan in closed loop; every call is bounded in time.

    The first plan follows the task's plan-failure protocol (`Planner.solve`). Open loop
    executes only an exact plan (an approximate one is a recorded 'plan_failed' with its
    distance to the goal). Closed loop also executes approximate plans, since each brings the
    object closer and the next replan starts from where it got to."""
    p = task.cfg.planner
    plan = planner.solve(start, seed, time_limit=time_limit, mode=mode)
    plans = [plan]
    log = SequenceResult(start=np.asarray(start, dtype=np.float64))
    if not closed_loop:
        if plan.solved:
            execute(task, plan, world, log, max_pushes=p.max_pushes)  # the budget of both loops
            if log.reached_at is None and log.invalid_at is None and log.n_pushes < plan.n_pushes:
                log.failure = Failure.PUSH_BUDGET  # the plan goes on beyond the budget
        else:
            log.failure = Failure.PLAN_FAILED
    else:
        while True:
            left = p.max_pushes - log.n_pushes
            before = log.n_pushes
            execute(task, plan, world, log, max_pushes=left)
            if log.reached_at is not None or log.invalid_at is not None:
                break
            if log.n_pushes >= p.max_pushes:
                log.failure = Failure.PUSH_BUDGET
                break
            if log.n_pushes == before:
                log.failure = Failure.PLAN_FAILED  # the planner found no push that helps from here
                break
            try:
                plan = planner.plan(log.pose, seed + 7919 * len(plans), time_limit=p.replan_time, mode=mode)
            except StartNotPlannableError:  # the measured pose is valid but not plannable (e.g. within the margin)
                log.failure = Failure.REPLAN_START_INVALID
                break
            plans.append(plan)
    if not log.failure and log.reached_at is None:
        log.failure = Failure.SHORT_OF_GOAL
    success = log.reached_at is not None
    first = plans[0]
    record = ProblemRecord(
        start_x=float(start[0]), start_y=float(start[1]), start_theta=float(start[2]),
        success=bool(success),
        invalid=log.invalid_at is not None,
        failure=Failure.NONE if success else log.failure,
        plan_solved=bool(first.solved),  # SST's exact status: approximate plans are never solved
        plan_attempts=int(first.attempts),
        tracking_error_state=metrics.tracking_error_state(log),
        tracking_error_push=metrics.tracking_error_push(log),
        path_length=first.path_length,
        planned_pushes=first.n_pushes,
        pushes_used=log.n_pushes,
        planning_time=float(sum(pl.planning_time for pl in plans)),
        first_planning_time=first.planning_time,
        planner_status=first.status,
        plan_goal_distance=first.goal_distance,
        plan_target_distance=first.target_distance,
        final_goal_distance=float(task.goal_distance(log.pose)) if np.isfinite(log.pose).all() else math.nan,
        replans=len(plans) - 1,
        pusher_hits=log.pusher_hits,  # pushes whose rod path crossed an obstacle (the planner ignores the rod)
        propagations=int(sum(pl.propagations for pl in plans)),
        plan_mean_variance=first.mean_variance,
    )
    return ProblemOutcome(record=record, plans=plans, execution=log)


# --------------------------------------------------------------------------------------------
# figures


def plot_problem(task: Task, outcome: ProblemOutcome, path: str | Path, title: str = "") -> Path:
    """Top-down figure: table, obstacles, goal, planned (blue) and executed (orange) footprints."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon, Rectangle

    hx, hy = task.table_half
    fig, ax = plt.subplots(figsize=(7.6, 4.4))
    ax.add_patch(Rectangle((-hx, -hy), 2 * hx, 2 * hy, facecolor="#f3efe6", edgecolor="black", lw=1.2))
    for o in task.obstacles:
        ax.add_patch(Circle((o[0], o[1]), o[2], color="dimgray"))
        if task.cfg.obstacle_margin > 0:
            ax.add_patch(Circle((o[0], o[1]), o[2] + task.cfg.obstacle_margin, fill=False, ls=":", color="dimgray"))
    g = task.cfg.goal
    if isinstance(g, RegionGoal):
        ax.add_patch(Rectangle((g.centre[0] - g.size[0] / 2, g.centre[1] - g.size[1] / 2), g.size[0], g.size[1],
                               facecolor="#b8e6b8", edgecolor="green", alpha=0.7))
    else:
        for e in g.edges:
            axis, sign = (0 if e[1] == "x" else 1), (1.0 if e[0] == "+" else -1.0)
            if axis == 0:
                ax.axvline(sign * (hx + g.overhang), color="green", ls="--", lw=1)
            else:
                ax.axhline(sign * (hy + g.overhang), color="green", ls="--", lw=1)
    for i, pl in enumerate(outcome.plans):
        for k, s in enumerate(pl.states):
            ax.add_patch(Polygon(geo.footprint(s, task.size_xy), closed=True, fill=False, ec="tab:blue",
                                 lw=0.8, alpha=0.35 + 0.65 * (k == len(pl.states) - 1), ls="-" if i == 0 else "--"))
        ax.plot(pl.states[:, 0], pl.states[:, 1], ".-", color="tab:blue", lw=0.8, ms=3,
                label=("planned" if i == 0 else "replanned") if i < 2 else None)
    ex = np.array(outcome.execution.executed)
    ex = ex[np.isfinite(ex).all(axis=1)]
    for s in ex:
        ax.add_patch(Polygon(geo.footprint(s, task.size_xy), closed=True, fill=False, ec="tab:orange", lw=1.0))
    if len(ex):
        ax.plot(ex[:, 0], ex[:, 1], "o-", color="tab:orange", lw=1.0, ms=3, label="executed (MuJoCo)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper right")
    r = outcome.record
    verdict = "success" if r.success else f"failure: {r.failure}"
    ax.set_title(title + (" — " if title else "") + f"{verdict}, {r.pushes_used} pushes, "
                 f"tracking {r.tracking_error_state:.3f} (state) {r.tracking_error_push:.3f} (push)", fontsize=9)
    ax.set_xlim(-hx - 0.12, hx + 0.12)
    ax.set_ylim(-hy - 0.12, hy + 0.12)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return p


# --------------------------------------------------------------------------------------------
# the entry point


def check_model_object(task: Task, meta: dict | None = None, model: Any = None) -> None:
    """ConfigError unless the model was trained on the task's object (by its meta, or its size)."""
    if meta is not None and meta.get("object") not in (None, task.cfg.object):
        raise ConfigError(
            f"the model checkpoint is for object {meta.get('object')!r}, but task {task.name!r} pushes {task.cfg.object!r}"
        )
    size = getattr(model, "size_xy", None)
    if size is not None:
        size = [float(v) for v in (size.tolist() if hasattr(size, "tolist") else size)]
        if not np.allclose(size, task.size_xy, atol=1e-6):
            raise ConfigError(
                f"the model is for an object of size {tuple(size)}, but task {task.name!r} pushes "
                f"{task.cfg.object!r} of size {task.size_xy}"
            )


def make_predictor(task: Task, model: Any, train_u: np.ndarray | None, sampler: str) -> Predictor:
    """A planner model from 'physics', a Predictor, or a `components.models` module."""
    if isinstance(model, Predictor):
        return model
    if isinstance(model, str):
        if model != "physics":
            raise ConfigError(f"model {model!r}: pass a loaded model, a Predictor, or 'physics'")
        if sampler == "active":
            raise ConfigError("active sampling needs a learned model and its training pushes, not the analytical model")
        return physics_predictor(task.size_xy)
    check_model_object(task, model=model)
    if sampler == "active" and train_u is None:
        raise ConfigError("active sampling needs the model's training pushes (train_u / --train-data)")
    # with the training pushes, uniform plans also get the posterior variance of their pushes (a metric only)
    has_params = any(True for _ in model.parameters()) if hasattr(model, "parameters") else False
    use_u = train_u if (sampler == "active" or has_params) else None
    return learned_predictor(model, use_u, task.cfg.planner.sigma)


def problem_seed(seed: int, i: int) -> int:
    """A per-problem seed: independent of how many problems run and of their order."""
    return int(np.random.SeedSequence([int(seed), int(i)]).generate_state(1)[0])


def plan_and_evaluate(
    task: Task | str,
    model: Any = "physics",
    train_u: np.ndarray | None = None,
    sampler: Sampler = "uniform",
    problems: int | np.ndarray = 10,
    seed: int = 0,
    closed_loop: bool = False,
    world: str | World = "sim",
    controls: np.ndarray | None = None,
    figures_dir: str | Path | None = None,
    time_limit: float | None = None,
    mode: str | None = None,
    progress: bool = False,
    physics: Physics | None = None,
) -> list[ProblemRecord]:
    """Plan and execute `problems` (a count of seeded problems, or start poses (N, 3)) and return
    one record per problem. Everything is checked before the first plan starts. `physics` is
    what the 'sim' world runs under: pass the one the model's data was collected with
    (`dataset_physics`)."""
    task = load_task(task) if isinstance(task, str) else task
    if sampler not in SAMPLERS:
        raise ConfigError(f"unknown sampler {sampler!r}; choose 'uniform' or 'active'")
    predictor = make_predictor(task, model, train_u, sampler)
    if isinstance(problems, (int, np.integer)):
        starts = task.problems(int(problems), seed)
    else:
        starts = np.asarray(problems, dtype=np.float64).reshape(-1, 3)
        for s in starts:
            task.check_start(s)
    planner = Planner(task, predictor, sampler, controls=controls)
    w = make_world(world, task, predictor, physics)
    rows = range(len(starts))
    if progress:
        from tqdm import tqdm

        rows = tqdm(rows, desc=f"{task.name} {sampler}", unit="problem")
    records = []
    for i in rows:
        out = evaluate_problem(task, planner, w, starts[i], problem_seed(seed, i), closed_loop, time_limit, mode)
        rec = dataclasses.replace(out.record, task=task.name, object=task.cfg.object, model=predictor.name,
                                  sampler=sampler, closed_loop=bool(closed_loop), seed=int(seed), problem=i)
        if figures_dir is not None:
            fig = plot_problem(task, out, Path(figures_dir) / f"{task.name}_{sampler}_{i:03d}.png",
                               title=f"{task.name} #{i} ({sampler})")
            rec = rec.with_figure(str(fig))
        records.append(rec)
    return records
