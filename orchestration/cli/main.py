"""The `activepusher` command. Subcommands live in `orchestration.cli.commands.*`; this module
only assembles them and turns known input errors into one clear line and exit status 2."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

import orchestration.cli.commands as _commands
from components.config import clip
from components.errors import UserError
from orchestration.cli.options import MAX_ERROR_CHARS, OneLineParser, parse_args


def command_modules() -> list[str]:
    """Every module in orchestration/cli/commands registers one subcommand; listed alphabetically."""
    return sorted(f"{_commands.__name__}.{m.name}" for m in pkgutil.iter_modules(_commands.__path__))


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="activepusher",
        description="Learn push skills actively and plan with them (ActivePusher, ICRA 2026).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in command_modules():
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:  # building the parser imports every command (seconds under load): Ctrl-C there is no traceback either
        args = parse_args(build_parser(), argv)
    except KeyboardInterrupt:
        print("activepusher: interrupted before it started; nothing was done", file=sys.stderr)
        return 130
    if isinstance(args, int):  # --help, or a bad flag already reported on one line
        return args
    try:
        return int(args.func(args) or 0)
    except UserError as e:  # one line, whatever a library put in the message
        line = clip(" ".join(part.strip() for part in str(e).splitlines() if part.strip()), MAX_ERROR_CHARS)
        print(f"activepusher {args.command}: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"activepusher {args.command}: interrupted; finished work is kept on disk", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
