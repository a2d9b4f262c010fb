"""`activepusher bench TARGET`: speed benchmarks, each against a baseline run in the same process.

A developer's tool, not a step of the work a user does: it registers without a help line, so
`activepusher --help` lists it only in its closing note (`SECONDARY`), and `activepusher bench
--help` lists the targets."""

from __future__ import annotations

import argparse
import importlib
import pkgutil

import orchestration.cli.benchmarks as _benchmarks

# the closing note of `activepusher --help`: how to reach the commands its list leaves out
SECONDARY = ("activepusher bench TARGET: speed benchmarks against an in-process baseline, a developer's tool "
             "(`activepusher bench --help` lists them).")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", description="Speed benchmarks, reported as ratios against an in-process baseline; "
                                            "their dated figures are docs/measurements.md.")
    targets = p.add_subparsers(dest="target", metavar="TARGET", required=True)
    for m in sorted(pkgutil.iter_modules(_benchmarks.__path__), key=lambda m: m.name):
        if m.name.startswith("_"):  # helpers the benches share, not a bench
            continue
        importlib.import_module(f"{_benchmarks.__name__}.{m.name}").register(targets)
