"""Typed, validated configuration: YAML files plus `a.b=value` overrides, checked by pydantic
models that forbid unknown keys, so a typo or an out-of-range number fails before any work
with a message that names the key, the value and what is allowed.

Each area defines its own schema next to the code that uses it (by subclassing
`StrictModel`); this module only holds the shared machinery.
"""

from __future__ import annotations

import copy
import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError
from pydantic_core import ErrorDetails

from components.errors import UserError

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_ROOT = REPO_ROOT / "configs"

M = TypeVar("M", bound=BaseModel)


class ConfigError(UserError):
    """A configuration that cannot be used; the message says where and why."""


class StrictModel(BaseModel):
    """Base for every config schema: unknown keys are errors, values are validated on assignment."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; a missing file or a non-mapping top level is a ConfigError."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping of keys to values, got {type(data).__name__}")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """'a.b=value' → (['a', 'b'], value); the value is read as YAML, so 3, 0.5, true, [1, 2] work."""
    if "=" not in text:
        raise ConfigError(f"override {text!r} must look like key.path=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".")]
    if not key.strip() or any(not p for p in parts):
        raise ConfigError(f"override {text!r}: the key path {key!r} is malformed")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as e:
        raise ConfigError(f"override {text!r}: the value {raw!r} is not valid YAML: {e}") from e
    return parts, value


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """A copy of `data` with each override applied; unknown keys are left for validation to reject."""
    out = copy.deepcopy(data)
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(
                    f"override {text!r}: {'.'.join(parts[: i + 1])} is a value ({nxt!r}), not a section"
                )
            node = nxt
        node[parts[-1]] = value
    return out


def _describe(err: ErrorDetails) -> str:
    key = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        return f"{key}: unknown key (value {err['input']!r})"
    if err["type"] == "missing":
        return f"{key}: required key is missing"
    msg = err["msg"].removeprefix("Value error, ")
    if isinstance(err["input"], dict):  # a check across a whole section: its message names the keys
        return f"{key}: {msg}"
    return f"{key} = {err['input']!r}: {msg}"


def validate(model_cls: type[M], data: dict[str, Any], source: str = "config") -> M:
    """Build `model_cls` from `data`, turning pydantic's errors into one readable ConfigError."""
    try:
        return model_cls.model_validate(data)
    except ValidationError as e:
        lines = [_describe(err) for err in e.errors(include_url=False)]
        allowed = _allowed_keys_hint(model_cls, e)
        raise ConfigError(f"invalid {source}:\n  " + "\n  ".join(lines) + allowed) from None


def _allowed_keys_hint(model_cls: type[BaseModel], e: ValidationError) -> str:
    hints = []
    for err in e.errors(include_url=False):
        if err["type"] != "extra_forbidden":
            continue
        node: Any = model_cls
        for part in err["loc"][:-1]:
            field = node.model_fields.get(str(part)) if isinstance(node, type) and issubclass(node, BaseModel) else None
            node = field.annotation if field is not None else None
        if isinstance(node, type) and issubclass(node, BaseModel):
            where = ".".join(str(p) for p in err["loc"][:-1]) or "the top level"
            hints.append(f"\n  allowed keys in {where}: {', '.join(sorted(node.model_fields))}")
    return "".join(dict.fromkeys(hints))


def load(model_cls: type[M], path: str | Path, overrides: Iterable[str] = ()) -> M:
    """Read, override and validate one config file."""
    data = apply_overrides(read_yaml(path), overrides)
    return validate(model_cls, data, source=f"config {path}")


def known_names(directory: Path) -> list[str]:
    """The names of the configs in a folder of NAME.yaml files."""
    return sorted(p.stem for p in Path(directory).glob("*.yaml"))


def load_named(model_cls: type[M], directory: Path, kind: str, name: str, overrides: Iterable[str] = ()) -> M:
    """Load `directory/NAME.yaml` whose `name` key must equal NAME; an unknown name lists the known ones."""
    path = Path(directory) / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown {kind} {name!r}; known {kind}s: {', '.join(known_names(directory))}")
    cfg = load(model_cls, path, overrides)
    if getattr(cfg, "name", name) != name:
        raise ConfigError(f"{path}: name {cfg.name!r} does not match the file name {name!r}")  # type: ignore[attr-defined]
    return cfg


def dump(model: BaseModel) -> str:
    """The fully resolved config as YAML (what gets logged to MLflow)."""
    return yaml.safe_dump(model.model_dump(mode="json"), sort_keys=False)


def flatten(model: BaseModel | dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested config → {'a.b': value}, the shape MLflow params want."""
    data = model.model_dump(mode="json") if isinstance(model, BaseModel) else model
    out: dict[str, Any] = {}
    for k, v in data.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """The dotted keys where two resolved configs (nested mappings, e.g. model_dump(mode="json"))
    differ, in a's key order (then b's extra keys); a key present in only one counts as differing."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: list[str] = []
        for k in list(dict.fromkeys([*a, *b])):
            out += differences(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".") or "(value)"]


def config_hash(config: BaseModel | Mapping[str, Any]) -> str:
    """A short stable hash of a resolved config (a model, or its JSON form such as a sweep cell's
    config), to recognise a run of the same config: sha256 of its sorted, compact JSON, 12 hex
    digits. The one place a config is hashed (`learn`'s run.json, every sweep cell's key)."""
    data = config.model_dump(mode="json") if isinstance(config, BaseModel) else config
    blob = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]
