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
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

from pydantic import BaseModel

from components import paths
from components.config import SEED_MAX, ConfigError, brief, check_value, clip
from components.paths import PathError

MAX_ERROR_CHARS = 2000  # an error line a person reads: whatever a library put in a message is cut there


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (`PROG: error: WHAT (see PROG --help)`) and
    exit 2, like every other bad input; subcommand parsers inherit it."""

    def error(self, message: str) -> NoReturn:
        flag, sep, rest = message.partition(": ")
        if sep and flag.startswith("argument ") and rest.startswith(flag.removeprefix("argument ").split("/")[0]):
            message = rest  # the parse function already named the flag
        message = clip(" ".join(message.split()), MAX_ERROR_CHARS)  # argparse quotes the argument whole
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


def _whole(text: str) -> int | None:
    """A whole number as typed, `1000000` or `1e6`; None where the text is not one."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        value = float(text)
    except ValueError:
        return None
    return int(value) if math.isfinite(value) and value.is_integer() else None


def _integer(flag: str, low: int, high: int | None, what: str) -> Callable[[str], int]:
    def parse(text: str) -> int:
        value = _whole(text)
        if value is None:
            raise argparse.ArgumentTypeError(f"{flag} {brief(text)}: expected a whole number ({what})")
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{flag} {clip(text)}: must be {what}")
        return value

    return parse


def seed(flag: str = "--seed") -> Callable[[str], int]:
    """A seed: a whole number in [0, 2³²−1]."""
    return _integer(flag, 0, SEED_MAX, f"in [0, {SEED_MAX}]")


def count(flag: str, low: int = 1, high: int | None = None) -> Callable[[str], int]:
    """A number of things (problems, workers, pushes per shard): a whole number ≥ `low` (and ≤ `high`)."""
    what = "positive" if low == 1 else f"at least {low}"
    return _integer(flag, low, high, what if high is None else f"in [{low}, {high}]")


def port(flag: str = "--port") -> Callable[[str], int]:
    """A TCP port to listen on: 1..65535."""
    return _integer(flag, 1, 65535, "a TCP port in [1, 65535]")


def number(flag: str, low: float | None = None, high: float | None = None) -> Callable[[str], float]:
    """A plain real-valued flag no config field owns: a finite number in [low, high] (NaN and
    infinity are never a sensible setting, and NaN passes every comparison)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} {brief(text)}: expected a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{flag} {clip(text)}: must be a finite number")
        if (low is not None and value < low) or (high is not None and value > high):
            bounds = f"in [{low:g}, {high:g}]" if low is not None and high is not None else \
                f"at least {low:g}" if low is not None else f"at most {high:g}"
            raise argparse.ArgumentTypeError(f"{flag} {clip(text)}: must be {bounds}")
        return value

    return parse


def zero_or(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """A flag where 0 turns something off and any other value is checked by `parse`."""

    def parse_or_zero(text: str) -> Any:
        return 0 if _number(text) == 0 else parse(text)

    parse_or_zero.__name__ = getattr(parse, "__name__", "value")
    return parse_or_zero


def _path_check(check: Callable[[str], Path]) -> Callable[[str], Path]:
    def parse(text: str) -> Path:
        try:
            return check(text)
        except PathError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    return parse


def output(flag: str, folder: bool = False) -> Callable[[str], Path]:
    """An output path, refused while the arguments are parsed (`paths.check_output`, the one output
    check) when it cannot be written as asked: a file (`folder` False) or a folder."""
    return _path_check(lambda text: paths.check_output(text, flag, folder=folder))


def input_file(flag: str) -> Callable[[str], Path]:
    """An input file that must exist (not a folder), checked while the arguments are parsed."""
    return _path_check(lambda text: paths.require_file(text, flag))


def parse_args(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace | int:
    """The parsed arguments, or the exit status when parsing ended the command (--help: 0, a bad
    flag: 2, already reported on one line)."""
    try:
        return parser.parse_args(argv)
    except SystemExit as e:
        sys.stdout.flush()
        return e.code if isinstance(e.code, int) else 2
