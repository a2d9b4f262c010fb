"""Object descriptions: the extents the push geometry needs and the physical properties the
simulator needs, loaded from `configs/objects/NAME.yaml`.

An object's shape is either (`geometry: mesh`) the convex collision pieces of a mesh asset under
`assets/` (the paper's YCB objects, or one made by `activepusher object add`), or
(`geometry: primitives`) a list of MuJoCo primitives (boxes, capsules, cylinders, spheres).
Both are expressed in the object frame, whose origin is the centre of the oriented bounding box
(DESIGN.md): z = 0 is half way up the object. A mesh's own origin is wherever its author put it
(the authors' YCB meshes: the mesh origin, up to 1.7 cm off the box centre), so the pieces are
translated by their bounding-box centre; nothing on disk is rewritten.

The config is checked when loaded: the shape's bounding box must have the declared extents
(`size_xy`, `height`), so the push geometry (which only knows `size_xy`) and the simulated body
agree; for a mesh a mismatch is an error naming the measured extents. Mass: a mesh's pieces get
mass in proportion to their volume (uniform density, the centre of mass where the mesh puts it);
primitives by volume times `density_scale`, which is how the primitive mustard bottle expresses an
off-centre centre of mass without a separate inertia model.

Pure numpy: no MuJoCo here, so the planner and the learner can read objects without a simulator.
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, PrivateAttr, model_validator

from components.config import CONFIG_ROOT, REPO_ROOT, ConfigError, StrictModel, differences, known_names, load_named
from components.meshes import CollisionMesh, MeshError, PlacedMesh, load_collision_mesh, place_mesh

Positive = Annotated[float, Field(gt=0)]
Vec3 = tuple[float, float, float]

EXTENT_TOLERANCE = 1e-3  # m: the shape's bounding box vs declared extents / centring


REPO_ASSETS = REPO_ROOT / "assets"  # the scene MJCF and the YCB objects ship here


def assets_dir() -> Path:
    """Where `object add` writes object assets and relative mesh folders are looked up first:
    `assets/` in the repository, or $ACTIVEPUSHER_ASSETS_DIR."""
    return Path(os.environ.get("ACTIVEPUSHER_ASSETS_DIR") or REPO_ASSETS)


def objects_dir() -> Path:
    """Where object configs live: `configs/objects/`, or $ACTIVEPUSHER_OBJECTS_DIR."""
    return Path(os.environ.get("ACTIVEPUSHER_OBJECTS_DIR") or CONFIG_ROOT / "objects")


class ObjectResized(UserWarning):
    """An override of size_xy/height scaled an object's primitives (`load_object` says so)."""


class MeshConfig(StrictModel):
    """A mesh asset: a folder (relative to the assets folder, or absolute) holding the convex
    collision pieces, the visual mesh and the object's MJCF (collision pieces as mesh geoms,
    the visual mesh in a visual-only group)."""

    folder: str
    collision: str = "collision_*.stl"  # glob of the convex pieces, in the folder
    visual: str | None = "visual.obj"  # rendering only (figures, videos)
    mjcf: str = "object.xml"
    # the mesh-frame direction that points up when the object rests on the table (a stable pose
    # of the pieces' hull with their centre of mass, found with trimesh by `object add`)
    up: Vec3 = (0.0, 0.0, 1.0)
    # the placed pieces, read once per config: both extents checks, bounds, masses and the centre
    # of mass need them (keyed by what they are read from, so a changed copy reads its own)
    _placed: tuple[tuple[str, str, tuple[float, ...]], PlacedMesh] | None = PrivateAttr(default=None)

    def path(self) -> Path:
        """The folder: absolute as given, else under assets_dir(), else under the repository's assets/."""
        p = Path(self.folder)
        if p.is_absolute():
            return p
        for base in (assets_dir(), REPO_ASSETS):
            if (base / p).is_dir():
                return base / p
        return assets_dir() / p

    def collision_mesh(self) -> CollisionMesh:
        return load_collision_mesh(self.path(), self.collision)

    def placed(self) -> PlacedMesh:
        """The pieces in the object frame (resting, centred on their bounding box); found once per
        config (and the files read once per process until one changes, `components.meshes`)."""
        key = (str(self.path()), self.collision, tuple(float(u) for u in self.up))
        if self._placed is None or self._placed[0] != key:
            self._placed = (key, place_mesh(self.collision_mesh(), self.up))
        return self._placed[1]


class GeomConfig(StrictModel):
    """One primitive of the object's shape, in the object frame.

    box: `pos` and `half_size` (+ optional `yaw` about z); sphere: `pos` and `radius`;
    capsule / cylinder: `fromto` (the two end points of the axis) and `radius`.
    """

    type: Literal["box", "sphere", "capsule", "cylinder"]
    pos: Vec3 = (0.0, 0.0, 0.0)
    half_size: tuple[Positive, Positive, Positive] | None = None
    yaw: float = 0.0
    fromto: tuple[float, float, float, float, float, float] | None = None
    radius: Positive | None = None
    density_scale: Positive = 1.0  # relative density; masses follow volume × density_scale

    @model_validator(mode="after")
    def _fields_for_type(self) -> GeomConfig:
        if self.type == "box" and self.half_size is None:
            raise ValueError("a box needs half_size: [hx, hy, hz]")
        if self.type in ("sphere", "capsule", "cylinder") and self.radius is None:
            raise ValueError(f"a {self.type} needs radius")
        if self.type in ("capsule", "cylinder"):
            if self.fromto is None:
                raise ValueError(f"a {self.type} needs fromto: [x1, y1, z1, x2, y2, z2]")
            if np.linalg.norm(np.subtract(self.fromto[3:], self.fromto[:3])) <= 0:
                raise ValueError(f"a {self.type}'s fromto end points must differ")
        return self

    def axis_and_length(self) -> tuple[np.ndarray, float, np.ndarray]:
        """For capsules and cylinders: unit axis, length and centre."""
        assert self.fromto is not None  # the validator: capsules and cylinders have one
        a, b = np.asarray(self.fromto[:3]), np.asarray(self.fromto[3:])
        length = float(np.linalg.norm(b - a))
        return (b - a) / length, length, (a + b) / 2

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact axis-aligned bounding box (lo, hi) in the object frame."""
        if self.type == "box":
            c, s = math.cos(self.yaw), math.sin(self.yaw)
            assert self.half_size is not None  # the validator: boxes have one
            hx, hy, hz = self.half_size
            ex = abs(c) * hx + abs(s) * hy
            ey = abs(s) * hx + abs(c) * hy
            half = np.array([ex, ey, hz])
            p = np.asarray(self.pos)
            return p - half, p + half
        if self.type == "sphere":
            p = np.asarray(self.pos)
            return p - self.radius, p + self.radius
        assert self.fromto is not None and self.radius is not None
        a, b = np.asarray(self.fromto[:3]), np.asarray(self.fromto[3:])
        if self.type == "capsule":  # segment ⊕ ball
            return np.minimum(a, b) - self.radius, np.maximum(a, b) + self.radius
        axis, _, _ = self.axis_and_length()  # cylinder: segment ⊕ disc ⟂ axis
        disc = self.radius * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))
        return np.minimum(a, b) - disc, np.maximum(a, b) + disc

    def volume(self) -> float:
        if self.type == "box":
            assert self.half_size is not None
            return 8.0 * float(np.prod(self.half_size))
        if self.type == "sphere":
            assert self.radius is not None
            return 4.0 / 3.0 * math.pi * self.radius**3
        _, length, _ = self.axis_and_length()
        assert self.radius is not None
        cyl = math.pi * self.radius**2 * length
        return cyl + (4.0 / 3.0 * math.pi * self.radius**3 if self.type == "capsule" else 0.0)

    def centre(self) -> np.ndarray:
        return np.asarray(self.pos, dtype=float) if self.fromto is None else self.axis_and_length()[2]


class ObjectConfig(StrictModel):
    """One object lying on the table. `size_xy` is the oriented bounding box's footprint,
    whose centre is the object frame (DESIGN.md); `height` its extent along z.

    `geometry` picks the simulated shape: `mesh` (the asset `mesh`) or `primitives` (`geoms`;
    empty means a single box filling the bounding box, handy for tests and new objects).
    Friction: `friction` is the object–table sliding coefficient, `pusher_friction` the
    object–pusher one; `torsional_friction` and `rolling_friction` only act with condim 4 / 6.
    """

    name: str
    size_xy: tuple[Positive, Positive]
    height: Positive
    mass: Positive
    friction: Annotated[float, Field(ge=0, le=2)] = 0.2
    pusher_friction: Annotated[float, Field(ge=0, le=2)] = 0.2
    torsional_friction: Annotated[float, Field(ge=0, le=1)] = 0.001  # the authors' scene ("0.2 0.001 0.0001")
    rolling_friction: Annotated[float, Field(ge=0, le=1)] = 0.0001
    condim: Literal[1, 3, 4, 6] = 6
    geometry: Literal["mesh", "primitives"] = "primitives"
    mesh: MeshConfig | None = None
    geoms: list[GeomConfig] = Field(default_factory=list)

    @model_validator(mode="before")
    @classmethod
    def _fit_geometry_to_extents(cls, data: Any) -> Any:
        """When size_xy / height say otherwise than the primitives (e.g. an override
        `size_xy=[0.2, 0.3]`), rescale the primitives to the declared box: positions and box
        half-sizes per axis, radii by the mean scale across their axis. Exact for boxes; for
        other shapes the extents check below still decides.

        Only a disagreement the extents check would refuse (beyond EXTENT_TOLERANCE) is rescaled,
        so a validated config validates to itself: a capsule or cylinder rescaled once is within
        tolerance, not exact, and used to be rescaled again on every validation (a worker
        validating a cell's object simulated a slightly other shape than the cell recorded).
        The shipped YAMLs keep their primitives at the authors' sizes, declared to be resized to
        the mesh's extents; an override is said (`load_object` warns with the scale)."""
        if not isinstance(data, dict) or not data.get("geoms") or "size_xy" not in data or "height" not in data:
            return data
        try:
            geoms = [g if isinstance(g, GeomConfig) else GeomConfig.model_validate(g) for g in data["geoms"]]
            want = np.array([float(data["size_xy"][0]), float(data["size_xy"][1]), float(data["height"])])
        except Exception:  # noqa: BLE001 - let field validation report it
            return data
        boxes = [g.bounds() for g in geoms]
        lo, hi = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
        got, centre = hi - lo, (hi + lo) / 2
        if np.all(np.abs(got - want) <= EXTENT_TOLERANCE) or np.any(want <= 0):
            return data
        k = want / got
        out = []
        for g in geoms:
            d = g.model_dump()
            d["pos"] = tuple((np.asarray(g.pos) - centre) * k) if g.fromto is None else g.pos
            if g.type == "box":
                d["half_size"] = tuple(np.asarray(g.half_size) * k)
            elif g.type == "sphere":
                assert g.radius is not None
                d["radius"] = g.radius * float(np.mean(k))
            else:
                assert g.fromto is not None and g.radius is not None
                a, b = np.asarray(g.fromto[:3]), np.asarray(g.fromto[3:])
                d["fromto"] = tuple(np.concatenate([(a - centre) * k, (b - centre) * k]))
                axis, _, _ = g.axis_and_length()
                weights = 1.0 - axis**2
                d["radius"] = g.radius * float((weights * k).sum() / weights.sum())
            out.append(d)
        return {**data, "geoms": out}

    @model_validator(mode="after")
    def _mesh_matches_extents(self) -> ObjectConfig:
        if self.geometry != "mesh":
            return self
        if self.mesh is None:
            raise ValueError("geometry: mesh needs a mesh: {folder: ...} section")
        try:
            got = self.mesh.placed().extents
        except MeshError as e:
            raise ValueError(str(e)) from None
        want = np.array([self.size_xy[0], self.size_xy[1], self.height])
        if np.any(np.abs(got - want) > EXTENT_TOLERANCE):
            raise ValueError(
                f"the collision mesh {self.mesh.path()} spans {np.round(got, 4).tolist()} m (x, y, z) but "
                f"size_xy/height say {want.tolist()} (tolerance {EXTENT_TOLERANCE} m): set them to the mesh's "
                f"extents, or use geometry: primitives to resize"
            )
        return self

    @model_validator(mode="after")
    def _geometry_matches_extents(self) -> ObjectConfig:
        if not self.geoms:
            return self
        lo, hi = self.bounds()
        want = np.array([self.size_xy[0], self.size_xy[1], self.height])
        got = hi - lo
        centre = (hi + lo) / 2
        if np.any(np.abs(got - want) > EXTENT_TOLERANCE):
            raise ValueError(
                f"geoms span {np.round(got, 4).tolist()} m but size_xy/height say {want.tolist()} "
                f"(tolerance {EXTENT_TOLERANCE} m)"
            )
        if np.any(np.abs(centre) > EXTENT_TOLERANCE):
            raise ValueError(
                f"geoms' bounding box is centred at {np.round(centre, 4).tolist()}, not at the object "
                f"frame origin (the bounding-box centre, DESIGN.md)"
            )
        return self

    def shape(self) -> list[GeomConfig]:
        """The primitives, with the default single box when none are given."""
        if self.geoms:
            return list(self.geoms)
        hx, hy = self.size_xy[0] / 2, self.size_xy[1] / 2
        return [GeomConfig(type="box", half_size=(hx, hy, self.height / 2))]

    @property
    def uses_mesh(self) -> bool:
        return self.geometry == "mesh"

    def mesh_pieces(self) -> list[np.ndarray]:
        """The collision pieces' vertices, each (N, 3), in the object frame (mesh geometry only)."""
        assert self.mesh is not None  # the validator: geometry mesh has one
        return list(self.mesh.placed().pieces)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box (lo, hi) of the simulated shape in the object frame."""
        if self.uses_mesh:
            v = np.concatenate(self.mesh_pieces())
            return v.min(0), v.max(0)
        boxes = [g.bounds() for g in self.shape()]
        return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)

    def geom_masses(self) -> np.ndarray:
        """Mass (kg) of each collision piece (mesh: by volume) or primitive (volume × density_scale),
        scaled to the total `mass`."""
        if self.uses_mesh:
            assert self.mesh is not None
            w = self.mesh.placed().volumes
        else:
            w = np.array([g.volume() * g.density_scale for g in self.shape()])
        return self.mass * w / w.sum()

    def com(self) -> np.ndarray:
        """Centre of mass (3,) in the object frame (pieces weighted by their masses)."""
        m = self.geom_masses()
        if self.uses_mesh:
            assert self.mesh is not None
            centres = self.mesh.placed().centroids
        else:
            centres = np.array([g.centre() for g in self.shape()])
        return (m[:, None] * centres).sum(0) / m.sum()

    def rest_height(self) -> float:
        """z of the object frame when resting on the table top (z = 0): its lowest point lifted to 0."""
        return float(-self.bounds()[0][2])

    def footprint(self) -> np.ndarray:
        """Corners (4, 2) of the bounding-box footprint in the object frame, counter-clockwise."""
        hx, hy = self.size_xy[0] / 2, self.size_xy[1] / 2
        return np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])

    def circumradius(self) -> float:
        """Distance from the origin to the farthest footprint corner."""
        return float(math.hypot(self.size_xy[0] / 2, self.size_xy[1] / 2))


def known_objects(directory: Path | None = None) -> list[str]:
    return known_names(directory or objects_dir())


def load_object(name: str, overrides: list[str] | tuple[str, ...] = (), directory: Path | None = None) -> ObjectConfig:
    """The named object's config; an unknown name lists the known ones.

    An override of size_xy/height on an object simulated with primitives scales them to the new
    box (a larger box is a fair experiment, so it is not refused) and says so with an
    `ObjectResized` warning naming the scale per axis: the simulated shape is then not the one its
    YAML describes, and only approximately so for capsules and cylinders. (An object simulated
    with its mesh refuses a size its mesh does not have.)"""
    obj = load_named(ObjectConfig, directory or objects_dir(), "object", name, overrides)
    if overrides and obj.geoms:
        base = load_named(ObjectConfig, directory or objects_dir(), "object", name)
        was, now = np.array([*base.size_xy, base.height]), np.array([*obj.size_xy, obj.height])
        if np.any(np.abs(now - was) > EXTENT_TOLERANCE):
            warnings.warn(ObjectResized(
                f"object {name}: size_xy/height set to {now.round(4).tolist()} (its config: {was.round(4).tolist()}): "
                f"its primitives are scaled by {(now / was).round(3).tolist()} (x, y, z) to fit"), stacklevel=2)
    return obj


def check_stored_object(meta: dict[str, Any], obj: ObjectConfig, source: str) -> None:
    """Refuse a dataset collected with another version of `obj` than today's config.

    Learning reads the object's geometry from its config while execution runs under the object
    stored in the dataset; one object for both, so a dataset whose stored object differs from
    today's YAML is refused (ConfigError naming the differing fields), never silently mixed.
    A dataset that stores no object config (not written by `collect`) cannot be compared."""
    stored = meta.get("object_config")
    if stored is None:
        return
    diff = differences(obj.model_dump(mode="json"), stored)  # in the config's field order
    if diff:
        raise ConfigError(f"{source} was collected with another {obj.name!r} than its config today "
                          f"(differs in: {', '.join(diff)}); collect the dataset again or restore the object's config")
