"""`activepusher config`: print a fully resolved config, overrides applied and validated, exactly
as it will be used and logged. A quick way to check a `--set` before starting a long sweep.
`config cell SWEEP KEY` prints one cell's spec: every value it runs with (code defaults
included), hashed for resume and logged as its MLflow params; without KEY, the cells and hashes."""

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
    print(dump(LOADERS[args.kind](args.name, args.overrides)), end="")
    return 0
