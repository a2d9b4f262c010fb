"""HACMan's settings (`configs/rl/hacman.yaml`): the values of HACMan's public code where they
apply to a planar push, and the few that had to be chosen for it (each says why).

Validated when loaded, like every config of the project; `--set KEY=VALUE` changes any of them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field, model_validator

from components.config import CONFIG_ROOT, StrictModel, load

Positive = Annotated[float, Field(gt=0)]
PositiveInt = Annotated[int, Field(ge=1)]
Unit = Annotated[float, Field(ge=0, le=1)]

RL_CONFIG = CONFIG_ROOT / "rl" / "hacman.yaml"


class TrainingScene(StrictModel):
    """Where the task's obstacles are drawn in training (the paper: randomized in training,
    the planning problems' fixed placements in evaluation). Each obstacle keeps its radius and
    height; its centre is uniform in this box, at least `gap` from the other obstacles."""

    obstacle_x: tuple[float, float] = (0.3, 0.6)
    obstacle_y: tuple[float, float] = (-0.3, 0.3)
    gap: Annotated[float, Field(ge=0)] = 0.02

    @model_validator(mode="after")
    def _ordered(self) -> TrainingScene:
        for name in ("obstacle_x", "obstacle_y"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"scene.{name} = ({lo}, {hi}): the lower limit exceeds the upper")
        return self


class HACManConfig(StrictModel):
    # --- the action map: HACMan's candidate points are ours (side, offset) grid (components.rl.contacts)
    points_per_side: PositiveInt = 9
    # --- HACMan's TD3 variant (their defaults: batch 64, lr 1e-4, gamma 0.99, actor and target
    # updates every 4 gradient steps, SB3's tau 0.005, target noise 0.2 clipped at 0.5)
    batch_size: PositiveInt = 64
    learning_rate: Positive = 1e-4
    gamma: Unit = 0.99
    tau: Unit = 0.005
    actor_update_interval: PositiveInt = 4
    target_update_interval: PositiveInt = 4
    target_noise: Annotated[float, Field(ge=0)] = 0.2
    target_noise_clip: Annotated[float, Field(ge=0)] = 0.5
    # HACMan: 40 gradient steps per step of 20 parallel environments
    updates_per_interaction: Annotated[float, Field(gt=0)] = 2.0
    # softmax temperature over the critic map, when exploring and in the target's expectation
    # (HACMan's location_model_temperature 0.1, used for both), and its epsilon-greedy share
    temperature: Positive = 0.1
    egreedy: Unit = 0.1
    # Gaussian noise on the explored motion (TD3's own exploration, in the actor's [-1, 1] units),
    # which HACMan's runs did not set: our motion has a do-nothing end (distance 0) that random
    # pushes make look best at first, and without noise the actor settles there before the
    # critic tells good pushes from bad, after which exploration never shows it otherwise
    motion_noise: Annotated[float, Field(ge=0)] = 0.1
    # interactions with uniformly random points and motions before learning starts (HACMan: 10,000)
    learning_starts: Annotated[int, Field(ge=0)] = 10_000
    # the critic's target clamped to [q_min, q_max] (HACMan's bin-environment run: -20, 0;
    # every reward here is <= 0)
    q_min: float = -20.0
    q_max: float = 0.0
    # networks: a per-point encoder, pooled over all points, then HACMan's [128, 128, 128] heads
    encoder: list[PositiveInt] = Field(default_factory=lambda: [64, 128])
    hidden: list[PositiveInt] = Field(default_factory=lambda: [128, 128, 128])
    buffer_size: PositiveInt = 100_000
    # --- episodes and evaluation
    max_pushes: PositiveInt = 10  # HACMan's episode length and the paper's closed-loop horizon
    eval_every: PositiveInt = 5_000  # interactions between evaluations (also one before any training)
    eval_problems: PositiveInt = 100  # the planning problems' count (paper: 100 a task)
    problem_seed: Annotated[int, Field(ge=0)] = 0  # the planning problems' seed (repetition 0)
    checkpoint_every: PositiveInt = 1_000  # interactions between checkpoints
    envs: PositiveInt = 2  # parallel training episodes (one per simulator worker)
    scene: TrainingScene = Field(default_factory=TrainingScene)

    @model_validator(mode="after")
    def _consistent(self) -> HACManConfig:
        if self.q_min >= self.q_max:
            raise ValueError(f"q_min {self.q_min} must be below q_max {self.q_max}")
        for name in ("eval_every", "checkpoint_every"):
            if getattr(self, name) % self.envs:
                raise ValueError(f"{name} = {getattr(self, name)} must be a multiple of envs = {self.envs} "
                                 "(interactions advance by one per environment)")
        return self


def load_hacman_config(overrides: list[str] | tuple[str, ...] = (), path: Path = RL_CONFIG) -> HACManConfig:
    """HACMan's settings from the YAML, with `KEY=VALUE` overrides (a ConfigError names a bad one)."""
    return load(HACManConfig, path, overrides)
