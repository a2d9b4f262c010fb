"""Shared test setup: a headless matplotlib, quiet MLflow, and Ray kept out of /tmp clutter."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
