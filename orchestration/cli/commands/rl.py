"""`activepusher rl train`: HACMan, the paper's RL baseline, trained on a planning task in
MuJoCo with rollouts on simulator actors; resumable (rerun the same command), recorded in MLflow."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from components import paths
from components.planning.tasks import known_tasks, load_task
from orchestration.cli import options
from orchestration.cli.errors import UsageError
from orchestration.execution.runtime import BACKENDS, RuntimeConfigError, make_runtime
from orchestration.store.lock import output_lock


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rl", help="the RL baseline (HACMan) on a planning task")
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    t = actions.add_parser("train", help="train HACMan (resumes from --out's checkpoint when there is one)")
    t.add_argument("--task", required=True, help=f"one of {', '.join(known_tasks())}")
    t.add_argument("--interactions", type=options.count("--interactions"), required=True,
                   help="pushes to train for (the paper: 100000); a multiple of the parallel episodes (envs)")
    t.add_argument("--out", type=Path, required=True,
                   help="folder of the run: checkpoint, curve.csv, networks.pt (rerun to resume)")
    t.add_argument("--seed", type=options.seed(), default=0)
    t.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override HACMan's settings (configs/rl/hacman.yaml), e.g. eval_every=1000 (repeatable)")
    t.add_argument("--task-set", dest="task_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override the task's settings, e.g. starts.x=[0.1,0.2] (repeatable)")
    t.add_argument("--backend", choices=BACKENDS, default="ray", help="ray (default) or local (in-process)")
    t.add_argument("--workers", type=options.count("--workers"), default=2, help="simulator actors (default 2)")
    t.add_argument("--address", default=None, help="Ray cluster to join (default: RAY_ADDRESS, else a local Ray)")
    t.add_argument("--tracking-uri", default=None, help="MLflow store (default: the project's results/mlflow.db)")
    t.add_argument("--no-tracking", action="store_true", help="record nothing in MLflow (the folder only)")
    t.set_defaults(func=train)


def train(args: argparse.Namespace) -> int:
    from components.rl.training import check_checkpoint
    from orchestration.store.tracking import Tracker
    from orchestration.sweep.rl_runner import HacmanSpec, run_hacman

    # every input is checked here, before anything is written or started
    load_task(args.task, args.task_overrides)  # an unknown task lists the known ones
    spec = HacmanSpec(args.task, args.seed, args.interactions, tuple(args.overrides), tuple(args.task_overrides))
    cfg = spec.config()
    if args.interactions % cfg.envs:
        raise UsageError(f"--interactions {args.interactions}: must be a multiple of envs = {cfg.envs} "
                         "(each round steps every parallel episode once)")
    paths.check_output(args.out, "--out", folder=True)
    check_checkpoint(args.out, spec.task, spec.seed, cfg)
    tracker = None if args.no_tracking else Tracker(args.tracking_uri)
    if tracker is not None:
        tracker.check()
    t0 = time.monotonic()

    def progress(trainer: Any) -> None:
        p = trainer.curve[-1]
        print(f"rl train {spec.key}: checkpoint at {trainer.interactions} interactions, {trainer.agent.updates} "
              f"updates; success {p.success:.2f} at {p.interactions} ({time.monotonic() - t0:.0f} s)",
              file=sys.stderr, flush=True)

    args.out.mkdir(parents=True, exist_ok=True)
    with output_lock(args.out, f"the RL run {args.out}"):
        try:
            runtime = make_runtime(args.backend, args.address)
        except RuntimeConfigError as e:
            raise UsageError(str(e)) from None
        with runtime:  # SIGTERM stops it as Ctrl-C does (orchestration/cli/signals.py): actors and a local Ray stop
            curve = run_hacman(spec, tracker, args.out, runtime, workers=args.workers, progress=progress)
    last = curve[-1]
    print(f"{args.out}: {spec.key} trained to {last.interactions} interactions; closed-loop success "
          f"{last.successes}/{last.n_problems} on the task's planning problems (curve: {args.out / 'curve.csv'})")
    return 0
