"""`activepusher sweep CONFIG`: run (or resume) a whole experiment: collect datasets if missing,
learn actively, plan and execute the tasks, record everything in MLflow, write the report."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from orchestration.sweep.config import SweepConfig


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="run or resume a sweep (configs/sweeps/*.yaml) on Ray or in-process",
                       description="Run a sweep: data collection, active learning, planning and execution, recorded "
                                   "in MLflow. Re-running the same command resumes: finished cells are skipped.")
    p.add_argument("config", help="a sweep name (smoke, quick, paper, reproduce, reproduce-planning, paper-planning) "
                                   "or a path to a sweep YAML")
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
    p.add_argument("--allow-long", action="store_true",
                   help="run even when the datasets to collect are estimated to take more than a week "
                        "(datasets that need more disk than is free are refused regardless)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from components import budget
    from orchestration.cli.errors import UsageError
    from orchestration.execution.runtime import RuntimeConfigError
    from orchestration.store.tracking import TrackingLostError
    from orchestration.sweep.config import load_sweep
    from orchestration.sweep.driver import run_sweep
    from orchestration.sweep.progress import log_every

    log_every()  # ACTIVEPUSHER_LOG_EVERY_S refused (exit 2) before any work, --dry-run too
    overrides = args.overrides + ([f"objects=[{','.join(args.objects)}]"] if args.objects else [])
    cfg = load_sweep(args.config, overrides)
    address = args.address or os.environ.get("RAY_ADDRESS") or None
    if address and args.backend != "ray":
        raise UsageError("--address (or RAY_ADDRESS) needs --backend ray")
    n = cfg.cells_at_least()  # before anything is expanded, --dry-run too
    budget.check(budget.cells_estimate(f"{n:,} cells (planning.repetitions {cfg.planning.repetitions})", n),
                 allow_long=args.allow_long)
    _check_collection_size(cfg, args.backend, address, args.allow_long)  # before any work, --dry-run too
    _check_learning_size(cfg, args.backend, address, args.allow_long)
    _check_planning_size(cfg, args.allow_long)
    try:  # run_sweep takes the sweep directory's one-writer lock once the input is checked
        summary = run_sweep(cfg, backend=args.backend, address=address, tracking_uri=args.tracking_uri,
                            report=not args.no_report, dry_run=args.dry_run, results_dir=args.results_dir)
    except RuntimeConfigError as e:
        raise UsageError(str(e)) from None
    except TrackingLostError as e:
        print(f"activepusher sweep: {e}", file=sys.stderr)
        return 1
    print(summary.describe())
    return 0 if summary.failed == 0 else 1


def _check_collection_size(cfg: SweepConfig, backend: str, address: str | None, allow_long: bool) -> None:
    """Refuse up front a sweep whose missing datasets could not be collected in any sensible time
    or disk (e.g. --set data.n_pool=1000000000), with the estimate: the same bound as `collect --n`."""
    from components import budget, dataset

    missing = 0
    for obj in cfg.objects:
        path = cfg.data.path_for(obj)
        try:
            have = (dataset.read_metadata(path).get("n") or 0) if path.is_file() else 0
        except dataset.DatasetError:
            have = 0  # the sweep says what is wrong with the file
        missing += max(0, cfg.data.n_collect - have)
    if not missing:
        return
    workers = 1 if backend == "local" else None if address else os.cpu_count() or 1  # a cluster's size is unknown here
    est = budget.collect_estimate(f"data.n_pool + data.n_test = {cfg.data.n_pool + cfg.data.n_test} pushes for "
                                  f"{len(cfg.objects)} object{'s' if len(cfg.objects) > 1 else ''}", missing,
                                  workers or 1, cfg.data.simulation.timestep)
    budget.check(est if workers else dataclasses.replace(est, seconds=0.0), out=cfg.data.path_for(cfg.objects[0]),
                 allow_long=allow_long)


def _check_learning_size(cfg: SweepConfig, backend: str, address: str | None, allow_long: bool) -> None:
    """Refuse up front learning that could not finish (e.g. --set learning.rounds=1000000 or
    learning.training.epochs=1e12): every fit of every round, a learning group's seeds counted
    once (fitted together they cost at least one fit), on the learners this machine has."""
    from components import budget

    lg = cfg.learning
    groups = len(cfg.objects) * len(lg.models) * len(lg.strategies)
    runs = groups * (len(lg.seeds) if cfg.resources.seeds_per_fit == 1 else 1)
    workers = 1 if backend == "local" else None if address else os.cpu_count() or 1  # a cluster's size is unknown here
    est = budget.learning_estimate(f"learning.rounds {lg.rounds} × learning.training.epochs {lg.training.epochs}", runs,
                                   lg.initial, lg.rounds, lg.batch, lg.training.epochs, lg.training.batch_size, workers or 1)
    budget.check(est if workers else dataclasses.replace(est, seconds=0.0), allow_long=allow_long)


def _check_planning_size(cfg: SweepConfig, allow_long: bool) -> None:
    """Refuse up front a plan cell that could not finish (e.g. --set planning.problems=1000000000):
    each cell plans its problems one after another in one worker, the same bound as `plan --problems`."""
    from components import budget
    from orchestration.sweep.config import task_config

    if not cfg.planning.enabled:
        return
    n = cfg.planning.problems
    for task in cfg.planning.tasks:
        planner = task_config(cfg, task).planner
        budget.check(budget.plan_estimate(f"planning.problems {n} (task {task}, per plan cell)", n, planner.time_limit,
                                          planner.mode), allow_long=allow_long)
