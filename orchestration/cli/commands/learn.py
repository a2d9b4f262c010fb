"""`activepusher learn`: one active-learning run on a collected dataset, in this process.

Prints a row per round as it finishes and writes, under --out, the same records a sweep writes
for a learning cell (`orchestration.store.cell_records`): `rounds/roundNNN.json` (every round's
figures and choices), `checkpoints/nN.pt` (the model after N labelled pushes, loadable with
components.learning.models.load_checkpoint), `checkpoints/spec.json` (the run and its resolved
LearningConfig) and, once done, `result.json`, `chosen_indices.json`, `train_indices.json` and
`learning_curve.png`. Re-running with the same arguments and --out resumes after the last
round found there; more --rounds extend the run. One `learn` writes an --out at a time (the
one-writer lock of collect and sweep): a second one is refused before it does anything.

Labels come from the dataset (`pool`, the paper's protocol), from the simulator replaying each
chosen push from the start the dataset recorded (`simulator`, as sweeps' `learning.labels`), or
from a robot server (`remote`), whose token, address and answer are checked before --out is made.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from components import budget, paths
from components import dataset as ds
from components.config import ConfigError, apply_overrides, config_hash, validate
from components.learning import models as mdl
from components.learning import rounds as learning
from components.learning.acquisition import STRATEGIES
from components.learning.labellers import LABEL_SOURCES, Labeller
from components.objects import ObjectConfig, check_stored_object, known_objects, load_object
from components.push import InvalidPushError
from components.records import RoundRecord
from orchestration.cli import options
from orchestration.execution.remote_labeller import LabellerUnreachableError, RemoteLabelsConfig, token_for
from orchestration.execution.results import learn_result
from orchestration.store.cell_records import CellRecords
from orchestration.store.lock import output_lock
from orchestration.store.runs import CellKind
from orchestration.sweep.cells import learn_key

if TYPE_CHECKING:
    import pandas as pd

_D = learning.LearningConfig()  # the defaults --help shows are the config's own




def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("learn", help="one active-learning run (fit → score → acquire → label) on a dataset",
                       description="One active-learning run in this process: fit the model on the labelled pushes, "
                                   "score it on the test set, choose the next batch from the pool with the strategy, "
                                   "label it (from the dataset, the simulator or a robot), for --rounds rounds. "
                                   "Prints a row per round; writes rounds, checkpoints and the result under --out; "
                                   "the same command again resumes.")
    p.add_argument("--data", required=True, help="a push dataset, e.g. results/datasets/mug-seed0.parquet")
    p.add_argument("--model", required=True, choices=list(mdl.MODEL_KINDS))
    p.add_argument("--strategy", required=True, help=f"one of {', '.join(STRATEGIES)}")
    p.add_argument("--seed", type=options.seed(), default=0)
    p.add_argument("--rounds", type=_field("rounds", "--rounds"),
                   help=f"acquisition rounds after the initial batch (default {_D.rounds})")
    p.add_argument("--batch", type=_field("batch_size", "--batch"),
                   help=f"pushes acquired per round (default {_D.batch_size})")
    p.add_argument("--initial", type=_field("initial_size", "--initial"),
                   help=f"initial batch, spread over the four faces (default {_D.initial_size})")
    p.add_argument("--pool", type=_field("n_pool", "--pool"),
                   help=f"pool size: the first N ok pushes (default {_D.n_pool})")
    p.add_argument("--test", type=_field("n_test", "--test"),
                   help=f"test size: the next N ok pushes (default {_D.n_test})")
    p.add_argument("--epochs", type=options.config_value(mdl.TrainingConfig, "epochs", "--epochs"),
                   help=f"training epochs per round (default {_D.training.epochs})")
    p.add_argument("--object", help=f"object name (default: the one recorded in the dataset); "
                   f"one of {', '.join(known_objects())}")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override any LearningConfig value, e.g. --set training.lr=5e-4 (repeatable)")
    p.add_argument("--labels", choices=list(LABEL_SOURCES), default="pool",
                   help="pool: the dataset's effects (the paper's protocol); simulator: each chosen push simulated "
                        "again from its recorded start, with the dataset's simulator settings; remote: pushed live by "
                        "a robot server (`activepusher robot serve`), see --robot")
    _r = RemoteLabelsConfig()
    p.add_argument("--robot", metavar="URL", help=f"the robot server, with --labels remote (default {_r.url})")
    p.add_argument("--token-file", help=f"the robot server's token, with --labels remote (default {_r.token_file})")
    p.add_argument("--give-up-after", type=options.config_value(RemoteLabelsConfig, "give_up_after", "--give-up-after"),
                   metavar="SECONDS", help="with --labels remote: how long the robot may stay unreachable before "
                                           f"the run stops, saying so (default {_r.give_up_after:g})")
    p.add_argument("--out", help="results folder (default results/learn/<object>/<model>-<strategy>-seed<S>)")
    p.set_defaults(func=run)


def _field(name: str, flag: str) -> Callable[[str], Any]:
    return options.config_value(learning.LearningConfig, name, flag)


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
    budget.check(budget.learning_estimate(f"--rounds {config.rounds} × --epochs {config.training.epochs}", 1,
                                          config.initial_size, config.rounds, config.batch_size, config.training.epochs,
                                          config.training.batch_size), allow_long=None)  # before the data is read
    remote = _remote_config(args)
    obj = load_object(_object_name(args))
    meta = ds.read_meta(args.data) or ds.DatasetMeta()
    check_stored_object(meta.to_dict(), obj, str(args.data))  # one object for learning and execution
    df = ds.read(args.data)
    try:
        pool_df, test_df = ds.split_pool_test(df, config.n_pool, config.n_test)
    except ds.DatasetError as e:  # a clean one-line error, like every other bad input
        raise ConfigError(f"{args.data}: {e} (see --pool/--test)") from None
    pool_u, pool_y = ds.arrays(pool_df)
    test_u, test_y = ds.arrays(test_df)
    split = _Split(meta, pool_df, pool_y, learning.LearningData(pool_u, test_u, test_y))
    spec = learning.RunSpec(object_name=obj.name, size_xy=obj.size_xy, kind=args.model, strategy=args.strategy,
                            config=config)
    try:
        learning.check_run(split.arrays, spec, args.seed)
    except InvalidPushError as e:  # the pushes of a file outside the bounds: name the file
        raise ConfigError(f"{args.data}: {e}") from None
    out = Path(args.out) if args.out else paths.learn_dir(obj.name, args.model, args.strategy, args.seed)
    paths.check_output(out, "--out")  # before the first file is written
    # the data's content, not only its path: a dataset collected again there is another run
    ident = {"data": str(Path(args.data).resolve()), "data_digest": _digest(pool_df, test_df), "object": obj.name,
             "model": args.model, "strategy": args.strategy, "seed": args.seed}
    if args.labels != "pool":  # a run labelled live is another run than the pool-labelled one
        ident["labels"] = args.labels
    # the run's identity: more rounds extend a run, anything else is another run
    run = LearnRun(learn_key(obj.name, args.model, args.strategy, args.seed),
                   {**ident, "learning": config.model_dump(mode="json")},
                   config_hash({**ident, "learning": config.model_copy(update={"rounds": 0}).model_dump(mode="json")}))
    with output_lock(out, f"--out {out}"):
        try:
            _run(args, obj, spec, run, remote, split, ident, out)
        except LabellerUnreachableError as e:  # a fault, not bad input: one line, the rounds so far are kept
            print(f"activepusher learn: error: {e}", file=sys.stderr)
            return 1
    return 0


@dataclass(frozen=True)
class _Split:
    """The dataset as a run reads it: its metadata (the simulator settings live labels replay
    with), the pool's rows (their starts and push ids), the pool's effects and the arrays."""

    meta: ds.DatasetMeta
    pool_df: pd.DataFrame
    pool_y: np.ndarray
    arrays: learning.LearningData


def _run(args: argparse.Namespace, obj: ObjectConfig, spec: learning.RunSpec, run: LearnRun,
         remote: RemoteLabelsConfig | None, split: _Split, ident: dict[str, Any], out: Path) -> None:
    """The run, holding --out's lock: its labeller (a robot checked first), then --out, then the rounds."""
    config, pool_df = spec.config, split.pool_df
    records = CellRecords(out, {run.key: run})
    resume = _resume(records, run, config.rounds)
    labeller: learning.LabelSource = split.pool_y
    if remote is not None:
        from orchestration.execution.remote_labeller import for_learn

        # the robot server knows the run by this identity (the schedule's hash without its rounds)
        robot_run = {**ident, "config_hash": config_hash(config.model_copy(update={"rounds": 0}))}
        labeller = for_learn(remote, robot_run, pool_df, obj.name, obj.size_xy, obj.friction, out)
    elif args.labels == "simulator":
        labeller = _simulator_labeller(obj, split)
    out.mkdir(parents=True, exist_ok=True)
    print(f"{obj.name}: {args.model}/{args.strategy} seed {args.seed}, pool {len(pool_df)}, test {len(split.arrays.test_u)}, "
          f"{config.initial_size} + {config.rounds} × {config.batch_size} pushes, {config.training.epochs} epochs"
          f"{'' if args.labels == 'pool' else f', labels from the {args.labels}'}")
    print(f"{'round':>5} {'labelled':>8} {'SE2':>9} {'pos[m]':>9} {'rot[rad]':>9} {'fit[s]':>7} {'select[s]':>9}")
    for rec in resume:
        _print_row(rec, resumed=True)
    done = list(resume)

    def on_round(rec: RoundRecord) -> None:
        done.append(rec)
        records.write_rounds(run, [rec])
        _print_row(rec)

    # the rounds so far, replayed: the last one's checkpoint is the model to continue from
    learning.run(split.arrays, labeller, spec, seed=args.seed, on_round=on_round, resume=resume)
    records.write_result(run, learn_result(done, 0))
    print(f"results in {out}")


def _digest(*frames: Any) -> str:
    """A digest of the pushes, starts and effects the run learns from."""
    h = hashlib.sha256()
    for df in frames:
        for col in ("push_id", *ds.PUSH_COLUMNS, *ds.START_COLUMNS, *ds.EFFECT_COLUMNS):
            h.update(np.ascontiguousarray(df[col].to_numpy()).tobytes())
    return h.hexdigest()[:16]


def _simulator_labeller(obj: ObjectConfig, split: _Split) -> Labeller:
    """`labels: simulator` in this process: one simulator with the settings the dataset was
    collected with, replaying each chosen push from the start the dataset recorded for it."""
    from components.scene import TableConfig
    from components.simulation.config import SimConfig
    from orchestration.execution.actors import SimulatorActor
    from orchestration.execution.learners import SimulatorLabeller
    from orchestration.execution.requests import ObjectData
    from orchestration.execution.runtime import LocalRuntime

    rt, meta, arrays = LocalRuntime(), split.meta, split.arrays
    table = TableConfig.model_validate(meta.table) if meta.table else None  # the settings it was collected with
    sim_config = SimConfig.model_validate(meta.sim) if meta.sim else None
    sim = rt.start_actor(SimulatorActor, obj, table, (), sim_config)
    data = ObjectData(object=obj.name, size_xy=obj.size_xy, pool_u=arrays.pool_u, pool_y=split.pool_y,
                      test_u=arrays.test_u, test_y=arrays.test_y,
                      pool_start=split.pool_df[ds.START_COLUMNS].to_numpy(np.float64),
                      pool_push_id=split.pool_df["push_id"].to_numpy(np.int64))
    return SimulatorLabeller(rt, [sim], data)


def _remote_config(args: argparse.Namespace) -> RemoteLabelsConfig | None:
    """With --labels remote: --robot / --token-file / --give-up-after as a RemoteLabelsConfig,
    its token file checked before any work."""
    given = {k: v for k, v in (("url", args.robot), ("token_file", args.token_file and str(Path(args.token_file).resolve())),
                                ("give_up_after", args.give_up_after)) if v is not None}
    if args.labels != "remote":
        if given:
            raise ConfigError(f"--robot, --token-file and --give-up-after go with --labels remote (not {args.labels})")
        return None
    config = validate(RemoteLabelsConfig, given, source="--robot/--token-file")
    token_for(config)  # a token file that cannot be read is named in one line, before any work
    return config


@dataclass(frozen=True)
class LearnRun:
    """One `learn` run as the store's cell records see it (`RecordedCell`): its folder is --out."""

    key: str
    config: dict[str, Any]
    config_hash: str
    kind: str = CellKind.LEARN
    slug: str = ""  # the records' root is the run's own folder


def _resume(records: CellRecords, run: LearnRun, rounds: int) -> list[RoundRecord]:
    """The rounds an earlier run of the same run in this --out finished (with checkpoints)."""
    stamp = records.dir(run) / "rounds" / "config_hash"
    if not stamp.is_file():
        return []
    if stamp.read_text() != run.config_hash:
        raise ConfigError(f"{records.dir(run)} holds results of a different run; choose another --out or remove it")
    return records.load_rounds(run, rounds)


def _print_row(rec: RoundRecord, resumed: bool = False) -> None:
    tag = "  (resumed)" if resumed else ""
    print(f"{rec.round:>5} {rec.n_labelled:>8} {rec.test_se2:>9.5f} {rec.test_position:>9.5f} "
          f"{rec.test_rotation:>9.5f} {rec.fit_seconds:>7.2f} {rec.select_seconds:>9.2f}{tag}", flush=True)
