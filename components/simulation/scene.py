"""Compose the MuJoCo scene programmatically with `mujoco.MjSpec`: a finite table box, one free
object made of primitives, the pusher rod on two slide joints, and cylinder obstacles as real
bodies. Contacts happen only through explicit `<pair>`s, so every coefficient is the one the
configs say (MuJoCo otherwise takes the max of the two geoms' values).

Frames: the world is the table frame (origin at the table-top centre, z = 0 on the top surface).
The pusher body sits at the world origin, so its slide-joint qpos is its world (x, y).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from components.objects import GeomConfig, ObjectConfig
from components.scene import ObstacleConfig, TableConfig
from components.simulation.config import SimConfig

_GEOM_TYPES = {
    "box": mujoco.mjtGeom.mjGEOM_BOX,
    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
    "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
}
_INTEGRATORS = {
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "Euler": mujoco.mjtIntegrator.mjINT_EULER,
    "RK4": mujoco.mjtIntegrator.mjINT_RK4,
}
_CONES = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}


@dataclass(frozen=True)
class SceneIndex:
    """Where things live in the compiled model's arrays."""

    obj_qpos: int  # start of the object's free joint in qpos (x, y, z, qw, qx, qy, qz)
    obj_qvel: int  # start of its 6 velocities (linear world, angular body)
    pusher_qpos: int  # start of the pusher's (x, y) slide joints in qpos
    pusher_qvel: int
    obj_body: int
    sensor_obstacle: int  # sensordata index: number of object–obstacle contacts (-1: no obstacles)
    sensor_mindist: int  # sensordata index: smallest object contact distance (negative: penetration)


def _add_object_geom(body: mujoco.MjsBody, g: GeomConfig, name: str, mass: float) -> None:
    geom = body.add_geom(name=name, type=_GEOM_TYPES[g.type])
    if g.type == "box":
        geom.size = list(g.half_size)
        geom.pos = list(g.pos)
        half = g.yaw / 2
        geom.quat = [np.cos(half), 0.0, 0.0, np.sin(half)]
    elif g.type == "sphere":
        geom.size = [g.radius, 0.0, 0.0]
        geom.pos = list(g.pos)
    else:
        geom.size = [g.radius, 0.0, 0.0]
        geom.fromto = list(g.fromto)
    geom.mass = float(mass)
    geom.contype = 0
    geom.conaffinity = 0
    geom.rgba = [0.85, 0.55, 0.2, 1.0]


def build_spec(obj: ObjectConfig, table: TableConfig, obstacles: list[ObstacleConfig], sim: SimConfig) -> mujoco.MjSpec:
    """The scene as an editable MjSpec (compile it with `.compile()`)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"push_{obj.name}"
    opt = spec.option
    opt.timestep = sim.timestep
    opt.integrator = _INTEGRATORS[sim.integrator]
    opt.cone = _CONES[sim.cone]
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = sim.solver_iterations
    # multi-point convex contacts (flat cylinder base on the box table) are on by default in 4.x

    world = spec.worldbody
    sx, sy = table.size
    world.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[sx / 2, sy / 2, table.thickness / 2],
        pos=[0, 0, -table.thickness / 2], contype=0, conaffinity=0, rgba=[0.6, 0.6, 0.6, 1],
    )

    body = world.add_body(name="object", pos=[0, 0, obj.rest_height()])
    body.add_freejoint(name="object_free")
    shape = obj.shape()
    masses = obj.geom_masses()
    obj_geoms = [f"object_{i}" for i in range(len(shape))]
    for g, name, m in zip(shape, obj_geoms, masses):
        _add_object_geom(body, g, name, m)

    pusher = world.add_body(name="pusher", pos=[0, 0, 0])
    for axis, jn in (([1, 0, 0], "pusher_x"), ([0, 1, 0], "pusher_y")):
        pusher.add_joint(name=jn, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
    rod = pusher.add_geom(name="pusher", type=mujoco.mjtGeom.mjGEOM_CAPSULE, contype=0, conaffinity=0,
                          rgba=[0.2, 0.3, 0.8, 1])
    rod.size = [sim.pusher_radius, 0, 0]
    rod.fromto = [0, 0, sim.pusher_bottom, 0, 0, sim.pusher_top]
    rod.mass = sim.pusher_mass
    for jn in ("pusher_x", "pusher_y"):
        act = spec.add_actuator(name=f"servo_{jn[-1]}", target=jn, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=sim.pusher_kp, kv=sim.pusher_kv)

    holder = world.add_body(name="obstacles")
    obstacle_geoms = []
    for i, ob in enumerate(obstacles):
        name = f"obstacle_{i}"
        holder.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[ob.radius, ob.height / 2, 0],
                        pos=[ob.x, ob.y, ob.height / 2], contype=0, conaffinity=0, rgba=[0.7, 0.1, 0.1, 1])
        obstacle_geoms.append(name)

    table_friction = [obj.friction, obj.friction, obj.torsional_friction, obj.rolling_friction, obj.rolling_friction]
    for g in obj_geoms:
        spec.add_pair(geomname1=g, geomname2="table", condim=obj.condim, friction=table_friction)
        spec.add_pair(geomname1=g, geomname2="pusher", condim=3, friction=[obj.pusher_friction] * 2 + [0, 0, 0])
        for o in obstacle_geoms:
            spec.add_pair(geomname1=g, geomname2=o, condim=3, friction=[obj.friction] * 2 + [0, 0, 0])

    found = 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)
    dist = 1 << int(mujoco.mjtConDataField.mjCONDATA_DIST)
    if obstacles:
        spec.add_sensor(name="hit_obstacle", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                        objname="object", reftype=mujoco.mjtObj.mjOBJ_BODY, refname="obstacles", intprm=[found, 0, 1])
    # reduce = 1: the contact with the smallest distance; negative distance is penetration
    spec.add_sensor(name="mindist", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname="object", intprm=[dist, 1, 1])
    return spec


def build_model(
    obj: ObjectConfig, table: TableConfig, obstacles: list[ObstacleConfig], sim: SimConfig
) -> tuple[mujoco.MjModel, SceneIndex]:
    """Compile the scene and index the arrays the simulator reads."""
    model = build_spec(obj, table, obstacles, sim).compile()
    j_obj = model.joint("object_free")
    j_px = model.joint("pusher_x")
    sensor_obstacle = model.sensor("hit_obstacle").adr[0] if obstacles else -1
    index = SceneIndex(
        obj_qpos=int(j_obj.qposadr[0]), obj_qvel=int(j_obj.dofadr[0]),
        pusher_qpos=int(j_px.qposadr[0]), pusher_qvel=int(j_px.dofadr[0]),
        obj_body=int(model.body("object").id),
        sensor_obstacle=int(sensor_obstacle), sensor_mindist=int(model.sensor("mindist").adr[0]),
    )
    return model, index
