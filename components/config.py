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
from typing import Annotated, Any, TypeVar, cast

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, TypeAdapter, ValidationError
from pydantic_core import ErrorDetails

from components.errors import UserError

REPO_ROOT = Path(__file__).resolve().parents[1]
CONFIG_ROOT = REPO_ROOT / "configs"

M = TypeVar("M", bound=BaseModel)


class ConfigError(UserError):
    """A configuration that cannot be used; the message says where and why."""


class StrictModel(BaseModel):
    """Base for every config schema: unknown keys are errors, values are validated on assignment,
    and a float must be a finite number (NaN or infinity is never a sensible setting, and NaN
    slips through every `gt`/`le` bound)."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False, allow_inf_nan=False)


SEED_MAX = 2**32 - 1  # numpy, torch and OMPL all take a seed this large; a negative one none of them
Seed = Annotated[int, Field(ge=0, le=SEED_MAX)]
"""A seed every library takes: a whole number in [0, 2³²−1] (`learning.seeds=[1e20]` is refused
when the config loads, not when the first cell seeds numpy)."""


def _folder_name(v: str) -> str:
    if not v or v.startswith((".", "-")) or any(not (c.isascii() and (c.isalnum() or c in "_.-")) for c in v) \
            or len(v) > 100:
        raise ValueError("must be usable as a folder name: letters, digits, _ . - (at most 100), not starting "
                         "with . or - (`.` and `..` would be the folder above)")
    return v


FolderName = Annotated[str, AfterValidator(_folder_name)]
"""A name that becomes a folder under results/ (a sweep's): `..` or `a/b` would write elsewhere."""


def _some_path(v: str) -> str:
    if not v.strip():
        raise ValueError("is empty: give a folder (relative to the repository, or absolute)")
    return v


SomePath = Annotated[str, AfterValidator(_some_path)]
"""A path in a config: an empty one would silently mean the repository root."""


# Bounds on what a config may be, checked before anything is built from it: a config is a few
# kB of a few levels, so these are far beyond any real one and far below what hurts. An alias
# bomb (a 1 kB file whose anchors refer to each other, 10⁹ values once expanded) or thousands of
# nested brackets is refused while its text is scanned, not after the loader has recursed or
# built it and an error message has printed it.
MAX_CONFIG_BYTES = 1_000_000
MAX_YAML_VALUES = 100_000  # values (scalars and collections) as the loader would build them, aliases expanded
MAX_YAML_DEPTH = 50
SHOWN_CHARS = 120  # how much of a value a message quotes


def clip(text: str, limit: int = SHOWN_CHARS) -> str:
    """`text` for a message, cut to about `limit` characters with how long the whole was: a
    message names the bad value, it does not echo a 100 kB one."""
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text):,} characters)"


def brief(value: Any, limit: int = SHOWN_CHARS) -> str:
    """`repr(value)` for a message, clipped (`clip`)."""
    return clip(repr(plain(value)), limit)


# libyaml's parser where PyYAML was built with it: ~10x faster than the pure-Python one, which
# matters as every object, task and sweep is read through here
_SafeLoader: type[yaml.SafeLoader] = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _UniqueKeyLoader(_SafeLoader):  # type: ignore[valid-type,misc]
    """SafeLoader that refuses a mapping with the same key twice (YAML says keys are unique;
    PyYAML silently keeps the last, so half of a config would be ignored)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        first: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *base` may be overridden key by key
                continue
            key, line = self.construct_object(key_node, deep=True), key_node.start_mark.line + 1
            try:
                if key in first:
                    raise ConfigError(f"line {line}: key {brief(key)} appears twice (first on line {first[key]})")
                first[key] = line
            except TypeError:  # an unhashable key: the base class says so
                continue
        return super().construct_mapping(node, deep)


def _yaml_bounds(text: str) -> None:
    """Refuse YAML text that nests deeper than MAX_YAML_DEPTH or expands (aliases included) to
    more than MAX_YAML_VALUES values, from its event stream alone: nothing is built, so the cost
    is that of reading the text once."""
    sizes: dict[str, int] = {}  # anchor -> the values it expands to
    opened: list[tuple[str | None, int]] = []  # (anchor, values counted when it opened)
    values = 0
    for event in yaml.parse(text, Loader=_SafeLoader):
        line = event.start_mark.line + 1 if event.start_mark is not None else 0
        if isinstance(event, yaml.AliasEvent):
            values += sizes.get(event.anchor or "", 0)
        elif isinstance(event, yaml.ScalarEvent):
            values += 1
            if event.anchor:
                sizes[event.anchor] = 1
        elif isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
            values += 1
            opened.append((event.anchor, values - 1))
            if len(opened) > MAX_YAML_DEPTH:
                raise ConfigError(f"line {line}: nested more than {MAX_YAML_DEPTH} levels deep")
        elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
            anchor, start = opened.pop()
            if anchor:
                sizes[anchor] = values - start
        if values > MAX_YAML_VALUES:
            raise ConfigError(f"line {line}: more than {MAX_YAML_VALUES:,} values once its "
                              "aliases (*name) are expanded; a config is far smaller")


def _yaml_problem(e: yaml.YAMLError) -> str:
    """A YAML error as one short clause: where and what (PyYAML's own text spans several lines
    and quotes the document)."""
    if isinstance(e, yaml.MarkedYAMLError) and e.problem:
        mark = e.problem_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        return f"{where}{e.problem}" + (f" ({e.context})" if e.context else "")
    return " ".join(str(e).split())


def parse_yaml(text: str, source: str) -> Any:
    """YAML text as Python values, bounded (`_yaml_bounds`) and with unique keys; every problem
    is a ConfigError that starts with `source` (a file, or an override as the user typed it)."""
    try:
        _yaml_bounds(text)
        return yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader subclass
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {_yaml_problem(e)}") from None


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping (UTF-8, at most MAX_CONFIG_BYTES); a missing, unreadable or oversized
    file, text that is not UTF-8, invalid or unbounded YAML, a duplicate key or a non-mapping top
    level is a ConfigError naming the file."""
    p = Path(path)
    if p.exists() and not p.is_file():
        raise ConfigError(f"config {p} is not a file")
    if not p.is_file():
        raise ConfigError(f"config file not found: {p}")
    try:
        if p.stat().st_size > MAX_CONFIG_BYTES:
            raise ConfigError(f"{p}: {p.stat().st_size:,} bytes is not a config (at most {MAX_CONFIG_BYTES:,})")
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"{p}: cannot be read ({e.strerror or e})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{p}: not UTF-8 text (byte {raw[e.start]:#04x} at offset {e.start}); save it as UTF-8") from None
    data = parse_yaml(text, str(p)) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: the top level must be a mapping of keys to values, got {type(data).__name__}")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """'a.b=value' → (['a', 'b'], value); the value is read as YAML, so 3, 0.5, true, [1, 2] work."""
    if "=" not in text:
        raise ConfigError(f"override {brief(text)} must look like key.path=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".")]
    if not key.strip() or any(not p for p in parts):
        raise ConfigError(f"override {brief(text)}: the key path {brief(key)} is malformed")
    value = parse_yaml(raw, f"override {brief(text)}") if raw.strip() else ""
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
                    f"override {brief(text)}: {'.'.join(parts[: i + 1])} is a value ({brief(nxt)}), not a section"
                )
            node = nxt
        node[parts[-1]] = value
    return out


def plain(value: Any) -> Any:
    """A value as a message shows it: numpy scalars and arrays as Python numbers and lists, so a
    message reads `1`, never `np.int64(1)`."""
    tolist = getattr(value, "tolist", None)
    return tolist() if callable(tolist) and type(value).__module__ == "numpy" else value


def describe_error(err: ErrorDetails) -> str:
    """One pydantic error as `key = value: what is allowed`."""
    key = ".".join(str(p) for p in err["loc"]) or "(top level)"
    if err["type"] == "extra_forbidden":
        return f"{key}: unknown key (value {brief(err['input'])})"
    if err["type"] == "missing":
        return f"{key}: required key is missing"
    msg = err["msg"].removeprefix("Value error, ")
    if isinstance(err["input"], dict):  # a check across a whole section: its message names the keys
        return f"{key}: {msg}"
    return f"{key} = {brief(err['input'])}: {msg}"


def validate(model_cls: type[M], data: dict[str, Any], source: str = "config") -> M:
    """Build `model_cls` from `data`, turning pydantic's errors into one readable ConfigError
    (one line: the errors joined with '; ')."""
    try:
        return model_cls.model_validate(data)
    except ValidationError as e:
        lines = [describe_error(err) for err in e.errors(include_url=False)]
        allowed = _allowed_keys_hint(model_cls, e)
        raise ConfigError(f"invalid {source}: " + "; ".join(lines) + allowed) from None


def check_value(model_cls: type[BaseModel], field: str, value: Any, label: str | None = None) -> Any:
    """`value` checked (and converted) by the constraint of `model_cls.field`, the one place that
    owns it, so a command-line flag that sets a config value obeys the same range as the config;
    a ConfigError says `LABEL = value: what is allowed` (LABEL defaults to the field's name)."""
    info = model_cls.model_fields[field]
    field_type = cast(Any, Annotated[info.annotation, info])  # the field's type with its constraints
    adapter: TypeAdapter[Any] = TypeAdapter(field_type, config=ConfigDict(allow_inf_nan=False))
    try:
        return adapter.validate_python(value)
    except ValidationError as e:
        err = e.errors(include_url=False)[0]
        raise ConfigError(describe_error({**err, "loc": (label or field,)})) from None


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
            hints.append(f"; allowed keys in {where}: {', '.join(sorted(node.model_fields))}")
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
    if not path.is_file() or Path(name).name != name or name.startswith("."):  # a name, not a path elsewhere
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
