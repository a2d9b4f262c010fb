"""`activepusher collect`: label pushes of one object in MuJoCo with parallel simulator actors."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable

from pydantic import Field

from components import budget, dataset, paths
from components.config import StrictModel, apply_overrides, read_yaml, validate
from components.objects import ObjectConfig, known_objects, load_object, objects_dir
from components.push import DEFAULT_BOUNDS, PushBounds
from components.scene import TableConfig
from components.simulation.config import SimConfig
from orchestration.cli import options
from orchestration.execution.collection import CollectError, CollectJob, ShardWritten, check_output, collect
from orchestration.execution.runtime import BACKENDS, RuntimeConfigError, make_runtime
from orchestration.store.lock import output_lock


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="simulate N random pushes of an object into a parquet dataset (resumable)")
    p.add_argument("--object", required=True, help=f"one of {', '.join(known_objects())}")
    p.add_argument("--n", type=options.count("--n"), required=True,
                   help="number of pushes (push ids 0..N-1); a number that would take more than a week, or more "
                        "disk than is free, is refused up front with the estimate")
    p.add_argument("--allow-long", action="store_true",
                   help="collect even when the estimate says it takes more than a week")
    p.add_argument("--seed", type=options.seed(), default=0, help="seed: push i of seed S is always the same push")
    p.add_argument("--out", type=options.output("--out"), default=None,
                   help="output parquet (default results/datasets/OBJECT-seedS.parquet, where a sweep looks)")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local (in-process) or ray")
    p.add_argument("--workers", type=options.count("--workers"), default=None,
                   help="simulator actors (default: the CPUs Ray sees; 1 locally)")
    p.add_argument("--address", default=None, help="Ray cluster to join (default: RAY_ADDRESS, else start a local Ray)")
    p.add_argument("--shard-size", type=options.count("--shard-size"), default=50, help="pushes per shard file / per actor call")
    p.add_argument("--margin", type=options.number("--margin", low=0), default=0.1,
                   help="free space (m) between the object's circumcircle and the table edge at the start")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override settings: object.mass=0.5, sim.timestep=0.001, table.size=[1.2,0.8], "
                        "push_bounds.distance_max=0.2 (repeatable)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress (a bar on a terminal; elsewhere, a line every ACTIVEPUSHER_LOG_EVERY_S seconds)")
    p.set_defaults(func=run)


class CollectConfig(StrictModel):
    """`collect`'s one typed root: the object (its YAML), the simulator and the table, each the
    owner's model, so `--set object.mass=0.5 sim.timestep=0.001 table.size=[1.2,0.8]
    push_bounds.distance_max=0.2` is checked
    in one pass by the same dotted-override parser as every other command."""

    object: ObjectConfig
    sim: SimConfig = Field(default_factory=SimConfig)
    table: TableConfig = Field(default_factory=TableConfig)
    push_bounds: PushBounds = DEFAULT_BOUNDS


def build_job(args: argparse.Namespace) -> CollectJob:
    name = load_object(args.object).name  # an unknown name lists the known ones
    data = apply_overrides({"object": read_yaml(objects_dir() / f"{name}.yaml")}, args.overrides)
    cfg = validate(CollectConfig, data, "collect settings (--set object.KEY / sim.KEY / table.KEY)")
    if cfg.object.name != name:
        raise CollectError(f"--set object.name: collect {name!r} under its own name (use `object add` for a new one)")
    out = args.out if args.out is not None else paths.dataset_path(name, args.seed)
    return CollectJob(obj=cfg.object, n=args.n, seed=args.seed, out=out, table=cfg.table, sim=cfg.sim, bounds=cfg.push_bounds,
                      margin=args.margin, shard_size=args.shard_size)


def _estimate(args: argparse.Namespace, job: CollectJob) -> budget.Estimate:
    """The least this collection takes: the pushes not yet in --out, on the workers it will have
    (its CPUs for a local Ray; unknown for a cluster without --workers, so no time bound then)."""
    try:
        have = (dataset.read_metadata(job.out).get("n") or 0) if job.out.is_file() else 0
    except dataset.DatasetError:
        have = 0  # check_output says what is wrong with the file
    if args.backend == "local":  # one process runs every push in turn, whatever --workers says
        workers: int | None = 1
    else:
        workers = args.workers or (None if args.address else os.cpu_count() or 1)
    est = budget.collect_estimate(f"--n {args.n}", max(0, job.n - have), workers or 1, job.sim.timestep)
    return est if workers else dataclasses.replace(est, seconds=0.0)


def _log_lines(job: CollectJob) -> Callable[[ShardWritten], None]:
    """The progress off a terminal (a job's log, `collect … > log 2>&1`), as the sweep writes it
    there: a plain line at most every ACTIVEPUSHER_LOG_EVERY_S seconds (30), and at the last shard."""
    from orchestration.sweep.progress import log_every

    every, t0 = log_every(), time.monotonic()
    last = t0
    shards = -(-job.n // job.shard_size)  # at most: a resumed run has fewer to do

    def on_shard(info: ShardWritten) -> None:
        nonlocal last
        now, k = time.monotonic(), min(job.n, info["shards_done"] * job.shard_size)
        if now - last >= every or info["shards_done"] >= shards:
            last = now
            print(f"{time.strftime('%H:%M:%S')} collect {job.obj.name}: {k} new pushes of --n {job.n}, "
                  f"{k / max(now - t0, 1e-9):.0f}/s", file=sys.stderr, flush=True)

    return on_shard


def run(args: argparse.Namespace) -> int:
    from orchestration.sweep.progress import log_every

    log_every()  # ACTIVEPUSHER_LOG_EVERY_S refused (exit 2) before any work
    job = build_job(args)  # every input error is raised here, before any simulation
    paths.check_output(job.out, "--out", folder=False)
    budget.check(_estimate(args, job), out=job.out, allow_long=args.allow_long)  # before anything is written
    check_output(job)  # an unwritable or mismatching output, before starting Ray
    with output_lock(job.out, f"the dataset {job.out}"):  # one writer per output, before starting Ray
        try:
            runtime = make_runtime(args.backend, args.address)
        except RuntimeConfigError as e:
            raise CollectError(str(e)) from None
        terminal = sys.stderr.isatty()  # tqdm's bar off a terminal piles its frames onto one line of a log
        with runtime:
            report = collect(job, runtime, workers=args.workers, progress=not args.quiet and terminal,
                             on_shard=None if args.quiet or terminal else _log_lines(job))
    counts = ", ".join(f"{k} {v}" for k, v in report.statuses.items() if v)
    print(f"{report.path}: {report.n_total} pushes ({report.n_new} new; {counts}); worker restarts: {report.restarts}")
    return 0
