"""The push skill u = (side, offset, distance), exactly as DESIGN.md defines it.

side ∈ {0,1,2,3}: the face whose outward normal in the object frame points at side·π/2.
offset ∈ [−0.4, 0.4]: contact position along the face, as a fraction of the face length,
    measured along t = (−sin(side·π/2), cos(side·π/2)).
distance ∈ [0, 0.3] m: pusher travel after contact over τ = 2 s with the sinusoidal profile.

Everything here is the single source of truth for that geometry: the simulator, the
analytical model and the planner all place the pusher through these functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from components.errors import UserError

N_SIDES = 4
PUSH_DURATION = 2.0  # τ, seconds


# a push that travels farther than this after contact crosses any table a task here is set on: a larger
# bound (a typo, 1e300) can only be a mistake, and it would make sampled pushes leave the table
MAX_PUSH_DISTANCE = 1.0


@dataclass(frozen=True)
class PushBounds:
    """Limits of the push parameters; the defaults are the paper's."""

    offset_max: float = 0.4
    distance_max: float = 0.3

    def __post_init__(self) -> None:
        if not (0.0 < self.offset_max < 0.5):
            raise ValueError(f"offset_max must be in (0, 0.5) so contact stays on the face, got {self.offset_max}")
        if not (0.0 < self.distance_max <= MAX_PUSH_DISTANCE):
            raise ValueError(f"distance_max must be a distance in metres in (0, {MAX_PUSH_DISTANCE}], got {self.distance_max}")


DEFAULT_BOUNDS = PushBounds()


class InvalidPushError(UserError):
    """A push outside the parameterization; the message names the push and the field."""


def validate(u: Any, bounds: PushBounds = DEFAULT_BOUNDS) -> np.ndarray:
    """Return pushes as a float64 array (N, 3), or raise naming the first bad push.

    Accepts one push (3,) or many (N, 3); side must be an integer value in {0,1,2,3}.
    """
    arr = np.asarray(u.detach().cpu().numpy() if isinstance(u, torch.Tensor) else u, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidPushError(f"pushes must have shape (N, 3) as (side, offset, distance), got {arr.shape}")
    checks = [
        (~np.isfinite(arr).all(axis=1), "contains NaN or infinity"),
        (~np.isin(arr[:, 0], np.arange(N_SIDES)), "side must be one of 0, 1, 2, 3"),
        (np.abs(arr[:, 1]) > bounds.offset_max, f"offset must be in [−{bounds.offset_max}, {bounds.offset_max}]"),
        ((arr[:, 2] < 0) | (arr[:, 2] > bounds.distance_max), f"distance must be in [0, {bounds.distance_max}] m"),
    ]
    for bad, why in checks:
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidPushError(f"push {i} = {tuple(arr[i].tolist())}: {why}")
    return arr


def sample(n: int, rng: np.random.Generator | int, bounds: PushBounds = DEFAULT_BOUNDS) -> np.ndarray:
    """n pushes uniform over the bounds: side uniform over the 4 faces, offset and distance uniform."""
    if n < 0:
        raise ValueError(f"number of pushes must be ≥ 0, got {n}")
    rng = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    side = rng.integers(0, N_SIDES, size=n).astype(np.float64)
    offset = rng.uniform(-bounds.offset_max, bounds.offset_max, size=n)
    distance = rng.uniform(0.0, bounds.distance_max, size=n)
    return np.stack([side, offset, distance], axis=1)


def from_continuous(u: Any) -> Any:
    """Map a planner control with side sampled continuously in [0, 4) to a canonical push."""
    lib = torch if isinstance(u, torch.Tensor) else np
    side = lib.clip(lib.floor(u[..., 0]), 0, N_SIDES - 1)
    return lib.stack([side, u[..., 1], u[..., 2]], -1) if lib is torch else np.stack([side, u[..., 1], u[..., 2]], axis=-1)


def _stack2(lib: Any, a: Any, b: Any) -> Any:
    return torch.stack([a, b], -1) if lib is torch else np.stack([a, b], axis=-1)


def face_frame(side: Any, size_xy: Any) -> tuple[Any, Any, Any, Any]:
    """For each side: outward normal n, tangent t (both unit, object frame), the distance
    from the centre to the face along n, and the face length along t."""
    lib = torch if isinstance(side, torch.Tensor) else np
    ang = side * (math.pi / 2)
    n = _stack2(lib, lib.cos(ang), lib.sin(ang))
    t = _stack2(lib, -n[..., 1], n[..., 0])
    sx, sy = size_xy[0], size_xy[1]
    even = lib.remainder(side, 2) == 0  # even sides are the ±x faces, odd sides the ±y faces
    zero = lib.zeros_like(ang)
    half_depth = lib.where(even, zero + sx / 2, zero + sy / 2)
    length = lib.where(even, zero + sy, zero + sx)
    return n, t, half_depth, length


def contact_point(u: Any, size_xy: Any) -> Any:
    """Contact point (..., 2) in the object frame: on the face, at offset·length along t."""
    n, t, half_depth, length = face_frame(u[..., 0], size_xy)
    return n * half_depth[..., None] + t * (u[..., 1] * length)[..., None]


def push_direction(side: Any) -> Any:
    """Unit direction (..., 2) the pusher moves in, in the object frame: the inward normal."""
    lib = torch if isinstance(side, torch.Tensor) else np
    ang = side * (math.pi / 2)
    return _stack2(lib, -lib.cos(ang), -lib.sin(ang))


def pusher_travel(t: Any, distance: Any, tau: float = PUSH_DURATION) -> Any:
    """Distance travelled after contact at time t ∈ [0, τ] for the paper's profile
    v(t) = (d/τ)(sin(2πt/τ − π/2) + 1), i.e. s(t) = d (t/τ − sin(2πt/τ)/(2π))."""
    lib = torch if isinstance(t, torch.Tensor) else np
    x = lib.clip(t / tau, 0.0, 1.0)
    return distance * (x - lib.sin(2 * math.pi * x) / (2 * math.pi))


ENCODINGS = ("raw", "onehot")
INPUT_WIDTH = {"raw": 3, "onehot": 6}  # raw: side/4, offset, distance; onehot: one-hot side (4), offset, distance


def encode(u: Any, encoding: str = "onehot", bounds: PushBounds = DEFAULT_BOUNDS) -> torch.Tensor:
    """Model input for pushes, by `encoding` (`ModelConfig.encoding` chooses):
    - 'raw' (the authors'): the 3-vector (side/4, offset fraction, distance in m);
    - 'onehot': one-hot side, offset scaled to [−1, 1], distance to [0, 1] — the faces as
      categories rather than an ordered quantity, every input of order one.
    """
    ut = u if isinstance(u, torch.Tensor) else torch.as_tensor(np.asarray(u), dtype=torch.float64)
    if encoding == "raw":
        return torch.stack([ut[..., 0] / N_SIDES, ut[..., 1], ut[..., 2]], -1)
    if encoding != "onehot":
        raise ValueError(f"unknown push encoding {encoding!r}; known: {', '.join(ENCODINGS)}")
    side = ut[..., 0].round().long().clamp(0, N_SIDES - 1)
    onehot = torch.nn.functional.one_hot(side, N_SIDES).to(ut.dtype)
    return torch.cat(
        [onehot, (ut[..., 1] / bounds.offset_max)[..., None], (ut[..., 2] / bounds.distance_max)[..., None]], -1
    )
