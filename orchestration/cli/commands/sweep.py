"""`activepusher sweep CONFIG`: run (or resume) a whole experiment: collect datasets if missing,
learn actively, plan and execute the tasks, record everything in MLflow, write the report."""

from __future__ import annotations

import argparse
import os
import sys


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run or resume a sweep (configs/sweeps/*.yaml) on Ray or in-process",
                       description="Run a sweep: data collection, active learning, planning and execution, recorded "
                                   "in MLflow. Re-running the same command resumes: finished cells are skipped.")
    p.add_argument("config", help="a sweep name (smoke, quick, paper, reproduce) or a path to a sweep YAML")
    p.add_argument("--object", dest="objects", action="append", default=[], metavar="NAME",
                   help="run the sweep on these objects (repeatable; same as --set objects=[...]), e.g. one "
                        "added with `activepusher object add`; tasks name their own objects, so add "
                        "--set planning.enabled=false for an object no task uses")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set learning.seeds=[0,1] (repeatable)")
    p.add_argument("--backend", choices=["ray", "local"], default="ray",
                   help="ray (default: a local Ray sized to this machine, or a cluster with --address) "
                        "or local (everything in this process)")
    p.add_argument("--address", default=None,
                   help="join a running Ray cluster (e.g. auto, or HOST:6379); default: RAY_ADDRESS if set")
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow tracking URI (default: sqlite store under results/; required for multi-node runs: "
                        "a tracking server http://HOST:PORT)")
    p.add_argument("--results-dir", default=None,
                   help="where per-cell results and the report go (default: the repository's results/)")
    p.add_argument("--no-report", action="store_true", help="do not write results/reports/SWEEP at the end")
    p.add_argument("--dry-run", action="store_true", help="validate and list the cells, run nothing")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from contextlib import nullcontext

    from components.paths import sweep_dir
    from orchestration.cli.errors import UsageError
    from orchestration.execution.runtime import RuntimeConfigError
    from orchestration.store.lock import output_lock
    from orchestration.store.tracking import TrackingLostError
    from orchestration.sweep.config import load_sweep
    from orchestration.sweep.driver import run_sweep

    overrides = args.overrides + ([f"objects=[{','.join(args.objects)}]"] if args.objects else [])
    cfg = load_sweep(args.config, overrides)
    address = args.address or os.environ.get("RAY_ADDRESS") or None
    if address and args.backend != "ray":
        raise UsageError("--address (or RAY_ADDRESS) needs --backend ray")
    # one writer per sweep directory: a second run of the same sweep is refused while one runs
    writing = nullcontext() if args.dry_run else output_lock(sweep_dir(cfg.name, args.results_dir), f"sweep {cfg.name}")
    try:
        with writing:
            summary = run_sweep(cfg, backend=args.backend, address=address, tracking_uri=args.tracking_uri,
                                report=not args.no_report, dry_run=args.dry_run, results_dir=args.results_dir)
    except RuntimeConfigError as e:
        raise UsageError(str(e)) from None
    except TrackingLostError as e:
        print(f"activepusher sweep: {e}", file=sys.stderr)
        return 1
    print(summary.describe())
    return 0 if summary.failed == 0 else 1
