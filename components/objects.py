"""Object descriptions: the extents the push geometry needs and the physical properties the
simulator needs, loaded from `configs/objects/NAME.yaml`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from pydantic import Field

from components.config import CONFIG_ROOT, ConfigError, StrictModel, load

Positive = Annotated[float, Field(gt=0)]


class ObjectConfig(StrictModel):
    """One object lying on the table. `size_xy` is the oriented bounding box's footprint,
    whose centre is the object frame (DESIGN.md)."""

    name: str
    size_xy: tuple[Positive, Positive]
    height: Positive
    mass: Positive
    friction: Annotated[float, Field(ge=0, le=2)] = 0.2


OBJECTS_DIR = CONFIG_ROOT / "objects"


def known_objects(directory: Path = OBJECTS_DIR) -> list[str]:
    return sorted(p.stem for p in directory.glob("*.yaml"))


def load_object(name: str, overrides: list[str] | tuple[str, ...] = (), directory: Path = OBJECTS_DIR) -> ObjectConfig:
    """The named object's config; an unknown name lists the known ones."""
    path = directory / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown object {name!r}; known objects: {', '.join(known_objects(directory))}")
    obj = load(ObjectConfig, path, overrides)
    if obj.name != name:
        raise ConfigError(f"{path}: name {obj.name!r} does not match the file name {name!r}")
    return obj
