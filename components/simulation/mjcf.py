"""MJCF files of the assets: an object's MJCF (its convex collision pieces as mesh geoms in the
object frame, the visual mesh in a visual-only group) written from its config, and the paths of
the scene's MJCF (table + pusher, obstacle) that `scene.py` composes with MjSpec.

Writing is plain XML (no MuJoCo needed); `scene.py` loads what is written here, so one function
decides the layout of every object MJCF, the YCB ones and those of `activepusher object add`.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from components.meshes import quat_of
from components.objects import REPO_ASSETS, ObjectConfig

COLLISION_GROUP = 3  # hidden by default in MuJoCo's viewer and renderer
VISUAL_GROUP = 2  # shown by default
OBJECT_RGBA = "0.85 0.55 0.2 1"


def scene_mjcf() -> Path:
    """The table, the pusher rod and its servos (numbers set from configs when composed)."""
    return REPO_ASSETS / "scene" / "table.xml"


def obstacle_mjcf() -> Path:
    """One cylinder obstacle (attached once per obstacle, radius/height/position from configs)."""
    return REPO_ASSETS / "scene" / "obstacle.xml"


def object_mjcf(obj: ObjectConfig) -> Path:
    assert obj.mesh is not None  # a mesh object
    return obj.mesh.path() / obj.mesh.mjcf


def _fmt(v: ArrayLike) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def texture_of(obj_file: Path) -> str | None:
    """The diffuse texture (map_Kd) named by an OBJ's material library, if any."""
    lib = None
    for line in obj_file.open(errors="replace"):
        if line.startswith("mtllib"):
            lib = obj_file.parent / line.split(None, 1)[1].strip()
            break
        if line.startswith(("v ", "f ")):
            break
    if lib is None or not lib.is_file():
        return None
    m = re.search(r"^\s*map_Kd\s+(\S+)", lib.read_text(errors="replace"), flags=re.M)
    return m.group(1) if m and (lib.parent / m.group(1)).is_file() else None


def object_mjcf_text(obj: ObjectConfig) -> str:
    """The MJCF of a mesh object: body `object` in the object frame (each mesh geom placed by the
    transform that rests the mesh on the table with its box centre at the origin), collision pieces
    `object_<i>` with masses by volume summing to `mass`, the visual mesh `object_visual`
    (massless, no contacts). Paths are relative to the file itself."""
    assert obj.mesh is not None  # a mesh object
    folder = obj.mesh.path()
    cm = obj.mesh.collision_mesh()
    placed = obj.mesh.placed()
    frame: dict[str, Any] = {"pos": _fmt(placed.t)}  # Any: mypy would match a str dict to SubElement's attrib
    if not np.allclose(placed.R, np.eye(3)):
        frame["quat"] = _fmt(quat_of(placed.R))
    root = ET.Element("mujoco", model=obj.name)
    root.append(ET.Comment(f" {obj.name}: written by components.simulation.mjcf from its object config; "
                           "the simulator resets placement, masses and contacts from the config when it composes a scene "))
    ET.SubElement(root, "compiler", meshdir=".", texturedir=".")
    asset = ET.SubElement(root, "asset")
    body_parent = ET.SubElement(root, "worldbody")
    body = ET.SubElement(body_parent, "body", name="object")
    masses = obj.geom_masses()
    for i, (f, m) in enumerate(zip(cm.files, masses)):
        ET.SubElement(asset, "mesh", name=f"collision_{i}", file=f.relative_to(folder).as_posix())
        ET.SubElement(body, "geom", name=f"object_{i}", type="mesh", mesh=f"collision_{i}", **frame,
                      mass=f"{m:.6g}", group=str(COLLISION_GROUP), contype="0", conaffinity="0", rgba=OBJECT_RGBA)
    if obj.mesh.visual and (folder / obj.mesh.visual).is_file():
        ET.SubElement(asset, "mesh", name="visual", file=obj.mesh.visual)
        tex = texture_of(folder / obj.mesh.visual)
        if tex:
            ET.SubElement(asset, "texture", name="visual", type="2d", file=tex)
            ET.SubElement(asset, "material", name="visual", texture="visual", specular="0.1")
        else:
            ET.SubElement(asset, "material", name="visual", rgba=OBJECT_RGBA)
        ET.SubElement(body, "geom", name="object_visual", type="mesh", mesh="visual", **frame, material="visual",
                      mass="0", group=str(VISUAL_GROUP), contype="0", conaffinity="0")
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def write_object_mjcf(obj: ObjectConfig) -> Path:
    path = object_mjcf(obj)
    path.write_text(object_mjcf_text(obj))
    return path
