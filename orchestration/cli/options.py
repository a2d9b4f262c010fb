"""How the `activepusher` command reads its flags: a parser whose errors are one line, and the
parse functions that check a flag's value where the value is owned.

A flag that sets a config value (`--batch` is `LearningConfig.batch_size`, `--c-ratio` is
`ModelConfig.c_ratio`, `--mass` is `ObjectConfig.mass`) is parsed by `config_value`, which checks
it against that field's own constraint: the range lives once, in the pydantic model, and the
error names the flag as the user typed it. Plain counts and seeds use `count` and `seed`. Every
check here runs while the arguments are parsed, so a bad value is refused before any work.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any, NoReturn

from pydantic import BaseModel

from components.config import ConfigError, check_value

SEED_MAX = 2**32 - 1  # numpy, torch and OMPL all take a seed this large; a negative one none of them


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (`PROG: error: WHAT (see PROG --help)`) and
    exit 2, like every other bad input; subcommand parsers inherit it."""

    def error(self, message: str) -> NoReturn:
        flag, sep, rest = message.partition(": ")
        if sep and flag.startswith("argument ") and rest.startswith(flag.removeprefix("argument ").split("/")[0]):
            message = rest  # the parse function already named the flag
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _number(text: str) -> Any:
    """A flag's text as an int or float where it reads as one, else the text (the check says why)."""
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def config_value(model_cls: type[BaseModel], field: str, flag: str) -> Callable[[str], Any]:
    """An argparse `type=` for a flag that sets `model_cls.field`: the field's constraint decides."""

    def parse(text: str) -> Any:
        try:
            return check_value(model_cls, field, _number(text), label=flag)
        except ConfigError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    parse.__name__ = field
    return parse


def _integer(flag: str, low: int, high: int | None, what: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} {text!r}: expected a whole number ({what})") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{flag} {value}: must be {what}")
        return value

    return parse


def seed(flag: str = "--seed") -> Callable[[str], int]:
    """A seed: a whole number in [0, 2³²−1]."""
    return _integer(flag, 0, SEED_MAX, f"in [0, {SEED_MAX}]")


def count(flag: str, low: int = 1) -> Callable[[str], int]:
    """A number of things (problems, workers, pushes per shard): a whole number ≥ `low`."""
    return _integer(flag, low, None, "positive" if low == 1 else f"at least {low}")


def port(flag: str = "--port") -> Callable[[str], int]:
    """A TCP port to listen on: 1..65535."""
    return _integer(flag, 1, 65535, "a TCP port in [1, 65535]")


def parse_args(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace | int:
    """The parsed arguments, or the exit status when parsing ended the command (--help: 0, a bad
    flag: 2, already reported on one line)."""
    try:
        return parser.parse_args(argv)
    except SystemExit as e:
        sys.stdout.flush()
        return e.code if isinstance(e.code, int) else 2
