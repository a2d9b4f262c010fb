"""The `activepusher` command. Subcommands live in `orchestration.cli.commands.*`; this module
only assembles them, turns known input errors into one clear line and exit status 2, and a stop
asked for (Ctrl-C, SIGTERM: `orchestration.cli.signals`) into one line and 130 or 143."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
import textwrap

import orchestration.cli.commands as _commands
from components.config import clip
from components.errors import UserError
from orchestration.cli.options import MAX_ERROR_CHARS, OneLineParser, parse_args
from orchestration.cli.signals import Stopped, stop_on_signals

EXIT_STATUS = ("Exit status: 0 done; 1 the work failed (said on stderr); 2 bad input (one line, before any work); "
               "130 Ctrl-C, 143 SIGTERM: the work in progress stopped, finished work kept (a sweep, collect, learn "
               "or rl train resumes with the same command); a second signal stops at once.")


def command_modules() -> list[str]:
    """Every module in orchestration/cli/commands registers one subcommand; listed alphabetically."""
    return sorted(f"{_commands.__name__}.{m.name}" for m in pkgutil.iter_modules(_commands.__path__))


def build_parser() -> argparse.ArgumentParser:
    modules = [importlib.import_module(name) for name in command_modules()]
    # a command registered without a help line is not in the list: its module's SECONDARY says how to reach it
    notes = [m.SECONDARY for m in modules if hasattr(m, "SECONDARY")]
    parser = OneLineParser(
        prog="activepusher",
        description="Learn push skills actively and plan with them (ActivePusher, ICRA 2026).",
        epilog="\n\n".join(textwrap.fill(text, 78) for text in [*notes, EXIT_STATUS]),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for m in modules:
        m.register(sub)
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
        with stop_on_signals():
            return int(args.func(args) or 0)
    except UserError as e:  # one line, whatever a library put in the message
        line = clip(" ".join(part.strip() for part in str(e).splitlines() if part.strip()), MAX_ERROR_CHARS)
        print(f"activepusher {args.command}: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM as Ctrl-C; the with blocks have closed on the way
        how = f"stopped by {e}" if isinstance(e, Stopped) and e.signum != signal.SIGINT else "interrupted"
        print(f"activepusher {args.command}: {how}; finished work is kept on disk", file=sys.stderr)
        return e.exit_status if isinstance(e, Stopped) else 130


if __name__ == "__main__":
    sys.exit(main())
