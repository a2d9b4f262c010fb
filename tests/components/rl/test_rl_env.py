"""The pusher tasks as a gymnasium env: gymnasium's own checker, the closed loop's verdicts,
HACMan's reward, obstacles randomized in training and fixed (the planning problems') in evaluation."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from components.planning import geometry as geo
from components.planning.tasks import load_task
from components.rl.config import TrainingScene
from components.rl.env import PushTaskEnv, goal_pose, layout_of, mean_flow


@pytest.mark.parametrize("name", ["push_to_region", "push_to_edge"])
def test_gymnasium_env_checker_passes(name: str) -> None:
    task = load_task(name)
    env = PushTaskEnv(task, problems=task.problems(3, 0))
    check_env(env, skip_render_check=True)  # raises on any violation of the gymnasium API


def test_evaluation_episodes_are_the_planning_problems_and_training_draws_obstacles() -> None:
    task = load_task("push_to_edge")
    problems = task.problems(4, 0)
    scene = TrainingScene()
    env = PushTaskEnv(task, problems=problems, scene=scene)
    for i in range(4):
        obs, _ = env.reset(options={"problem": i})
        np.testing.assert_array_equal(obs[:3], problems[i])
        assert env.layout == layout_of(task.cfg.obstacles)
    env.reset(seed=3)
    layouts = []
    for _ in range(5):
        obs, _ = env.reset()
        xy = obs[6:].reshape(-1, 3)
        assert len(xy) == len(task.cfg.obstacles)
        assert ((xy[:, 0] >= scene.obstacle_x[0]) & (xy[:, 0] <= scene.obstacle_x[1])).all()
        assert ((xy[:, 1] >= scene.obstacle_y[0]) & (xy[:, 1] <= scene.obstacle_y[1])).all()
        np.testing.assert_array_equal(xy[:, 2], [o.radius for o in task.cfg.obstacles])
        # the start is one the task would draw among these obstacles
        assert geo.valid(obs[:3], task.size_xy, task.table_half, xy, task.cfg.obstacle_margin, task.contained)
        layouts.append(env.layout)
    assert len(set(layouts)) == 5


def test_a_push_ends_an_episode_like_the_planners_closed_loop() -> None:
    region = load_task("push_to_region")
    env = PushTaskEnv(region, problems=np.array([[0.12, 0.0, 0.0]]))
    env.reset(options={"problem": 0})
    _, reward, terminated, truncated, info = env.step(np.array([0.0, 0.0, 0.1]))  # +x face, pushed 0.1 m to -x
    assert info["success"] and terminated and not truncated
    assert region.in_goal(env.pose)
    assert reward == pytest.approx(-mean_flow(env.points_obj, env.pose, goal_pose(region, env.pose)))

    edge = load_task("push_to_edge")
    env = PushTaskEnv(edge, problems=np.array([[0.6, 0.25, 0.0], [0.3, 0.1, 0.0]]), max_pushes=10)
    env.reset(options={"problem": 0})
    before = mean_flow(env.points_obj, env.pose, goal_pose(edge, env.pose))
    _, reward, terminated, _, info = env.step(np.array([2.0, 0.0, 0.3]))  # 0.3 m towards +x from 0.16 m short
    assert terminated and not info["success"] and info["failure"] == "fell_off"
    assert reward == pytest.approx(-before * 10)  # as if it had stayed put for the whole episode
    np.testing.assert_array_equal(env.pose, [0.6, 0.25, 0.0])  # a failed push leaves the last valid pose
    env.reset(options={"problem": 1})
    _, _, terminated, _, info = env.step(np.array([2.0, 0.0, 0.2]))  # into the obstacle at (0.45, 0.1)
    assert terminated and info["failure"] == "hit_obstacle"


def test_an_episode_is_cut_after_max_pushes_as_the_push_budget() -> None:
    task = load_task("push_to_region")
    env = PushTaskEnv(task, problems=np.array([[-0.2, 0.15, 0.5]]), max_pushes=2)
    env.reset(options={"problem": 0})
    _, _, terminated, truncated, _ = env.step(np.array([1.0, 0.0, 0.0]))  # no push at all
    assert not terminated and not truncated
    _, _, terminated, truncated, info = env.step(np.array([1.0, 0.0, 0.0]))
    assert truncated and not terminated and info["failure"] == "push_budget"


def test_the_flow_points_to_the_planning_target_at_the_yaw_success_needs() -> None:
    region, edge = load_task("push_to_region"), load_task("push_to_edge")
    g = goal_pose(region, np.array([0.3, -0.1, 1.0]))
    box = region.target_box
    assert box is not None
    np.testing.assert_allclose(g, [box.centre[0] + box.half[0], box.centre[1] - box.half[1], 1.0])  # any yaw
    g = goal_pose(edge, np.array([0.1, 0.0, 1.2]))
    assert edge.in_goal(g) and g[2] == pytest.approx(np.pi / 2)  # the long side over the edge
