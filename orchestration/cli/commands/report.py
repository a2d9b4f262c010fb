"""`activepusher report SWEEP`: tables and figures of a sweep from the MLflow store."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write results/reports/SWEEP/ (learning curves, planning, REPORT.md)")
    p.add_argument("sweep", help="the sweep's name (its MLflow experiment)")
    p.add_argument("--tracking-uri", default=None, help="MLflow tracking URI (default: the project's store under results/)")
    p.add_argument("--out", default=None, help="output folder (default results/reports/SWEEP)")
    p.add_argument("--no-log", action="store_true", help="do not log the files to the sweep's parent run")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from orchestration.reports.report import write_report
    from orchestration.store.tracking import Tracker

    tracker = Tracker(args.tracking_uri)
    tracker.check()
    files = write_report(tracker, args.sweep, args.out, log_to_parent=not args.no_log)
    report = next(f for f in files if f.name == "REPORT.md")
    print(f"wrote {len(files)} files to {report.parent}  (open {report})")
    return 0
