"""`activepusher plan`: plan a task's problems with SST and a push model, execute them in
MuJoCo (open or closed loop), print the scores and write per-problem results and figures."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from components import budget, dataset, paths
from components.config import ConfigError
from components.planning.tasks import PlannerConfig, Task, known_tasks, load_task
from orchestration.cli import options

if TYPE_CHECKING:
    from components.learning.models import PushModel
    from components.planning.evaluation import Physics, PlanJob
    from components.records import ProblemRecord


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan and execute push tasks with SST (uniform or active sampling)")
    p.add_argument("--task", required=True, help=f"one of {', '.join(known_tasks())}")
    p.add_argument("--object", help="push this object instead of the task's own (e.g. one made by `object add`); "
                                    "same as --set object=NAME")
    p.add_argument("--model", required=True, metavar="CHECKPOINT",
                   help="a model checkpoint (.pt) trained on the task's object, or 'physics' for the analytical model")
    p.add_argument("--train-data", type=Path, metavar="PARQUET",
                   help="the model's training pushes (a push dataset) for --sampler active; default: the "
                        "pushes stored in the checkpoint by `activepusher learn` / sweeps")
    p.add_argument("--train-size", type=options.count("--train-size"), metavar="N",
                   help="use only the first N ok rows of --train-data")
    p.add_argument("--sampler", choices=["active", "uniform"], default="active")
    p.add_argument("--controls", type=Path, metavar="PARQUET",
                   help="sample pushes from this dataset's pushes instead of the continuous bounds "
                        "(the --train-data rows in use are left out when it is the same file)")
    p.add_argument("--problems", type=options.count("--problems"), default=10,
                   help="number of seeded problems (default 10); a count that would take more than a week "
                        "(or more memory than is free) is refused up front with the estimate")
    p.add_argument("--allow-long", action="store_true",
                   help="run even when the estimate says it takes more than a week")
    p.add_argument("--seed", type=options.seed(), default=0)
    p.add_argument("--closed-loop", action="store_true",
                   help="replan from the measured pose when short of the goal: after every push (ours), or once after the "
                        "whole plan with --set planner.closed_loop_policy=authors_once (the authors' preset's)")
    p.add_argument("--world", choices=["sim", "model"], default="sim",
                   help="execute in MuJoCo (default) or with the planning model itself")
    p.add_argument("--time-limit", type=options.config_value(PlannerConfig, "time_limit", "--time-limit"),
                   help="planning seconds per problem (default: the task's); same as --set planner.time_limit=S")
    p.add_argument("--mode", choices=["first", "anytime"],
                   help="stop at the first solution or refine to the limit; same as --set planner.mode=M")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a task value, e.g. --set planner.candidates=10 (repeatable)")
    p.add_argument("--out", type=Path, help="output folder (default results/plan/TASK-SAMPLER-seedS)")
    p.add_argument("--no-figures", action="store_true", help="skip the per-problem figures")
    p.set_defaults(func=run)


def _ok_pushes(path: Path) -> np.ndarray:
    """The pushes (N, 3) of a dataset's ok rows; a bad file is a one-line config error."""
    try:
        return dataset.arrays(dataset.read(path))[0]
    except dataset.DatasetError as e:
        raise ConfigError(str(e)) from None


def _train_pushes(args: argparse.Namespace) -> np.ndarray | None:
    if args.train_data is None:
        return None
    u = _ok_pushes(args.train_data)
    if args.train_size is not None:
        if not 0 < args.train_size <= len(u):
            raise ConfigError(f"--train-size {args.train_size}: {args.train_data} has {len(u)} ok pushes")
        u = u[: args.train_size]
    return u


def _control_list(args: argparse.Namespace) -> np.ndarray | None:
    if args.controls is None:
        return None
    u = _ok_pushes(args.controls)
    if args.train_data is not None and args.controls.resolve() == args.train_data.resolve():
        u = u[args.train_size:] if args.train_size is not None else u[:0]
    if not len(u):
        raise ConfigError(f"--controls {args.controls}: no pushes left to sample from")
    return u


def _task(args: argparse.Namespace) -> Task:
    """The task is this command's one typed root: every flag that sets a task value is an override of it."""
    flags = [f"object={args.object}"] if args.object else []
    flags += [f"planner.time_limit={args.time_limit}"] if args.time_limit is not None else []
    flags += [f"planner.mode={args.mode}"] if args.mode is not None else []
    return load_task(args.task, args.overrides + flags)


def _job(args: argparse.Namespace, task: Task, out: Path) -> PlanJob:
    """The flags as the one planning job, every input checked before any planning."""
    from components.planning.evaluation import PlanJob, check_model_object
    from orchestration.cli.errors import UsageError

    if args.model == "physics" and args.sampler == "active":
        raise UsageError("--sampler active needs a learned model: the analytical model has no posterior variance "
                         "(use --sampler uniform with --model physics)")
    meta: dict = {}
    if args.model == "physics":
        model: PushModel | str = "physics"
    else:
        from components.learning.models import load_checkpoint

        model, meta = load_checkpoint(args.model)
        check_model_object(task, meta, model)
    train_u = _train_pushes(args)
    if train_u is None and meta.get("train_pushes"):
        train_u = np.asarray(meta["train_pushes"], dtype=np.float64).reshape(-1, 3)
    pool = None
    if task.cfg.planner.controls == "pool":  # the authors' protocol: the --controls dataset is the pool
        if args.controls is None:
            raise UsageError("planner.controls = pool plans with a pool's pushes: give the pool dataset as --controls")
        try:
            pool = dataset.arrays(dataset.read(args.controls))
        except dataset.DatasetError as e:
            raise ConfigError(str(e)) from None
        controls = None  # the job leaves out the training pushes
    else:
        controls = _control_list(args)
    if args.sampler == "active" and train_u is None:
        raise UsageError("--sampler active needs the pushes the model was trained on: the checkpoint holds "
                         "none, so give --train-data")
    return PlanJob(task, model, train_u=train_u, sampler=args.sampler, problems=args.problems, seed=args.seed,
                   closed_loop=args.closed_loop, world=args.world, controls=controls, pool=pool,
                   physics=_physics(args, task), figures_dir=None if args.no_figures else out / "figures",
                   progress=True)


def _physics(args: argparse.Namespace, task: Task) -> Physics | None:
    """Execute under the physics the training data was collected with, when it is given and runs in MuJoCo."""
    if args.train_data is None or args.world != "sim":
        return None
    from components.objects import check_stored_object
    from components.planning.evaluation import dataset_physics

    meta_data = dataset.read_metadata(args.train_data)
    check_stored_object(meta_data, task.object, str(args.train_data))  # one object for planning and execution
    return dataset_physics(meta_data, task, source=str(args.train_data))


def run(args: argparse.Namespace) -> int:
    from components.planning.evaluation import run_job

    task = _task(args)
    out = args.out or paths.plan_dir(task.name, args.sampler, args.seed)
    paths.check_output(out, "--out")  # before any planning
    budget.check(budget.plan_estimate(f"--problems {args.problems}", args.problems, task.cfg.planner.time_limit,
                                      task.cfg.planner.mode), allow_long=args.allow_long)
    records = run_job(_job(args, task, out))
    _report(args, task, records, out)
    return 0


def _report(args: argparse.Namespace, task: Task, records: list[ProblemRecord], out: Path) -> None:
    """Write results.csv, print the per-problem table and the sweep's scores."""
    from components.metrics import plan_metrics

    df = pd.DataFrame([r.to_dict() for r in records])
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(out / "results.csv", index=False)
    cols = ["problem", "success", "invalid", "failure", "tracking_error_state", "tracking_error_push", "path_length",
            "planned_pushes", "pushes_used",
            "planning_time", "planner_status"]
    with pd.option_context("display.width", 160, "display.max_columns", 20, "display.float_format", "{:.3f}".format):
        print(df[cols].to_string(index=False))
    s = plan_metrics(records)  # the sweep's metrics: path length over exact plans only
    loop = "closed loop" if args.closed_loop else "open loop"
    world = "lookup" if task.cfg.planner.execution == "lookup" else args.world
    print(f"\n{task.name} | protocol {task.cfg.planner.protocol} | model {args.model} | sampler {args.sampler} | "
          f"{loop} | world {world} | seed {args.seed}")
    print(f"success {s['success_rate']:.0%}  invalid {s['invalid_rate']:.0%}  solved {s['solved_rate']:.0%}  "
          f"tracking error {s['tracking_error_state']:.3f} (state) {s['tracking_error_push']:.3f} (push)  "
          f"path length {s['path_length']:.3f} (SE(2)) {s['planned_pushes']:.1f} (planned pushes)  "
          f"pushes {s['pushes']:.1f}  planning time {s['planning_time']:.3f} s")
    print(f"results: {out / 'results.csv'}" + ("" if args.no_figures else f"  figures: {out / 'figures'}"))
