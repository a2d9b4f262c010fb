"""Our planning tasks as a `gymnasium.Env`: the MuJoCo pusher on the finite table with the
task's obstacles, one push per step.

The pieces are the project's own, never re-implemented: the task (`components.planning.tasks`:
its goal, its planning target, its starts, what makes a pose plannable), MuJoCo through
`components.planning.evaluation.SimulatorWorld`, and the closed loop's verdicts (`components.planning.evaluation`:
what makes a push invalid). An episode ends like a closed-loop problem: success once the goal
is reached, an irrecoverable failure on an invalid push (hit an obstacle, fell off, tipped,
unstable, a start the world refuses, a pose execution refuses), and it is cut
(truncated, not failed, for learning) after `max_pushes` pushes, where the closed loop would
fail with 'push_budget'.

Training episodes (`reset()`) draw the obstacles anew (`TrainingScene`) and a start from the
task's start region valid among them; evaluation episodes (`reset(options={"problem": i})`)
use the task's fixed obstacles and the i-th of the given starts, the planners' problems.

Action: a push (side, offset, distance) as a Box, side continuous in [0, 4] and floored (as
the planner samples it, `components.push.from_continuous`). Observation: the object's pose, the
goal pose it is steered to (below) and the obstacles' (x, y, radius), one vector.

Reward, HACMan's: minus the mean distance of the object's points from where they would be at
the goal pose (its "flow"), after each push. HACMan's goal is one pose; ours is a set (a region
at any yaw, or a corner over an edge), so the goal pose is the nearest pose of the task's
planning target, the same box SST plans to: the position clamped into it, the yaw the target's
yaw centre nearest to the object's (the edge: the box's long side over the edge), or the
object's own where success takes any yaw (the region). The points are the
contact grid's (`components.rl.contacts`). HACMan's bin has no irrecoverable failure; here one
ends the episode, and an episode that ends early collects no more negative rewards, so failing
would pay. A failed push is therefore rewarded as if the object had stayed where it was for the
rest of the episode: minus its flow before the push times the pushes left (this one included),
never better than standing still.

Pushes can also run elsewhere (simulator actors on Ray): `request` gives what to simulate,
`advance` takes the outcome; `step` is the two with the env's own in-process world between.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from components import push as push_mod
from components import se2
from components.outcomes import Failure, PushResult
from components.planning import geometry as geo
from components.planning.evaluation import SimulatorWorld, invalid_reason
from components.planning.tasks import Task
from components.rl.config import TrainingScene
from components.rl.contacts import ContactGrid
from components.scene import ObstacleConfig

Layout = tuple[tuple[float, float, float, float], ...]  # obstacles as (x, y, radius, height)


def layout_of(obstacles: list[ObstacleConfig] | tuple[ObstacleConfig, ...]) -> Layout:
    return tuple((float(o.x), float(o.y), float(o.radius), float(o.height)) for o in obstacles)


def with_obstacles(task: Task, layout: Layout) -> Task:
    """The task with its obstacles at `layout` (`Task.with_obstacles`)."""
    return task.with_obstacles([ObstacleConfig(x=x, y=y, radius=r, height=h) for x, y, r, h in layout])


def goal_pose(task: Task, pose: np.ndarray) -> np.ndarray:
    """The pose the reward's flow points to: the nearest position of the task's planning target
    (the region goal itself when the task has no target), and the object's own yaw when the
    success goal takes any yaw (a region): the reward asks for no more than success does, where
    the region's planning target (yaw 0 ± π/12) would make a turn the push rarely gives
    outweigh the distance (learning then stops pushing at all)."""
    pose = np.asarray(pose, dtype=np.float64)
    box = task.target_box
    if box is None:
        g = task.goal
        if g.kind != "region":
            raise ValueError(f"task {task.name!r}: an edge goal needs a planning target to steer to")
        box = geo.TargetBox((float(g.centre[0]), float(g.centre[1])), (g.size[0] / 2, g.size[1] / 2), (), 0.0)
    x = np.clip(pose[0], box.centre[0] - box.half[0], box.centre[0] + box.half[0])
    y = np.clip(pose[1], box.centre[1] - box.half[1], box.centre[1] + box.half[1])
    yaw = None if task.goal.kind == "region" else geo.nearest_yaw(box, float(pose[2]))
    return np.array([x, y, pose[2] if yaw is None else yaw])


def mean_flow(points_obj: np.ndarray, pose: np.ndarray, goal: np.ndarray) -> float:
    """HACMan's flow: the mean distance between the points at `pose` and at `goal`."""
    here = se2.transform_points(pose, points_obj)
    there = se2.transform_points(goal, points_obj)
    return float(np.mean(np.linalg.norm(there - here, axis=-1)))


@dataclass(frozen=True)
class PushRequest:
    """One push to simulate: the obstacles it runs among, the object's pose and the push."""

    layout: Layout
    pose: np.ndarray
    u: np.ndarray


class LayoutWorlds:
    """In-process MuJoCo worlds, one per obstacle layout met recently (building one is ~8 ms; a
    training episode keeps its layout for up to `max_pushes` pushes)."""

    def __init__(self, task: Task, sim_config: Any = None, obj: Any = None, keep: int = 4):
        self.task, self.sim_config, self.obj, self.keep = task, sim_config, obj, keep
        self._worlds: dict[Layout, SimulatorWorld] = {}

    def push(self, req: PushRequest) -> PushResult:
        world = self._worlds.pop(req.layout, None)
        if world is None:
            world = SimulatorWorld(with_obstacles(self.task, req.layout), self.sim_config, self.obj)
            while len(self._worlds) >= self.keep:
                self._worlds.pop(next(iter(self._worlds)))
        self._worlds[req.layout] = world  # most recent last
        return world.push(req.pose, req.u)


class PushTaskEnv(gym.Env):
    """One of our planning tasks as an episodic RL problem (see the module docstring)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, task: Task, problems: np.ndarray | None = None, scene: TrainingScene | None = None,
                 max_pushes: int = 10, points_per_side: int = 9, worlds: LayoutWorlds | None = None,
                 sim_config: Any = None) -> None:
        self.task = task
        self.problems = np.zeros((0, 3)) if problems is None else np.asarray(problems, dtype=np.float64).reshape(-1, 3)
        self.scene = scene or TrainingScene()
        self.max_pushes = max_pushes
        self.grid = ContactGrid((task.size_xy[0], task.size_xy[1]), points_per_side)
        self.points_obj, _ = self.grid.points()
        self.fixed = layout_of(task.cfg.obstacles)
        self.n_obstacles = len(self.fixed)
        self.worlds = worlds if worlds is not None else LayoutWorlds(task, sim_config)
        b = push_mod.DEFAULT_BOUNDS
        self._low = np.array([0.0, -b.offset_max, 0.0])
        self._high = np.array([float(push_mod.N_SIDES), b.offset_max, b.distance_max])
        self.action_space = gym.spaces.Box(self._low, self._high, dtype=np.float64)
        # every pose observed is valid (a failed push leaves the pose before it): its centre on the table
        hx, hy = task.table_half
        pose_lo, pose_hi = [-hx, -hy, -math.pi], [hx, hy, math.pi]
        self.observation_space = gym.spaces.Box(np.array(pose_lo * 2 + [-hx, -hy, 0.0] * self.n_obstacles),
                                                np.array(pose_hi * 2 + [hx, hy, 1.0] * self.n_obstacles),
                                                dtype=np.float64)
        self.layout: Layout = self.fixed
        self.layout_task = task
        self.pose = np.zeros(3)
        self.pushes = 0

    # ---- episodes ------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        problem = (options or {}).get("problem")
        if problem is not None:
            if not 0 <= int(problem) < len(self.problems):
                raise ValueError(f"problem {problem} is not one of the env's {len(self.problems)} problems")
            self.layout, self.layout_task = self.fixed, self.task
            self.pose = self.problems[int(problem)].copy()
        else:
            self.layout = self._draw_layout()
            self.layout_task = with_obstacles(self.task, self.layout)
            self.pose = self.layout_task.problems(1, int(self.np_random.integers(2**62)))[0]
        self.pushes = 0
        return self._obs(), {"success": bool(self.task.in_goal(self.pose))}

    def _draw_layout(self) -> Layout:
        s, rng = self.scene, self.np_random
        for _ in range(1000):
            centres = np.stack([rng.uniform(*s.obstacle_x, self.n_obstacles),
                                rng.uniform(*s.obstacle_y, self.n_obstacles)], axis=-1)
            radii = np.array([o[2] for o in self.fixed])
            apart = all(math.dist(centres[i], centres[j]) >= radii[i] + radii[j] + s.gap
                        for i in range(self.n_obstacles) for j in range(i))
            if apart:
                return tuple((float(c[0]), float(c[1]), o[2], o[3]) for c, o in zip(centres, self.fixed))
        raise ValueError(f"no {self.n_obstacles} obstacles fit {s.gap} m apart in the training scene {s.model_dump()}")

    def _obs(self) -> np.ndarray:
        obstacles = [v for x, y, r, _ in self.layout for v in (x, y, r)]
        return np.concatenate([self.pose, goal_pose(self.task, self.pose), obstacles]).astype(np.float64)

    # ---- one push --------------------------------------------------------------------------
    def request(self, action: np.ndarray) -> PushRequest:
        """The push `action` asks for, from where the object is, among this episode's obstacles."""
        u = push_mod.from_continuous(np.clip(np.asarray(action, dtype=np.float64), self._low, self._high))
        return PushRequest(self.layout, self.pose.copy(), u)

    def advance(self, out: PushResult) -> tuple[np.ndarray, float, bool, bool, dict]:
        """The step's result from the push's outcome (from any world that ran `request`'s push)."""
        before = mean_flow(self.points_obj, self.pose, goal_pose(self.task, self.pose))
        self.pushes += 1
        failure = invalid_reason(self.layout_task, out)
        end = np.asarray(out.end_pose, dtype=np.float64)
        success = False
        if not failure:  # a pose execution accepts is a replanning start (`Task.refusal`)
            self.pose = end.copy()
            success = bool(self.task.in_goal(self.pose))
        if failure:
            reward = -before * (self.max_pushes - self.pushes + 1)
        else:
            reward = -mean_flow(self.points_obj, self.pose, goal_pose(self.task, self.pose))
        terminated = success or bool(failure)
        truncated = not terminated and self.pushes >= self.max_pushes
        if truncated:
            failure = Failure.PUSH_BUDGET  # what the closed loop records; for learning, a cut episode
        info = {"success": success, "failure": str(failure), "pushes": self.pushes}
        return self._obs(), float(reward), terminated, truncated, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        return self.advance(self.worlds.push(self.request(action)))

    # ---- checkpoints: the episode in progress, without the simulators ------------------------
    def episode_state(self) -> dict[str, Any]:
        return {"layout": self.layout, "pose": self.pose.copy(), "pushes": self.pushes,
                "rng": self.np_random.bit_generator.state}

    def restore_episode(self, state: dict[str, Any]) -> None:
        self.layout = tuple((float(x), float(y), float(r), float(h)) for x, y, r, h in state["layout"])
        self.layout_task = self.task if self.layout == self.fixed else with_obstacles(self.task, self.layout)
        self.pose = np.asarray(state["pose"], dtype=np.float64).copy()
        self.pushes = int(state["pushes"])
        self.np_random.bit_generator.state = state["rng"]
