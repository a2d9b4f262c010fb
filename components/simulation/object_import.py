"""Bring your own object: a mesh (OBJ/STL, a scan or a CAD export) becomes an asset folder
(convex collision pieces, the visual mesh, its MJCF) and an object config, like the YCB objects.

Steps (`import_object`): load with trimesh and check it (readable, one watertight solid with a
volume); choose the resting pose (`--flat`: the most stable pose of its hull, largest support;
`--upright`: the stable pose nearest to how the mesh is given); turn the footprint so its
minimum-area bounding box lies along x/y; decompose into convex pieces with CoACD; measure the
extents; refuse a mesh that does not fit on the table. Only then are files written.
"""

from __future__ import annotations

import re
import shutil
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from components.config import ConfigError, check_value
from components.meshes import rotation_to_z
from components.objects import ObjectConfig, assets_dir, known_objects, objects_dir
from components.paths import PathError, check_output, require_file
from components.scene import TableConfig

if TYPE_CHECKING:  # for the annotations only: the functions import it where they use it (~1 s to import)
    import trimesh

NAME_RE = re.compile(r"^[a-z][a-z0-9_]{0,39}$")
RESERVED = {"ycb", "scene"}  # folders under assets/ that are not user objects
MIN_EXTENT = 0.005  # m: anything thinner is degenerate for pushing
# CoACD settings: coarse (a push sees the hull of each part), seconds on a small mesh
COACD = dict(threshold=0.1, max_convex_hull=8, preprocess_mode="off", resolution=1000, mcts_iterations=50,
             mcts_max_depth=2, mcts_nodes=10, decimate=True, max_ch_vertex=32, seed=0)


class ObjectImportError(ConfigError):
    """Bad input for `object add`; nothing has been written."""


@dataclass
class ImportedObject:
    name: str
    config: ObjectConfig
    folder: Path
    config_path: Path
    pieces: int
    seconds: float

    def summary(self) -> str:
        c = self.config
        return (f"object {self.name}: {c.size_xy[0]:.4f} x {c.size_xy[1]:.4f} x {c.height:.4f} m, {c.mass:g} kg, "
                f"friction {c.friction:g}, {self.pieces} convex pieces ({self.seconds:.1f} s) -> {self.folder}, "
                f"{self.config_path}")


def resting_up(mesh: trimesh.Trimesh, com: np.ndarray, flat: bool) -> np.ndarray:
    """The mesh-frame direction that points up when it rests on the table: a stable pose of the
    convex hull with this centre of mass (trimesh), the most probable one for `flat`, else the one
    whose up direction is nearest the mesh's own +z (the object as it was modelled)."""
    import trimesh

    poses, prob = trimesh.poses.compute_stable_poses(mesh.convex_hull, center_mass=com, n_samples=1)
    if len(poses) == 0:
        return np.array([0.0, 0.0, 1.0])
    ups = np.array([T[2, :3] for T in poses])  # row 2 of R: the mesh direction mapped to +z
    best = int(np.argmax(prob)) if flat else int(np.argmax(ups[:, 2]))
    return ups[best] / np.linalg.norm(ups[best])


def footprint_yaw(xy: np.ndarray) -> float:
    """The turn about z that aligns the minimum-area bounding rectangle of points (N, 2) with the
    axes, the longer side along y (as the YCB objects lie)."""
    from scipy.spatial import ConvexHull

    h = xy[ConvexHull(xy).vertices]
    best = (np.inf, 0.0)
    for i in range(len(h)):
        e = h[(i + 1) % len(h)] - h[i]
        a = float(np.arctan2(e[1], e[0]))
        c, s = np.cos(-a), np.sin(-a)
        q = h @ np.array([[c, s], [-s, c]])
        area = float(np.ptp(q[:, 0]) * np.ptp(q[:, 1]))
        if area < best[0] - 1e-12:
            best = (area, -a if np.ptp(q[:, 0]) <= np.ptp(q[:, 1]) else -a + np.pi / 2)
    return best[1]


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def load_mesh(path: Path) -> trimesh.Trimesh:
    """The mesh at `path` as one trimesh.Trimesh, or ObjectImportError saying why not."""
    import trimesh

    try:
        require_file(path, "--mesh")
    except PathError as e:
        raise ObjectImportError(str(e)) from None
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):  # the error below says what matters
            warnings.simplefilter("ignore")
            mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # noqa: BLE001 - whatever the parser says, it is unreadable
        raise ObjectImportError(f"--mesh {path}: not a readable mesh ({type(e).__name__}: {e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) < 4:
        raise ObjectImportError(f"--mesh {path}: no triangles found (an OBJ or STL surface mesh is needed)")
    if not mesh.is_watertight:
        raise ObjectImportError(f"--mesh {path}: not watertight (holes or open edges): a closed surface is "
                                "needed for its volume and centre of mass; repair it (e.g. in Blender/MeshLab)")
    if not mesh.is_volume or mesh.volume <= 1e-9:
        raise ObjectImportError(f"--mesh {path}: degenerate (no enclosed volume, or inside-out faces)")
    ext = mesh.extents
    if ext.min() < MIN_EXTENT:
        raise ObjectImportError(f"--mesh {path}: degenerate: its extents {np.round(ext, 4).tolist()} m have a side "
                                f"thinner than {MIN_EXTENT} m (units? the mesh must be in metres)")
    return mesh


def check_inputs(name: str, mass: float, friction: float, force: bool) -> None:
    if not NAME_RE.match(name) or name in RESERVED:
        raise ObjectImportError(f"object name {name!r}: use lower-case letters, digits and _ (starting with a "
                                f"letter, at most 40), not {', '.join(sorted(RESERVED))}")
    for field, value in (("mass", mass), ("friction", friction)):  # ObjectConfig owns their ranges
        try:
            check_value(ObjectConfig, field, value, label=f"--{field}")
        except ConfigError as e:
            raise ObjectImportError(str(e)) from None
    try:  # where it will be written, before any work: a file in the way would fail after CoACD
        check_output(assets_dir() / name, "the object's assets")
        check_output(objects_dir() / f"{name}.yaml", "the object's config", folder=False)
    except PathError as e:
        raise ObjectImportError(str(e)) from None
    exists = name in known_objects() or (assets_dir() / name).exists()
    if exists and not force:
        raise ObjectImportError(f"object {name!r} already exists ({objects_dir() / (name + '.yaml')}); "
                                "pass --force to overwrite it")
    if exists and name in known_objects():
        from components.objects import load_object

        try:
            old = load_object(name)
        except ConfigError:
            old = None
        if old is not None and (old.mesh is None or Path(old.mesh.folder) != Path(name)):
            raise ObjectImportError(f"object {name!r} is not one made by `object add` (its shape lives elsewhere); "
                                    "choose another name")


def import_object(name: str, mesh_path: Path, mass: float, friction: float = 0.2, flat: bool = False,
                  force: bool = False, table: TableConfig | None = None, margin: float = 0.1) -> ImportedObject:
    """Check everything, decompose, then write assets/NAME/ and configs/objects/NAME.yaml."""
    import coacd
    import trimesh

    t0 = time.perf_counter()
    check_inputs(name, mass, friction, force)
    mesh = load_mesh(Path(mesh_path))
    # rest it on the table, footprint box along x/y, origin at the box centre
    up = resting_up(mesh, mesh.center_mass, flat)
    R = rotation_to_z(up)
    v = mesh.vertices @ R.T
    R = _rot_z(footprint_yaw(v[:, :2])) @ R
    T = np.eye(4)
    T[:3, :3] = R
    mesh = mesh.copy()
    mesh.apply_transform(T)
    lo, hi = mesh.bounds
    mesh.apply_translation(-(lo + hi) / 2)
    table = table or TableConfig()
    ext = mesh.extents
    room = np.array(table.size) - 2 * margin
    if np.hypot(ext[0], ext[1]) > room.min():
        raise ObjectImportError(f"--mesh {mesh_path}: footprint {ext[0]:.3f} x {ext[1]:.3f} m is too large for the "
                                f"{table.size[0]} x {table.size[1]} m table (its circumcircle must fit inside "
                                f"{room.min():.2f} m, the table less a {margin} m margin on each side; units?)")
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(mesh.vertices, mesh.faces), **COACD)
    pieces = [trimesh.Trimesh(np.asarray(pv), np.asarray(pf)).convex_hull for pv, pf in parts]
    pieces = [p for p in pieces if p.volume > 1e-12]
    if not pieces:
        raise ObjectImportError(f"--mesh {mesh_path}: the convex decomposition produced no solid pieces")

    # write into a staging folder, check the result as the simulator will read it, then move it
    # into place (replacing an old one only with --force, checked above)
    folder = assets_dir() / name
    staging = assets_dir() / f".{name}.staging"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    for i, p in enumerate(pieces):
        p.export(staging / f"collision_{i}.stl")
    mesh.export(staging / "visual.obj")
    allv = np.concatenate([p.vertices for p in pieces])
    ext = np.ptp(allv, axis=0)
    cfg: dict[str, Any] = {
        "name": name,
        "size_xy": [round(float(ext[0]), 5), round(float(ext[1]), 5)],
        "height": round(float(ext[2]), 5),
        "mass": float(mass),
        "friction": float(friction),
        "pusher_friction": float(friction),
        "condim": 6,
        "geometry": "mesh",
        "mesh": {"folder": name, "collision": "collision_*.stl", "visual": "visual.obj", "mjcf": "object.xml"},
    }
    from components.config import validate
    from components.simulation.mjcf import write_object_mjcf

    try:
        staged = validate(ObjectConfig, {**cfg, "mesh": {**cfg["mesh"], "folder": str(staging)}}, f"object {name}")
        write_object_mjcf(staged)
    except Exception:
        shutil.rmtree(staging)
        raise
    if folder.exists():
        shutil.rmtree(folder)
    staging.rename(folder)
    obj = validate(ObjectConfig, cfg, f"object {name}")
    config_path = objects_dir() / f"{name}.yaml"
    config_path.parent.mkdir(parents=True, exist_ok=True)
    header = (f"# {name}: added by `activepusher object add` from {Path(mesh_path).name}\n"
              f"# ({len(pieces)} CoACD convex pieces; extents measured from them; the box model is "
              f"geometry: primitives)\n")
    config_path.write_text(header + yaml.safe_dump(cfg, sort_keys=False))
    return ImportedObject(name=name, config=obj, folder=folder, config_path=config_path, pieces=len(pieces),
                          seconds=time.perf_counter() - t0)
