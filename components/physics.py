"""The analytical quasi-static push model (Lynch, Maekawa & Tanie 1992) with the paper's
simplifications: the contact point stays fixed on the face, the pusher moves along the
face's inward normal, and the contact sticks throughout.

Under those assumptions the body-frame twist of the object per metre of pusher travel is
constant, so a push is the SE(2) exponential of that twist times the distance. The motion
ends early once the object has turned so far that the pusher, which really travels on a
straight line, would slide off the face past a corner. Everything is batched and
differentiable because the residual network sits on top of it.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from components import push as push_mod
from components.se2 import exp_twist

C_RATIO = 0.0187  # m; ratio of maximal frictional moment to force, as recommended by Lynch et al.
C_RATIO_MAX = 1.0  # m: c is a length of the order of the object's size; far beyond it the model no longer rotates
_MIN_TURN_RATE = 1e-6  # rad per metre of travel below which the pusher cannot leave the face


def unit_twist(u: torch.Tensor, size_xy: Any, c_ratio: float = C_RATIO) -> torch.Tensor:
    """Body twist (vx, vy, ω) of the object per metre of pusher travel, shape (N, 3)."""
    contact = push_mod.contact_point(u, size_xy)
    direction = push_mod.push_direction(u[..., 0])
    xc, yc = contact[..., 0], contact[..., 1]
    vpx, vpy = direction[..., 0], direction[..., 1]
    c2 = c_ratio * c_ratio
    denom = c2 + xc * xc + yc * yc
    vx = ((c2 + xc * xc) * vpx + xc * yc * vpy) / denom
    vy = ((c2 + yc * yc) * vpy + xc * yc * vpx) / denom
    w = (xc * vy - yc * vx) / c2
    return torch.stack([vx, vy, w], -1)


def _first_crossing(
    twist: torch.Tensor, corner: torch.Tensor, contact: torch.Tensor, tangent: torch.Tensor
) -> torch.Tensor:
    """Pusher travel s at which `corner` first crosses the pusher's straight line, or +inf.

    The object rotates about its instantaneous centre of rotation r by φ = ω·s, so the
    corner's lateral coordinate to the pusher line is A cos φ + B sin φ + C: solved in closed
    form, which keeps it smooth and batched.
    """
    vx, vy, w = twist[..., 0], twist[..., 1], twist[..., 2]
    turning = w.abs() > _MIN_TURN_RATE
    w_safe = torch.where(turning, w, torch.ones_like(w))
    icr = torch.stack([-vy / w_safe, vx / w_safe], -1)
    q = corner - icr
    q_perp = torch.stack([-q[..., 1], q[..., 0]], -1)
    a = (q * tangent).sum(-1)
    b = (q_perp * tangent).sum(-1)
    c = ((icr - contact) * tangent).sum(-1)
    radius = torch.sqrt(a * a + b * b).clamp_min(1e-12)
    ratio = -c / radius
    has_root = turning & (ratio.abs() <= 1.0)
    alpha = torch.atan2(b, a)
    beta = torch.acos(ratio.clamp(-1.0 + 1e-12, 1.0 - 1e-12))
    sign = torch.sign(w_safe)
    two_pi = 2 * math.pi
    psi1 = torch.remainder(sign * (alpha + beta), two_pi)
    psi2 = torch.remainder(sign * (alpha - beta), two_pi)
    psi = torch.minimum(psi1, psi2)
    s = psi / w_safe.abs()
    return torch.where(has_root, s, torch.full_like(s, math.inf))


def contact_travel(u: torch.Tensor, size_xy: Any, c_ratio: float = C_RATIO) -> torch.Tensor:
    """How far (m) the pusher stays on the face: the push distance, or less if it slides off."""
    twist = unit_twist(u, size_xy, c_ratio)
    n, t, half_depth, length = push_mod.face_frame(u[..., 0], size_xy)
    contact = push_mod.contact_point(u, size_xy)
    travel = u[..., 2]
    for sign in (1.0, -1.0):
        corner = n * half_depth[..., None] + t * (sign * length / 2)[..., None]
        travel = torch.minimum(travel, _first_crossing(twist, corner, contact, t))
    return travel


def push_physics(u: torch.Tensor, size_xy: Any, c_ratio: float = C_RATIO) -> torch.Tensor:
    """Predicted effects ΔT = (dx, dy, dθ) (N, 3) in the object's start frame of N canonical
    pushes u = (side, offset, distance) (N, 3), for an object with extents `size_xy`.

    Computed in float64 (the centre of rotation of a barely turning push is far away, and
    float32 loses the corner-crossing there), returned in u's dtype and on u's device.
    """
    if not isinstance(u, torch.Tensor):
        raise TypeError(f"push_physics takes a torch tensor of pushes, got {type(u).__name__}")
    if u.shape[-1] != 3:
        raise ValueError(f"pushes must have shape (N, 3) as (side, offset, distance), got {tuple(u.shape)}")
    u64 = u.to(torch.float64)
    size = (size_xy.to(torch.float64) if isinstance(size_xy, torch.Tensor)
            else torch.as_tensor(size_xy, dtype=torch.float64, device=u.device))
    twist = unit_twist(u64, size, c_ratio)
    travel = contact_travel(u64, size, c_ratio)
    return exp_twist(twist, travel).to(u.dtype)
