"""Top-down matplotlib figures of a push and of a push sequence: the table, obstacles, the
object's footprint (the outline of each collision piece or primitive seen from above) before and
after, and the rod's path. (The textured meshes appear in the MuJoCo-rendered video and
snapshot, `components.simulation.video`.)"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.patches import Circle, Polygon, Rectangle  # noqa: E402
from scipy.spatial import ConvexHull  # noqa: E402

from components import se2  # noqa: E402
from components.objects import GeomConfig, ObjectConfig  # noqa: E402
from components.outcomes import PushResult, SequenceResult  # noqa: E402
from components.scene import ObstacleConfig, TableConfig  # noqa: E402


def _ring(centre: np.ndarray, e1: np.ndarray, e2: np.ndarray, r: float, k: int = 24) -> np.ndarray:
    phi = np.linspace(0, 2 * np.pi, k, endpoint=False)
    return centre + r * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)


def primitive_outline(g: GeomConfig) -> np.ndarray:
    """The convex outline (K, 2) of one primitive seen from above, in the object frame."""
    if g.type == "box":
        assert g.half_size is not None  # the config validator: boxes have one
        hx, hy, _ = g.half_size
        c, s = np.cos(g.yaw), np.sin(g.yaw)
        corners = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        return corners @ np.array([[c, s], [-s, c]]) + np.asarray(g.pos[:2])
    if g.type == "sphere":
        assert g.radius is not None
        return _ring(np.asarray(g.pos), np.eye(3)[0], np.eye(3)[1], g.radius)[:, :2]
    assert g.fromto is not None and g.radius is not None
    a, b = np.asarray(g.fromto[:3]), np.asarray(g.fromto[3:])
    if g.type == "capsule":
        pts = np.concatenate([_ring(p, np.eye(3)[0], np.eye(3)[1], g.radius) for p in (a, b)])
    else:  # cylinder: the two end discs, perpendicular to the axis
        axis, _, _ = g.axis_and_length()
        helper = np.eye(3)[np.argmin(np.abs(axis))]
        e1 = np.cross(axis, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        pts = np.concatenate([_ring(p, e1, e2, g.radius) for p in (a, b)])
    xy = pts[:, :2]
    return xy[ConvexHull(xy).vertices]


def outlines(obj: ObjectConfig) -> list[np.ndarray]:
    """The object's shape from above, in the object frame: one convex outline (K, 2) per mesh
    collision piece (`geometry: mesh`) or per primitive."""
    if obj.uses_mesh:
        return [v[:, :2][ConvexHull(v[:, :2]).vertices] for v in obj.mesh_pieces()]
    return [primitive_outline(g) for g in obj.shape()]


def draw_object(ax: Axes, obj: ObjectConfig, pose: np.ndarray, **style: Any) -> None:
    """The object's outlines at planar pose (x, y, θ), and its frame's x axis."""
    for ring in outlines(obj):
        ax.add_patch(Polygon(se2.transform_points(np.asarray(pose), ring), closed=True, **style))
    tip = se2.transform_points(np.asarray(pose), np.array([[obj.size_xy[0] / 2, 0.0]]))[0]
    ax.plot([pose[0], tip[0]], [pose[1], tip[1]], color=style.get("edgecolor", "k"), lw=0.8)


def draw_scene(ax: Axes, table: TableConfig, obstacles: Sequence[ObstacleConfig] = ()) -> None:
    sx, sy = table.size
    ax.add_patch(Rectangle((-sx / 2, -sy / 2), sx, sy, facecolor="0.93", edgecolor="0.4"))
    for ob in obstacles:
        ax.add_patch(Circle((ob.x, ob.y), ob.radius, facecolor="tab:red", alpha=0.6))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (table frame)")
    ax.set_ylabel("y [m]")


def _zoom(ax: Axes, points: np.ndarray, pad: float = 0.15) -> None:
    pts = points[np.isfinite(points).all(axis=1)]
    lo, hi = pts.min(0) - pad, pts.max(0) + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])


def plot_push(result: PushResult, obj: ObjectConfig, table: TableConfig | None = None,
              obstacles: Sequence[ObstacleConfig] = (), rod_radius: float = 0.01, zoom: bool = True) -> plt.Figure:
    """A PushResult from above: footprint before (dashed) and after (filled), rod path."""
    table = table or TableConfig()
    fig, ax = plt.subplots(figsize=(7, 5))
    draw_scene(ax, table, obstacles)
    draw_object(ax, obj, result.start_pose, facecolor="none", edgecolor="tab:blue", ls="--", lw=1.2)
    if np.isfinite(result.end_pose).all():
        draw_object(ax, obj, result.end_pose, facecolor="tab:orange", alpha=0.5, edgecolor="tab:orange")
    path = result.pusher_path
    ax.plot(path[:, 0], path[:, 1], color="tab:green", lw=1.5, label="rod path")
    ax.add_patch(Circle(tuple(path[0]), rod_radius, color="tab:green", alpha=0.4))
    ax.add_patch(Circle(tuple(path[-1]), rod_radius, color="tab:green"))
    ax.plot(result.object_path[:, 0], result.object_path[:, 1], color="tab:orange", lw=0.8, ls=":", label="object centre")
    u = result.u
    d = result.delta
    ax.set_title(f"{obj.name}: push side {int(u[0])}, offset {u[1]:+.2f}, distance {u[2]:.3f} m — {result.status}\n"
                 f"ΔT = ({d[0]:+.3f} m, {d[1]:+.3f} m, {d[2]:+.3f} rad)"
                 + ("  HIT OBSTACLE" if result.hit_obstacle else ""), fontsize=9)
    ax.legend(loc="lower right", fontsize=8)
    if zoom:
        _zoom(ax, np.concatenate([path, result.object_path[:, :2]]))
    fig.tight_layout()
    return fig


def plot_sequence(seq: SequenceResult, obj: ObjectConfig, table: TableConfig | None = None,
                  obstacles: Sequence[ObstacleConfig] = (), zoom: bool = False) -> plt.Figure:
    """A SequenceResult from above: the footprint at every measured pose and each push's rod path."""
    table = table or TableConfig()
    fig, ax = plt.subplots(figsize=(8, 5))
    draw_scene(ax, table, obstacles)
    colours = plt.cm.viridis(np.linspace(0, 1, len(seq.poses)))
    for k, pose in enumerate(seq.poses):
        if np.isfinite(pose).all():
            draw_object(ax, obj, pose, facecolor=colours[k], alpha=0.35, edgecolor=colours[k])
            ax.annotate(str(k), pose[:2], fontsize=8, ha="center")
    for r in seq.results:
        ax.plot(r.pusher_path[:, 0], r.pusher_path[:, 1], color="tab:green", lw=1.0)
    ax.set_title(f"{obj.name}: {len(seq.statuses)} pushes, statuses {', '.join(seq.statuses)}"
                 + ("  HIT OBSTACLE" if seq.hit_obstacle else ""), fontsize=9)
    if zoom:
        pts = np.concatenate([seq.poses[:, :2]] + [r.pusher_path for r in seq.results])
        _zoom(ax, pts)
    fig.tight_layout()
    return fig
