"""Where outputs go by default: every path under `results/`, in one place and one naming style,
always relative to the repository (never to the current directory, so a command run from a
subfolder writes where a sweep reads). Explicit paths (--out, --results-dir, data.dir) replace
these; a relative explicit path is the caller's, as a command-line user expects."""

from __future__ import annotations

from pathlib import Path

from components.config import REPO_ROOT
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
