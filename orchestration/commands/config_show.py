"""`activepusher config`: print a fully resolved config, overrides applied and validated, exactly
as it will be used and logged. A quick way to check a `--set` before starting a long sweep."""

from __future__ import annotations

import argparse

from components.config import dump


def _object(name: str, overrides: list[str]):
    from components.objects import load_object

    return load_object(name, overrides)


def _task(name: str, overrides: list[str]):
    from components.planning.tasks import load_task

    return load_task(name, overrides).cfg


def _sweep(name: str, overrides: list[str]):
    from orchestration.sweep_config import load_sweep

    return load_sweep(name, overrides)


LOADERS = {"object": _object, "task": _task, "sweep": _sweep}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print a resolved, validated config (object, task or sweep) with --set overrides")
    p.add_argument("kind", choices=sorted(LOADERS), help="what to show")
    p.add_argument("name", help="its name (configs/<kind>s/NAME.yaml), e.g. mug, push_to_edge, quick; a sweep may be a path")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value, e.g. --set mass=0.5 (repeatable)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(dump(LOADERS[args.kind](args.name, args.overrides)), end="")
    return 0
