"""`activepusher ui`: the MLflow UI on the project's tracking store, bound to 127.0.0.1."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

from orchestration.cli import options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("ui", help="serve the MLflow UI for the project's store on http://127.0.0.1:PORT")
    p.add_argument("--port", type=options.port(), default=5000)
    p.add_argument("--tracking-uri", default=None, help="store to show (default: the project's sqlite store under results/)")
    p.set_defaults(func=run)


def command(tracking_uri: str | None, port: int) -> list[str]:
    """The `mlflow server` command line: localhost only, the project's store and artifact folder."""
    from orchestration.store.tracking import Tracker

    t = Tracker(tracking_uri)
    cmd = [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port), "--workers", "1",
           "--backend-store-uri", t.uri]
    if t.artifact_root is not None:
        cmd += ["--artifacts-destination", str(t.artifact_root)]
    return cmd


def run(args: argparse.Namespace) -> int:
    from orchestration.store.tracking import Tracker

    Tracker(args.tracking_uri).check()
    cmd = command(args.tracking_uri, args.port)
    print(f"MLflow UI on http://127.0.0.1:{args.port}  (Ctrl-C to stop)", flush=True)
    return serve(cmd, server_env())


def server_env() -> dict[str, str]:
    """The environment of every `mlflow server` we start: no telemetry, and no MLflow job runner.

    The job runner executes MLflow's GenAI jobs (online scoring, trace archival, issue detection),
    which experiment tracking never uses; it is a job-runner process plus one huey consumer per
    job type, and with it the server took 60-120 s to answer on a loaded 2-core machine."""
    return {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}


def serve(cmd: list[str], env: dict[str, str]) -> int:
    """Run the server in its own process group and stop the whole group when we stop.

    `mlflow server` starts uvicorn (and, with job execution on, a job runner and huey consumers); signalling only its first
    process (or dying on SIGTERM without passing it on) leaves them holding the port. So SIGTERM
    and SIGINT to us become SIGTERM to the group, then SIGKILL for whatever is left after 10 s."""
    proc = subprocess.Popen(cmd, env=env, start_new_session=True)

    def stop(signum: int, frame: object) -> None:
        raise _Stop(signum)

    old = {s: signal.signal(s, stop) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        return proc.wait()
    except _Stop:
        return 0
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        stop_group(proc)


class _Stop(Exception):
    """SIGTERM or SIGINT arrived while the server ran."""


def stop_group(proc: subprocess.Popen, grace_s: float = 10.0) -> None:
    """SIGTERM the process group led by `proc`, wait, SIGKILL what is still there."""
    for sig, wait_s in ((signal.SIGTERM, grace_s), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return  # the group is gone
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            proc.poll()
            try:
                os.killpg(proc.pid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)
