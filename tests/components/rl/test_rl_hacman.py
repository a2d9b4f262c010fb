"""HACMan's learning: a TD3 update lowers the TD error on its batch, and a short training beats
random pushes on the same problems (a goal one short push away)."""

from __future__ import annotations

import numpy as np
import torch

from components.planning.tasks import load_task
from components.rl.config import load_hacman_config
from components.rl.env import PushTaskEnv
from components.rl.training import LocalExecutor, Trainer

SMALL = ["hidden=[64,64]", "encoder=[32,64]", "batch_size=32", "eval_problems=2"]


def test_one_update_lowers_the_td_error_on_a_fixed_batch() -> None:
    task = load_task("push_to_region")
    cfg = load_hacman_config([*SMALL, "learning_starts=100"])
    trainer = Trainer(task, cfg, 0, LocalExecutor(task), None)
    trainer.run(20)  # random pushes into the buffer
    batch = trainer.buffer.sample(32)

    def td() -> float:
        torch.manual_seed(1)  # the same target-smoothing noise each time
        return trainer.agent.td_error(batch)

    before = td()
    torch.manual_seed(1)
    trainer.agent.update(batch)
    assert td() < before
    assert trainer.agent.updates == 1


def test_a_short_training_beats_random_pushes_on_the_same_problems() -> None:
    # the goal one push away: starts 0.1-0.14 m to the +x side of the region, about aligned
    task = load_task("push_to_region", ["starts.x=[0.15,0.19]", "starts.y=[-0.02,0.02]", "starts.yaw=[-0.2,0.2]"])
    cfg = load_hacman_config([*SMALL, "eval_problems=30", "learning_starts=100", "eval_every=600",
                              "checkpoint_every=600", "max_pushes=1", "updates_per_interaction=1",
                              "learning_rate=3e-4", "gamma=0"])
    trainer = Trainer(task, cfg, 0, LocalExecutor(task), None)
    curve = trainer.run(600)
    env = PushTaskEnv(task, trainer.problems, max_pushes=1)
    env.action_space.seed(0)
    random = []
    for i in range(len(trainer.problems)):
        env.reset(options={"problem": i})
        random.append(env.step(env.action_space.sample())[4]["success"])
    assert [p.interactions for p in curve] == [0, 600]
    assert curve[-1].success >= float(np.mean(random)) + 0.25, (curve[-1], np.mean(random))
