"""The push dataset: one row per push, stored as parquet. This module is the contract between
the collector (who writes it), the learner and the planner (who read it).

Columns (SI units, effect in the object's start frame):
  push_id (int64)                         position in the seed's push sequence, unique
  side (int8), offset, distance           the push u
  start_x, start_y, start_theta           object pose on the table before the push
  dx, dy, dtheta                          measured effect ΔT (NaN when the push is not ok)
  status (str)                            one of STATUSES (`components.outcomes.Status`); only 'ok'
                                          rows are used for training
Extra columns written by the collector (readers must not rely on them): end_x, end_y, end_theta
(resting pose after the push), max_tilt, settle_time, tracking_error.

File metadata (parquet schema metadata under the key b"activepusher", JSON): a `DatasetMeta`
(`read_meta`; `read_metadata` gives it as a plain dict): object name and full object config,
seed, scene (table) and physics (sim) parameters, push bounds, start-pose sampling, package
version, status counts, and the format version. A file of another format version is refused
(`DatasetVersionError`) by every reader, rather than read as if it were this one.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from pydantic import BaseModel, ConfigDict, ValidationError

from components.errors import UserError
from components.outcomes import DATASET_STATUSES, Status
from components.paths import PathError, require_file
from components.push import N_SIDES

PUSH_COLUMNS = ["side", "offset", "distance"]
START_COLUMNS = ["start_x", "start_y", "start_theta"]
EFFECT_COLUMNS = ["dx", "dy", "dtheta"]
STATUSES = tuple(s.value for s in DATASET_STATUSES)  # the plain strings stored in the column
REQUIRED_COLUMNS = ["push_id", *PUSH_COLUMNS, *START_COLUMNS, *EFFECT_COLUMNS, "status"]
EXTRA_COLUMNS = ["end_x", "end_y", "end_theta", "max_tilt", "settle_time", "tracking_error"]


class Row(TypedDict):
    """One push as a simulator labels it and a dataset row holds it (a plain dict at runtime, so it
    crosses to Ray and into a DataFrame as it is; typed so a reader's key is checked). Its keys are
    the columns above, in their order: the check below fails at import if the two drift apart."""

    push_id: int
    side: int
    offset: float
    distance: float
    start_x: float
    start_y: float
    start_theta: float
    dx: float  # NaN unless the push ended ok
    dy: float
    dtheta: float
    status: str  # a `STATUSES`
    end_x: float
    end_y: float
    end_theta: float
    max_tilt: float
    settle_time: float
    tracking_error: float


if list(Row.__annotations__) != [*REQUIRED_COLUMNS, *EXTRA_COLUMNS]:
    raise ImportError("components.dataset.Row and the dataset's columns differ")
METADATA_KEY = b"activepusher"
FORMAT_VERSION = 1


NUMERIC_COLUMNS = ["push_id", *PUSH_COLUMNS, *START_COLUMNS, *EFFECT_COLUMNS]


class DatasetError(UserError):
    """A dataset that cannot be used as asked; the message names the file and the problem."""


class DatasetVersionError(DatasetError):
    """A dataset written in a format version this code does not read."""


class DatasetMeta(BaseModel):
    """What a dataset file records about how it was made (its parquet schema metadata).

    Every field but the version is optional: a file written by `write` without metadata (a
    shard, a test's file) has only the version. Keys this version does not know are kept as
    they are (`extra="allow"`), so reading and writing back never drops anything."""

    model_config = ConfigDict(extra="allow")

    format_version: int = FORMAT_VERSION
    object: str | None = None
    object_config: dict[str, Any] | None = None  # components.objects.ObjectConfig, as JSON
    seed: int | None = None
    table: dict[str, Any] | None = None  # components.scene.TableConfig
    sim: dict[str, Any] | None = None  # components.simulation.config.SimConfig
    bounds: dict[str, float] | None = None  # push bounds: offset_max, distance_max
    start_margin: float | None = None
    n: int | None = None
    package_version: str | None = None
    statuses: dict[str, int] | None = None  # pushes per status

    def to_dict(self) -> dict[str, Any]:
        """The plain JSON mapping stored in the file (fields never set are left out)."""
        return self.model_dump(mode="json", exclude_none=True)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_json(cls, raw: bytes | str, source: str = "dataset") -> DatasetMeta:
        """Parse and check stored metadata: a format version other than this code's is refused."""
        try:
            data = json.loads(raw)
        except ValueError:
            raise DatasetError(f"{source}: its activepusher metadata is not valid JSON") from None
        if not isinstance(data, dict):
            raise DatasetError(f"{source}: its activepusher metadata is not a JSON object")
        version = data.get("format_version")
        if version != FORMAT_VERSION:
            raise DatasetVersionError(f"{source}: dataset format version {version!r} is not one this version of "
                                      f"activepusher reads (it reads version {FORMAT_VERSION}); collect it again")
        try:
            return cls.model_validate(data)
        except ValidationError as e:
            first = e.errors(include_url=False)[0]
            where = ".".join(str(x) for x in first["loc"])
            raise DatasetError(f"{source}: its metadata has a bad {where}: {first['msg']}") from None


def check_frame(df: pd.DataFrame, source: str = "dataset") -> pd.DataFrame:
    """Raise if columns are missing, push ids repeat, or ok rows hold non-finite values."""
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise DatasetError(f"{source}: missing columns {missing}")
    for c in NUMERIC_COLUMNS:  # a column stored as text would be read as numbers only by luck
        if not (pd.api.types.is_numeric_dtype(df[c]) and not pd.api.types.is_bool_dtype(df[c])):
            raise DatasetError(f"{source}: column {c!r} holds {df[c].dtype} values, not numbers")
    if not pd.api.types.is_integer_dtype(df["push_id"]):
        raise DatasetError(f"{source}: column 'push_id' holds {df['push_id'].dtype} values, not whole numbers")
    if not pd.api.types.is_string_dtype(df["status"]):
        raise DatasetError(f"{source}: column 'status' must hold text (one of {', '.join(STATUSES)})")
    if df["push_id"].duplicated().any():
        dup = df.loc[df["push_id"].duplicated(), "push_id"].iloc[0]
        raise DatasetError(f"{source}: push_id {dup} appears more than once")
    bad_status = set(df["status"].unique()) - set(STATUSES)
    if bad_status:
        raise DatasetError(f"{source}: unknown status values {sorted(bad_status)}; known: {list(STATUSES)}")
    side = df["side"].to_numpy(dtype=np.float64)
    bad_side = ~np.isin(side, np.arange(N_SIDES))
    if bad_side.any():
        i = int(np.flatnonzero(bad_side)[0])
        raise DatasetError(f"{source}: push_id {int(df['push_id'].iloc[i])} has side {side[i]:g}; "
                           f"side must be one of {', '.join(map(str, range(N_SIDES)))}")
    ok = df[df["status"] == Status.OK.value]
    vals = ok[PUSH_COLUMNS + EFFECT_COLUMNS].to_numpy(dtype=np.float64)
    if not np.isfinite(vals).all():
        raise DatasetError(f"{source}: rows with status 'ok' contain NaN or infinite values")
    return df


def read(path: str | Path) -> pd.DataFrame:
    """Read and check a dataset file, sorted by push_id."""
    p = _dataset_file(path)
    read_meta(p)  # another format version is refused before its rows are read as this one's
    try:
        df = pd.read_parquet(p)
    except (pa.ArrowException, OSError, ValueError) as e:
        raise _unreadable(p, e) from None
    return check_frame(df, str(p)).sort_values("push_id", ignore_index=True)


def _dataset_file(path: str | Path) -> Path:
    try:
        return require_file(path, "dataset")
    except PathError as e:
        raise DatasetError(str(e)) from None


def _unreadable(p: Path, e: BaseException) -> DatasetError:
    """One line for a file pyarrow cannot read (corrupt, truncated, not parquet at all)."""
    why = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
    return DatasetError(f"{p} is not a readable parquet dataset (corrupt or truncated?): {why}")


def ok_rows(df: pd.DataFrame) -> pd.DataFrame:
    """Rows usable for training and testing (status 'ok'), in push_id order."""
    return df[df["status"] == Status.OK.value].sort_values("push_id", ignore_index=True)


def arrays(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """(pushes u (N, 3), effects ΔT (N, 3)) of the ok rows, float64."""
    ok = ok_rows(df)
    return ok[PUSH_COLUMNS].to_numpy(np.float64), ok[EFFECT_COLUMNS].to_numpy(np.float64)


def split_pool_test(df: pd.DataFrame, n_pool: int, n_test: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The paper's split of the ok rows: the first n_pool are the pool, the next n_test the test set."""
    ok = ok_rows(df)
    if n_pool + n_test > len(ok):
        raise DatasetError(f"asked for a pool of {n_pool} and a test set of {n_test}, but only {len(ok)} pushes are ok")
    return ok.iloc[:n_pool].reset_index(drop=True), ok.iloc[n_pool : n_pool + n_test].reset_index(drop=True)


def write(df: pd.DataFrame, path: str | Path, metadata: DatasetMeta | dict[str, Any] | None = None) -> Path:
    """Check and write a dataset (sorted by push_id) atomically: a temporary file renamed into
    place, so a reader or a resumed run never sees half a file. `metadata` is stored as JSON,
    always with this code's format version."""
    p = Path(path)
    frame = check_frame(df, str(p)).sort_values("push_id", ignore_index=True)
    table = pa.Table.from_pandas(frame, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    meta.pop(b"pandas", None)  # pandas' blob holds nothing we need and varies between versions
    if isinstance(metadata, DatasetMeta):
        metadata = metadata.to_dict()
    meta[METADATA_KEY] = json.dumps({**(metadata or {}), "format_version": FORMAT_VERSION}, sort_keys=True).encode()
    table = table.replace_schema_metadata(meta)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{p.name}.tmp{os.getpid()}")
    pq.write_table(table, tmp)
    os.replace(tmp, p)
    return p


def read_meta(path: str | Path) -> DatasetMeta | None:
    """The typed metadata stored with a dataset file (None if it has none: a parquet file not
    written by `write`); DatasetVersionError for another format version."""
    p = _dataset_file(path)
    try:
        raw = (pq.read_schema(p).metadata or {}).get(METADATA_KEY)
    except (pa.ArrowException, OSError, ValueError) as e:
        raise _unreadable(p, e) from None
    return DatasetMeta.from_json(raw, str(p)) if raw else None


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The metadata stored with a dataset file as a plain mapping ({} if it has none)."""
    meta = read_meta(path)
    return meta.to_dict() if meta is not None else {}
