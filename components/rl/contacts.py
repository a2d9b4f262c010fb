"""HACMan's candidate contact locations, in our push skill: a fixed grid of (side, offset) points
on the object's footprint.

HACMan picks a contact point among a few hundred points of the object's observed point cloud
and regresses the motion there. Our push skill only ever touches one of the four faces of the
footprint at an offset in [-offset_max, offset_max] of the face length, so every point a push
can start from is a (side, offset) pair: the candidate points are that set, sampled evenly on
each face. A point is then a push but for its distance, and the actor map regresses exactly
that distance. Point index i is (side i // per_side, offset number i % per_side), so the
mapping is exact in both directions (no nearest-point search as on a real point cloud).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from components import push as push_mod


@dataclass(frozen=True)
class ContactGrid:
    """`per_side` evenly spaced offsets on each of the four faces of a footprint `size_xy`."""

    size_xy: tuple[float, float]
    per_side: int = 9
    bounds: push_mod.PushBounds = push_mod.DEFAULT_BOUNDS

    def __post_init__(self) -> None:
        if self.per_side < 1:
            raise ValueError(f"a contact grid needs at least one point per side, got {self.per_side}")

    @property
    def n_points(self) -> int:
        return push_mod.N_SIDES * self.per_side

    @property
    def offsets(self) -> np.ndarray:
        """The offsets of one face, lowest first (a single point sits at the face's middle)."""
        if self.per_side == 1:
            return np.zeros(1)
        return np.linspace(-self.bounds.offset_max, self.bounds.offset_max, self.per_side)

    def side_offset(self, index: np.ndarray | int) -> tuple[np.ndarray, np.ndarray]:
        """(side, offset) of point indices; an index outside the grid is a ValueError."""
        i = np.asarray(index)
        if np.any((i < 0) | (i >= self.n_points)):
            raise ValueError(f"contact point index must be in [0, {self.n_points}), got {i.tolist()}")
        return (i // self.per_side).astype(np.float64), self.offsets[i % self.per_side]

    def index(self, side: np.ndarray | int, offset: np.ndarray | float) -> np.ndarray:
        """The grid point of each (side, offset): its side and the nearest offset of the grid."""
        s = np.asarray(side, dtype=np.int64)
        if np.any((s < 0) | (s >= push_mod.N_SIDES)):
            raise ValueError(f"side must be in 0..{push_mod.N_SIDES - 1}, got {s.tolist()}")
        j = np.abs(np.asarray(offset, dtype=np.float64)[..., None] - self.offsets).argmin(axis=-1)
        return s * self.per_side + j

    def pushes(self, index: np.ndarray | int, distance: np.ndarray | float) -> np.ndarray:
        """Pushes (..., 3) = (side, offset, distance) at the given points."""
        side, offset = self.side_offset(index)
        d = np.broadcast_to(np.asarray(distance, dtype=np.float64), np.shape(side))
        return np.stack([side, offset, d], axis=-1)

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """Every point's position and outward face normal (n_points, 2) each, in the object frame:
        the contact point `components.push` places the pusher at."""
        side, offset = self.side_offset(np.arange(self.n_points))
        u = np.stack([side, offset, np.zeros_like(side)], axis=-1)
        normal, _, _, _ = push_mod.face_frame(side, self.size_xy)
        return push_mod.contact_point(u, self.size_xy), normal
