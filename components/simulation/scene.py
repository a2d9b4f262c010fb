"""Compose the MuJoCo scene with `mujoco.MjSpec` from the MJCF assets: the table and pusher
(`assets/scene/table.xml`), one obstacle (`assets/scene/obstacle.xml`) attached per configured
obstacle, and the object: its MJCF (`assets/.../<object>.xml`: convex collision pieces as mesh
geoms) attached for `geometry: mesh`, or its primitives built here for `geometry: primitives`.
Every number the configs own (table size, rod, servo gains, physics options, obstacle sizes,
masses, friction) is set from them after loading, so the MJCF files only give structure.
Contacts happen only through explicit `<pair>`s, so every coefficient is the one the configs say
(MuJoCo otherwise takes the max of the two geoms' values).

Frames: the world is the table frame (origin at the table-top centre, z = 0 on the top surface).
The pusher body sits at the world origin, so its slide-joint qpos is its world (x, y).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from components.config import ConfigError
from components.meshes import quat_of
from components.objects import GeomConfig, ObjectConfig
from components.scene import ObstacleConfig, TableConfig
from components.simulation.config import SimConfig
from components.simulation.mjcf import object_mjcf, obstacle_mjcf, scene_mjcf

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
    sensor_obstacle: tuple[int, ...]  # sensordata indices: object–obstacle contacts, one per obstacle
    sensor_mindist: int  # sensordata index: smallest object contact distance (negative: penetration)


def _add_object_geom(body: mujoco.MjsBody, g: GeomConfig, name: str, mass: float) -> None:
    geom = body.add_geom(name=name, type=_GEOM_TYPES[g.type])
    if g.type == "box":
        assert g.half_size is not None  # the config validator: boxes have one
        geom.size = list(g.half_size)
        geom.pos = list(g.pos)
        half = g.yaw / 2
        geom.quat = [np.cos(half), 0.0, 0.0, np.sin(half)]
    elif g.type == "sphere":
        geom.size = [g.radius, 0.0, 0.0]
        geom.pos = list(g.pos)
    else:
        geom.size = [g.radius, 0.0, 0.0]
        assert g.fromto is not None
        geom.fromto = list(g.fromto)
    geom.mass = float(mass)
    geom.contype = 0
    geom.conaffinity = 0
    geom.rgba = [0.85, 0.55, 0.2, 1.0]


def _load(path: Path) -> mujoco.MjSpec:
    """An MJCF asset as a spec, its asset files made absolute (so an attached copy, and the
    composed scene written back as XML, find them wherever they are read from)."""
    if not path.is_file():
        raise ConfigError(f"MJCF asset not found: {path}")
    spec = mujoco.MjSpec.from_file(str(path))
    for el in [*spec.meshes, *spec.textures]:
        if el.file and not Path(el.file).is_absolute():
            el.file = str(path.parent / el.file)
    return spec


def _attach_mesh_object(world: mujoco.MjsBody, obj: ObjectConfig, visual: bool) -> list[str]:
    """Attach the object's MJCF at its resting height; placement and masses from the config. Returns the
    collision geoms' names. Without `visual` the visual mesh is dropped before compiling
    (parsing a textured YCB mesh costs ~150 ms; the physics never sees it)."""
    child = _load(object_mjcf(obj))
    if not visual:
        for getter, name in ((child.geom, "object_visual"), (child.mesh, "visual"), (child.material, "visual"),
                             (child.texture, "visual")):
            el = getter(name)
            if el is not None:
                child.delete(el)
    frame = world.add_frame(pos=[0, 0, obj.rest_height()])
    body = frame.attach_body(child.body("object"), "object/", "")
    body.name = "object"
    body.add_freejoint(name="object_free")
    geoms = {g.name: g for g in body.geoms}
    names = [f"object/object_{i}" for i in range(len(obj.geom_masses()))]
    if set(geoms) - {"object/object_visual"} != set(names):
        raise ConfigError(f"{object_mjcf(obj)} has geoms {sorted(geoms)} but the config's mesh has {len(names)} "
                          "collision pieces: rewrite it with components.simulation.mjcf.write_object_mjcf")
    assert obj.mesh is not None
    placed = obj.mesh.placed()  # the object frame from the config, whatever the file says
    for g in geoms.values():
        g.pos, g.quat = placed.t.tolist(), quat_of(placed.R).tolist()
    for name, m in zip(names, obj.geom_masses()):
        geoms[name].mass = float(m)
    return names


def _add_primitive_object(world: mujoco.MjsBody, obj: ObjectConfig) -> list[str]:
    body = world.add_body(name="object", pos=[0, 0, obj.rest_height()])
    body.add_freejoint(name="object_free")
    names = [f"object_{i}" for i in range(len(obj.shape()))]
    for g, name, m in zip(obj.shape(), names, obj.geom_masses()):
        _add_object_geom(body, g, name, m)
    return names


def build_spec(obj: ObjectConfig, table: TableConfig, obstacles: list[ObstacleConfig], sim: SimConfig,
               visual: bool = False) -> mujoco.MjSpec:
    """The scene as an editable MjSpec (compile it with `.compile()`); `visual` keeps a mesh
    object's textured visual mesh (for rendering)."""
    spec = _load(scene_mjcf())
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
    top = spec.geom("table")
    top.size = [sx / 2, sy / 2, table.thickness / 2]
    top.pos = [0, 0, -table.thickness / 2]

    obj_geoms = _attach_mesh_object(world, obj, visual) if obj.uses_mesh else _add_primitive_object(world, obj)

    rod = spec.geom("pusher")
    rod.size = [sim.pusher_radius, 0, 0]
    rod.fromto = [0, 0, sim.pusher_bottom, 0, 0, sim.pusher_top]
    rod.mass = sim.pusher_mass
    for act in spec.actuators:
        act.set_to_position(kp=sim.pusher_kp, kv=sim.pusher_kv)

    obstacle_geoms = []
    for i, ob in enumerate(obstacles):
        frame = world.add_frame(pos=[ob.x, ob.y, 0])
        body = frame.attach_body(_load(obstacle_mjcf()).body("obstacle"), f"obstacle_{i}/", "")
        g = body.geoms[0]
        g.size = [ob.radius, ob.height / 2, 0]
        g.pos = [0, 0, ob.height / 2]
        obstacle_geoms.append(g.name)

    table_friction = [obj.friction, obj.friction, obj.torsional_friction, obj.rolling_friction, obj.rolling_friction]
    for g in obj_geoms:
        spec.add_pair(geomname1=g, geomname2="table", condim=obj.condim, friction=table_friction)
        spec.add_pair(geomname1=g, geomname2="pusher", condim=3, friction=[obj.pusher_friction] * 2 + [0, 0, 0])
        for o in obstacle_geoms:
            spec.add_pair(geomname1=g, geomname2=o, condim=3, friction=[obj.friction] * 2 + [0, 0, 0])

    found = 1 << int(mujoco.mjtConDataField.mjCONDATA_FOUND)
    dist = 1 << int(mujoco.mjtConDataField.mjCONDATA_DIST)
    for i in range(len(obstacles)):
        spec.add_sensor(name=f"hit_obstacle_{i}", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                        objname="object", reftype=mujoco.mjtObj.mjOBJ_BODY, refname=f"obstacle_{i}/obstacle",
                        intprm=[found, 0, 1])
    # reduce = 1: the contact with the smallest distance; negative distance is penetration
    spec.add_sensor(name="mindist", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_BODY,
                    objname="object", intprm=[dist, 1, 1])
    return spec


def build_model(
    obj: ObjectConfig, table: TableConfig, obstacles: list[ObstacleConfig], sim: SimConfig, visual: bool = False
) -> tuple[mujoco.MjModel, SceneIndex]:
    """Compile the scene and index the arrays the simulator reads."""
    model = build_spec(obj, table, obstacles, sim, visual).compile()
    j_obj = model.joint("object_free")
    j_px = model.joint("pusher_x")
    sensor_obstacle = tuple(int(model.sensor(f"hit_obstacle_{i}").adr[0]) for i in range(len(obstacles)))
    index = SceneIndex(
        obj_qpos=int(j_obj.qposadr[0]), obj_qvel=int(j_obj.dofadr[0]),
        pusher_qpos=int(j_px.qposadr[0]), pusher_qvel=int(j_px.dofadr[0]),
        obj_body=int(model.body("object").id),
        sensor_obstacle=sensor_obstacle, sensor_mindist=int(model.sensor("mindist").adr[0]),
    )
    return model, index
