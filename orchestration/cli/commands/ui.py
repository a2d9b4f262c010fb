"""`activepusher ui`: the MLflow UI on the project's tracking store, bound to 127.0.0.1.

The server's processes live and die with the command: they run in a process group of their own
under a small guard (this module run as a program), which stops the whole group when asked or
when the command is gone, even killed with SIGKILL, which it could not pass on itself."""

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
    from orchestration.store.tracking import existing_store

    check_port(args.port)
    existing_store(args.tracking_uri).check()  # a mistyped store is refused, never created
    cmd = command(args.tracking_uri, args.port)
    print(f"MLflow UI on http://127.0.0.1:{args.port}  (Ctrl-C to stop)", flush=True)
    return serve(cmd, server_env())


def server_env() -> dict[str, str]:
    """The environment of every `mlflow server` we start: no telemetry, and no MLflow job runner.

    The job runner executes MLflow's GenAI jobs (online scoring, trace archival, issue detection),
    which experiment tracking never uses; it is a job-runner process plus one huey consumer per
    job type, and with it the server took 60-120 s to answer on a loaded 2-core machine."""
    return {**os.environ, "MLFLOW_DISABLE_TELEMETRY": "true", "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}


def check_port(port: int) -> None:
    """Refuse at once a port another program holds on 127.0.0.1 (the server would print a dozen
    lines of uvicorn's error and exit); bound as uvicorn binds it, so a closed socket still in
    TIME_WAIT is no holder."""
    import socket

    from orchestration.cli.errors import UsageError

    with socket.socket() as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(("127.0.0.1", port))
        except OSError as e:
            raise UsageError(f"--port {port}: 127.0.0.1:{port} is taken ({e.strerror or e}); "
                             "stop what holds it or choose another --port") from None


def serve(cmd: list[str], env: dict[str, str]) -> int:
    """Run the server in its own process group, under `guard`, and stop the whole group when we stop.

    `mlflow server` starts uvicorn (and, with job execution on, a job runner and huey consumers); signalling only its first
    process (or dying on SIGTERM without passing it on) leaves them holding the port. So SIGTERM
    and SIGINT to us become SIGTERM to the group, then SIGKILL for whatever is left after 10 s;
    if we are killed outright, the guard sees it and does the same."""
    proc = subprocess.Popen([sys.executable, "-m", __name__, str(os.getpid()), *cmd], env=env, start_new_session=True)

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


GUARD_POLL_S = 0.5  # how often the guard looks whether the `ui` process that started it is still there


def guard(parent: int, cmd: list[str], grace_s: float = 10.0) -> int:
    """The server's first process: run `cmd` in this process group, and stop every process it
    started once the server ends, SIGTERM/SIGINT/SIGHUP come, or `parent` (the `ui` command) is
    gone: its children are then this guard's, and a SIGKILL of `ui` would orphan them otherwise.
    Returns the server's exit status (0 when stopped)."""
    import psutil

    asked: list[int] = []
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
        signal.signal(sig, lambda signum, frame: asked.append(signum))
    server = subprocess.Popen(cmd)
    while not asked and os.getppid() == parent:
        try:
            return server.wait(timeout=GUARD_POLL_S)
        except subprocess.TimeoutExpired:
            continue
    procs = psutil.Process().children(recursive=True)  # before any exits: an orphan leaves the tree
    for p in procs:
        try:
            p.terminate()
        except psutil.NoSuchProcess:
            pass
    _, alive = psutil.wait_procs(procs, timeout=grace_s)
    for p in alive:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass
    psutil.wait_procs(alive, timeout=5.0)
    return 0


if __name__ == "__main__":  # the guard (`serve`): python -m orchestration.cli.commands.ui PARENT_PID CMD...
    sys.exit(guard(int(sys.argv[1]), sys.argv[2:]))
