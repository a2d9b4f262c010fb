"""Where outputs go by default: every path under `results/`, in one place and one naming style,
always relative to the repository (never to the current directory, so a command run from a
subfolder writes where a sweep reads). Explicit paths (--out, --results-dir, data.dir) replace
these; a relative explicit path is the caller's, as a command-line user expects."""

from __future__ import annotations

import os
from pathlib import Path

from components.config import REPO_ROOT
from components.errors import UserError
from components.method import Method

RESULTS_DIR = REPO_ROOT / "results"
MLFLOW_DB = RESULTS_DIR / "mlflow.db"


def mlflow_artifacts(db: Path) -> Path:
    """Where an embedded (sqlite) MLflow store keeps its artifacts: `mlartifacts/` beside its file."""
    return db.parent / "mlartifacts"


MLFLOW_ARTIFACTS = mlflow_artifacts(MLFLOW_DB)
DATASETS_DIR = RESULTS_DIR / "datasets"
ROBOT_DIR = RESULTS_DIR / "robot"  # the robot server's token and label store, the learners' label journals
ROBOT_TOKEN = ROBOT_DIR / "token"


def in_repo(path: str | Path) -> Path:
    """A config's path (e.g. a sweep's `data.dir`): relative to the repository unless absolute."""
    p = Path(path)
    return p if p.is_absolute() else REPO_ROOT / p


def dataset_path(obj: str, seed: int, directory: str | Path | None = None) -> Path:
    """OBJECT-seedS.parquet: what `collect` writes and a sweep collects (push i of seed S is the
    same push in both, so either resumes or reuses the other's file when its settings match)."""
    return (in_repo(directory) if directory is not None else DATASETS_DIR) / f"{obj}-seed{seed}.parquet"


def learn_dir(obj: str, model: str, strategy: str, seed: int) -> Path:
    return RESULTS_DIR / "learn" / obj / f"{Method(model, strategy)}-seed{seed}"


def plan_dir(task: str, sampler: str, seed: int) -> Path:
    return RESULTS_DIR / "plan" / f"{task}-{sampler}-seed{seed}"


def figure_path(obj: str) -> Path:
    return RESULTS_DIR / "figures" / f"{obj}-sim.png"


def sweep_dir(sweep: str, results: str | Path | None = None) -> Path:
    """Per-cell records and checkpoints of a sweep."""
    return (Path(results) if results is not None else RESULTS_DIR) / "sweeps" / sweep


def report_dir(sweep: str, results: str | Path | None = None) -> Path:
    return (Path(results) if results is not None else RESULTS_DIR) / "reports" / sweep


class PathError(UserError):
    """A path given for input or output that cannot be used as asked; nothing has been written."""


def require_file(path: str | Path, what: str) -> Path:
    """`path` as an existing file, or a PathError that says `WHAT not found: PATH` or that it is a
    folder (a folder given where a file is read is a different mistake from a typo)."""
    p = Path(path)
    if p.is_dir():
        raise PathError(f"{what} {p} is a folder, not a file")
    if p.exists() and not p.is_file():
        raise PathError(f"{what} {p} is not a regular file (a device, a pipe or a socket)")
    if not p.is_file():
        raise PathError(f"{what} not found: {p}")
    return p


def _writable(p: Path) -> bool:
    return os.access(p, os.W_OK | os.X_OK if p.is_dir() else os.W_OK,
                     effective_ids=os.access in os.supports_effective_ids)


def check_output(path: str | Path, what: str, folder: bool = True, writable: bool = True) -> Path:
    """Refuse, before any work, an output that could not be written, naming it (`what` is how
    the user gave it, e.g. '--out'): an empty path, a file where a folder is wanted or the reverse
    (a path as typed that ends in `/` names a folder), a file among its parents, or (with
    `writable`) a place the user may not write to. Creates nothing."""
    if not str(path).strip():
        raise PathError(f"{what or 'the output'} is empty: give a path")
    p = Path(path)
    name = f"{what} {p}" if what else str(p)
    if not folder and str(path).endswith(("/", os.sep)):
        raise PathError(f"{name}/ ends in /, so it names a folder, but this output is one file: give the file's path")
    try:
        return _check_output(p, name, folder, writable)
    except OSError as e:  # a name the file system refuses even to look up (too long, a loop of links)
        raise PathError(f"{name}: {e.strerror or e}") from None


def _check_output(p: Path, name: str, folder: bool, writable: bool) -> Path:
    if p.exists():
        if folder and not p.is_dir():
            raise PathError(f"{name} is a file, not a folder")
        if not folder and p.is_dir():
            raise PathError(f"{name} is a folder, not a file")
        if writable and (not _writable(p) or (not folder and not _writable(p.parent))):
            raise PathError(f"{name} is not writable")
        return p
    parent = p.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise PathError(f"{name}: {parent} is a file, so {p} cannot be created")
    if writable and not _writable(parent):
        raise PathError(f"{name}: {parent} is not writable")
    return p
