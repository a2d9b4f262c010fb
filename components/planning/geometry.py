"""Batched planar geometry of the planning problems: the object's footprint, its clearance to
the cylinder obstacles, validity on the finite table, the goal tests and goal sampling, and
the interpolation of a push's motion for checking it on the way.

Pure numpy on poses (..., 3) in the table frame, so the planner's callbacks, the problem
generator, the evaluation and the figures all judge a pose the same way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from components import se2
from components.scene import ObstacleConfig

if TYPE_CHECKING:  # the task's config models, which themselves resolve through this module
    from components.planning.tasks import EdgeGoal, EdgeTarget, RegionGoal, RegionTarget

_CORNER_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
EDGE_NAMES = ("+x", "-x", "+y", "-y")
XY = tuple[float, float]  # an (x, y) pair: an object's footprint size, a table's half extents, a centre
PoseCheck = Callable[[float, float, float], bool]  # one pose (x, y, θ) in plain Python
PoseDistance = Callable[[float, float, float], float]


def footprint(poses: np.ndarray, size_xy: XY) -> np.ndarray:
    """Corners (..., 4, 2) of the object's oriented bounding box at `poses` (..., 3)."""
    poses = np.asarray(poses, dtype=np.float64)
    local = _CORNER_SIGNS * (np.asarray(size_xy, dtype=np.float64) / 2)
    c, s = np.cos(poses[..., 2])[..., None], np.sin(poses[..., 2])[..., None]
    x = poses[..., 0:1] + c * local[:, 0] - s * local[:, 1]
    y = poses[..., 1:2] + s * local[:, 0] + c * local[:, 1]
    return np.stack([x, y], axis=-1)


def obstacle_array(obstacles: Iterable[ObstacleConfig]) -> np.ndarray:
    """Obstacles as an (M, 3) array of (x, y, radius)."""
    return np.array([[o.x, o.y, o.radius] for o in obstacles], dtype=np.float64).reshape(-1, 3)


def obstacle_clearance(poses: np.ndarray, size_xy: XY, obstacles: np.ndarray) -> np.ndarray:
    """Distance (..., M) from the footprint at each pose to each cylinder's surface; negative
    when they overlap. Exact for a rectangle and a circle: the obstacle centre is moved into
    the object frame and its distance to the box is taken there."""
    poses = np.asarray(poses, dtype=np.float64)
    if len(obstacles) == 0:
        return np.zeros(poses.shape[:-1] + (0,))
    dx = obstacles[:, 0] - poses[..., 0:1]
    dy = obstacles[:, 1] - poses[..., 1:2]
    c, s = np.cos(poses[..., 2])[..., None], np.sin(poses[..., 2])[..., None]
    lx, ly = np.abs(c * dx + s * dy), np.abs(-s * dx + c * dy)
    hx, hy = size_xy[0] / 2, size_xy[1] / 2
    ox, oy = np.maximum(lx - hx, 0.0), np.maximum(ly - hy, 0.0)
    outside = np.sqrt(ox * ox + oy * oy)
    inside = np.minimum(np.maximum(lx - hx, ly - hy), 0.0)  # ≤ 0 when the centre is inside the box
    return outside + inside - obstacles[:, 2]


def centre_on_table(poses: np.ndarray, table_half: XY) -> np.ndarray:
    poses = np.asarray(poses)
    return (np.abs(poses[..., 0]) <= table_half[0]) & (np.abs(poses[..., 1]) <= table_half[1])


def valid(poses: np.ndarray, size_xy: XY, table_half: XY, obstacles: np.ndarray, margin: float,
          contained: tuple[str, ...] = EDGE_NAMES) -> np.ndarray:
    """Valid poses: the centre on the table top, the footprint inside every edge named in
    `contained` (it may hang over the others, as push-to-edge needs) and at least `margin`
    from every obstacle."""
    poses = np.asarray(poses, dtype=np.float64)
    ok = centre_on_table(poses, table_half)
    if contained:
        half = half_extents(poses[..., 2], size_xy)
        for e in contained:
            a, sign = (0 if e[1] == "x" else 1), (1.0 if e[0] == "+" else -1.0)
            ok &= sign * poses[..., a] + half[a] <= table_half[a]
    if len(obstacles):
        ok &= (obstacle_clearance(poses, size_xy, obstacles) > margin).all(axis=-1)
    return ok


def region_distance(poses: np.ndarray, centre: XY, size: XY) -> np.ndarray:
    """How far the centre is outside an axis-aligned square goal (0 inside), any yaw."""
    poses = np.asarray(poses)
    ox = np.maximum(np.abs(poses[..., 0] - centre[0]) - size[0] / 2, 0.0)
    oy = np.maximum(np.abs(poses[..., 1] - centre[1]) - size[1] / 2, 0.0)
    return np.sqrt(ox * ox + oy * oy)


def half_extents(yaw: np.ndarray, size_xy: XY) -> tuple[np.ndarray, np.ndarray]:
    """Half extents along the table's x and y of the footprint turned by `yaw`."""
    c, s = np.abs(np.cos(yaw)), np.abs(np.sin(yaw))
    return (size_xy[0] * c + size_xy[1] * s) / 2, (size_xy[0] * s + size_xy[1] * c) / 2


def overhang(poses: np.ndarray, size_xy: XY, table_half: XY, edge: str) -> np.ndarray:
    """How far the footprint's furthest corner reaches beyond the named table edge (m)."""
    poses = np.asarray(poses, dtype=np.float64)
    axis = 0 if edge[1] == "x" else 1
    sign = 1.0 if edge[0] == "+" else -1.0
    return sign * poses[..., axis] + half_extents(poses[..., 2], size_xy)[axis] - table_half[axis]


def edge_distance(poses: np.ndarray, size_xy: XY, table_half: XY, edges: Sequence[str],
                  min_overhang: float) -> np.ndarray:
    """0 when the centre is on the table and a corner reaches ≥ min_overhang beyond one of
    `edges`; otherwise the shortfall (plus how far the centre is off the table)."""
    poses = np.asarray(poses)
    off = np.sqrt(
        np.maximum(np.abs(poses[..., 0]) - table_half[0], 0.0) ** 2
        + np.maximum(np.abs(poses[..., 1]) - table_half[1], 0.0) ** 2
    )
    short = np.min(
        [np.maximum(min_overhang - overhang(poses, size_xy, table_half, e), 0.0) for e in edges], axis=0
    )
    return short + off


def sample_edge_goal(
    rng: np.random.Generator, size_xy: XY, table_half: XY, edges: Sequence[str], min_overhang: float,
    max_tries: int = 100,
) -> np.ndarray | None:
    """A pose that meets the edge goal: random yaw, a random one of `edges`, the centre at a
    random place along it and placed so the overhang lies in [min_overhang, the most that
    keeps the centre on the table]. None when the yaws tried leave no such place."""
    for _ in range(max_tries):
        yaw = rng.uniform(-math.pi, math.pi)
        edge = edges[int(rng.integers(len(edges)))]
        axis = 0 if edge[1] == "x" else 1
        c, s = abs(math.cos(yaw)), abs(math.sin(yaw))
        half_ext = (size_xy[0] * c + size_xy[1] * s) / 2 if axis == 0 else (size_xy[0] * s + size_xy[1] * c) / 2
        slack = half_ext - min_overhang
        if slack <= 0:
            continue
        depth = table_half[axis] + min_overhang - half_ext + rng.uniform(0.0, slack)
        along = rng.uniform(-table_half[1 - axis], table_half[1 - axis])
        sign = 1.0 if edge[0] == "+" else -1.0
        pose = np.zeros(3)
        pose[axis], pose[1 - axis], pose[2] = sign * depth, along, yaw
        return pose
    return None


@dataclass(frozen=True)
class TargetBox:
    """A planning target resolved on the table: the centre within ±half of `centre`, the yaw
    within ±tolerance of a yaw centre chosen per problem from `yaws` (empty: any yaw)."""

    centre: tuple[float, float]
    half: tuple[float, float]
    yaws: tuple[float, ...]
    tolerance: float


def target_box(target: RegionTarget | EdgeTarget, table_half: XY) -> TargetBox:
    """A task's `RegionTarget` or `EdgeTarget` config as a box on this table."""
    yaws = tuple(float(y) for y in target.yaws)
    if target.kind == "region":
        (cx, cy), (hx, hy) = map(float, target.centre), map(float, target.half_size)
        return TargetBox((cx, cy), (hx, hy), yaws, float(target.yaw_tolerance))
    axis, sign = (0 if target.edge[1] == "x" else 1), (1.0 if target.edge[0] == "+" else -1.0)
    centre, half = [0.0, 0.0], [0.0, 0.0]
    centre[axis], half[axis] = sign * (table_half[axis] - target.inset), target.half_across
    centre[1 - axis], half[1 - axis] = target.along_centre, target.half_along
    return TargetBox((centre[0], centre[1]), (half[0], half[1]), yaws, float(target.yaw_tolerance))


def nearest_yaw(box: TargetBox, yaw: float) -> float | None:
    """The yaw centre of `box` nearest to `yaw` (None: any yaw)."""
    if not box.yaws:
        return None
    return min(box.yaws, key=lambda y: abs(math.remainder(yaw - y, 2 * math.pi)))


def signed_angle_difference(a: float, b: float) -> float:
    """a − b wrapped to [−π, π) by (a − b + π) mod 2π − π: the difference the authors' edge
    script ranks the target yaws by (see `authors_yaw`)."""
    return (a - b + math.pi) % (2 * math.pi) - math.pi


def authors_yaw(box: TargetBox, yaw: float) -> float | None:
    """The yaw centre the authors' push-to-edge script chooses: the one with the smallest
    *signed* difference `yaw − centre` (not the smallest absolute one). For the edge target's
    ±π/2 that is the nearer one for starts in [−π, −π/2) ∪ [0, π/2) and the farther one for
    starts in [−π/2, 0) ∪ [π/2, π). Ties (impossible for ±π/2) go to the first of `yaws`."""
    if not box.yaws:
        return None
    return min(box.yaws, key=lambda y: signed_angle_difference(yaw, y))


YAW_RULES = {"nearer": nearest_yaw, "authors": authors_yaw}


def target_distance(poses: np.ndarray, box: TargetBox, yaw_centre: float | None) -> np.ndarray:
    """0 inside the target, else how far outside: metres of position plus radians of yaw
    beyond the tolerance (SST only needs 0 exactly inside and positive outside)."""
    poses = np.asarray(poses, dtype=np.float64)
    ox = np.maximum(np.abs(poses[..., 0] - box.centre[0]) - box.half[0], 0.0)
    oy = np.maximum(np.abs(poses[..., 1] - box.centre[1]) - box.half[1], 0.0)
    d = np.sqrt(ox * ox + oy * oy)
    if yaw_centre is not None:
        d = d + np.maximum(np.abs(se2.wrap_angle(poses[..., 2] - yaw_centre)) - box.tolerance, 0.0)
    return d


def target_check(box: TargetBox, yaw_centre: float | None) -> PoseDistance:
    """The scalar `target_distance` for one pose (x, y, θ), in plain Python (the planner's goal test)."""
    cx, cy = box.centre
    hx, hy = box.half
    tol, hypot, rem, two_pi = box.tolerance, math.hypot, math.remainder, 2 * math.pi

    def distance(x: float, y: float, yaw: float) -> float:
        d = hypot(max(abs(x - cx) - hx, 0.0), max(abs(y - cy) - hy, 0.0))
        if yaw_centre is not None:
            d += max(abs(rem(yaw - yaw_centre, two_pi)) - tol, 0.0)
        return d

    return distance


def sample_target(rng: np.random.Generator, box: TargetBox, yaw_centre: float | None) -> np.ndarray:
    """A pose uniform in the target (any yaw when it has no yaw centre)."""
    x = rng.uniform(box.centre[0] - box.half[0], box.centre[0] + box.half[0])
    y = rng.uniform(box.centre[1] - box.half[1], box.centre[1] + box.half[1])
    if yaw_centre is None:
        yaw = rng.uniform(-math.pi, math.pi)
    else:
        yaw = math.remainder(yaw_centre + rng.uniform(-box.tolerance, box.tolerance), 2 * math.pi)
    return np.array([x, y, yaw])


def motion_steps(delta: np.ndarray, steps: int) -> np.ndarray:
    """Relative poses (..., steps, 3) along each push's motion at fractions 1/steps … 1 of it
    (the last one is ΔT itself), following the constant-twist motion the model implies."""
    delta = np.asarray(delta, dtype=np.float64)
    twist = se2.log_twist(delta)
    frac = np.arange(1, steps + 1, dtype=np.float64) / steps
    rel = se2.exp_twist(twist[..., None, :], np.broadcast_to(frac, delta.shape[:-1] + (steps,)))
    rel[..., -1, :] = delta
    return rel


def pose_checks(size_xy: XY, table_half: XY, obstacles: np.ndarray, margin: float, goal: RegionGoal | EdgeGoal,
                contained: tuple[str, ...] = EDGE_NAMES) -> tuple[PoseCheck, PoseDistance]:
    """Scalar versions of `valid` and the goal distance for one pose (x, y, θ), in plain Python:
    the planner calls them once per propagation, where numpy's per-call overhead dominates.
    They agree with the batched functions (tested)."""
    hx, hy = float(table_half[0]), float(table_half[1])
    ex, ey = float(size_xy[0]) / 2, float(size_xy[1]) / 2
    obs = [(float(o[0]), float(o[1]), float(o[2]) + float(margin)) for o in obstacles]
    cos, sin, hypot = math.cos, math.sin, math.hypot
    inside = [(0 if e[1] == "x" else 1, 1.0 if e[0] == "+" else -1.0) for e in contained]
    sx, sy = float(size_xy[0]), float(size_xy[1])
    # the edges as four flags, so a check is a few comparisons (the planner calls this ~6 times a
    # propagation, along the motion); ±1.0 · x is exact, so this is `sign * pos + half > lim`
    px, mx, py, my = ("+x" in contained), ("-x" in contained), ("+y" in contained), ("-y" in contained)
    any_x, any_y = px or mx, py or my

    def is_valid(x: float, y: float, yaw: float) -> bool:
        if abs(x) > hx or abs(y) > hy:
            return False
        c, s = cos(yaw), sin(yaw)
        if inside:
            ac, as_ = abs(c), abs(s)
            if any_x:
                half_x = (sx * ac + sy * as_) / 2
                if (px and x + half_x > hx) or (mx and -x + half_x > hx):
                    return False
            if any_y:
                half_y = (sx * as_ + sy * ac) / 2
                if (py and y + half_y > hy) or (my and -y + half_y > hy):
                    return False
        if obs:
            for ox, oy, reach in obs:
                dx, dy = ox - x, oy - y
                lx, ly = abs(c * dx + s * dy) - ex, abs(c * dy - s * dx) - ey
                d = hypot(max(lx, 0.0), max(ly, 0.0)) if (lx > 0.0 or ly > 0.0) else max(lx, ly)
                if d <= reach:
                    return False
        return True

    if goal.kind == "region":
        gx, gy = float(goal.centre[0]), float(goal.centre[1])
        gw, gh = float(goal.size[0]) / 2, float(goal.size[1]) / 2

        def goal_distance(x: float, y: float, yaw: float) -> float:
            return hypot(max(abs(x - gx) - gw, 0.0), max(abs(y - gy) - gh, 0.0))
    else:
        edges = [(0 if e[1] == "x" else 1, 1.0 if e[0] == "+" else -1.0) for e in goal.edges]
        need = float(goal.overhang)

        def goal_distance(x: float, y: float, yaw: float) -> float:
            c, s = abs(cos(yaw)), abs(sin(yaw))
            half = ((2 * ex) * c + (2 * ey) * s) / 2, ((2 * ex) * s + (2 * ey) * c) / 2
            pos, lim = (x, y), (hx, hy)
            short = min(max(need - (sign * pos[a] + half[a] - lim[a]), 0.0) for a, sign in edges)
            return short + hypot(max(abs(x) - hx, 0.0), max(abs(y) - hy, 0.0))

    return is_valid, goal_distance
