"""Geometry of the work scene shared by the simulator and the planner: the table and the
cylinder obstacles on it. Pure data, no MuJoCo, so the planner can use it without a simulator.

Table frame (the world frame of every pose in this project): origin at the centre of the table
top, x along the table's long side, y along its short side, z up; the table top is at z = 0.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from components.config import StrictModel

Positive = Annotated[float, Field(gt=0)]


class TableConfig(StrictModel):
    """A finite table top: objects past its edges hang over and can fall off."""

    size: tuple[Positive, Positive] = (1.52, 0.80)  # extent along x, along y (m)
    thickness: Positive = 0.05

    def contains(self, xy: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether points (..., 2) lie on the table top, at least `margin` inside its edges."""
        hx, hy = self.size[0] / 2 - margin, self.size[1] / 2 - margin
        xy = np.asarray(xy)
        return (np.abs(xy[..., 0]) <= hx) & (np.abs(xy[..., 1]) <= hy)


class ObstacleConfig(StrictModel):
    """A fixed upright cylinder standing on the table."""

    x: float
    y: float
    radius: Positive = 0.04
    height: Positive = 0.1
