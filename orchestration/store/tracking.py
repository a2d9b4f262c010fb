"""MLflow as the record of every sweep: one experiment per sweep, a parent run for the sweep,
one child run per cell carrying the cell's fully resolved config as params, its identity as
tags, stepped metrics and artifacts.

Why it looks like this:
- Only the driver process talks to MLflow. Several processes writing one sqlite file race
  ("database is locked"), and a Ray worker on another node cannot see a local sqlite file
  anyway, so workers return results and the driver logs them.
- Everything goes through `MlflowClient.log_batch` (about 50x cheaper than one call per
  metric on sqlite), which splits a batch into MLflow's per-call limits itself.
- The default store is embedded: `sqlite:///<repo>/results/mlflow.db` with artifacts under
  `<repo>/results/mlartifacts/<experiment>`; set explicitly so nothing lands relative to the
  current directory. A tracking server URI (`http://...`) replaces it, and is what
  multi-node runs need.
- Resume works on tags: every child run carries `activepusher.cell_key`; a cell is done when a
  FINISHED run with that key and config hash exists.
"""

from __future__ import annotations

import logging
import math
import os
import subprocess
import time
import warnings
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from components.config import REPO_ROOT
from components.errors import ActivePusherError, UserError
from components.paths import MLFLOW_DB as DEFAULT_DB  # components.paths owns every results path
from components.paths import RESULTS_DIR, mlflow_artifacts
from orchestration.store.runs import RunStatus

if TYPE_CHECKING:
    import pandas as pd
    from mlflow.tracking import MlflowClient

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
# MLflow draws a tqdm bar for every artifact download (a resumed sweep fetches its upstream cells' files,
# the report every cell's): carriage-return frames in a log, and our own progress line says more.
os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
# MLflow says at INFO, twice for every new embedded store, that it creates and updates its tables
# (alembic, what it migrates): noise in a sweep's log. Their warnings and errors still show.
for _logger in ("mlflow.store.db.utils", "alembic"):
    logging.getLogger(_logger).setLevel(logging.WARNING)


TAG_SWEEP = "activepusher.sweep"
TAG_ROLE = "activepusher.role"  # "sweep" (parent) or "cell" (child)
TAG_CELL_KEY = "activepusher.cell_key"
TAG_CELL_KIND = "activepusher.cell_kind"
TAG_CONFIG_HASH = "activepusher.config_hash"
TAG_GIT_COMMIT = "activepusher.git_commit"
TAG_ERROR = "activepusher.error"
TAG_SUPERSEDED = "activepusher.superseded"
TAG_PARENT = "mlflow.parentRunId"
TAG_RUN_NAME = "mlflow.runName"
# MLflow's own tags, so its UI shows what a researcher expects: the runs table and charts (not the
# GenAI view MLflow 3 opens for an untagged experiment), the commit and the command in "Source"
TAG_EXPERIMENT_KIND = "mlflow.experimentKind"
EXPERIMENT_KIND = "custom_model_development"
TAG_SOURCE_COMMIT = "mlflow.source.git.commit"
TAG_SOURCE_NAME = "mlflow.source.name"
TAG_SOURCE_TYPE = "mlflow.source.type"
DATASET_CONTEXT = "mlflow.data.context"

# MLflow's limit on a param value (characters); `log_batch` chunks batches to its per-call limits itself
_MAX_PARAM_VALUE = 6000


class TrackingError(UserError):
    """The tracking store cannot be used (unreachable, not writable); raised before any work."""


class TrackingLostError(ActivePusherError, RuntimeError):
    """The tracking store stopped answering mid-sweep (results computed so far stay on disk)."""


def default_tracking_uri() -> str:
    return f"sqlite:///{DEFAULT_DB}"


def resolve_tracking_uri(uri: str | None = None, results_dir: str | Path | None = None) -> str:
    """An explicit URI, else MLFLOW_TRACKING_URI, else the embedded sqlite store of `results_dir`
    (a sweep's --results-dir: its store moves with its records), else the project's."""
    if uri or os.environ.get("MLFLOW_TRACKING_URI"):
        return uri or os.environ["MLFLOW_TRACKING_URI"]
    if results_dir is not None:
        return f"sqlite:///{Path(results_dir).resolve() / DEFAULT_DB.relative_to(RESULTS_DIR)}"
    return default_tracking_uri()


def existing_store(uri: str | None = None) -> Tracker:
    """The store that `ui` and `report` read, refused at once (TrackingError, one line naming it)
    unless it is already there: an embedded store that is missing (a mistyped path, which MLflow
    would create), a folder (MLflow would retry it for minutes), or a file that is not an MLflow
    database (MLflow would add its tables to it) — checked read-only, so nothing is written. A
    server URI is left to `Tracker.check`."""
    import sqlite3

    from orchestration.store.sqlite_files import table_names

    t = Tracker(uri)
    if not t.is_sqlite:
        return t
    given = (f"--tracking-uri {uri}" if uri else f"MLFLOW_TRACKING_URI {t.uri}" if os.environ.get("MLFLOW_TRACKING_URI")
             else "the project's store")
    db = t.db_path
    if db.is_dir():
        raise TrackingError(f"{given}: {db} is a folder, not an MLflow store (the store is the .db file a sweep writes)")
    if not db.is_file():
        hint = "a sweep creates it; check the path" if uri else "a sweep creates it; run one, or pass --tracking-uri"
        raise TrackingError(f"{given}: no MLflow store at {db} ({hint})")
    try:
        tables = table_names(db)
    except sqlite3.Error as e:
        raise TrackingError(f"{given}: {db} is not an MLflow store ({e})") from None
    if not {"experiments", "runs"} <= tables:
        raise TrackingError(f"{given}: {db} is a database but not an MLflow store (it has no experiments or runs table)")
    return t


_COMMITS: dict[Path, str] = {}


COMMIT_ENV = "ACTIVEPUSHER_GIT_COMMIT"  # the commit of a copy without .git (a Ray job's uploaded working dir)


def git_commit(repo: Path = REPO_ROOT) -> str:
    """The checkout's commit (with '-dirty' when tracked files changed); outside git the value of
    $ACTIVEPUSHER_GIT_COMMIT (the README's `ray job submit` sets it, since the uploaded working dir
    has no .git), else 'unknown'. Read once per process: a sweep's cells all run the code the
    driver started with."""
    if repo not in _COMMITS:
        _COMMITS[repo] = _git_commit(repo)
        if _COMMITS[repo] == "unknown":
            _COMMITS[repo] = os.environ.get(COMMIT_ENV, "").strip() or "unknown"
    return _COMMITS[repo]


def _git_commit(repo: Path) -> str:
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=repo,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return sha + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def source_tags(sweep: str) -> dict[str, str]:
    """MLflow's standard source tags (and ours, which keeps the '-dirty' mark) for a sweep's runs."""
    commit = git_commit()
    tags = {TAG_GIT_COMMIT: commit, TAG_SOURCE_NAME: f"activepusher sweep {sweep}".strip(), TAG_SOURCE_TYPE: "JOB"}
    if commit != "unknown":
        tags[TAG_SOURCE_COMMIT] = commit.removesuffix("-dirty")
    return tags


_DIGESTS: dict[tuple[str, int, int], str] = {}


def file_digest(path: str | Path) -> str:
    """A short content digest of a file (sha256, 16 hex digits), cached by path, size and mtime."""
    import hashlib

    p = Path(path)
    st = p.stat()
    key = (str(p.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        h = hashlib.sha256()
        with p.open("rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        _DIGESTS[key] = h.hexdigest()[:16]
    return _DIGESTS[key]


@dataclass(frozen=True)
class CellRecord:
    """What the store knows about one earlier run of a cell."""

    run_id: str
    status: RunStatus
    config_hash: str
    start_time: int


@dataclass(frozen=True)
class RunRow:
    """One run as `search_runs` returns it in its DataFrame: its tags, params and latest metric
    values as plain mappings (columns a run does not have are left out)."""

    run_id: str
    status: RunStatus
    start_time: int  # ms since the epoch
    tags: dict[str, str]
    params: dict[str, str]
    metrics: dict[str, float]


# (name, DataFrame, parquet path, context such as "train"): one MLflow dataset input of a run
DatasetInput = tuple[str, "pd.DataFrame", str | Path, str]


def run_rows(frame: pd.DataFrame) -> Iterator[RunRow]:
    """The rows of an `mlflow.search_runs` DataFrame (columns run_id, status, start_time, tags.*,
    params.*, metrics.*) as RunRows, in the frame's order."""
    import pandas as pd

    groups = {pre: [c for c in frame.columns if c.startswith(pre + ".")] for pre in ("tags", "params", "metrics")}

    def part(row: pd.Series, pre: str) -> dict[str, Any]:
        return {c[len(pre) + 1:]: row[c] for c in groups[pre] if row[c] is not None and not pd.isna(row[c])}

    for _, row in frame.iterrows():
        start = row["start_time"]
        yield RunRow(str(row["run_id"]), RunStatus(row["status"]),
                     int(start.value // 1_000_000) if isinstance(start, pd.Timestamp) else int(start or 0),
                     part(row, "tags"), part(row, "params"), part(row, "metrics"))


@contextmanager
def _fluent_uri(uri: str) -> Iterator[None]:
    """MLflow's fluent API pointed at `uri` for the duration, then exactly as it was before
    (its global URI and the MLFLOW_TRACKING_URI variable it sets along)."""
    import mlflow

    env = os.environ.get("MLFLOW_TRACKING_URI")
    before = mlflow.get_tracking_uri() if mlflow.is_tracking_uri_set() else None
    mlflow.set_tracking_uri(uri)
    try:
        yield
    finally:
        mlflow.set_tracking_uri(before)  # type: ignore[arg-type]  # None: back to unset, which MLflow accepts
        if env is None:
            os.environ.pop("MLFLOW_TRACKING_URI", None)
        else:
            os.environ["MLFLOW_TRACKING_URI"] = env


def _check_writable(uri: str, folder: Path) -> None:
    """The embedded store's folder can be written (MLflow would fail later, mid-sweep)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise TrackingError(f"tracking store {uri}: folder {folder} is not writable ({e})") from None


def _check_health(uri: str, timeout_s: float) -> None:
    """A tracking server answers its /health within `timeout_s` (MLflow's client would retry for minutes)."""
    import urllib.error
    import urllib.request

    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as r:  # noqa: S310 (user-given URI)
            if r.status != 200:
                raise TrackingError(f"tracking server {uri} answered {r.status} on /health")
    except (urllib.error.URLError, OSError, ValueError) as e:
        raise TrackingError(
            f"tracking server {uri} cannot be reached ({e}); start it "
            f"(mlflow server --host 127.0.0.1 --port PORT ...) or pass another --tracking-uri"
        ) from None


class Tracker:
    """The driver's single handle on the MLflow store.

    `Tracker(uri).check()` raises TrackingError with a message naming the store when it cannot
    be reached or written; the driver calls it before it starts any work.
    """

    def __init__(self, uri: str | None = None, artifact_root: str | Path | None = None):
        self.uri = resolve_tracking_uri(uri)
        self.is_sqlite = self.uri.startswith("sqlite:")
        if artifact_root is None and self.is_sqlite:
            artifact_root = mlflow_artifacts(self.db_path)
        self.artifact_root = Path(artifact_root).resolve() if artifact_root is not None else None
        self._client: MlflowClient | None = None

    @property
    def db_path(self) -> Path:
        """The file of an embedded (sqlite) store."""
        return Path(self.uri.removeprefix("sqlite:///"))

    # ---- connection ---------------------------------------------------------------------
    @property
    def client(self) -> MlflowClient:
        """MLflow's client, for this module (and tests that inspect the store): callers elsewhere
        use the Tracker's operations, so every MLflow call the sweep makes is one of them (timed,
        typed, and found here)."""
        if self._client is None:
            from mlflow.tracking import MlflowClient

            self._client = MlflowClient(tracking_uri=self.uri)
        return self._client

    def check(self, timeout_s: float = 10.0) -> None:
        """Raise TrackingError unless the store answers (and, for sqlite, its folder is writable)."""
        if self.is_sqlite:
            _check_writable(self.uri, self.db_path.parent)
        elif self.uri.startswith(("http://", "https://")):
            _check_health(self.uri, timeout_s)
        try:
            self.client.search_experiments(max_results=1)
        except Exception as e:  # noqa: BLE001 - any store failure means "cannot use it"
            raise TrackingError(f"tracking store {self.uri} cannot be used: {type(e).__name__}: {e}") from None

    def answers(self, timeout_s: float = 5.0) -> bool:
        """Whether the store still answers (a quick check after an error: was it the store?)."""
        try:
            self.check(timeout_s)
        except TrackingError:
            return False
        return True

    # ---- experiments and runs -------------------------------------------------------------
    def experiment(self, name: str) -> str:
        """The id of the experiment named `name`, created (artifacts under the project's results) if new."""
        exp = self.client.get_experiment_by_name(name)
        if exp is not None:
            if exp.lifecycle_stage == "deleted":
                self.client.restore_experiment(exp.experiment_id)
            if exp.tags.get(TAG_EXPERIMENT_KIND) != EXPERIMENT_KIND:  # made by an older version
                self.client.set_experiment_tag(exp.experiment_id, TAG_EXPERIMENT_KIND, EXPERIMENT_KIND)
            return exp.experiment_id
        location = None
        if self.artifact_root is not None:
            location = (self.artifact_root / name).as_uri()
        return self.client.create_experiment(name, artifact_location=location,
                                             tags={TAG_EXPERIMENT_KIND: EXPERIMENT_KIND})

    def parent_run(self, experiment_id: str, sweep: str, params: Mapping[str, object],
                   tags: Mapping[str, str] | None = None) -> str:
        """The sweep's parent run: the existing one (reopened) on resume, else a new one."""
        runs = self.client.search_runs(
            [experiment_id], filter_string=f"tags.`{TAG_ROLE}` = 'sweep' and tags.`{TAG_SWEEP}` = '{sweep}'",
            order_by=["attributes.start_time ASC"], max_results=10)
        if runs:
            run_id = runs[0].info.run_id
            self.client.update_run(run_id, status=RunStatus.RUNNING)
            self.log(run_id, tags=dict(tags or {}))
            return run_id
        all_tags = {TAG_ROLE: "sweep", TAG_SWEEP: sweep, TAG_RUN_NAME: sweep, **source_tags(sweep), **dict(tags or {})}
        run = self.client.create_run(experiment_id, tags=all_tags, run_name=sweep)
        self.log(run.info.run_id, params=params)
        return run.info.run_id

    def find_experiment(self, name: str) -> str | None:
        """The id of the experiment named `name`, None when the store has none (nothing is created)."""
        exp = self.client.get_experiment_by_name(name)
        return exp.experiment_id if exp is not None else None

    def experiment_names(self) -> list[str]:
        return [e.name for e in self.client.search_experiments()]

    def sweep_run(self, experiment_id: str) -> str | None:
        """The experiment's parent (sweep) run as a report names it: the newest, in MLflow's order
        (a sweep reopens its one parent run, so there is one), None before any."""
        runs = self.client.search_runs([experiment_id], filter_string=f"tags.`{TAG_ROLE}` = 'sweep'")
        return runs[0].info.run_id if runs else None

    def cell_runs(self, experiment_id: str, parent_id: str | None = None) -> dict[str, list[CellRecord]]:
        """Every earlier child run in the experiment, grouped by cell key (oldest first)."""
        filt = f"tags.`{TAG_ROLE}` = 'cell'"
        if parent_id:
            filt += f" and tags.`{TAG_PARENT}` = '{parent_id}'"
        out: dict[str, list[CellRecord]] = {}
        for r in self.runs(experiment_id, filt):
            key = r.tags.get(TAG_CELL_KEY)
            if key is None or r.tags.get(TAG_SUPERSEDED):
                continue
            out.setdefault(key, []).append(CellRecord(r.run_id, r.status, r.tags.get(TAG_CONFIG_HASH, ""),
                                                      r.start_time))
        return out

    def runs(self, experiment_id: str, filter_string: str = "") -> list[RunRow]:
        """Every run of the experiment matching the filter, oldest first: MLflow's `search_runs`
        to a DataFrame (it pages through the store itself), read as RunRows."""
        import mlflow

        with _fluent_uri(self.uri):
            frame = mlflow.search_runs([experiment_id], filter_string=filter_string,
                                       order_by=["attributes.start_time ASC"], output_format="pandas")
        return list(run_rows(frame))

    def start_cell(self, experiment_id: str, parent_id: str, key: str, kind: str, config_hash: str,
                   params: Mapping[str, object], tags: Mapping[str, str] | None = None, sweep: str = "") -> str:
        """A new child run for one cell (named by its key), with its resolved config as params."""
        all_tags = {TAG_ROLE: "cell", TAG_PARENT: parent_id, TAG_CELL_KEY: key, TAG_CELL_KIND: kind,
                    TAG_CONFIG_HASH: config_hash, **source_tags(sweep), **dict(tags or {})}
        run = self.client.create_run(experiment_id, tags=all_tags, run_name=key)
        self.log(run.info.run_id, params=params)
        return run.info.run_id

    def finish(self, run_id: str, status: RunStatus = RunStatus.FINISHED, error: str | None = None) -> None:
        """Close a run; a failed one keeps the error (last 5000 chars) as a tag for the UI."""
        if error:
            self.log(run_id, tags={TAG_ERROR: error[-5000:]})
        self.client.set_terminated(run_id, status=status)

    def mark_superseded(self, run_id: str, by: str) -> None:
        """Hide an earlier run of a cell from resume and reports (it stays in the store)."""
        self.client.set_tag(run_id, TAG_SUPERSEDED, by)

    # ---- logging -------------------------------------------------------------------------
    def log(self, run_id: str, metrics: Iterable[tuple[str, float, int]] = (),
            params: Mapping[str, object] | None = None, tags: Mapping[str, str] | None = None) -> None:
        """Batched logging: metrics as (name, value, step); params and tags as mappings."""
        from mlflow.entities import Metric, Param, RunTag

        now = int(time.time() * 1000)
        ms = [Metric(_clean_key(k), float(v), now, int(s)) for k, v, s in metrics
              if v is not None and not (isinstance(v, float) and math.isnan(v))]
        ps = [Param(_clean_key(k), _param_value(v)) for k, v in (params or {}).items()]
        ts = [RunTag(k, str(v)) for k, v in (tags or {}).items()]
        self.client.log_batch(run_id, metrics=ms, params=ps, tags=ts)  # chunked to MLflow's limits by MLflow

    def log_datasets(self, run_id: str, datasets: Iterable[DatasetInput]) -> None:
        """Record datasets as the run's MLflow dataset inputs (the UI's Dataset column): each is
        (name, DataFrame, parquet path, context such as "train"), with the parquet file's digest and
        path as source, so runs that used the same file show the same dataset."""
        from mlflow.data.pandas_dataset import from_pandas
        from mlflow.entities import DatasetInput, InputTag

        inputs = []
        for name, frame, path, context in datasets:
            with warnings.catch_warnings():  # MLflow's hints on ambiguous sources and integer columns
                warnings.simplefilter("ignore", UserWarning)
                ds = from_pandas(frame, source=str(Path(path).resolve()), name=name,
                                             digest=file_digest(path))
                entity = ds._to_mlflow_entity()
            inputs.append(DatasetInput(entity, tags=[InputTag(DATASET_CONTEXT, context)]))
        if inputs:
            self.client.log_inputs(run_id, datasets=inputs)

    def log_artifacts(self, run_id: str, local_path: str | Path, artifact_path: str | None = None) -> None:
        p = Path(local_path)
        if p.is_dir():
            self.client.log_artifacts(run_id, str(p), artifact_path)
        elif p.is_file():
            self.client.log_artifact(run_id, str(p), artifact_path)

    def list_artifacts(self, run_id: str, path: str | None = None) -> list[str]:
        """The paths of the run's artifacts at `path` (the top level when None), not recursing."""
        return [f.path for f in self.client.list_artifacts(run_id, path)]

    def download_artifact(self, run_id: str, path: str, dest_dir: str | Path) -> Path:
        """The run's artifact at `path`, downloaded under `dest_dir` (made if missing); its local path."""
        Path(dest_dir).mkdir(parents=True, exist_ok=True)
        return Path(self.client.download_artifacts(run_id, path, str(dest_dir)))

    def metric_history(self, run_id: str, key: str) -> list[tuple[int, float]]:
        return sorted((m.step, m.value) for m in self.client.get_metric_history(run_id, key))


def _clean_key(key: str) -> str:
    """MLflow keys allow alphanumerics, _ - . space / : only."""
    return "".join(c if c.isalnum() or c in "_-. /:" else "_" for c in str(key))[:250]


def _param_value(v: object) -> str:
    s = "" if v is None else str(v)
    return s if len(s) <= _MAX_PARAM_VALUE else s[: _MAX_PARAM_VALUE - 3] + "..."
