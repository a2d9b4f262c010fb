"""`activepusher learn`: one active-learning run on a collected dataset, in this process.

Prints a row per round as it finishes and writes, under --out, `rounds.json` (every round's
figures and choices), `config.yaml` (the resolved LearningConfig) and `round_NN.pt` checkpoints
(loadable with components.models.load_checkpoint). Re-running with the same arguments and
--out resumes after the last round found there.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from components import dataset as ds
from components import learning, paths
from components import models as mdl
from components.acquisition import STRATEGIES
from components.config import ConfigError, apply_overrides, config_hash, dump, validate
from components.objects import check_stored_object, known_objects, load_object

if TYPE_CHECKING:
    from orchestration.execution.remote_labeller import RemoteLabelsConfig

_D = learning.LearningConfig()  # the defaults --help shows are the config's own


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("learn", help="one active-learning run (fit → score → acquire → label) on a dataset")
    p.add_argument("--data", required=True, help="a push dataset, e.g. results/datasets/mug-seed0.parquet")
    p.add_argument("--model", required=True, choices=list(mdl.MODEL_KINDS))
    p.add_argument("--strategy", required=True, help=f"one of {', '.join(STRATEGIES)}")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--rounds", type=int, help=f"acquisition rounds after the initial batch (default {_D.rounds})")
    p.add_argument("--batch", type=int, help=f"pushes acquired per round (default {_D.batch_size})")
    p.add_argument("--initial", type=int, help=f"initial batch, spread over the four faces (default {_D.initial_size})")
    p.add_argument("--pool", type=int, help=f"pool size: the first N ok pushes (default {_D.n_pool})")
    p.add_argument("--test", type=int, help=f"test size: the next N ok pushes (default {_D.n_test})")
    p.add_argument("--epochs", type=int, help=f"training epochs per round (default {_D.training.epochs})")
    p.add_argument("--object", help=f"object name (default: the one recorded in the dataset); "
                   f"one of {', '.join(known_objects())}")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override any LearningConfig value, e.g. --set training.lr=5e-4 (repeatable)")
    p.add_argument("--labels", choices=["pool", "remote"], default="pool",
                   help="pool: the dataset's effects (the paper's protocol); remote: pushed live by a robot server "
                        "(`activepusher robot serve`), see --robot")
    p.add_argument("--robot", metavar="URL", help="the robot server, with --labels remote (default http://127.0.0.1:8765)")
    p.add_argument("--token-file", help="the robot server's token, with --labels remote (default results/robot/token)")
    p.add_argument("--out", help="results folder (default results/learn/<object>/<model>-<strategy>-seed<S>)")
    p.set_defaults(func=run)


def _object_name(args: argparse.Namespace) -> str:
    """The object the dataset was collected with (its metadata); --object must agree with it."""
    try:
        recorded = ds.read_metadata(args.data).get("object")
    except ds.DatasetError as e:
        raise ConfigError(str(e)) from None
    if args.object and recorded and args.object != recorded:
        raise ConfigError(f"--object {args.object!r}, but {args.data} was collected with {recorded!r}")
    name = args.object or recorded
    if not name:
        raise ConfigError(f"{args.data} records no object (not written by `activepusher collect`): pass --object")
    return name


def build_config(args: argparse.Namespace) -> learning.LearningConfig:
    data: dict = {}
    for flag, key in [("rounds", "rounds"), ("batch", "batch_size"), ("initial", "initial_size"),
                      ("pool", "n_pool"), ("test", "n_test")]:
        if getattr(args, flag) is not None:
            data[key] = getattr(args, flag)
    if args.epochs is not None:
        data["training"] = {"epochs": args.epochs}
    return validate(learning.LearningConfig, apply_overrides(data, args.overrides), source="learning config")


def run(args: argparse.Namespace) -> int:
    config = build_config(args)
    learning.check_arguments(args.model, args.strategy, config)
    remote = _remote_config(args)
    obj = load_object(_object_name(args))
    check_stored_object(ds.read_metadata(args.data), obj, str(args.data))  # one object for learning and execution
    try:
        df = ds.read(args.data)
        pool_df, test_df = ds.split_pool_test(df, config.n_pool, config.n_test)
    except ds.DatasetError as e:  # a clean one-line error, like every other bad input
        raise ConfigError(f"{e} (see --pool/--test)") from None
    pool_u, pool_y = ds.arrays(pool_df)
    learning.check_pool_size(config, len(pool_u))
    test_u, test_y = ds.arrays(test_df)
    out = Path(args.out) if args.out else paths.learn_dir(obj.name, args.model, args.strategy, args.seed)
    out.mkdir(parents=True, exist_ok=True)
    ident = {"data": str(Path(args.data).resolve()), "object": obj.name, "model": args.model,
             "strategy": args.strategy, "seed": args.seed,
             "config_hash": config_hash(config.model_copy(update={"rounds": 0}))}  # more rounds extend a run
    if remote is not None:  # a run labelled by a robot is another run than the pool-labelled one
        ident["labels"] = "remote"
    resume = _resume(out, ident)
    (out / "config.yaml").write_text(dump(config))
    (out / "run.json").write_text(json.dumps(ident, indent=1))

    print(f"{obj.name}: {args.model}/{args.strategy} seed {args.seed}, pool {len(pool_u)}, test {len(test_u)}, "
          f"{config.initial_size} + {config.rounds} × {config.batch_size} pushes, {config.training.epochs} epochs")
    print(f"{'round':>5} {'labelled':>8} {'SE2':>9} {'pos[m]':>9} {'rot[rad]':>9} {'fit[s]':>7} {'select[s]':>9}")
    for rec in resume:
        _print_row(rec, resumed=True)

    summaries = [learning.summary(r) for r in resume]

    def on_round(rec: dict) -> None:
        mdl.write_payload(out / f"round_{rec['round']:02d}.pt", rec["checkpoint"])
        summaries.append(learning.summary(rec))
        (out / "rounds.json").write_text(json.dumps(summaries, indent=1))
        _print_row(rec)

    labeller: Any = pool_y
    if remote is not None:
        from orchestration.execution.remote_labeller import for_learn

        labeller = for_learn(remote, ident, pool_df, obj.name, obj.size_xy, obj.friction, out)
    learning.run(pool_u, labeller, test_u, test_y, kind=args.model, strategy=args.strategy, size_xy=obj.size_xy,
                 object_name=obj.name, config=config, seed=args.seed, on_round=on_round, resume=resume)
    print(f"results in {out}")
    return 0


def _remote_config(args: argparse.Namespace) -> RemoteLabelsConfig | None:
    """With --labels remote: --robot / --token-file as a RemoteLabelsConfig, its token file
    checked before any work."""
    from orchestration.execution.remote_labeller import RemoteLabelsConfig, check_config

    if args.labels != "remote":
        if args.robot or args.token_file:
            raise ConfigError("--robot and --token-file go with --labels remote")
        return None
    given = {k: v for k, v in (("url", args.robot), ("token_file", args.token_file and str(Path(args.token_file).resolve())))
             if v}
    config = validate(RemoteLabelsConfig, given, source="--robot/--token-file")
    check_config(config)
    return config


def _resume(out: Path, ident: dict) -> list[dict]:
    """The rounds an earlier run of the same run in this --out finished (with checkpoints)."""
    f = out / "rounds.json"
    if not f.is_file():
        return []
    old = json.loads((out / "run.json").read_text()) if (out / "run.json").is_file() else None
    if old != ident:
        raise ConfigError(f"{out} holds results of a different run ({old}); choose another --out or remove it")
    recs = json.loads(f.read_text())
    good = []
    for rec in recs:
        ckpt = out / f"round_{rec['round']:02d}.pt"
        if rec["round"] != len(good) or not ckpt.is_file():
            break
        rec["checkpoint"] = torch.load(ckpt, weights_only=True)
        good.append(rec)
    return good


def _print_row(rec: dict, resumed: bool = False) -> None:
    tag = "  (resumed)" if resumed else ""
    print(f"{rec['round']:>5} {rec['n_labelled']:>8} {rec['test_se2']:>9.5f} {rec['test_position']:>9.5f} "
          f"{rec['test_rotation']:>9.5f} {rec['fit_seconds']:>7.2f} {rec['select_seconds']:>9.2f}{tag}", flush=True)
