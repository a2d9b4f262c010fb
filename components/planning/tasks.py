"""Planning tasks (`configs/tasks/NAME.yaml`): the object, the scene, the goal, where problems
start, and the planner settings — validated when loaded, and checked for feasibility on this
table before any planning starts.

Geometry follows the authors' setup moved into our table frame. Their table spans
x ∈ [−0.76, 0.76], y ∈ [−1.1, −0.3] in the robot frame, i.e. 1.52 m × 0.80 m like ours, so
ours is theirs shifted by +0.7 m in y: their region starts x ~ U(−0.2, 0.2), y ~ U(−0.9, −0.5)
become y ~ U(−0.2, 0.2) around the table centre; their edge starts x ~ U(0.1, 0.2),
y ~ U(−0.8, −0.6) and obstacles at (0.45, −0.6), (0.45, −0.8) become y ~ U(−0.1, 0.1) and
obstacles at (0.45, ±0.1), between the starts and the +x edge they push to.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, model_validator

from components.config import CONFIG_ROOT, ConfigError, StrictModel, known_names, load_named
from components.learning.uncertainty import SIGMA
from components.objects import known_objects, load_object
from components.outcomes import Failure
from components.planning import geometry as geo
from components.planning.protocol import PAPER_HORIZON, ProtocolName, protocol_settings
from components.push import DEFAULT_BOUNDS, PushBounds
from components.scene import ObstacleConfig, TableConfig
from components.simulation.config import SimConfig


class StartNotPlannableError(ConfigError):
    """A start pose the task cannot be planned from (off the table, over a forbidden edge, on an
    obstacle). A ConfigError when the start comes from a config or a flag; a closed-loop replan
    catches exactly this one to record `replan_start_invalid`."""


TASKS_DIR = CONFIG_ROOT / "tasks"
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Edge = Literal["+x", "-x", "+y", "-y"]


class RegionGoal(StrictModel):
    """The object's centre inside an axis-aligned rectangle, any yaw."""

    kind: Literal["region"] = "region"
    centre: tuple[float, float] = (0.0, 0.0)
    size: tuple[Positive, Positive] = (0.1, 0.1)

    def distance(self, poses: np.ndarray, size_xy: geo.XY, table_half: geo.XY) -> np.ndarray:
        """How far the centre is outside the region (0 inside); the footprint does not enter."""
        return geo.region_distance(poses, self.centre, self.size)

    def sample(self, rng: np.random.Generator, size_xy: geo.XY, table_half: geo.XY) -> np.ndarray | None:
        """A pose in the region, any yaw."""
        (cx, cy), (w, h) = self.centre, self.size
        return np.array([rng.uniform(cx - w / 2, cx + w / 2), rng.uniform(cy - h / 2, cy + h / 2),
                         rng.uniform(-math.pi, math.pi)])


class EdgeGoal(StrictModel):
    """The centre on the table and at least one footprint corner `overhang` beyond one of `edges`."""

    kind: Literal["edge"] = "edge"
    edges: list[Edge] = Field(default=["+x"], min_length=1)  # pydantic copies the default per instance
    overhang: Positive = 0.03

    def distance(self, poses: np.ndarray, size_xy: geo.XY, table_half: geo.XY) -> np.ndarray:
        """The overhang still missing beyond the nearest of `edges` (0 when met), plus how far the centre is off."""
        return geo.edge_distance(poses, size_xy, table_half, self.edges, self.overhang)

    def sample(self, rng: np.random.Generator, size_xy: geo.XY, table_half: geo.XY) -> np.ndarray | None:
        """A pose meeting the goal (`geometry.sample_edge_goal`; None when no yaw tried fits)."""
        return geo.sample_edge_goal(rng, size_xy, table_half, self.edges, self.overhang)


class RegionTarget(StrictModel):
    """Where SST plans to for a region goal (tighter than the goal, so a plan ends well inside
    it rather than on its boundary): the centre within ±half_size of `centre` and the yaw
    within ±yaw_tolerance of the nearest of `yaws` to the start's yaw (empty: any yaw).
    The authors': the table centre ±0.015 m, yaw 0 ± π/12."""

    kind: Literal["region"] = "region"
    centre: tuple[float, float] = (0.0, 0.0)
    half_size: tuple[Positive, Positive] = (0.015, 0.015)
    yaws: list[float] = Field(default_factory=lambda: [0.0])
    yaw_tolerance: NonNegative = math.pi / 12


class EdgeTarget(StrictModel):
    """Where SST plans to for an edge goal: the centre `inset` inside `edge` (±half_across
    across it, ±half_along along it around `along_centre`), the yaw within ±yaw_tolerance of
    the nearest of `yaws` to the start's yaw. The authors': 0.04 m inside, ±0.015, ±0.3,
    yaw ±π/2 ± π/12, so the box's long side overhangs the edge by ≈ 0.067 m."""

    kind: Literal["edge"] = "edge"
    edge: Edge = "+x"
    inset: float = 0.04
    half_across: Positive = 0.015
    half_along: Positive = 0.3
    along_centre: float = 0.0
    yaws: list[float] = Field(default_factory=lambda: [math.pi / 2, -math.pi / 2])
    yaw_tolerance: NonNegative = math.pi / 12


class StartRegion(StrictModel):
    """Problem starts are drawn uniformly from this box of poses (rejecting invalid ones and ones in the goal)."""

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float] = (-math.pi, math.pi)

    @model_validator(mode="after")
    def _ordered(self) -> StartRegion:
        for name in ("x", "y", "yaw"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"starts.{name} = ({lo}, {hi}): the lower limit exceeds the upper")
        return self


class PlannerConfig(StrictModel):
    """SST and sampler settings; the defaults are OMPL's radii and the paper's budget."""

    time_limit: Positive = 3.0  # s per problem
    # 'anytime' refines the path for the whole budget, which is what OMPL's SST does unless told
    # otherwise, so it is how the paper's 3 s runs behaved; 'first' stops at the first solution
    mode: Literal["first", "anytime"] = "anytime"
    selection_radius: Positive = 0.2
    pruning_radius: Positive = 0.1
    goal_bias: Annotated[float, Field(ge=0, le=1)] = 0.05
    # bounded at 100x the defaults: both are held in memory at once with the model's predictions and
    # variances, so a typo (1e12) is refused when the config is read rather than when memory runs out
    batch_size: Annotated[int, Field(ge=1, le=1_000_000)] = 10_000  # controls drawn (and predicted) at once
    candidates: Annotated[int, Field(ge=1, le=500)] = 5  # b: candidates per active sample
    sigma: Positive = SIGMA  # σ_d: noise of the GP posterior used by the active sampler (the learning's default)
    motion_checks: Annotated[int, Field(ge=1)] = 6  # poses checked along each push
    replan_time: Positive = 1.0  # s per closed-loop replan (the paper: within 1 s)
    # closed loop: more than this many pushes is an irrecoverable failure (the paper's horizon)
    max_pushes: Annotated[int, Field(ge=1)] = PAPER_HORIZON
    # open loop: the pushes of a plan executed at most (None: the whole plan, the paper's and the
    # authors' open loop; a number cuts longer plans there, recorded as 'push_budget')
    open_loop_pushes: Annotated[int, Field(ge=1)] | None = None
    # SST never extends a tree node deeper than this many pushes (None: unbounded, the authors'),
    # so no plan exceeds the budget it is executed under; closed-loop replans get what is left
    horizon: Annotated[int, Field(ge=1)] | None = PAPER_HORIZON
    # weight of rotation in SST's SE(2) state metric (selection/pruning radii, nearest neighbour,
    # the path-length objective and the reported path length): OMPL's SE2 default, as the authors
    # ran it. Not the paper's error weight w_o = 0.2 (components.se2.W_ORIENTATION), which the
    # training loss and the reported tracking errors use.
    metric_rotation_weight: NonNegative = 0.5
    # what a problem does when SST finds no exact plan in its budget: 'bounded' records a plan
    # failure (ours); 'resolve' plans again with a fresh seed until an exact plan is found, at
    # most `resolve_attempts` times in all (the authors' protocol, bounded), so success then
    # measures execution alone
    plan_failures: Literal["bounded", "resolve"] = "bounded"
    # the cap on 'resolve' attempts: a safety net the authors' loop does not have (it re-solves
    # until exact); problems that reach it are counted (`plan_capped`, `plan_capped_rate`)
    resolve_attempts: Annotated[int, Field(ge=1)] = 10
    # --- the planning protocol (`components.planning.protocol`: the presets that set these) ---
    # the named preset these fields were filled from (fields set explicitly win over it)
    protocol: ProtocolName = "simulation"
    # SST's pushes: 'random' uniform over the push bounds; 'pool' the dataset's pool pushes not in
    # the model's training set (the authors' `predef_controls=1`), handed in by the caller
    controls: Literal["random", "pool"] = "random"
    # where plans run: 'simulate' in MuJoCo; 'lookup' composes each pool push's recorded effect
    # from the start (the authors' scoring; needs controls 'pool')
    execution: Literal["simulate", "lookup"] = "simulate"
    # which poses make a push invalid: 'swept' the object's poses along the push and the rod's
    # path (planning) and any contact with an obstacle on the way (execution); 'end_state' only
    # the pose each push ends in (the authors' scoring), in planning and execution alike
    validity: Literal["swept", "end_state"] = "swept"
    # which of the target's yaw centres a problem plans to: 'nearer' to the start's yaw, or
    # 'authors' (their push-to-edge script's signed rule, `geometry.authors_yaw`)
    target_yaw: Literal["nearer", "authors"] = "nearer"
    # starts drawn inside the goal: redrawn (ours) or kept, a success at step 0 (the authors')
    redraw_starts_in_goal: bool = True
    # planning repetition r of a sweep: 'independent' the model of learning seed r on problem
    # set r; 'authors' the first seed's model on the first problem set every time, only SST's
    # seed varying (the authors' n_reps)
    repetition_seeds: Literal["independent", "authors"] = "independent"
    # how a closed loop replans (`components.planning.evaluation`): 'every_push' after every push that
    # leaves the object valid outside the goal, within `replan_time`, at most `max_pushes` in all
    # (the paper's text, ours); 'authors_once' runs the whole first plan, then replans once from
    # the final pose of a plan that ended valid and short of the goal, under the plan-failure
    # protocol, and runs that (the authors' `run_plans_closed_loop.py`, `max_retries=1`)
    closed_loop_policy: Literal["every_push", "authors_once"] = "every_push"
    # the obstacle margin of a closed-loop replan (None: the task's `obstacle_margin`); the
    # authors replanned with the obstacles at their true radius (0.04 m), no margin
    replan_obstacle_margin: NonNegative | None = None
    # executing a plan stops once the goal is reached (ours, as a robot would); False runs the
    # whole plan (the authors' scoring: success is the goal reached at some push before any
    # invalid one, and the tracking errors average over all planned pushes)
    stop_at_goal: bool = True
    # the edge goal's overhang for success under this protocol (None: the task's goal.overhang,
    # the paper's 0.03 m); the authors' `is_edge_success` used 0.025
    goal_overhang: Positive | None = None
    # a diagnostic, not part of either protocol: each problem's first plan, if exact, is also run
    # open loop in this other world ('simulate': MuJoCo; 'lookup': the pool's recorded effects),
    # so the same plans are scored both ways, problem by problem (`rescored_success`)
    rescore: Literal["none", "simulate", "lookup"] = "none"
    # the pusher rod's path (approach start, contact, riding the face) kept clear of obstacles
    # too; radius and clearance are the simulator's (SimConfig.pusher_radius / clearance): its
    # defaults here, and a sweep fills in its data.simulation unless a task or the sweep sets them
    check_pusher: bool = True
    pusher_radius: NonNegative = SimConfig.model_fields["pusher_radius"].default
    pusher_clearance: NonNegative = SimConfig.model_fields["clearance"].default
    # the pushes SST samples: those the model was trained on (a sweep fills in its data.push_bounds)
    push_bounds: PushBounds = DEFAULT_BOUNDS

    # fields added after sweeps had recorded results: at their default, which is what ran before
    # they existed, they leave a sweep cell's hash as it was (`orchestration.sweep.cells`)
    ADDED_FIELDS: ClassVar[tuple[str, ...]] = ("closed_loop_policy", "replan_obstacle_margin", "stop_at_goal",
                                               "goal_overhang")

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data: Any) -> Any:
        """Fill the protocol's fields from its preset where not given explicitly."""
        if isinstance(data, dict) and data.get("protocol") is not None:
            return {**protocol_settings(data["protocol"]), **data}
        return data

    @model_validator(mode="after")
    def _lookup_needs_pool(self) -> PlannerConfig:
        for name in ("execution", "rescore"):
            if getattr(self, name) == "lookup" and self.controls != "pool":
                raise ValueError(f"planner.{name} = lookup composes the pool's recorded effects, so it needs "
                                 f"planner.controls = pool (got {self.controls!r})")
        return self

    @model_validator(mode="after")
    def _radii(self) -> PlannerConfig:
        if self.pruning_radius >= self.push_bounds.distance_max:
            raise ValueError(
                f"pruning_radius {self.pruning_radius} must be smaller than a push "
                f"(≤ {self.push_bounds.distance_max} m), or the tree never grows"
            )
        return self


class TaskConfig(StrictModel):
    name: str
    object: str
    table: TableConfig = Field(default_factory=TableConfig)
    obstacles: list[ObstacleConfig] = Field(default_factory=list)
    obstacle_margin: NonNegative = 0.01  # m of clearance the planner keeps from obstacles
    # table edges the footprint may hang over (the centre stays on the table); over every other
    # edge the whole footprint must stay on the table top. Push-to-edge allows its goal edge.
    allow_overhang: list[Edge] = Field(default_factory=list)
    goal: Annotated[RegionGoal | EdgeGoal, Field(discriminator="kind")]
    # what SST plans to; it must lie inside the goal. None: plan straight to the goal
    target: Annotated[RegionTarget | EdgeTarget, Field(discriminator="kind")] | None = None
    starts: StartRegion
    planner: PlannerConfig = Field(default_factory=PlannerConfig)




def known_tasks(directory: Path = TASKS_DIR) -> list[str]:
    return known_names(directory)


def load_task(name: str, overrides: list[str] | tuple[str, ...] = (), directory: Path = TASKS_DIR) -> Task:
    """The named task, validated and checked for feasibility; an unknown name lists the known ones."""
    return Task(load_named(TaskConfig, directory, "task", name, overrides))


class Task:
    """A validated task with its geometry resolved: the one object every planning and
    evaluation function takes. Construction fails (ConfigError) on a task that cannot work."""

    def __init__(self, cfg: TaskConfig):
        if cfg.object not in known_objects():
            raise ConfigError(f"task {cfg.name!r}: unknown object {cfg.object!r}; known objects: {', '.join(known_objects())}")
        self.cfg = cfg
        # the success goal under the planner's protocol (the authors' edge threshold is theirs)
        over = cfg.planner.goal_overhang
        self.goal: RegionGoal | EdgeGoal = (cfg.goal.model_copy(update={"overhang": over})
                                            if isinstance(cfg.goal, EdgeGoal) and over is not None else cfg.goal)
        self.object = load_object(cfg.object)
        sx, sy = self.object.size_xy
        self.size_xy: geo.XY = (float(sx), float(sy))
        self.table_half: geo.XY = (cfg.table.size[0] / 2, cfg.table.size[1] / 2)
        self.obstacles = geo.obstacle_array(cfg.obstacles)
        self.contained = tuple(e for e in geo.EDGE_NAMES if e not in cfg.allow_overhang)
        self.target_box = geo.target_box(cfg.target, self.table_half) if cfg.target is not None else None
        self._check_goal_feasible()
        self._check_target_inside_goal()

    @property
    def name(self) -> str:
        return self.cfg.name

    def with_obstacles(self, obstacles: list[ObstacleConfig]) -> Task:
        """This task with its obstacles replaced and everything else (goal, target, table, starts)
        kept. Copied rather than rebuilt: construction re-reads the object and re-checks the goal's
        feasibility (~80 ms), which obstacles do not enter, and RL training draws a layout per episode."""
        moved = copy.copy(self)
        moved.cfg = self.cfg.model_copy(update={"obstacles": list(obstacles)})
        moved.obstacles = geo.obstacle_array(moved.cfg.obstacles)
        return moved

    # --- judging poses -------------------------------------------------------------------
    def valid(self, poses: np.ndarray) -> np.ndarray:
        return geo.valid(poses, self.size_xy, self.table_half, self.obstacles, self.cfg.obstacle_margin, self.contained)

    def collides(self, poses: np.ndarray) -> np.ndarray:
        """Whether the footprint touches an obstacle (no margin): what execution counts as a hit,
        and the planner's validity with a margin of 0 (`pose_checks`: a clearance ≤ the margin)."""
        if not len(self.obstacles):
            return np.zeros(np.asarray(poses).shape[:-1], dtype=bool)
        return np.asarray((geo.obstacle_clearance(poses, self.size_xy, self.obstacles) <= 0).any(axis=-1))

    def goal_distance(self, poses: np.ndarray) -> np.ndarray:
        return self.goal.distance(poses, self.size_xy, self.table_half)

    def in_goal(self, poses: np.ndarray) -> np.ndarray:
        return self.goal_distance(poses) <= 0.0

    def sample_goal(self, rng: np.random.Generator) -> np.ndarray | None:
        """A pose in the goal (possibly invalid: the planner only steers toward it)."""
        return self.goal.sample(rng, self.size_xy, self.table_half)

    # --- the planning target ---------------------------------------------------------------
    def target_yaw(self, start: ArrayLike) -> float | None:
        """The target's yaw centre for a problem from `start` (by `planner.target_yaw`: the
        nearest of its yaws, or the authors' signed rule), or None when any yaw will do (or
        there is no target)."""
        if self.target_box is None:
            return None
        rule = geo.YAW_RULES[self.cfg.planner.target_yaw]
        return rule(self.target_box, float(np.asarray(start, dtype=np.float64).reshape(-1)[2]))

    def target_distance(self, poses: np.ndarray, start: ArrayLike) -> np.ndarray:
        """What SST plans to reach, 0 exactly inside: the target for `start`, else the goal."""
        if self.target_box is None:
            return self.goal_distance(poses)
        return geo.target_distance(poses, self.target_box, self.target_yaw(start))

    def in_target(self, poses: np.ndarray, start: ArrayLike) -> np.ndarray:
        return self.target_distance(poses, start) <= 0.0

    def sample_target(self, rng: np.random.Generator, start: ArrayLike) -> np.ndarray | None:
        """A pose to steer toward (goal bias): in the target for `start`, else in the goal."""
        if self.target_box is None:
            return self.sample_goal(rng)
        return geo.sample_target(rng, self.target_box, self.target_yaw(start))

    # --- checks before planning ----------------------------------------------------------
    def _check_goal_feasible(self) -> None:
        """Raise unless some valid pose meets the goal (a deterministic search over goal samples)."""
        rng = np.random.default_rng(0)
        drawn = [self.sample_goal(rng) for _ in range(2000)]
        samples = np.array([s for s in drawn if s is not None]).reshape(-1, 3)
        if not len(samples) or not (self.valid(samples) & self.in_goal(samples)).any():
            g = self.goal
            what = (
                f"a {g.size[0]} m × {g.size[1]} m region at {tuple(g.centre)}"
                if isinstance(g, RegionGoal)
                else f"a corner {g.overhang} m beyond edge(s) {', '.join(g.edges)} with the centre on the table; "
                f"allow_overhang = {self.cfg.allow_overhang}"
            )
            raise ConfigError(
                f"task {self.name!r}: the goal ({what}) cannot be met by a valid pose of {self.cfg.object} "
                f"(size {self.size_xy}) on the {self.cfg.table.size[0]} m × {self.cfg.table.size[1]} m table "
                f"with these obstacles"
            )

    def _check_target_inside_goal(self) -> None:
        """Raise unless the target's valid poses all meet the goal and some exist (samples for
        each of its yaws): a plan that reaches the target must count as a success."""
        if self.target_box is None:
            return
        assert self.cfg.target is not None  # the box is made from it
        rng = np.random.default_rng(0)
        yaws: list[float | None] = list(self.target_box.yaws) or [None]
        poses = np.array([geo.sample_target(rng, self.target_box, y) for y in yaws for _ in range(500)])
        ok = self.valid(poses)
        if not ok.any():
            raise ConfigError(f"task {self.name!r}: no pose in the planning target {self.cfg.target.model_dump()} is "
                              f"valid for {self.cfg.object} (size {self.size_xy}) on this table")
        outside = ok & ~self.in_goal(poses)
        if outside.any():
            p = poses[np.flatnonzero(outside)[0]]
            raise ConfigError(f"task {self.name!r}: the planning target {self.cfg.target.model_dump()} is not inside "
                              f"the goal (e.g. pose {tuple(p.round(4).tolist())} is in the target but misses the goal)")

    def refusal(self, pose: ArrayLike) -> Failure:
        """Why execution refuses a measured pose (`Failure.NONE` when it accepts it): the centre
        off the table ('fell_off') or the footprint overlapping an obstacle ('hit_obstacle').
        The one validity rule for a pose: the executor judges every measured pose by it and the
        planner plans from any pose it accepts (`check_start`), so a pose a closed loop reached
        validly is always a replanning start. A footprint hanging over an edge with its centre on
        the table is supported (the simulator agrees), and a clearance below the planner's margin
        is no contact; both stay planning preferences for the poses a plan passes through."""
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if not np.isfinite(p).all() or not geo.centre_on_table(p, self.table_half):
            return Failure.FELL_OFF
        if self.collides(p):
            return Failure.HIT_OBSTACLE
        return Failure.NONE

    def check_start(self, pose: ArrayLike) -> np.ndarray:
        """The start as a float array (3,), or a StartNotPlannableError (a ConfigError) naming why
        it cannot be planned from: exactly the poses execution refuses (`refusal`)."""
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise StartNotPlannableError(f"task {self.name!r}: a start must be three finite numbers (x, y, θ), got {pose!r}")
        why = self.refusal(p)
        if why == Failure.FELL_OFF:
            raise StartNotPlannableError(
                f"task {self.name!r}: start {tuple(p.round(4).tolist())} is off the table (half extents {self.table_half})")
        if why == Failure.HIT_OBSTACLE:
            clear = geo.obstacle_clearance(p, self.size_xy, self.obstacles)
            i = int(np.argmin(clear))
            raise StartNotPlannableError(
                f"task {self.name!r}: start {tuple(p.round(4).tolist())} overlaps obstacle {i} at "
                f"{tuple(self.obstacles[i, :2].tolist())} (clearance {clear[i]:.3f} m)")
        return p

    def planning_margins(self, start: ArrayLike, obstacle_margin: float | None = None) -> tuple[float, tuple[str, ...]]:
        """The obstacle margin and the edges the footprint must stay inside for the poses a plan
        from `start` passes through: the task's (`obstacle_margin`, or the one given), relaxed
        where the start itself lies within them — a start nearer an obstacle than the margin
        plans with none (the execution's rule: no contact), a start hanging over an edge may keep
        hanging over it — so every start execution accepts is a valid state for SST."""
        p = np.asarray(start, dtype=np.float64).reshape(3)
        margin = self.cfg.obstacle_margin if obstacle_margin is None else float(obstacle_margin)
        if len(self.obstacles) and (geo.obstacle_clearance(p, self.size_xy, self.obstacles) <= margin).any():
            margin = 0.0
        inside = tuple(e for e in self.contained
                       if geo.valid(p, self.size_xy, self.table_half, np.zeros((0, 3)), 0.0, (e,)))
        return margin, inside

    def problems(self, n: int, seed: int) -> np.ndarray:
        """n seeded start poses (n, 3): uniform over `starts` and valid; one already in the goal
        is redrawn unless `planner.redraw_starts_in_goal` is off (the authors kept them).
        Problem i is drawn from its own stream (seed, i), so it is the same whatever n is, and
        the same under both protocols unless its first valid draw lies in the goal."""
        if n < 0:
            raise ConfigError(f"number of problems must be ≥ 0, got {n}")
        s = self.cfg.starts
        redraw = self.cfg.planner.redraw_starts_in_goal
        out = np.zeros((n, 3))
        for i in range(n):
            rng = np.random.default_rng([int(seed), i])
            for _ in range(50):
                cand = np.stack([rng.uniform(*s.x, 16), rng.uniform(*s.y, 16), rng.uniform(*s.yaw, 16)], axis=1)
                keep = self.valid(cand)
                if redraw:
                    keep &= ~self.in_goal(cand)
                if keep.any():
                    out[i] = cand[np.flatnonzero(keep)[0]]
                    break
            else:
                raise ConfigError(f"task {self.name!r}: could not draw {n} valid starts"
                                  f"{' outside the goal' if redraw else ''} from starts {s.model_dump()}")
        return out
