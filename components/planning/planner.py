"""Plan one multi-push problem with SST: wire a task (validity, goal), a push model (through the
control cache) and a sampler into the OMPL adapter, and return the plan as arrays.

SST plans to the task's planning target (tighter than the success goal; the goal itself when
the task has none). `plan` is one SST call within its time budget: a path that does not end in
the target is a failed plan (status 'approximate' or 'none') with its distance to it. `solve`
applies the task's plan-failure protocol on top: 'bounded' (one call, ours) or 'resolve' (fresh
seeds until an exact plan, at most `resolve_attempts` calls: the authors' protocol, with a cap
as a safety net; a plan that reached it is `capped`). SST never plans deeper than
`planner.horizon` pushes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from components import se2
from components.planning import geometry as geo
from components.planning import ompl_adapter as oa
from components.planning.predictors import Predictor
from components.planning.sampling import ControlCache, Sampler
from components.planning.tasks import Task
from components.push import N_SIDES


@dataclass
class Plan:
    """A planned push sequence: states (K+1, 3) from the start, pushes (K, 3) canonical, the
    predicted effects (K, 3). `solved` only for SST's exact solutions, whose last state is in
    the planning target; `goal_distance` is the last state's distance to the success goal."""

    start: np.ndarray
    states: np.ndarray
    pushes: np.ndarray
    effects: np.ndarray
    solved: bool
    status: str
    goal_distance: float
    planning_time: float
    propagations: int
    path_length: float
    target_distance: float = math.nan
    attempts: int = 1
    capped: bool = False  # re-solving stopped at `resolve_attempts` without an exact plan
    controls_drawn: int = 0
    model_time: float = 0.0
    mean_variance: float = math.nan
    extra: dict = field(default_factory=dict)

    @property
    def n_pushes(self) -> int:
        return len(self.pushes)


def path_length(states: np.ndarray, rotation_weight: float) -> float:
    """Sum of SE(2) distances ‖Δp‖ + rotation_weight·|Δθ| between consecutive states: SST's
    path-length objective when `rotation_weight` is the planner's metric weight."""
    states = np.asarray(states)
    if len(states) < 2:
        return 0.0
    return float(se2.se2_error(states[1:], states[:-1], rotation_weight).sum())


class Planner:
    """SST on one task with one model and one sampler; `plan` solves a problem from a start."""

    def __init__(
        self,
        task: Task,
        predictor: Predictor,
        sampler: Sampler = "uniform",
        controls: np.ndarray | None = None,
    ) -> None:
        self.task, self.predictor, self.sampler, self.controls = task, predictor, sampler, controls
        # fail now, not at the first problem, when active sampling has no variance to use
        ControlCache(predictor, np.random.default_rng(0), sampler, controls=controls)

    def _cache(self, rng: np.random.Generator) -> ControlCache:
        p = self.task.cfg.planner
        rod = (p.pusher_radius, p.pusher_clearance) if (p.check_pusher and p.validity == "swept"
                                                         and len(self.task.obstacles)) else None
        return ControlCache(self.predictor, rng, self.sampler, p, controls=self.controls, size_xy=self.task.size_xy,
                            rod=rod)

    def propagator(self, cache: ControlCache,
                   margins: tuple[float, tuple[str, ...]] | None = None) -> Callable[[oa.Pose, int], oa.Pose | None]:
        """propagate(pose, index) → the pose after cached push `index`, or None when the object
        passes an invalid pose on the way (the end pose is left to the validity checker) or the
        pusher rod's path comes within the margin of an obstacle; with `planner.validity`
        'end_state', only the end pose counts. `margins`: the obstacle margin and contained edges
        of this problem (`Task.planning_margins`; default the task's)."""
        task, p = self.task, self.task.cfg.planner
        margin, contained = margins if margins is not None else (task.cfg.obstacle_margin, task.contained)
        if p.validity == "end_state":  # only the end pose, which the validity checker judges
            def propagate_end(pose: oa.Pose, index: int) -> oa.Pose:
                x, y, yaw = pose
                c, s = math.cos(yaw), math.sin(yaw)
                rx, ry, rt = cache.motion(index)[-1]
                return x + c * rx - s * ry, y + s * rx + c * ry, math.remainder(yaw + rt, 2 * math.pi)

            return propagate_end
        valid_xy, _ = geo.pose_checks(task.size_xy, task.table_half, task.obstacles, margin, task.goal, contained)
        reach = [(float(o[0]), float(o[1]), float(o[2] + margin + p.pusher_radius))
                 for o in task.obstacles]
        cos, sin, remainder, two_pi = math.cos, math.sin, math.remainder, 2 * math.pi

        def propagate(pose: oa.Pose, index: int) -> oa.Pose | None:
            x, y, yaw = pose
            c, s = cos(yaw), sin(yaw)
            steps = cache.motion(index)
            for rx, ry, rt in steps[:-1]:
                if not valid_xy(x + c * rx - s * ry, y + s * rx + c * ry, yaw + rt):
                    return None
            if cache.rod is not None:
                for px, py in cache.rod_path(index):
                    wx, wy = x + c * px - s * py, y + s * px + c * py
                    for ox, oy, r in reach:
                        if (wx - ox) ** 2 + (wy - oy) ** 2 <= r * r:
                            return None
            rx, ry, rt = steps[-1]
            return x + c * rx - s * ry, y + s * rx + c * ry, remainder(yaw + rt, two_pi)

        return propagate

    def plan(self, start: ArrayLike, seed: int, time_limit: float | None = None, mode: str | None = None,
             horizon: int | None | Literal["task"] = "task", obstacle_margin: float | None = None) -> Plan:
        """Plan from `start` (checked first: any pose execution accepts) with the per-problem
        `seed`, at most `horizon` pushes deep ('task': the task's `planner.horizon`; a closed loop
        passes what is left), keeping `obstacle_margin` from obstacles (None: the task's), relaxed
        where the start lies within it (`Task.planning_margins`)."""
        task, p = self.task, self.task.cfg.planner
        start = task.check_start(start)
        margins = task.planning_margins(start, obstacle_margin)
        rng = np.random.default_rng(seed)
        cache = self._cache(rng)
        hx, hy = task.table_half

        wx, wy, pi = hx - -hx, hy - -hy, math.pi
        random = rng.random

        def sample_state() -> oa.Pose:
            if p.goal_bias > 0 and random() < p.goal_bias:
                g = task.sample_target(rng, start)
                if g is not None:
                    return float(g[0]), float(g[1]), float(g[2])
            # = rng.uniform(-hx, hx), rng.uniform(-hy, hy), rng.uniform(-π, π), bit for bit (numpy
            # draws low + (high − low)·u from the same stream), at a fifth of the cost: numpy's
            # scalar `uniform` was the largest Python cost of a propagation
            ux, uy, ut = random(3).tolist()
            return -hx + wx * ux, -hy + wy * uy, -pi + (pi - -pi) * ut

        valid_xy, goal_xy = geo.pose_checks(task.size_xy, task.table_half, task.obstacles, margins[0], task.goal,
                                            margins[1])
        if task.target_box is not None:  # plan to the target, not to the success goal
            goal_xy = geo.target_check(task.target_box, task.target_yaw(start))
        propagate = self.propagator(cache, margins)
        pb = p.push_bounds

        def is_valid(pose: oa.Pose) -> bool:
            return valid_xy(pose[0], pose[1], pose[2])

        def goal_distance(pose: oa.Pose) -> float:
            return goal_xy(pose[0], pose[1], pose[2])

        problem = oa.SSTProblem(
            bounds_xy=((-hx, hx), (-hy, hy)),
            control_bounds=((0.0, float(N_SIDES)), (-pb.offset_max, pb.offset_max), (0.0, pb.distance_max)),
            start=(float(start[0]), float(start[1]), float(start[2])),
            is_valid=is_valid, propagate=propagate, sample_control=cache.draw,
            sample_state=sample_state, goal_distance=goal_distance,
        )
        params = oa.SSTParams(
            selection_radius=p.selection_radius, pruning_radius=p.pruning_radius,
            time_limit=float(time_limit if time_limit is not None else p.time_limit),
            first_solution=(mode or p.mode) == "first", rotation_weight=p.metric_rotation_weight,
            horizon=p.horizon if horizon == "task" else horizon,
        )
        res = oa.solve_sst(problem, params)
        return self._to_plan(start, res, cache)

    def empty_plan(self, start: ArrayLike) -> Plan:
        """The plan of a problem that starts in the goal: no pushes, nothing to plan."""
        start = np.asarray(start, dtype=np.float64).reshape(3)
        return Plan(start=start, states=start[None, :].copy(), pushes=np.zeros((0, 3)), effects=np.zeros((0, 3)),
                    solved=True, status="exact", goal_distance=float(self.task.goal_distance(start)),
                    planning_time=0.0, propagations=0, path_length=0.0, target_distance=math.nan, attempts=0)

    def solve(self, start: ArrayLike, seed: int, time_limit: float | None = None, mode: str | None = None,
              horizon: int | None | Literal["task"] = "task", obstacle_margin: float | None = None) -> Plan:
        """`plan` under the task's plan-failure protocol: 'bounded' returns the one attempt;
        'resolve' plans again (seeds derived from `seed`) until an exact plan or
        `resolve_attempts` attempts. The plan returned carries the attempts and their total time."""
        p = self.task.cfg.planner
        tries = p.resolve_attempts if p.plan_failures == "resolve" else 1
        total, propagations = 0.0, 0
        for k in range(tries):
            plan = self.plan(start, seed if k == 0 else int(np.random.SeedSequence([seed, k]).generate_state(1)[0]),
                             time_limit=time_limit, mode=mode, horizon=horizon, obstacle_margin=obstacle_margin)
            total += plan.planning_time
            propagations += plan.propagations
            if plan.solved:
                break
        plan.attempts, plan.planning_time, plan.propagations = k + 1, total, propagations
        plan.capped = p.plan_failures == "resolve" and not plan.solved  # the safety net, not the protocol, ended it
        return plan

    def _to_plan(self, start: np.ndarray, res: oa.SSTResult, cache: ControlCache) -> Plan:
        idx = res.control_indices
        pushes = np.array([cache.push(i) for i in idx]).reshape(-1, 3)
        effects = np.array([cache.effect(i) for i in idx]).reshape(-1, 3)
        states = np.array(res.states).reshape(-1, 3) if res.states else start[None, :].copy()
        to_target = float(self.task.target_distance(states[-1], start))
        solved = bool(res.exact and to_target <= 0.0)
        mean_var = math.nan
        if self.predictor.has_variance and len(pushes):
            mean_var = float(self.predictor.variance(pushes).mean())
        return Plan(
            start=start, states=states, pushes=pushes, effects=effects, solved=solved,
            status="exact" if solved else ("approximate" if res.states else "none"),
            goal_distance=float(self.task.goal_distance(states[-1])), target_distance=to_target,
            planning_time=res.solve_time, propagations=res.propagations,
            path_length=path_length(states, self.task.cfg.planner.metric_rotation_weight),
            controls_drawn=cache.drawn, model_time=cache.model_time, mean_variance=mean_var,
            extra={"ompl_status": res.status, "drawn_pushes": cache.drawn_pushes()},
        )
