"""What a push episode's recorded MuJoCo states say: where the object and the rod are in a
FULLPHYSICS state, whether the object has come to rest or fallen, and the `PushResult` the
paper's measurements make of the whole episode (its status, the effect ΔT, contacts, paths).

Apart from running the episode (`simulator.py`), so the judging rules — at rest, fallen,
unstable, tipped — sit in one place and read the states the same way however they were stepped.
"""

from __future__ import annotations

import mujoco
import numpy as np

from components import se2
from components.outcomes import PushResult, Status
from components.scene import ObstacleConfig, TableConfig
from components.simulation.config import SimConfig
from components.simulation.scene import SceneIndex

QPOS0 = 1  # a FULLPHYSICS state is [time, qpos, qvel, act, ...]


def yaw_and_tilt(quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Yaw (rad) and tilt of the body z axis from vertical (rad) of quaternions (..., 4) (w, x, y, z)."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    zz = 1 - 2 * (x * x + y * y)  # R[2, 2]
    return yaw, np.arccos(np.clip(zz, -1.0, 1.0))


class Measurement:
    """Reads recorded states (..., nstate) of one scene: its index, settings, table, obstacles and
    the object's resting height decide where to look and what counts as at rest or fallen."""

    def __init__(self, model: mujoco.MjModel, index: SceneIndex, sim: SimConfig, table: TableConfig,
                 obstacles: list[ObstacleConfig], rest_z: float) -> None:
        self.index, self.sim, self.table, self.obstacles, self.rest_z = index, sim, table, obstacles, rest_z
        self._qvel0 = QPOS0 + model.nq

    def object_qpos(self, states: np.ndarray) -> np.ndarray:
        """The object's free-joint position and quaternion (..., 7)."""
        a = QPOS0 + self.index.obj_qpos
        return states[..., a : a + 7]

    def pusher_xy(self, states: np.ndarray) -> np.ndarray:
        """The rod's (x, y) slide positions (..., 2)."""
        a = QPOS0 + self.index.pusher_qpos
        return states[..., a : a + 2]

    def at_rest(self, window: np.ndarray) -> bool:
        """Whether the object stayed put over a window of states: its planar position moved less
        than settle_linear_speed·window and its yaw less than settle_angular_speed·window.
        Judged by the planar pose rather than instantaneous speeds, because a box resting across
        the table edge chatters vertically (~0.1 mm, velocities flickering around zero) without
        going anywhere; tipping is judged separately by the tilt."""
        s = self.sim
        q = self.object_qpos(window)
        if not np.isfinite(q).all():
            return False
        yaw, _ = yaw_and_tilt(q[:, 3:7])
        duration = len(window) * s.timestep
        moved = float(np.max(np.ptp(q[:, :2], axis=0)))
        turned = float(np.ptp(np.unwrap(yaw)))
        return moved < s.settle_linear_speed * duration and turned < s.settle_angular_speed * duration

    def fallen(self, state: np.ndarray) -> bool:
        q = self.object_qpos(state)[:3]
        return bool(q[2] < self.rest_z - self.sim.fall_drop)

    def result(self, start: np.ndarray, u: np.ndarray, states: np.ndarray, sens: np.ndarray,
               settled: bool, settle_steps: int, tracking: float) -> PushResult:
        """The episode's PushResult from all its states and sensor readings, in step order."""
        ix, s = self.index, self.sim
        oq = self.object_qpos(states)
        ov = states[:, self._qvel0 + ix.obj_qvel : self._qvel0 + ix.obj_qvel + 3]
        pq = self.pusher_xy(states)
        finite = bool(np.isfinite(states).all())
        yaw, tilt = yaw_and_tilt(oq[:, 3:7])
        min_dist = float(np.min(sens[:, ix.sensor_mindist])) if finite else float("nan")
        hit = bool(ix.sensor_obstacle and np.nanmax(sens[:, list(ix.sensor_obstacle)]) > 0)
        final = oq[-1]
        end = np.array([final[0], final[1], yaw[-1]])
        on_table = bool(self.table.contains(final[:2]))
        on_top = oq[:, 2] >= self.rest_z - s.fall_drop  # free fall after leaving the table is not a blow-up
        too_fast = bool(finite and np.any(np.linalg.norm(ov[on_top], axis=1) > s.max_speed))
        if not finite or min_dist < -s.max_penetration or too_fast:
            status = Status.UNSTABLE
        elif not on_table or final[2] < self.rest_z - s.fall_drop:
            status = Status.FELL_OFF
        elif tilt[-1] > s.tip_angle:
            status = Status.TIPPED
        elif not settled:
            status = Status.NOT_SETTLED
        else:
            status = Status.OK
        if not finite:
            end = np.full(3, np.nan)
        pusher_hit = False
        for ob in self.obstacles:
            gap = np.hypot(pq[:, 0] - ob.x, pq[:, 1] - ob.y) - (ob.radius + s.pusher_radius)
            pusher_hit |= bool(np.nanmin(gap) < 0)
        k = s.path_every
        obj_path = np.concatenate([oq[::k, :2], yaw[::k, None]], axis=1)
        return PushResult(
            u=u.copy(), start_pose=start.copy(), end_pose=end,
            delta=se2.relative(start, end) if finite else np.full(3, np.nan),
            status=status, hit_obstacle=hit, pusher_hit_obstacle=pusher_hit, pusher_path=pq[::k].copy(), object_path=obj_path,
            tracking_error=tracking, max_tilt=float(np.nanmax(tilt)) if finite else float("nan"),
            min_distance=min_dist, settle_time=settle_steps * s.timestep, steps=len(states),
        )
