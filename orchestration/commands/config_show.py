"""`activepusher config`: print a fully resolved config, overrides applied, as it will be logged."""

from __future__ import annotations

import argparse

from components.config import dump
from components.objects import known_objects, load_object


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="print a resolved config (object) with --set overrides applied")
    p.add_argument("kind", choices=["object"], help="what to show")
    p.add_argument("name", help=f"which one, e.g. {', '.join(known_objects())}")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value, e.g. --set mass=0.5 (repeatable)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    print(dump(load_object(args.name, args.overrides)), end="")
    return 0
