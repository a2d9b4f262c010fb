"""Executing pushes in MuJoCo and measuring them the way the paper does.

One push episode (all durations are integer step counts):
  1. place the object at rest at the start pose and the rod `clearance` outside the chosen face,
     at the offset (DESIGN.md's push geometry from `components.push`);
  2. approach along the inward normal until `approach_gap` short of the face;
  3. push: travel `gap + distance` along the inward normal with the paper's profile over τ, so
     the rod ends `distance` past where the face was;
  4. retreat `retreat_distance` back along the push line, then hold;
  5. settle: step in windows until every step of a window is below the speed thresholds, or the cap.
The effect ΔT is measured in the start frame from the resting pose. The fixed part (1–4) runs in
one `mujoco.rollout` call (a C loop over precomputed servo targets), settling in further windowed
calls, so Python costs a few calls per push rather than one per step.

The servo target leads the reference by (kv/kp)·v_ref: a position servo with velocity damping
lags a moving reference by exactly that much, so the rod tracks the commanded path closely.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from components import push as push_mod
from components import se2
from components.errors import UserError
from components.objects import ObjectConfig
from components.outcomes import PushResult, SequenceResult, Status
from components.scene import ObstacleConfig, TableConfig
from components.simulation.config import SimConfig
from components.simulation.measurement import Measurement, yaw_and_tilt
from components.simulation.scene import build_model

STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
CTRL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL)
SKIPPED = Status.SKIPPED  # status of the pushes of a sequence left out after a failed push


class StartPoseError(UserError):
    """A start pose the object cannot be placed at (off the table, not finite): a bad input the
    user can fix, not a configuration."""


def _yaw_quat(theta: float) -> np.ndarray:
    return np.array([math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2)])


def _profile(n: int, dt: float, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Travel s and speed v at the end of each of n steps for the sinusoidal profile over n·dt."""
    t = np.arange(1, n + 1) * dt
    T = n * dt
    s = push_mod.pusher_travel(t, length, T)
    v = (length / T) * (1.0 - np.cos(2 * math.pi * t / T))
    return s, v


class PushSimulator:
    """A MuJoCo scene of one object on a finite table with a pusher rod and fixed obstacles.

    Build once (compiling the model costs milliseconds), then call `push` / `execute_sequence`
    as often as needed: each push starts from a fresh state, so results do not depend on what ran
    before, and the same push from the same pose gives the same result in any process.
    """

    def __init__(
        self,
        obj: ObjectConfig,
        table: TableConfig | None = None,
        obstacles: list[ObstacleConfig] | tuple[ObstacleConfig, ...] = (),
        sim: SimConfig | None = None,
        visual: bool = False,
    ) -> None:
        self.obj = obj
        self.table = table if table is not None else TableConfig()
        self.obstacles = list(obstacles)
        self.sim = sim if sim is not None else SimConfig()
        self.model, self.index = build_model(self.obj, self.table, self.obstacles, self.sim, visual)
        self.data = mujoco.MjData(self.model)
        self.rest_z = obj.rest_height()
        s = self.sim
        self.n_approach, self.n_push, self.n_retreat = s.steps(s.approach_time), s.steps(s.push_time), s.steps(s.retreat_time)
        self.n_fixed = self.n_approach + self.n_push + self.n_retreat
        self.n_window = s.steps(s.settle_window)
        self.n_settle_max = s.steps(s.settle_max_time)
        self.nstate = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.measurement = Measurement(self.model, self.index, self.sim, self.table, self.obstacles, self.rest_z)
        # preallocated rollout buffers (reused every push)
        self._ctrl = np.zeros((1, self.n_fixed, self.model.nu))
        self._state = np.zeros((1, self.n_fixed, self.nstate))
        self._sens = np.zeros((1, self.n_fixed, self.model.nsensordata))
        self._wctrl = np.zeros((1, self.n_window, self.model.nu))
        self._wstate = np.zeros((1, self.n_window, self.nstate))
        self._wsens = np.zeros((1, self.n_window, self.model.nsensordata))
        self._init = np.zeros((1, self.nstate))
        self._roller = mj_rollout.Rollout(nthread=0)  # runs on the calling thread: one core per simulator

    # ----------------------------------------------------------------- placing
    def check_start_pose(self, pose: np.ndarray) -> np.ndarray:
        """The pose as float (3,), or StartPoseError if it is not finite or the object would not
        be supported: its centre of mass must lie on the table top. A footprint overhanging an
        edge is allowed (push-to-edge passes through such poses)."""
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise StartPoseError(f"start pose must be three finite numbers (x, y, θ), got {np.asarray(pose).tolist()}")
        com = se2.transform_points(p, self.obj.com()[None, :2])[0]
        if not self.table.contains(com):
            raise StartPoseError(
                f"start pose {tuple(np.round(p, 4).tolist())}: the {self.obj.name}'s centre of mass "
                f"({com[0]:.3f}, {com[1]:.3f}) is off the {self.table.size[0]} m × {self.table.size[1]} m table "
                f"(x in ±{self.table.size[0] / 2}, y in ±{self.table.size[1] / 2})"
            )
        return p

    def place(self, pose: np.ndarray, pusher_xy: np.ndarray | None = None) -> None:
        """Put the object at rest at planar pose (x, y, θ), z from its geometry, and the rod at
        `pusher_xy` (default: a corner of the table, out of the way). Velocities are zero."""
        m, d, ix = self.model, self.data, self.index
        mujoco.mj_resetData(m, d)
        d.qpos[ix.obj_qpos : ix.obj_qpos + 3] = [pose[0], pose[1], self.rest_z]
        d.qpos[ix.obj_qpos + 3 : ix.obj_qpos + 7] = _yaw_quat(float(pose[2]))
        xy = np.asarray(pusher_xy) if pusher_xy is not None else np.array(self.table.size) / 2
        d.qpos[ix.pusher_qpos : ix.pusher_qpos + 2] = xy
        d.ctrl[:] = xy
        mujoco.mj_forward(m, d)

    def object_pose(self) -> np.ndarray:
        """Current planar pose (x, y, θ) of the object in the table frame."""
        q = self.data.qpos[self.index.obj_qpos : self.index.obj_qpos + 7]
        yaw, _ = yaw_and_tilt(q[3:7])
        return np.array([q[0], q[1], float(yaw)])

    # ----------------------------------------------------------------- one push
    def reference_path(self, start_pose: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rod start (2,), and reference positions and velocities (n_fixed, 2) in the table frame."""
        s = self.sim
        side = float(u[0])
        n_obj, _, _, _ = push_mod.face_frame(np.array(side), self.obj.size_xy)
        contact = push_mod.contact_point(np.asarray(u, dtype=np.float64), self.obj.size_xy)
        r = s.pusher_radius
        p0_obj = contact + n_obj * (r + s.clearance)
        p0 = se2.transform_points(start_pose, p0_obj[None])[0]
        c, sn = math.cos(start_pose[2]), math.sin(start_pose[2])
        inward = -np.array([c * n_obj[0] - sn * n_obj[1], sn * n_obj[0] + c * n_obj[1]])
        dt = s.timestep
        sa, va = _profile(self.n_approach, dt, s.clearance - s.approach_gap)
        sp, vp = _profile(self.n_push, dt, s.approach_gap + float(u[2]))
        sr, vr = _profile(self.n_retreat, dt, s.retreat_distance)
        travel = np.concatenate([sa, sa[-1] + sp, sa[-1] + sp[-1] - sr])
        speed = np.concatenate([va, vp, -vr])
        pos = p0 + travel[:, None] * inward
        vel = speed[:, None] * inward
        return p0, pos, vel

    def push(self, start_pose: np.ndarray, u: np.ndarray) -> PushResult:
        """Execute push u = (side, offset, distance) with the object at rest at `start_pose`."""
        u = push_mod.validate(u)[0]
        start = self.check_start_pose(start_pose)
        return self._push(start, u)

    def _push(self, start: np.ndarray, u: np.ndarray) -> PushResult:
        m, d, s = self.model, self.data, self.sim
        p0, ref_pos, ref_vel = self.reference_path(start, u)
        self.place(start, pusher_xy=p0)
        self._ctrl[0] = ref_pos + (s.pusher_kv / s.pusher_kp) * ref_vel
        mujoco.mj_getState(m, d, self._init[0], STATE_SPEC)
        self._roller.rollout([m], [d], self._init, self._ctrl, control_spec=CTRL_SPEC, skip_checks=True,
                             nstep=self.n_fixed, state=self._state, sensordata=self._sens)
        states = [self._state[0].copy()]
        sens = [self._sens[0].copy()]
        a, b = self.n_approach, self.n_approach + self.n_push
        pq = self.measurement.pusher_xy(self._state[0])
        tracking = float(np.max(np.linalg.norm(pq[a:b] - ref_pos[a:b], axis=1)))

        # settle in windows, holding the rod where the retreat ended
        self._wctrl[0] = ref_pos[-1]
        settled = False
        settle_steps = 0
        last = self._state[0, -1]
        while settle_steps < self.n_settle_max:
            if not np.isfinite(last).all() or self.measurement.fallen(last):
                break
            self._init[0] = last
            self._roller.rollout([m], [d], self._init, self._wctrl, control_spec=CTRL_SPEC, skip_checks=True,
                                 nstep=self.n_window, state=self._wstate, sensordata=self._wsens)
            states.append(self._wstate[0].copy())
            sens.append(self._wsens[0].copy())
            settle_steps += self.n_window
            last = self._wstate[0, -1]
            if self.measurement.at_rest(self._wstate[0]):
                settled = True
                break
        return self.measurement.result(start, u, np.concatenate(states), np.concatenate(sens), settled,
                                       settle_steps, tracking)

    # ----------------------------------------------------------------- sequences
    def execute_sequence(self, start_pose: np.ndarray, pushes: np.ndarray) -> SequenceResult:
        """Run pushes (K, 3) one after another, each from the measured pose after the previous one
        (the object re-placed at rest there). Stops at the first push that is not ok."""
        us = push_mod.validate(pushes) if len(np.asarray(pushes)) else np.zeros((0, 3))
        start = self.check_start_pose(start_pose)
        seq = SequenceResult(start=start)
        pose = start
        for i, u in enumerate(us):
            r = self._push(pose, u)
            seq.results.append(r)
            if not r.ok:
                seq.skipped = len(us) - i - 1
                break
            pose = r.end_pose
        return seq
