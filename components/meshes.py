"""Collision meshes of an object: convex pieces (STL files) read with numpy, their volumes,
centroids and bounding box, and the rigid transform that puts them in the object frame DESIGN.md
wants: resting on the table (the mesh-frame direction `up` turned to +z) with the origin at the
centre of the bounding box.

Plain numpy on purpose: `load_object` runs in every process that touches an object (planner,
learner, each simulator actor), and importing trimesh costs ~0.8 s there. Binary STL is what
CoACD and `activepusher object add` write; an ASCII STL falls back to trimesh.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from components.errors import UserError


class MeshError(UserError):
    """A mesh file that cannot be used; the message names the file and the reason."""


def read_stl(path: str | Path) -> np.ndarray:
    """Triangles (T, 3, 3) of an STL file (binary; ASCII through trimesh)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise MeshError(f"{p}: cannot read ({e.strerror})") from None
    if len(raw) >= 84:
        n = int(np.frombuffer(raw, dtype="<u4", count=1, offset=80)[0])
        if len(raw) == 84 + 50 * n:
            rec = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
            return np.frombuffer(raw, dtype=rec, count=n, offset=84)["v"].astype(np.float64)
    import trimesh  # ASCII STL: rare here, worth the import

    try:
        m = trimesh.load(p, file_type="stl", force="mesh")
    except Exception as e:  # noqa: BLE001 - any parser failure is an unreadable mesh
        raise MeshError(f"{p}: not a readable STL ({e})") from None
    if not isinstance(m, trimesh.Trimesh):
        raise MeshError(f"{p}: not a readable STL (no triangle mesh in it)")
    return np.asarray(m.triangles, dtype=np.float64)


def volume_and_centroid(tri: np.ndarray) -> tuple[float, np.ndarray]:
    """Volume and centroid of a closed triangle mesh (T, 3, 3) of uniform density, from signed
    tetrahedra to the origin (divergence theorem); orientation-independent in sign."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    v = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    vol = float(v.sum())
    if abs(vol) < 1e-15:
        return 0.0, tri.reshape(-1, 3).mean(0)
    centroid = (v[:, None] * (a + b + c) / 4.0).sum(0) / vol
    return abs(vol), centroid


@dataclass(frozen=True, eq=False)
class CollisionMesh:
    """The convex pieces of an object in the mesh's own frame, and the offset to the object frame."""

    files: tuple[Path, ...]
    triangles: tuple[np.ndarray, ...]  # per piece (T, 3, 3), mesh frame
    volumes: np.ndarray  # (P,) m³
    centroids: np.ndarray  # (P, 3), mesh frame

    @property
    def vertices(self) -> np.ndarray:
        return np.concatenate([t.reshape(-1, 3) for t in self.triangles])

    @property
    def centre(self) -> np.ndarray:
        """Bounding-box centre in the mesh frame: the object frame's origin (DESIGN.md)."""
        v = self.vertices
        return (v.min(0) + v.max(0)) / 2

    @property
    def extents(self) -> np.ndarray:
        return np.ptp(self.vertices, axis=0)


@functools.lru_cache(maxsize=64)
def _load(files: tuple[Path, ...], stamps: tuple[float, ...]) -> CollisionMesh:
    del stamps  # part of the cache key only: an edited file is read again
    tris, vols, cents = [], [], []
    for f in files:
        t = read_stl(f)
        if len(t) < 4:
            raise MeshError(f"{f}: {len(t)} triangles, not a closed solid")
        vol, c = volume_and_centroid(t)
        if vol <= 0:
            raise MeshError(f"{f}: zero volume (a flat or open piece)")
        tris.append(t)
        vols.append(vol)
        cents.append(c)
    return CollisionMesh(files=files, triangles=tuple(tris), volumes=np.array(vols), centroids=np.array(cents))


def rotation_to_z(up: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking direction `up` to +z (no turn about z beyond that)."""
    n = np.asarray(up, dtype=np.float64)
    n = n / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(n, z)
    s, c = float(np.linalg.norm(axis)), float(n @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


def quat_of(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (MuJoCo's convention)."""
    w = np.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    if w > 1e-6:
        return np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    q = np.zeros(4)
    q[i + 1] = np.sqrt(max(0.0, 1.0 + R[i, i] - R[j, j] - R[k, k])) / 2
    q[0] = (R[k, j] - R[j, k]) / (4 * q[i + 1])
    q[j + 1] = (R[j, i] + R[i, j]) / (4 * q[i + 1])
    q[k + 1] = (R[k, i] + R[i, k]) / (4 * q[i + 1])
    return q


@dataclass(frozen=True)
class PlacedMesh:
    """Collision pieces in the object frame: x' = R x + t, with R turning the resting direction
    `up` to +z and t putting the bounding-box centre at the origin."""

    R: np.ndarray
    t: np.ndarray
    pieces: tuple[np.ndarray, ...]  # vertices (N, 3) per piece, object frame
    centroids: np.ndarray  # (P, 3), object frame
    volumes: np.ndarray

    @property
    def extents(self) -> np.ndarray:
        v = np.concatenate(self.pieces)
        return np.ptp(v, axis=0)


@functools.lru_cache(maxsize=64)
def _place(cm: CollisionMesh, up: tuple[float, float, float]) -> PlacedMesh:
    R = rotation_to_z(np.array(up))
    rotated = [t.reshape(-1, 3) @ R.T for t in cm.triangles]
    v = np.concatenate(rotated)
    t = -(v.min(0) + v.max(0)) / 2
    return PlacedMesh(R=R, t=t, pieces=tuple(r + t for r in rotated), centroids=cm.centroids @ R.T + t,
                      volumes=cm.volumes)


def place_mesh(cm: CollisionMesh, up: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> PlacedMesh:
    """The pieces turned to rest on the table (`up`: the mesh-frame direction that points up)
    and centred on their bounding box (cached)."""
    return _place(cm, tuple(float(u) for u in up))


def load_collision_mesh(folder: Path, pattern: str) -> CollisionMesh:
    """The pieces `folder/pattern` (sorted by name), cached until a file changes."""
    files = tuple(sorted(Path(folder).glob(pattern)))
    if not files:
        raise MeshError(f"no collision pieces {pattern!r} in {folder}")
    return _load(files, tuple(f.stat().st_mtime for f in files))
