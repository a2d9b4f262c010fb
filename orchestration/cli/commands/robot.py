"""`activepusher robot serve`: serve the labeller protocol beside a robot (or the simulator).

The server runs in the foreground until Ctrl-C / SIGTERM (the push in progress finishes first);
it prints one line saying where it listens, which executor pushes and where its token and label
store are. Every input is checked before a file is written: first the address binds (a port in
use is the likeliest mistake), then the token file reads or can be made, the store is a label
store that no other server holds, and the executor loads; only then are the token file and the
store created.
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from components import paths
from components.config import ConfigError, apply_overrides
from components.learning.labeller_protocol import check_token_file, ensure_token
from components.push import DEFAULT_BOUNDS, PushBounds

if TYPE_CHECKING:
    from orchestration.robot.server import RobotService

DEFAULT_PORT = 8765
MAX_RETRIES = 10


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="serve the labeller protocol beside a robot (or the simulator standing in)")
    rsub = p.add_subparsers(dest="robot_command", metavar="ACTION", required=True)
    s = rsub.add_parser("serve", help="label pushes for remote learners (`learning.labels=remote`)",
                        description="Serve the labeller protocol over HTTP: learners send batches of pushes, the "
                                    "executor pushes, the server stores every label before answering.")
    s.add_argument("--executor", required=True, metavar="sim|module:Class",
                   help="'sim' (the MuJoCo simulator of labels=simulator) or your class with push(command)")
    s.add_argument("--object", help="the object pushed (required with --executor sim; reported to learners, "
                                    "who refuse a server pushing another object)")
    s.add_argument("--option", dest="options", action="append", default=[], metavar="KEY=VALUE",
                   help="passed to the executor's constructor (repeatable); sim: pace=SECONDS, simulation.KEY=VALUE")
    s.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only; give the robot's LAN address "
                        "on purpose to serve learners elsewhere)")
    s.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; 0: any free one)")
    s.add_argument("--token-file", default=str(paths.ROBOT_TOKEN),
                   help="file holding the shared token; created (mode 0600) with a random one if missing, refused if "
                        "other users may read it "
                        f"(default {paths.ROBOT_TOKEN.relative_to(paths.REPO_ROOT)})")
    s.add_argument("--store", default=str(paths.ROBOT_DIR / "labels.sqlite"),
                   help="the label store (sqlite); keep it across restarts so retried pushes are not pushed again "
                        f"(default {(paths.ROBOT_DIR / 'labels.sqlite').relative_to(paths.REPO_ROOT)})")
    s.add_argument("--offset-max", type=float, default=DEFAULT_BOUNDS.offset_max,
                   help=f"pushes with |offset| above this are refused (default {DEFAULT_BOUNDS.offset_max})")
    s.add_argument("--distance-max", type=float, default=DEFAULT_BOUNDS.distance_max,
                   help=f"pushes longer than this (m) are refused (default {DEFAULT_BOUNDS.distance_max})")
    s.add_argument("--retries", type=int, default=2,
                   help="times an executor's TryAgain is retried, after 1 s, 2 s, … doubling (default 2); then the "
                        "push is labelled failed")
    s.add_argument("--quiet", action="store_true", help="do not print a line per push on stderr")
    s.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from orchestration.robot.executors import load_executor
    from orchestration.robot.server import RobotService, bind
    from orchestration.robot.store import LabelStore, check_store
    from orchestration.store.lock import output_lock

    if not 0 <= args.port <= 65535:
        raise ConfigError(f"--port {args.port}: must be in 0..65535")
    if not 0 <= args.retries <= MAX_RETRIES:
        raise ConfigError(f"--retries {args.retries}: must be in 0..{MAX_RETRIES} (the pauses double: "
                          f"{MAX_RETRIES} retries wait {2**MAX_RETRIES - 1} s in all)")
    try:
        bounds = PushBounds(offset_max=args.offset_max, distance_max=args.distance_max)
    except ValueError as e:
        raise ConfigError(f"--offset-max {args.offset_max:g} --distance-max {args.distance_max:g}: {e}") from None
    try:
        options = apply_overrides({}, args.options)
    except ConfigError as e:
        raise ConfigError(f"--option: {e}") from None
    if args.store.strip() and Path(args.store).resolve() == Path(args.token_file).resolve():
        raise ConfigError(f"--store and --token-file both name {args.store}: the token and the labels need a file each")
    sock = bind(args.host, args.port)
    try:
        check_token_file(args.token_file)
        check_store(args.store)
        with output_lock(args.store, f"--store {args.store}"):  # one server per store: no push executed twice
            executor = load_executor(args.executor, options, args.object)
            store = LabelStore(args.store)  # the store first: it is the one that can still fail to open
            try:
                token, created = ensure_token(args.token_file)
                service = RobotService(executor, store, bounds, args.executor, args.object, retries=args.retries)
                return _serve(args, sock, service, token, created)
            finally:
                store.close()
    finally:
        sock.close()


def _serve(args: argparse.Namespace, sock: socket.socket, service: RobotService, token: str, created: bool) -> int:
    """Announce, serve until a signal, say how it stopped."""
    from orchestration.robot.server import build_app, is_loopback, serve

    host, port = sock.getsockname()[:2]
    url_host = f"[{host}]" if ":" in host else host
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("robot server: %(message)s"))
    log = logging.getLogger("activepusher.robot")
    log.addHandler(handler)
    log.setLevel(logging.WARNING if args.quiet else logging.INFO)
    if not is_loopback(args.host):
        print(f"robot server: listening beyond this machine on {host}:{port}; only clients with the token are "
              "served, and HTTP is not encrypted: keep it on a network you trust", file=sys.stderr, flush=True)
    counts = service.store.counts()
    print(f"robot server on http://{url_host}:{port} (executor {service.info.executor}, object {args.object or '-'}, "
          f"bounds offset ±{service.bounds.offset_max} distance ≤ {service.bounds.distance_max} m); "
          f"token {'created in' if created else 'from'} {args.token_file}; store {args.store} "
          f"({counts['labels']} labels); Ctrl-C or SIGTERM to stop", flush=True)

    def on_stop(sig: str) -> None:
        print(f"robot server: {sig}: stopping after the push in progress (again to stop at once)", file=sys.stderr,
              flush=True)

    why = serve(build_app(service, token), sock, service, on_stop)
    print(f"robot server: stopped ({why}); {service.store.counts()['labels']} labels in {args.store}",
          file=sys.stderr, flush=True)
    return 0
