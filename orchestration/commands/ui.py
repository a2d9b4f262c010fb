"""`activepusher ui`: the MLflow UI on the project's tracking store, bound to 127.0.0.1."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ui", help="serve the MLflow UI for the project's store on http://127.0.0.1:PORT")
    p.add_argument("--port", type=int, default=5000)
    p.add_argument("--tracking-uri", default=None, help="store to show (default: the project's sqlite store under results/)")
    p.set_defaults(func=run)


def command(tracking_uri: str | None, port: int) -> list[str]:
    """The `mlflow server` command line: localhost only, the project's store and artifact folder."""
    from orchestration.tracking import Tracker

    t = Tracker(tracking_uri)
    cmd = [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1",
           "--backend-store-uri", t.uri]
    if t.artifact_root is not None:
        cmd += ["--artifacts-destination", str(t.artifact_root)]
    return cmd


def run(args: argparse.Namespace) -> int:
    from orchestration.tracking import Tracker

    Tracker(args.tracking_uri).check()
    cmd = command(args.tracking_uri, args.port)
    print(f"MLflow UI on http://127.0.0.1:{args.port}  (Ctrl-C to stop)", flush=True)
    env = {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true"}
    try:
        return subprocess.call(cmd, env=env)
    except KeyboardInterrupt:
        return 0
