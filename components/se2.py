"""Planar rigid-body poses T = (x, y, θ), batched, for numpy arrays and torch tensors.

Every function accepts arrays of shape (..., 3) and works with either library, so the
same algebra serves the simulator (numpy), the learned models (torch, differentiable)
and the planner. Composition follows DESIGN.md: T_next = T ∘ ΔT, with ΔT expressed in
the frame of T.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import numpy as np
import torch

Array = TypeVar("Array", np.ndarray, torch.Tensor)

W_ORIENTATION = 0.2  # the paper's w_o: weight of |Δθ| against ‖Δp‖ in the SE(2) error


def _lib(a: Any) -> Any:
    return torch if isinstance(a, torch.Tensor) else np


def _stack(lib: Any, parts: list) -> Any:
    return lib.stack(parts, -1) if lib is torch else np.stack(parts, axis=-1)


def wrap_angle(theta: Array) -> Array:
    """Wrap angles to (−π, π]; exact at the boundary (π stays π, −π becomes π)."""
    lib = _lib(theta)
    wrapped = lib.remainder(theta + math.pi, 2 * math.pi) - math.pi  # [−π, π)
    return lib.where(wrapped <= -math.pi, wrapped + 2 * math.pi, wrapped)


def compose(a: Array, b: Array) -> Array:
    """a ∘ b: the pose b, given in the frame of a, expressed in a's parent frame."""
    lib = _lib(a)
    ca, sa = lib.cos(a[..., 2]), lib.sin(a[..., 2])
    x = a[..., 0] + ca * b[..., 0] - sa * b[..., 1]
    y = a[..., 1] + sa * b[..., 0] + ca * b[..., 1]
    return _stack(lib, [x, y, wrap_angle(a[..., 2] + b[..., 2])])


def inverse(a: Array) -> Array:
    """a⁻¹, so that a ∘ a⁻¹ = identity."""
    lib = _lib(a)
    c, s = lib.cos(a[..., 2]), lib.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    return _stack(lib, [x, y, wrap_angle(-a[..., 2])])


def relative(a: Array, b: Array) -> Array:
    """a⁻¹ ∘ b: b expressed in the frame of a; the effect ΔT of a push from a to b."""
    return compose(inverse(a), b)


def transform_points(pose: Array, points: Array) -> Array:
    """Map points (..., 2) given in the frame of `pose` (..., 3) to the parent frame."""
    lib = _lib(pose)
    c, s = lib.cos(pose[..., 2])[..., None], lib.sin(pose[..., 2])[..., None]
    px, py = points[..., 0], points[..., 1]
    x = pose[..., 0:1] + c * px - s * py
    y = pose[..., 1:2] + s * px + c * py
    return _stack(lib, [x, y])


def _safe_norm(lib: Any, dx: Any, dy: Any) -> Any:
    sq = dx * dx + dy * dy
    if lib is torch:
        # sqrt has an infinite derivative at 0: route exact zeros through a harmless branch
        zero = sq == 0
        return torch.where(zero, torch.zeros_like(sq), torch.sqrt(torch.where(zero, torch.ones_like(sq), sq)))
    return np.sqrt(sq)


def position_error(pred: Array, obs: Array) -> Array:
    """‖p_pred − p_obs‖, per pose."""
    lib = _lib(pred)
    return _safe_norm(lib, pred[..., 0] - obs[..., 0], pred[..., 1] - obs[..., 1])


def rotation_error(pred: Array, obs: Array) -> Array:
    """Geodesic angle |wrap(θ_pred − θ_obs)| on SO(2), per pose."""
    lib = _lib(pred)
    return lib.abs(wrap_angle(pred[..., 2] - obs[..., 2]))


def se2_error(pred: Array, obs: Array, w_o: float = W_ORIENTATION) -> Array:
    """The paper's SE(2) distance ‖Δp‖ + w_o·|Δθ| (OMPL's SE2 metric); the training loss
    and the reported error. Differentiable in torch, including at zero error."""
    return position_error(pred, obs) + w_o * rotation_error(pred, obs)


def _exp_coefficients(lib: Any, phi: Any) -> tuple[Any, Any]:
    """sin(φ)/φ and (1 − cos φ)/φ, with series for small φ so both are smooth through φ = 0."""
    small = lib.abs(phi) < 1e-4
    phi_safe = lib.where(small, lib.ones_like(phi), phi)
    phi2 = phi * phi
    a = lib.where(small, 1 - phi2 / 6, lib.sin(phi_safe) / phi_safe)
    b = lib.where(small, phi / 2 - phi * phi2 / 24, (1 - lib.cos(phi_safe)) / phi_safe)
    return a, b


def exp_twist(twist: Array, s: Array) -> Array:
    """SE(2) exponential of a constant body twist (vx, vy, ω) (..., 3) applied for `s` (...).

    Exact and smooth through pure translation (ω = 0), where the naive formula divides by zero.
    """
    lib = _lib(twist)
    vx, vy, w = twist[..., 0], twist[..., 1], twist[..., 2]
    phi = w * s
    a, b = _exp_coefficients(lib, phi)
    dx = s * (vx * a - vy * b)
    dy = s * (vx * b + vy * a)
    return _stack(lib, [dx, dy, wrap_angle(phi)])


def log_twist(delta: Array) -> Array:
    """The body twist (vx, vy, ω) whose exponential over unit travel is ΔT (..., 3):
    the inverse of `exp_twist(·, 1)` for |dθ| < π, so scaling it interpolates a push's motion."""
    lib = _lib(delta)
    phi = delta[..., 2]
    a, b = _exp_coefficients(lib, phi)
    det = a * a + b * b
    vx = (a * delta[..., 0] + b * delta[..., 1]) / det
    vy = (-b * delta[..., 0] + a * delta[..., 1]) / det
    return _stack(lib, [vx, vy, phi])
