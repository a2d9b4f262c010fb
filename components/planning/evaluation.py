"""Executing plans and scoring them the way the paper does.

Open loop: the planned pushes run one after another, each from the object's measured pose, in
the task's world (`planner.execution`): MuJoCo with the finite table and the obstacles as real
bodies ('simulate', ours), or the pool's recorded effects composed from the start ('lookup',
`LookupWorld`, the authors' scoring). The whole plan runs (the paper's open loop; SST's
`planner.horizon` bounds its length) unless `planner.open_loop_pushes` cuts it
('push_budget'). Closed loop is one executor with two policies (`planner.closed_loop_policy`):
'every_push', the paper's text (ours): after every push that leaves the object valid and
outside the goal, the planner replans from the measured pose within `replan_time` (at most the
pushes left deep); a collision, falling off the table or needing more than `max_pushes` pushes
is irrecoverable. 'authors_once', the authors' script: the whole first plan runs, and a plan
that ended valid and short of the goal is replanned once from its final pose and that plan
runs. Execution stops at the first invalid push: hit an obstacle, fell off the table, or a push
the simulator could not finish — judged along the push, or on its end pose only
(`planner.validity`: 'swept' / 'end_state') — and at the goal (a robot would) unless
`planner.stop_at_goal` is off (the authors' scoring runs the whole plan). A measured pose is
judged by the one rule replanning starts share (`Task.refusal`): whatever execution accepted,
a replan may start from.

Plans end inside the task's planning target; success is judged with the success goal. A start
already inside the goal (kept when `planner.redraw_starts_in_goal` is off, as the authors did)
is a success at step 0, with no plan.
Per problem: success (the goal reached at some step, never invalid before), invalid, whether
SST found an exact plan (`plan_solved`; approximate plans never count as solved), the failure
reason, two path-tracking errors (below), the planned path's length both in SST's metric
(`path_length`, see `PlannerConfig.metric_rotation_weight`) and in pushes (`planned_pushes`),
pushes used, planning time and the planner's status; whether the start already met the goal
(`start_in_goal`).

Tracking errors, both with the paper's error weight w_o (`components.se2.W_ORIENTATION`):
- `tracking_error_state`: mean SE(2) deviation of each executed state from the state the plan
  expected there (ours; it accumulates drift along the path);
- `tracking_error_push`: mean SE(2) error between each executed push's predicted effect ΔT and
  its executed effect, both in that push's start frame (the authors' definition).

`PlanJob` is the one way into planning: the `plan` command and the sweep's planners build one and
hand it to `run_job`; `plan_and_evaluate` is its short form for a notebook.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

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

if TYPE_CHECKING:  # for the annotations only: the functions below import them where they build them
    from components.objects import ObjectConfig
    from components.simulation.config import SimConfig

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

    def __init__(self, task: Task, sim_config: SimConfig | None = None, obj: ObjectConfig | None = None) -> None:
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


class LookupWorld:
    """The authors' scoring: a push is one of the pool's recorded pushes, and its effect is the
    one recorded for it, composed onto the current pose (T ∘ ΔT) wherever the object is. No path
    is known, so validity is judged on the end pose (centre on the table, footprint clear of
    the obstacles). A push that is not in the pool is a ValueError: plan with the pool's pushes
    (`planner.controls: pool`)."""

    def __init__(self, task: Task, pushes: np.ndarray, effects: np.ndarray):
        pushes, effects = np.asarray(pushes, dtype=np.float64), np.asarray(effects, dtype=np.float64)
        if pushes.shape != effects.shape or pushes.ndim != 2 or pushes.shape[1] != 3:
            raise ConfigError(f"a lookup world needs pushes and effects of one shape (N, 3), got {pushes.shape} "
                              f"and {effects.shape}")
        self.task = task
        self._effect = {tuple(u): e for u, e in zip(pushes.tolist(), effects)}

    def push(self, pose: np.ndarray, u: np.ndarray) -> PushResult:
        u = np.asarray(u, dtype=np.float64)
        pose = np.asarray(pose, dtype=np.float64)
        delta = self._effect.get(tuple(u.tolist()))
        if delta is None:
            raise ValueError(f"push {tuple(u)} is not one of the pool's recorded pushes")
        end = se2.compose(pose, delta)
        status = Status.OK if geo.centre_on_table(end, self.task.table_half) else Status.FELL_OFF
        return PushResult(u=u, start_pose=pose, end_pose=end, delta=np.array(delta), status=status,
                          hit_obstacle=bool(self.task.collides(end)))


def untrained_pool(pool_u: np.ndarray, pool_y: np.ndarray, train_u: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The pool's pushes and recorded effects without any push the model was trained on (by value,
    so it holds whatever indexing the caller used): the authors' planning controls."""
    pool_u, pool_y = np.asarray(pool_u, dtype=np.float64), np.asarray(pool_y, dtype=np.float64)
    if train_u is None or not len(train_u):
        return pool_u, pool_y
    trained = {tuple(u) for u in np.asarray(train_u, dtype=np.float64).reshape(-1, 3).tolist()}
    keep = np.array([tuple(u) not in trained for u in pool_u.tolist()], dtype=bool)
    return pool_u[keep], pool_y[keep]


@dataclass(frozen=True)
class Physics:
    """What a simulated execution runs under: the object's physical config (friction, mass …)
    and the simulator's (SimConfig). Plans must run under the physics their model's data was
    collected with: `dataset_physics` reads it from the dataset."""

    obj: ObjectConfig
    sim: SimConfig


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


def invalid_reason(task: Task, out: PushResult) -> Failure:
    """Why a push's outcome ends a problem (NONE: it does not); the planners' executor and the RL
    environment both judge by it, so an episode ends exactly where a plan would."""
    if out.hit_obstacle and task.cfg.planner.validity == "swept":  # a contact on the way
        return Failure.HIT_OBSTACLE
    if out.status in INVALID_STATUSES:
        return Failure(str(out.status))  # a Status, or its plain string from a world of ours or yours
    return task.refusal(out.end_pose)  # the one rule for a pose, which replanning starts share


def execute(task: Task, plan: Plan, world: World, log: SequenceResult | None = None,
            max_pushes: int | None = None) -> SequenceResult:
    """Run the plan's pushes from the current pose (the plan's start), each from the measured
    pose, until an invalid push, the plan's end or `max_pushes`, and the goal unless
    `planner.stop_at_goal` is off (the authors' scoring runs the whole plan; success stays the
    first push that reached the goal). The execution is the simulator's sequence record
    (`components.outcomes.SequenceResult`) with the plans' expected states and ΔT per push; its
    tracking errors are computed by `components.metrics`."""
    log = log if log is not None else SequenceResult(start=np.asarray(plan.start, dtype=np.float64))
    n = plan.n_pushes if max_pushes is None else min(plan.n_pushes, max_pushes)
    for k in range(n):
        if not _step(task, plan, k, world, log):
            break
    return log


def _step(task: Task, plan: Plan, k: int, world: World, log: SequenceResult) -> bool:
    """Run push k of `plan` from the measured pose; False once the execution has ended (the
    push invalid, or the goal reached under `planner.stop_at_goal`; both recorded in `log`)."""
    u = plan.pushes[k]
    out = world.push(log.pose, u)
    log.results.append(dataclasses.replace(out, u=np.asarray(u, dtype=np.float64),
                                           end_pose=np.asarray(out.end_pose, dtype=np.float64)))
    log.planned.append(plan.states[k + 1])
    log.predicted.append(np.asarray(plan.effects[k], dtype=np.float64))
    reason = invalid_reason(task, out)
    if reason:
        log.invalid_at, log.failure = log.n_pushes, reason
        return False
    if log.reached_at is None and task.in_goal(log.pose):
        log.reached_at = log.n_pushes
    return log.reached_at is None or not task.cfg.planner.stop_at_goal


def _run_plan(task: Task, plan: Plan, world: World, log: SequenceResult) -> None:
    """Open loop: an exact plan's pushes run (within `planner.open_loop_pushes`); an
    approximate one is a plan failure, never executed."""
    if not plan.solved:
        log.failure = Failure.PLAN_FAILED
        return
    before = log.n_pushes
    execute(task, plan, world, log, max_pushes=task.cfg.planner.open_loop_pushes)
    if log.reached_at is None and log.invalid_at is None and log.n_pushes - before < plan.n_pushes:
        log.failure = Failure.PUSH_BUDGET  # the plan goes on beyond the open-loop budget


# --------------------------------------------------------------------------------------------
# one problem


@dataclass
class ProblemOutcome:
    record: ProblemRecord
    plans: list[Plan]
    execution: SequenceResult


def evaluate_problem(
    task: Task, planner: Planner, world: World, start: np.ndarray, seed: int, closed_loop: bool = False,
) -> ProblemOutcome:
    """Plan from `start`, execute, and in closed loop replan by the task's
    `planner.closed_loop_policy`; every call is bounded in time.

    The first plan follows the task's plan-failure protocol (`Planner.solve`). Open loop
    executes only an exact plan (an approximate one is a recorded 'plan_failed' with its
    distance to the goal). Closed loop is one executor with two policies: 'every_push' (the
    paper's, ours) executes the plan in force one push at a time and replans from the measured
    pose after each push that leaves the object valid and outside the goal (within
    `replan_time`, at most the pushes left deep); an exact replan replaces the plan in force, an
    approximate one only when the plan in force has no pushes left; needing more than
    `max_pushes` pushes is the irrecoverable 'push_budget'. 'authors_once' (their script) runs
    the first plan open loop, and only if it ended valid and short of the goal replans once from
    the final pose (`replan_time`, the plan-failure protocol, `replan_obstacle_margin`) and
    runs that plan open loop too."""
    p = task.cfg.planner
    log = SequenceResult(start=np.asarray(start, dtype=np.float64))
    in_goal = bool(task.in_goal(start))
    if in_goal:  # kept by the authors' protocol: done before any push
        log.reached_at = 0
        plans = [planner.empty_plan(start)]
    else:
        every_push = closed_loop and p.closed_loop_policy == "every_push"
        horizon = _capped(p.horizon, p.max_pushes) if every_push else p.horizon
        plan = planner.solve(start, seed, horizon=horizon)
        plans = [plan]
        if every_push:
            _closed_loop(task, planner, world, plan, plans, log, seed)
        else:
            _run_plan(task, plan, world, log)
            if closed_loop and plan.solved and log.reached_at is None and not log.failure:  # valid, short of the goal
                _replan_once(task, planner, world, plans, log, seed)
    if not log.failure and log.reached_at is None:
        log.failure = Failure.SHORT_OF_GOAL
    success = log.reached_at is not None
    first = plans[0]
    record = ProblemRecord(
        start_x=float(start[0]), start_y=float(start[1]), start_theta=float(start[2]),
        start_in_goal=in_goal,
        success=bool(success),
        invalid=log.invalid_at is not None,
        failure=Failure.NONE if success else log.failure,
        plan_solved=bool(first.solved),  # SST's exact status: approximate plans are never solved
        plan_attempts=int(first.attempts),
        plan_capped=bool(first.capped),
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


def rescore(task: Task, outcome: ProblemOutcome, world: World) -> ProblemRecord:
    """The problem's record with its first plan, if exact, also run open loop in `world` (the
    same pushes, the same open-loop budget): whether it succeeds there and why not."""
    plan = outcome.plans[0]
    if not plan.solved:
        return outcome.record
    log = SequenceResult(start=np.asarray(plan.start, dtype=np.float64))
    if task.in_goal(plan.start):
        log.reached_at = 0
    else:
        _run_plan(task, plan, world, log)
    ok = log.reached_at is not None
    failure = "" if ok else str(log.failure or Failure.SHORT_OF_GOAL)
    return dataclasses.replace(outcome.record, rescored_success=ok, rescored_failure=failure)


def _capped(horizon: int | None, budget: int) -> int:
    """A closed loop's planning horizon: the task's, never beyond the pushes the budget leaves."""
    return budget if horizon is None else min(horizon, budget)


def _replan_seed(seed: int, plans: list[Plan]) -> int:
    """The SST seed of a problem's next replan (distinct per replan, fixed by the problem's seed)."""
    return seed + 7919 * len(plans)


def _replan_once(task: Task, planner: Planner, world: World, plans: list[Plan], log: SequenceResult,
                 seed: int) -> None:
    """The authors' closed loop after its first plan ran valid and short of the goal: one plan
    from the final pose under the plan-failure protocol (they re-solved until exact), with the
    obstacles at `replan_obstacle_margin`, run open loop; fills `log`."""
    p = task.cfg.planner
    try:
        new = planner.solve(log.pose, _replan_seed(seed, plans), time_limit=p.replan_time,
                            obstacle_margin=p.replan_obstacle_margin)
    except StartNotPlannableError:  # cannot happen for a pose execution accepted (`Task.refusal`)
        log.failure = Failure.REPLAN_START_INVALID
        return
    plans.append(new)
    _run_plan(task, new, world, log)


def _closed_loop(task: Task, planner: Planner, world: World, plan: Plan, plans: list[Plan], log: SequenceResult,
                 seed: int) -> None:
    """The paper's closed loop from the first plan (see `evaluate_problem`); fills `log`."""
    p = task.cfg.planner
    k = 0  # the next push of the plan in force
    while True:
        if k >= plan.n_pushes:  # the planner found no push that helps from here
            log.failure = Failure.PLAN_FAILED
            return
        if not _step(task, plan, k, world, log) or log.reached_at is not None:
            return  # the goal, or an irrecoverable invalid push
        k += 1
        left = p.max_pushes - log.n_pushes
        if left <= 0:  # the next push would be one more than the budget
            log.failure = Failure.PUSH_BUDGET
            return
        try:
            new = planner.plan(log.pose, _replan_seed(seed, plans), time_limit=p.replan_time,
                               horizon=_capped(p.horizon, left), obstacle_margin=p.replan_obstacle_margin)
        except StartNotPlannableError:  # cannot happen for a pose execution accepted (`Task.refusal`)
            log.failure = Failure.REPLAN_START_INVALID
            return
        plans.append(new)
        if new.solved or (k >= plan.n_pushes and new.n_pushes):
            plan, k = new, 0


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
    g = task.goal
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
        where = "recorded effects" if task.cfg.planner.execution == "lookup" else "MuJoCo"
        ax.plot(ex[:, 0], ex[:, 1], "o-", color="tab:orange", lw=1.0, ms=3, label=f"executed ({where})")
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


def make_predictor(task: Task, model: Any, train_u: np.ndarray | None, sampler: Sampler) -> Predictor:
    """A planner model from 'physics', a Predictor, or a `components.learning.models` module."""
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


@dataclass(frozen=True, eq=False)
class PlanJob:
    """One planning job: the one way into planning. The `plan` command and the sweep's planner
    actor each build one and hand it to `run_job`; in a notebook the defaults make
    `run_job(PlanJob(task))` plan ten seeded problems with the analytical model in MuJoCo. How
    long SST plans and whether it stops at its first solution are the task's
    (`planner.time_limit`, `planner.mode`), so a job cannot disagree with its task about them."""

    task: Task
    model: Any = "physics"  # 'physics', a Predictor, or a loaded `components.learning.models` model
    train_u: np.ndarray | None = None  # the model's training pushes (N, 3): the active sampler's posterior
    sampler: Sampler = "uniform"
    problems: int | np.ndarray = 10  # a count of seeded problems, or start poses (N, 3)
    seed: int = 0  # draws the starts, and seeds SST unless `plan_seed` is given
    plan_seed: int | None = None
    closed_loop: bool = False  # by the task's `planner.closed_loop_policy`
    world: str | World = "sim"  # not used with `planner.execution: lookup` (the pool's effects score)
    controls: np.ndarray | None = None  # pushes SST samples from instead of the continuous bounds
    # the dataset's pool (pushes, recorded effects): `planner.controls: pool` plans with its pushes not in
    # `train_u`, `planner.execution: lookup` scores by its effects
    pool: tuple[np.ndarray, np.ndarray] | None = None
    physics: Physics | None = None  # what 'sim' runs under: the model's dataset's (`dataset_physics`)
    figures_dir: str | Path | None = None
    progress: bool = False
    # who the records are of, so rows of other cells pair with them; `data_size` defaults to len(train_u)
    data_size: int | None = None
    model_seed: int = 0
    repetition: int = 0
    strategy: str = ""


@dataclass
class _Setup:
    """A job checked and built, before its first plan."""

    predictor: Predictor
    planner: Planner
    starts: np.ndarray
    world: World
    other: World | None  # the world the same plans are also scored in (`planner.rescore`)


def _setup(job: PlanJob) -> _Setup:
    """Everything checked and built before the first plan starts."""
    task, p, pool, controls = job.task, job.task.cfg.planner, job.pool, job.controls
    if job.sampler not in SAMPLERS:
        raise ConfigError(f"unknown sampler {job.sampler!r}; choose 'uniform' or 'active'")
    if p.controls == "pool":
        if pool is None:
            raise ConfigError("planner.controls = pool needs the dataset's pool (its pushes and recorded effects)")
        if controls is not None:
            raise ConfigError("planner.controls = pool plans with the pool's pushes: pass no other controls")
        pool = untrained_pool(*pool, job.train_u)
        controls = pool[0]
    predictor = make_predictor(task, job.model, job.train_u, job.sampler)
    if isinstance(job.problems, (int, np.integer)):
        starts = task.problems(int(job.problems), job.seed)
    else:
        starts = np.asarray(job.problems, dtype=np.float64).reshape(-1, 3)
        for s in starts:
            task.check_start(s)
    planner = Planner(task, predictor, job.sampler, controls=controls)
    world = LookupWorld(task, *pool) if (p.execution == "lookup" and pool is not None) \
        else make_world(job.world, task, predictor, job.physics)
    other: World | None = None
    if p.rescore == "lookup" and pool is not None:
        other = LookupWorld(task, *pool)
    elif p.rescore == "simulate":
        other = make_world("sim", task, predictor, job.physics)
    return _Setup(predictor, planner, starts, world, other)


def _identified(job: PlanJob, record: ProblemRecord, i: int, model: str) -> ProblemRecord:
    """Problem i's record with who planned it."""
    p = job.task.cfg.planner
    size = job.data_size if job.data_size is not None else (len(job.train_u) if job.train_u is not None else 0)
    return dataclasses.replace(record, task=job.task.name, object=job.task.cfg.object, model=model,
                               strategy=job.strategy, sampler=job.sampler, protocol=p.protocol,
                               closed_loop=bool(job.closed_loop), seed=int(job.seed), problem=i,
                               repetition=int(job.repetition), data_size=int(size), model_seed=int(job.model_seed),
                               closed_loop_policy=p.closed_loop_policy if job.closed_loop else "")


def run_job(job: PlanJob) -> list[ProblemRecord]:
    """Plan and execute the job's problems, one record per problem (problem i's SST seed is fixed
    by (seed, i) alone); everything is checked before the first plan starts."""
    task, setup = job.task, _setup(job)
    sst_seed = job.seed if job.plan_seed is None else int(job.plan_seed)
    rows: Iterable[int] = range(len(setup.starts))
    if job.progress:
        from tqdm import tqdm

        rows = tqdm(rows, desc=f"{task.name} {job.sampler}", unit="problem")
    records = []
    for i in rows:
        out = evaluate_problem(task, setup.planner, setup.world, setup.starts[i], problem_seed(sst_seed, i),
                               job.closed_loop)
        if setup.other is not None:
            out.record = rescore(task, out, setup.other)
        rec = _identified(job, out.record, i, setup.predictor.name)
        if job.figures_dir is not None:
            fig = plot_problem(task, out, Path(job.figures_dir) / f"{task.name}_{job.sampler}_{i:03d}.png",
                               title=f"{task.name} #{i} ({job.sampler})")
            rec = rec.with_figure(str(fig))
        records.append(rec)
    return records


def plan_and_evaluate(task: Task | str, model: Any = "physics", **job: Any) -> list[ProblemRecord]:
    """A notebook's short way to `run_job`: the task by name or loaded, `job` any other `PlanJob` field."""
    return run_job(PlanJob(load_task(task) if isinstance(task, str) else task, model, **job))
