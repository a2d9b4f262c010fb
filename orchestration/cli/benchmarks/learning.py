"""`activepusher bench learning`: a sweep's learning cells (planning off) run twice in the same
command on the same datasets, each seed on its own learner (`resources.seeds_per_fit=1`, how
sweeps ran before) and then the seeds of each (object, model, strategy) as one group fitted as
one batched network (the default): the training and acquisition worker-seconds and the wall
time of both, their ratios, and whether every learning cell's rounds came out the same
(labelled pushes, training losses, test errors: they must, bit for bit).

The quick sweep by default, `make run`'s; its datasets are collected first if missing (that time
is not in the ratios). The stores and results of both runs are temporary.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

from components import paths
from orchestration.cli import options
from orchestration.cli.benchmarks._limits import MAX_THREADS
from orchestration.store.cell_records import CellRecords
from orchestration.store.runs import CellKind
from orchestration.sweep.cells import Cell, expand
from orchestration.sweep.config import SweepConfig, load_sweep
from orchestration.sweep.driver import run_sweep

ARMS = {"alone": 1, "grouped": 0}  # seeds_per_fit of each run, in the order they run


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("learning", help="a sweep's learning cells with each seed alone vs seeds fitted together")
    p.add_argument("sweep", nargs="?", default="quick", help="sweep config name or path (default quick)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config value")
    p.add_argument("--backend", choices=["ray", "local"], default="ray", help="as `sweep` (default ray)")
    p.add_argument("--num-cpus", type=options.count("--num-cpus", high=MAX_THREADS), default=None,
                   help="CPUs of the local Ray (default: the machine's)")
    p.add_argument("--allow-long", action="store_true",
                   help="as `sweep`: collect even when the datasets' estimate says more than a week")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=run)


def _rounds(results: Path, cfg: SweepConfig, cells: list[Cell]) -> dict[str, list[dict[str, Any]]]:
    records = CellRecords(paths.sweep_dir(cfg.name, results), {c.key: c for c in cells})
    return {c.key: [r.to_dict() for r in records.load_rounds(c, cfg.learning.rounds)] for c in cells}


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    keys = ("round", "labelled", "chosen_effects", "train_loss", "test_se2", "test_position", "test_rotation")
    return json.dumps([a[k] for k in keys]) == json.dumps([b[k] for k in keys])


def run(args: argparse.Namespace) -> int:
    from orchestration.cli.commands.sweep import _check_collection_size

    base = load_sweep(args.sweep, [*args.set, "planning.enabled=false"])
    _check_collection_size(base, args.backend, None, args.allow_long)  # the sweep's own bound, before any work
    res: dict[str, Any] = {"bench": "learning", "sweep": base.name, "load_average_1min": round(os.getloadavg()[0], 2)}
    rounds: dict[str, dict[str, list[dict[str, Any]]]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-learning-") as tmp:
        for arm, per_fit in ARMS.items():
            cfg = base.model_copy(update={"resources": base.resources.model_copy(update={"seeds_per_fit": per_fit})})
            out = Path(tmp) / arm
            print(f"{cfg.name}'s learning cells, {'each seed alone' if per_fit == 1 else 'seeds fitted together'} "
                  f"(resources.seeds_per_fit={per_fit}) …", file=sys.stderr, flush=True)
            s = run_sweep(cfg, backend=args.backend, num_cpus=args.num_cpus, tracking_uri=f"sqlite:///{out / 'mlflow.db'}",
                          results_dir=out, report=False, progress=not args.json)
            if s.failed:
                print(f"error: {s.failed} cells failed in the {arm} run: {s.failures[0][1].splitlines()[-1]}",
                      file=sys.stderr)
                return 1
            t = s.timing
            res[f"{arm}_training_s"] = t["time_training_s"]
            res[f"{arm}_acquisition_s"] = t["time_acquisition_s"]
            res[f"{arm}_wall_s"] = round(s.seconds - t["time_collection_s"], 1)
            learn = [c for c in expand(cfg) if c.kind == CellKind.LEARN]
            rounds[arm] = _rounds(out, cfg, learn)
    res["cells"] = len(rounds["alone"])
    res["rounds"] = sum(len(v) for v in rounds["alone"].values())
    res["rounds_identical"] = sum(_same(a, b) for key, alone in rounds["alone"].items()
                                  for a, b in zip(alone, rounds["grouped"][key]))
    for what in ("training", "acquisition", "wall"):
        res[f"{what}_ratio"] = round(res[f"grouped_{what}_s"] / max(res[f"alone_{what}_s"], 1e-9), 3)
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"{base.name}: {res['cells']} learning cells, {res['rounds']} rounds   load {res['load_average_1min']}")
    print(f"  {'':28}{'training':>12}{'acquisition':>14}{'wall':>10}   (worker-seconds; wall without collection)")
    for arm in ARMS:
        print(f"  {'each seed alone' if arm == 'alone' else 'seeds fitted together':28}{res[f'{arm}_training_s']:>11.0f}s"
              f"{res[f'{arm}_acquisition_s']:>13.0f}s{res[f'{arm}_wall_s']:>9.0f}s")
    print(f"  together ÷ alone: training {res['training_ratio']:.2f}, acquisition {res['acquisition_ratio']:.2f}, "
          f"wall {res['wall_ratio']:.2f}; rounds identical: {res['rounds_identical']} of {res['rounds']}")
    return 0
