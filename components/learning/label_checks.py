"""What a measured label must satisfy before a learner trains on it: finite poses, and an effect
no larger than the push could have caused.

The bound on the object's displacement |Δp| for a push u = (side, offset, distance = d), derived
from the contact geometry rather than guessed:

* at first contact the rod touches the face at the contact point c₀ (`components.push`), at
  ρ₀ = |c₀| from the object's centre, in the object frame;
* while touching, the rod's centre moves along the push line by at most d past that point (the
  approach stops `approach_gap` short, a margin we drop in the bound's favour), and the point of
  the rod's surface that touches can move round it by at most its diameter 2r;
* the object's centre always lies within R (the footprint's circumradius) of any point of the
  object the rod touches — the last contact included;
* after the last contact the object coasts at most v²/(2μg), v the rod's top speed 2d/τ with the
  sinusoidal profile and μ the object–table friction (a translating slider's stopping distance;
  quasi-static pushing ends at almost no speed, so this is generous).

Hence |Δp| ≤ ρ₀ + d + 2r + R + (2d/τ)²/(2μg) + tolerance, the last term the measurement's
noise (a camera's). Rotation has no useful bound — a push near a corner can turn the object by
any angle in (−π, π] — so only its finiteness is checked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from components import push as push_mod
from components import se2

GRAVITY = 9.81  # m/s²


def displacement_bound(u: Sequence[float] | np.ndarray, size_xy: Sequence[float], friction: float,
                       pusher_radius: float, tolerance: float, push_duration: float = push_mod.PUSH_DURATION) -> float:
    """The largest |Δp| (m) push u could cause on a box footprint `size_xy` (see the module)."""
    u = np.asarray(u, dtype=np.float64)
    rho0 = float(np.linalg.norm(push_mod.contact_point(u, np.asarray(size_xy, dtype=np.float64))))
    circumradius = math.hypot(size_xy[0] / 2, size_xy[1] / 2)
    d = float(u[2])
    top_speed = 2 * d / push_duration
    coast = math.inf if friction <= 0 else top_speed**2 / (2 * friction * GRAVITY)
    return rho0 + d + 2 * pusher_radius + circumradius + coast + tolerance


def label_problem(u: Sequence[float] | np.ndarray, start: np.ndarray | None, end: np.ndarray | None,
                  size_xy: Sequence[float], friction: float, pusher_radius: float, tolerance: float) -> str | None:
    """Why an `ok` label of push u cannot be right, or None when it can."""
    for name, pose in (("start", start), ("end", end)):
        if pose is None:
            return f"no {name} pose measured"
        if not np.isfinite(pose).all():
            return f"the {name} pose {np.asarray(pose).tolist()} is not finite"
    assert start is not None and end is not None
    moved = float(np.linalg.norm(np.asarray(end[:2]) - np.asarray(start[:2])))
    bound = displacement_bound(u, size_xy, friction, pusher_radius, tolerance)
    if moved > bound:
        return (f"the object moved {moved:.3f} m, more than the {bound:.3f} m push "
                f"{tuple(float(x) for x in u)} can cause on a {size_xy[0]:.3f} × {size_xy[1]:.3f} m object")
    return None


def effect(start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """ΔT of a label, in the start frame (what the simulator records for the same poses)."""
    return se2.relative(np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64))
