"""MuJoCo push simulation: the only package in the project that imports mujoco.

Public API
----------
``PushSimulator(obj, table=None, obstacles=(), sim=None, visual=False)``
    One object (``components.objects.ObjectConfig``: its YCB/user mesh MJCF attached for
    ``geometry: mesh``, or its primitives; ``visual`` keeps the textured visual mesh, for
    rendering) on a finite table
    (``components.scene.TableConfig``, default 1.52 m × 0.80 m, table frame: origin at the
    table-top centre, z = 0 on the top surface) with cylinder obstacles
    (``components.scene.ObstacleConfig``) as real bodies and a pusher rod of radius
    ``sim.pusher_radius`` (0.01 m) on x/y slide joints with stiff position servos.

    ``sim.push(start_pose (3,), u (3,)) -> PushResult``
        One push u = (side, offset, distance) with the object at rest at start_pose (x, y, θ).
        Raises ``components.push.InvalidPushError`` for a push out of bounds and
        ``StartPoseError`` (a UserError) for a start pose whose footprint is off the table,
        both before simulating.
    ``sim.execute_sequence(start_pose, pushes (K, 3)) -> SequenceResult``
        Each push from the measured pose after the previous one; stops at the first push
        that is not ok (later pushes get status 'skipped', their poses are NaN).
    ``sim.place(pose)`` / ``sim.object_pose()``
        Put the object at rest at any planar pose (z from its geometry); read its pose back.

``PushResult`` fields: u, start_pose, end_pose (at rest, table frame), delta (ΔT in the start
frame = se2.relative(start, end)), status (a ``components.outcomes.Status``: 'ok',
'fell_off', 'tipped', 'unstable', 'not_settled'), hit_obstacle (a contact between the object
and any obstacle at any step), pusher_hit_obstacle (the rod, which has no contacts with obstacles and
passes through them, came within its radius of one), pusher_path (M, 2), object_path (M, 3), tracking_error,
max_tilt, min_distance, settle_time, steps.

``SequenceResult`` (``components.outcomes``, shared with the plan execution): start, results (the
PushResults run), skipped; properties poses (K+1, 3), statuses (K,), n_executed, stopped_early,
ok, hit_obstacle.

``SimConfig``: timestep, integrator, cone, pusher servo gains, clearance, approach/push/retreat
times, settle thresholds and cap, tip angle, penetration limit, etc. (validated StrictModel).

Figures: ``components.simulation.figures.plot_push`` / ``plot_sequence`` (matplotlib, top-down).
Video / textured snapshot: ``components.simulation.video.render_push_video`` where offscreen GL works.
Scene composition from the MJCF assets: ``components.simulation.scene.build_spec``; object MJCF
writing: ``components.simulation.mjcf.write_object_mjcf``.
"""

from components.outcomes import PushResult, SequenceResult
from components.simulation.config import SimConfig
from components.simulation.simulator import SKIPPED, PushSimulator, StartPoseError

__all__ = ["PushSimulator", "PushResult", "SequenceResult", "SimConfig", "StartPoseError", "SKIPPED"]
