"""HACMan's agent: choosing a contact point from the critic map and a motion from the actor
map, and its TD3 variant (Zhou et al., CoRL 2023), for the planar push.

The hybrid action is (point index, motion). TD3's pieces apply per point: the target's motion
at every point of the next state comes from the target actor with clipped Gaussian smoothing
noise, the twin target critics' minimum gives every point's value, and since the next point is
chosen by a softmax over the critic map, the next state's value is that softmax's expectation
(temperature `temperature`), not a max. The actor maximizes the same softmax-weighted Q of its
motions over the points, and is updated (with the targets, by Polyak averaging from
Stable-Baselines3) only every few critic updates. The critic's target is clamped to
[q_min, q_max], as HACMan's bin-environment run did.

Acting: exploring, a point is drawn from the softmax of the critic map (or uniformly with
probability `egreedy`); evaluating, the argmax. The motion is the actor's at that point, with
no added noise (HACMan's runs set no TD3 action noise: the point's softmax explores).

Replay actions are stored as (point index, motion in [-1, 1]).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.utils import polyak_update

from components.rl.config import HACManConfig
from components.rl.contacts import ContactGrid
from components.rl.network import ActorMap, CriticMap, PointFeatures


class HACMan:
    """The actor and critic maps, their targets and optimizers, and the update counter."""

    def __init__(self, grid: ContactGrid, table_half: tuple[float, float], cfg: HACManConfig, seed: int = 0) -> None:
        self.cfg, self.grid = cfg, grid
        torch.manual_seed(seed)
        features = PointFeatures(grid, table_half)  # parameter-free: shared by the four networks
        self.actor = ActorMap(features, cfg.encoder, cfg.hidden)
        self.critic = CriticMap(features, cfg.encoder, cfg.hidden)
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        for net in (self.actor_target, self.critic_target):
            net.requires_grad_(False)
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=cfg.learning_rate)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=cfg.learning_rate)
        self.updates = 0

    # ---- acting ----------------------------------------------------------------------------
    @torch.no_grad()
    def maps(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The critic map (B, P) (the first critic, as HACMan ranks points) and the actor map (B, P)."""
        o = torch.as_tensor(np.asarray(obs), dtype=torch.float32).reshape(len(obs), -1)
        motion = self.actor(o)
        q1 = self.critic.first(o, motion)
        return q1.numpy().astype(np.float64), motion.numpy().astype(np.float64)

    def act(self, obs: np.ndarray, rng: np.random.Generator, explore: bool) -> np.ndarray:
        """Replay actions (B, 2) = (point index, motion) for observations (B, D)."""
        q, motion = self.maps(obs)
        if explore:
            z = (q - q.max(axis=1, keepdims=True)) / self.cfg.temperature
            p = np.exp(z) / np.exp(z).sum(axis=1, keepdims=True)
            index = np.array([rng.choice(len(row), p=row) for row in p])
            uniform = rng.random(len(q)) < self.cfg.egreedy
            index[uniform] = rng.integers(self.grid.n_points, size=int(uniform.sum()))
        else:
            index = q.argmax(axis=1)
        chosen = motion[np.arange(len(q)), index]
        if explore and self.cfg.motion_noise > 0:
            chosen = np.clip(chosen + rng.normal(0.0, self.cfg.motion_noise, len(chosen)), -1.0, 1.0)
        return np.stack([index.astype(np.float64), chosen], axis=-1)

    def random_act(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform points and motions: the interactions before learning starts."""
        return np.stack([rng.integers(self.grid.n_points, size=n).astype(np.float64), rng.uniform(-1, 1, n)], axis=-1)

    # ---- learning --------------------------------------------------------------------------
    def _targets(self, data: ReplayBufferSamples) -> torch.Tensor:
        cfg = self.cfg
        with torch.no_grad():
            motion = self.actor_target(data.next_observations)
            noise = (torch.randn_like(motion) * cfg.target_noise).clamp(-cfg.target_noise_clip, cfg.target_noise_clip)
            q1, q2 = self.critic_target(data.next_observations, (motion + noise).clamp(-1.0, 1.0))
            q = torch.minimum(q1, q2).clamp(cfg.q_min, cfg.q_max)
            value = (torch.softmax(q / cfg.temperature, dim=1) * q).sum(dim=1)
            y = data.rewards.reshape(-1) + (1.0 - data.dones.reshape(-1)) * cfg.gamma * value
            return y.clamp(cfg.q_min, cfg.q_max).to(torch.float32)

    def td_error(self, data: ReplayBufferSamples) -> float:
        """The critics' mean squared TD error on a batch (both critics' losses, summed)."""
        with torch.no_grad():
            y = self._targets(data)
            q1, q2 = self.critic.at(data.observations, data.actions[:, 0], data.actions[:, 1])
            return float(F.mse_loss(q1, y) + F.mse_loss(q2, y))

    def update(self, data: ReplayBufferSamples) -> dict[str, float]:
        """One gradient step of the critics; of the actor and the targets every few steps."""
        cfg = self.cfg
        y = self._targets(data)
        q1, q2 = self.critic.at(data.observations, data.actions[:, 0], data.actions[:, 1])
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self.critic_optimizer.zero_grad()
        critic_loss.backward()
        self.critic_optimizer.step()
        self.updates += 1
        out = {"critic_loss": float(critic_loss.detach())}
        if self.updates % cfg.actor_update_interval == 0:
            q = self.critic.first(data.observations, self.actor(data.observations))
            actor_loss = -(torch.softmax(q / cfg.temperature, dim=1) * q).sum(dim=1).mean()
            self.actor_optimizer.zero_grad()
            actor_loss.backward()
            self.actor_optimizer.step()
            out["actor_loss"] = float(actor_loss.detach())
        if self.updates % cfg.target_update_interval == 0:
            polyak_update(self.critic.parameters(), self.critic_target.parameters(), cfg.tau)
            polyak_update(self.actor.parameters(), self.actor_target.parameters(), cfg.tau)
        return out

    # ---- checkpoints -----------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_optimizer": self.actor_optimizer.state_dict(),
                "critic_optimizer": self.critic_optimizer.state_dict(), "updates": self.updates}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in ("actor", "critic", "actor_target", "critic_target", "actor_optimizer", "critic_optimizer"):
            getattr(self, name).load_state_dict(state[name])
        self.updates = int(state["updates"])
