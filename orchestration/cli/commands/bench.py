"""`activepusher bench TARGET`: speed benchmarks, each against a baseline run in the same process."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

import orchestration.cli.benchmarks as _benchmarks


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="speed benchmarks, reported as ratios against an in-process baseline")
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    for m in sorted(pkgutil.iter_modules(_benchmarks.__path__), key=lambda m: m.name):
        if m.name.startswith("_"):  # helpers the benches share, not a bench
            continue
        importlib.import_module(f"{_benchmarks.__name__}.{m.name}").register(targets)
