"""`activepusher report SWEEP`: tables and figures of a sweep from the MLflow store."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write results/reports/SWEEP/ (learning curves, planning, REPORT.md)")
    p.add_argument("sweep", help="the sweep's name (its MLflow experiment)")
    p.add_argument("--tracking-uri", default=None, help="MLflow tracking URI (default: the project's store under results/)")
    p.add_argument("--out", default=None, help="output folder (default results/reports/SWEEP)")
    p.add_argument("--no-log", action="store_true", help="do not log the files to the sweep's parent run")
    p.add_argument("--hacman-curves", default=None,
                   help="HACMan's closed-loop curves (csv: task, seed, interactions, success, n_problems; "
                        "default: hacman_curves.csv in the output folder)")
    p.add_argument("--readme", action="store_true",
                   help="also replace README.md's reproduction table (between its markers) with this report's")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from components import paths
    from components.config import REPO_ROOT
    from orchestration.cli.errors import UsageError
    from orchestration.reports.hacman import read_curves
    from orchestration.reports.report import check_readme_markers, with_reproduction_table, write_report
    from orchestration.store.tracking import existing_store

    readme = REPO_ROOT / "README.md"
    if args.readme:  # checked before any work: a README without the markers is refused at once
        try:
            check_readme_markers(readme.read_text(), args.sweep)
        except (OSError, ValueError) as e:
            raise UsageError(f"--readme: {e}") from None
    curves = None
    if args.hacman_curves is not None:  # read (once) before the store is opened: a bad file leaves nothing behind
        if not Path(args.hacman_curves).is_file():
            raise UsageError(f"--hacman-curves: {args.hacman_curves} is not a file")
        curves = read_curves(Path(args.hacman_curves))
    if args.out is not None:
        paths.check_output(args.out, "--out")  # a folder; a file there (or among its parents) is refused
    tracker = existing_store(args.tracking_uri)  # a mistyped store is refused, never created
    tracker.check()
    files = write_report(tracker, args.sweep, args.out, log_to_parent=not args.no_log,
                         hacman_curves=curves)
    report = next(f for f in files if f.name == "REPORT.md")
    print(f"wrote {len(files)} files to {report.parent}  (open {report})")
    if args.readme:
        readme.write_text(with_reproduction_table(readme.read_text(), args.sweep, report.parent))
        print(f"wrote the reproduction table into {readme}")
    return 0
