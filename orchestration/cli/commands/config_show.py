"""`activepusher config`: print a fully resolved config, overrides applied and validated, exactly
as it will be used and logged. A quick way to check a `--set` before starting a long sweep.
`config cell SWEEP KEY` prints one cell's spec: every value it runs with (code defaults
included), hashed for resume and logged as its MLflow params; without KEY, the cells and hashes.
`config sweep` adds, as YAML comments, what its planning cells run per protocol and task (a
protocol's preset applies under the sweep's planning.planner, not in the block printed)."""

from __future__ import annotations

import argparse
import textwrap
from typing import TYPE_CHECKING

from components.config import dump

if TYPE_CHECKING:
    from components.objects import ObjectConfig
    from components.planning.tasks import TaskConfig
    from orchestration.sweep.config import SweepConfig


def _object(name: str, overrides: list[str]) -> ObjectConfig:
    from components.objects import load_object

    return load_object(name, overrides)


def _task(name: str, overrides: list[str]) -> TaskConfig:
    from components.planning.tasks import load_task

    return load_task(name, overrides).cfg


def _sweep(name: str, overrides: list[str]) -> SweepConfig:
    from orchestration.sweep.config import load_sweep

    return load_sweep(name, overrides)


def _cell(name: str, overrides: list[str], key: str | None) -> str:
    import yaml

    from orchestration.sweep.cells import expand
    from orchestration.sweep.config import load_sweep

    cells = expand(load_sweep(name, overrides))
    if key is None:
        return "".join(f"{c.key}  [{c.config_hash}]\n" for c in cells)
    found = {c.key: c for c in cells}
    if key not in found:
        from components.config import ConfigError

        raise ConfigError(f"sweep {name!r} has no cell {key!r}; run `activepusher config cell {name}` to list them")
    c = found[key]
    return yaml.safe_dump({"key": c.key, "kind": str(c.kind), "config_hash": c.config_hash, "config": c.config},
                          sort_keys=False)


def planner_notes(cfg: SweepConfig) -> str:
    """What the planning cells of `cfg` run, as YAML comments under its dump: the dump's
    `planning.planner` is PlannerConfig's defaults under the fields the sweep sets, while each cell
    runs its task's planner with its protocol's preset under those fields (`task_config`, as the
    cells are built); here, per protocol and task, where that differs from the dump's block."""
    import yaml

    from orchestration.sweep.config import planner_settings, task_config

    if not cfg.planning.enabled:
        return ""
    shown = cfg.planning.planner.model_dump(mode="json")
    differs = {protocol: {task: {k: v for k, v in task_config(cfg, task, protocol).planner.model_dump(mode="json").items()
                                 if v != shown.get(k)} or "as planning.planner above"
                          for task in cfg.planning.tasks}
               for protocol in cfg.planning.all_protocols}
    set_here = ", ".join(planner_settings(cfg.planning.planner)) or "none"
    head = ("What the planning cells run: planning.planner above is the planner's defaults under the fields this "
            f"sweep sets ({set_here}); a cell runs its task's planner (configs/tasks) with its protocol's preset "
            "(components/planning/protocol.py) under those fields. Where that differs from planning.planner "
            "above, per protocol and task (`activepusher config cell SWEEP KEY` shows a cell whole):")
    body = yaml.safe_dump(differs, sort_keys=False, width=10_000)
    return "".join(f"# {line}\n" for line in [*textwrap.wrap(head, 98), *body.splitlines()])


LOADERS = {"object": _object, "task": _task, "sweep": _sweep}  # and "cell", which shows one cell of a sweep


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print a resolved, validated config (object, task or sweep) with --set overrides")
    p.add_argument("kind", choices=sorted([*LOADERS, "cell"]), help="what to show")
    p.add_argument("name", help="its name (configs/<kind>s/NAME.yaml), e.g. mug, push_to_edge, quick; a sweep may be "
                               "a path; for `cell`, the sweep")
    p.add_argument("key", nargs="?", help="`cell` only: the cell's key, e.g. learn/cracker_box/mlp-random/seed0 "
                                          "(omitted: list the cells)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value, e.g. --set mass=0.5 (repeatable)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from orchestration.cli.errors import UsageError

    if args.kind == "cell":
        print(_cell(args.name, args.overrides, args.key), end="")
        return 0
    if args.key is not None:
        raise UsageError(f"config {args.kind}: takes one name, got also {args.key!r}")
    if args.kind == "sweep":  # with what its planning cells run, which its planning.planner block alone does not say
        sweep = _sweep(args.name, args.overrides)
        print(dump(sweep) + planner_notes(sweep), end="")
        return 0
    print(dump(LOADERS[args.kind](args.name, args.overrides)), end="")
    return 0
