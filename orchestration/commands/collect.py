"""`activepusher collect`: label pushes of one object in MuJoCo with parallel simulator actors."""

from __future__ import annotations

import argparse
from pathlib import Path

from components import paths
from components.config import apply_overrides, validate
from components.objects import known_objects, load_object
from components.scene import TableConfig
from components.simulation.config import SimConfig
from orchestration.collection import CollectError, CollectJob, check_output, collect
from orchestration.runtime import BACKENDS, RuntimeConfigError, make_runtime



def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("collect", help="simulate N random pushes of an object into a parquet dataset (resumable)")
    p.add_argument("--object", required=True, help=f"one of {', '.join(known_objects())}")
    p.add_argument("--n", type=int, required=True, help="number of pushes (push ids 0..N-1)")
    p.add_argument("--seed", type=int, default=0, help="seed: push i of seed S is always the same push")
    p.add_argument("--out", type=Path, default=None,
                   help="output parquet (default results/datasets/OBJECT-seedS.parquet, where a sweep looks)")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local (in-process) or ray")
    p.add_argument("--workers", type=int, default=None, help="simulator actors (default: the CPUs Ray sees; 1 locally)")
    p.add_argument("--address", default=None, help="Ray cluster to join (default: RAY_ADDRESS, else start a local Ray)")
    p.add_argument("--shard-size", type=int, default=50, help="pushes per shard file / per actor call")
    p.add_argument("--margin", type=float, default=0.1,
                   help="free space (m) between the object's circumcircle and the table edge at the start")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override settings: object.mass=0.5, sim.timestep=0.001, table.size=[1.2,0.8] (repeatable)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def build_job(args: argparse.Namespace) -> CollectJob:
    groups: dict[str, list[str]] = {"object": [], "sim": [], "table": []}
    for text in args.overrides:
        head, _, rest = text.partition(".")
        if head not in groups or not rest:
            raise CollectError(f"--set {text!r}: the key must start with object., sim. or table.")
        groups[head].append(rest)
    obj = load_object(args.object, groups["object"])
    sim = validate(SimConfig, apply_overrides({}, groups["sim"]), "sim settings")
    table = validate(TableConfig, apply_overrides({}, groups["table"]), "table settings")
    if args.workers is not None and args.workers <= 0:
        raise CollectError(f"--workers must be positive, got {args.workers}")
    out = args.out if args.out is not None else paths.dataset_path(obj.name, args.seed)
    return CollectJob(obj=obj, n=args.n, seed=args.seed, out=out, table=table, sim=sim,
                      margin=args.margin, shard_size=args.shard_size)


def run(args: argparse.Namespace) -> int:
    job = build_job(args)  # every input error is raised here, before any simulation
    check_output(job)  # an unwritable or mismatching output, before starting Ray
    try:
        runtime = make_runtime(args.backend, args.address)
    except RuntimeConfigError as e:
        raise CollectError(str(e)) from None
    with runtime:
        report = collect(job, runtime, workers=args.workers, progress=not args.quiet)
    counts = ", ".join(f"{k} {v}" for k, v in report.statuses.items() if v)
    print(f"{report.path}: {report.n_total} pushes ({report.n_new} new; {counts}); worker restarts: {report.restarts}")
    return 0
