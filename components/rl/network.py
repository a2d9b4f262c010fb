"""HACMan's two maps over the candidate contact points: the critic map (a Q value per point and
motion) and the actor map (a motion per point), for the planar push.

Per-point features (`point_features`), HACMan's inputs moved to the plane: each contact point's
position in the table frame and relative to the object's centre, its goal flow (where the point
would be at the goal pose, minus where it is: HACMan's "flow" preprocessing), the face's outward
normal, and a type. The scene enters as more points, as HACMan's background cloud does, with a
zero flow: each obstacle's centre (with its radius as a feature) and the point of each table
edge nearest the object (with the edge's outward normal). HACMan runs a PointNet++ segmentation
network over ~800 points; on ~40 points of a planar scene a PointNet does the same job (every
point's own encoding joined with one pooled over the whole scene), so that is what both maps
use, each with its own encoder (HACMan shares none between actor and critic).

The actor's output is one motion parameter per point, the push distance, in [-1, 1] (tanh,
as TD3 expects), mapped to [0, distance_max] by `distance_of`.
"""

from __future__ import annotations

from typing import Any

import torch
from torch import nn

from components import push as push_mod
from components.rl.contacts import ContactGrid

N_FEATURES = 12  # position (2), relative to the object (2), flow (2), normal (2), type (3), radius (1)


def _rotate(c: torch.Tensor, s: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Vectors v (..., P, 2) turned by angles of cos c, sin s (...)."""
    c, s = c[..., None], s[..., None]
    return torch.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], dim=-1)


class PointFeatures(nn.Module):
    """Observations (B, 6 + 3M) of `components.rl.env.PushTaskEnv` -> point features
    (B, P + M + 4, N_FEATURES): the P contact points first, then the M obstacles, then the 4 edges."""

    points: torch.Tensor
    normals: torch.Tensor

    def __init__(self, grid: ContactGrid, table_half: tuple[float, float]) -> None:
        super().__init__()
        points, normals = grid.points()
        self.register_buffer("points", torch.as_tensor(points, dtype=torch.float32))
        self.register_buffer("normals", torch.as_tensor(normals, dtype=torch.float32))
        self.table_half = (float(table_half[0]), float(table_half[1]))
        self.n_points = grid.n_points

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        obs = obs.to(torch.float32)
        batch = obs.shape[0]
        pose, goal = obs[:, 0:3], obs[:, 3:6]
        obstacles = obs[:, 6:].reshape(batch, -1, 3)
        centre = pose[:, None, :2]
        c, s = torch.cos(pose[:, 2]), torch.sin(pose[:, 2])
        here = centre + _rotate(c, s, self.points.expand(batch, -1, -1))
        there = goal[:, None, :2] + _rotate(torch.cos(goal[:, 2]), torch.sin(goal[:, 2]),
                                            self.points.expand(batch, -1, -1))
        normal = _rotate(c, s, self.normals.expand(batch, -1, -1))

        def rows(pos: torch.Tensor, flow: torch.Tensor, nrm: torch.Tensor, kind: int, radius: torch.Tensor) -> torch.Tensor:
            onehot = torch.zeros(*pos.shape[:2], 3, dtype=pos.dtype, device=pos.device)
            onehot[..., kind] = 1.0
            return torch.cat([pos, pos - centre, flow, nrm, onehot, radius[..., None]], dim=-1)

        zeros = torch.zeros_like
        parts = [rows(here, there - here, normal, 0, zeros(here[..., 0]))]
        if obstacles.shape[1]:
            pos = obstacles[..., :2]
            parts.append(rows(pos, zeros(pos), zeros(pos), 1, obstacles[..., 2]))
        hx, hy = self.table_half
        x, y = pose[:, 0], pose[:, 1]
        one = torch.ones_like(x)
        edges = torch.stack([torch.stack([hx * one, y], -1), torch.stack([-hx * one, y], -1),
                             torch.stack([x, hy * one], -1), torch.stack([x, -hy * one], -1)], dim=1)
        outward = torch.tensor([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]], device=obs.device).expand(batch, -1, -1)
        parts.append(rows(edges, zeros(edges), outward, 2, zeros(edges[..., 0])))
        return torch.cat(parts, dim=1)


def mlp(sizes: list[int], out: int, final: nn.Module | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        layers += [nn.Linear(a, b), nn.ReLU()]
    layers.append(nn.Linear(sizes[-1], out))
    if final is not None:
        layers.append(final)
    return nn.Sequential(*layers)


class PointNetEncoder(nn.Module):
    """Each contact point's encoding joined with the max over every point of the scene."""

    def __init__(self, features: PointFeatures, widths: list[int]) -> None:
        super().__init__()
        self.features = features
        self.local = mlp([N_FEATURES, *widths[:-1]], widths[-1])
        self.width = 2 * widths[-1]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.local(self.features(obs)))
        pooled = h.max(dim=1, keepdim=True).values.expand(-1, self.features.n_points, -1)
        return torch.cat([h[:, : self.features.n_points], pooled], dim=-1)  # (B, P, width)


class ActorMap(nn.Module):
    """A motion (push distance, in [-1, 1]) per contact point: (B, P)."""

    def __init__(self, features: PointFeatures, encoder: list[int], hidden: list[int]) -> None:
        super().__init__()
        self.encoder = PointNetEncoder(features, encoder)
        self.head = mlp([self.encoder.width, *hidden], 1, nn.Tanh())

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(obs)).squeeze(-1)


class CriticMap(nn.Module):
    """Twin Q values (B, P) each, of every contact point with the motion given at it (B, P)."""

    def __init__(self, features: PointFeatures, encoder: list[int], hidden: list[int]) -> None:
        super().__init__()
        self.encoder = PointNetEncoder(features, encoder)
        self.q1 = mlp([self.encoder.width + 1, *hidden], 1)
        self.q2 = mlp([self.encoder.width + 1, *hidden], 1)

    def forward(self, obs: torch.Tensor, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([self.encoder(obs), motion[..., None].to(torch.float32)], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)

    def first(self, obs: torch.Tensor, motion: torch.Tensor) -> torch.Tensor:
        """The first critic's map (B, P) alone: what the actor maximizes and the points are ranked by."""
        x = torch.cat([self.encoder(obs), motion[..., None].to(torch.float32)], dim=-1)
        return self.q1(x).squeeze(-1)

    def at(self, obs: torch.Tensor, index: torch.Tensor, motion: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Twin Q values (B,) of one point per observation (index (B,)) with its motion (B,)."""
        h = self.encoder(obs)
        h = h[torch.arange(h.shape[0], device=h.device), index.long()]
        x = torch.cat([h, motion[:, None].to(torch.float32)], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


def distance_of(motion: Any, bounds: push_mod.PushBounds = push_mod.DEFAULT_BOUNDS) -> Any:
    """The actor's motion in [-1, 1] as a push distance in [0, distance_max]."""
    return (motion + 1.0) * (bounds.distance_max / 2)
