"""`activepusher bench figures`: the measured-figures rows (docs/measurements.md) for uncertainty, bait, train and
plan, regenerated from the benches' `--json` output (so the table says what the benches said).

  activepusher bench figures --run            run the four benches now (in this process), print the rows
  activepusher bench figures --from FILE      rows from saved `--json` lines (one bench per line)
  … --write                                  also replace those four rows in docs/measurements.md
Other rows of the table (e.g. `bench sim`) are left as they are.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import re
from pathlib import Path
from typing import Any

from components import paths
from components.config import REPO_ROOT
from orchestration.cli import options

BENCHES = ("uncertainty", "bait", "train", "plan")
# the dated figures live beside README, never in it: nothing a user runs rewrites README
MEASUREMENTS = REPO_ROOT / "docs" / "measurements.md"


def _seeds_together(r: dict) -> str:
    """The seeds fitted as one batched network against one by one, where the bench ran them."""
    if not r.get("seeds"):
        return ""
    diff = r["seeds_max_weight_difference"]
    same = "the same weights" if diff == 0 else f"weights within {diff:.0e}"
    return (f"; {r['seeds']} seeds as one batched network {r['seeds_fused_s']:.2f} s vs {r['seeds_one_by_one_s']:.2f} s "
            f"one by one ({r['seeds_speedup']}×, {same})")


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("figures", help="regenerate the measured-figures rows (docs/measurements.md) from the benches' --json")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", action="store_true", help="run the uncertainty, bait, train and plan benches now")
    src.add_argument("--from", dest="from_file", type=options.input_file("--from"),
                     help="a file of the benches' --json lines")
    p.add_argument("--write", action="store_true", help="replace the four rows in docs/measurements.md")
    # another copy of the table to write (the tests'); hidden: the table of record is MEASUREMENTS
    p.add_argument("--table", type=options.input_file("--table"), default=MEASUREMENTS, help=argparse.SUPPRESS)
    p.set_defaults(func=run)


def _both_solved(r: dict[str, Any]) -> str:
    """Time to first solution on the problems both samplers solved (results from before it was measured lack it)."""
    if "first_solution_ratio_both_solved" not in r:
        return ""
    return f"; ×{r['first_solution_ratio_both_solved']:.2f} on the {r['both_solved']} problems both solved"


def _threads(r: dict[str, Any]) -> str:
    return f"{r['threads']} thread" + ("s" if r["threads"] != 1 else "")


def _inputs(r: dict[str, Any]) -> str:
    """The share of the uncertainty time that is the network's inputs (results from before it was measured lack it)."""
    ms = r.get("network_inputs_ms")
    return "" if ms is None else f" (of which {ms:.1f} ms the network's inputs: encoding, physics)"


def _roofline(r: dict[str, Any], dtype: str) -> str:
    """How the limit was counted (results from before the roofline lack the bandwidth)."""
    gflop = r.get("gflop_per_call", r.get("gflop_forward_backward"))
    rate = f"{gflop} GFLOP at the measured {dtype} matmul rate {r['matmul_gflops_' + dtype]} GFLOP/s"
    if "memory_gbps" not in r:
        return rate
    return f"roofline per phase: {rate}, bytes at the measured {r['memory_gbps']} GB/s, the larger"


def _cpu(r: dict[str, Any], key: str, to_ms: float) -> str:
    """The fraction in thread CPU time, where the bench measured it (one thread)."""
    if key not in r:
        return ""
    return (f" ({r[key] * to_ms:.1f} ms of CPU time against a limit of "
            f"{r.get('limit_cpu_ms', r.get('limit_cpu_s', 0) * 1000):.1f} ms timed alike: {r['fraction_of_limit_cpu']:.0%})")


def _floor(r: dict[str, Any]) -> str:
    """Uniform's rate against the floor (the same searches replayed with callbacks that only return
    recorded values), where the bench measured it."""
    if "fraction_of_floor" not in r:
        return ""
    return (f"; uniform runs at {r['fraction_of_floor']:.0%} of the floor's {r['floor_props_per_s']:.0f} "
            f"propagations/s ({r['fraction_of_floor_cpu']:.0%} per CPU-second)")


def row(r: dict[str, Any]) -> str:
    """One table row, `| command | result |`, from one bench's JSON."""
    name = r["bench"]
    load = f"load {r['load_average_1min']}" if "load_average_1min" in r else ""
    if name == "uncertainty":
        text = (f"{r['candidates']:,} candidates, {r['train']} training pushes, {_threads(r)}, {r['device']}: "
                f"{r['fast_ms']:.1f} ms{_inputs(r)}, "
                f"max relative difference {r['max_rel_difference_vs_float64']:.0e} to the float64 "
                f"twin; the limit is {r['limit_ms']:.1f} ms ({_roofline(r, 'float64')}; {r['limit_if_float32_ms']:.1f} ms if "
                f"all float32), we run at {r['fraction_of_limit']:.0%} of it{_cpu(r, 'fast_cpu_ms', 1)}; "
                f"plain float64 formula {r['plain_float64_ms']:.0f} ms, materialized "
                f"Jacobian {r['materialized_jacobian_ms']:.0f} ms; the paper: 8.1 ms on an RTX 4070 Ti Super GPU "
                f"(no GPU measured here); {load}")
    elif name == "bait":
        text = (f"batch {r['batch']} from {r['pool']:,}, {r['train']} training, {_threads(r)}: "
                f"{r['bait_forward_backward_s']:.2f} s forward–backward, {r['bait_forward_s']:.2f} s forward only; the limit "
                f"is {r['limit_s']:.2f} s ({_roofline(r, 'float32')}), we run at {r['fraction_of_limit']:.0%} of it"
                f"{_cpu(r, 'bait_forward_backward_cpu_s', 1000)}; {load}")
    elif name == "train":
        text = (f"1,000 epochs on {r['pushes']} pushes: {r['fused_s']:.2f} s vs {r['dataloader_s']:.1f} s for a plain "
                f"DataLoader loop ({r['fused_speedup']}×), final loss {r['fused_final_loss']:.5f} vs "
                f"{r['dataloader_final_loss']:.5f} (fused, over seeds: "
                f"{r['fused_final_loss_range_over_seeds'][0]:.5f}–{r['fused_final_loss_range_over_seeds'][1]:.5f})"
                f"{_seeds_together(r)}; {load}")
    elif name == "plan":
        u, a = r["samplers"]["uniform"], r["samplers"]["active"]
        cpu = f" (×{r['props_ratio_anytime_cpu']:.2f} per CPU-second)" if "props_ratio_anytime_cpu" in r else ""
        text = (f"{r['task']}: active sampling ×{r['props_ratio_anytime']:.2f} propagations/s of uniform (anytime){cpu}, "
                f"time to first solution ×{r['first_solution_ratio']:.2f} ({_ms(a['median_first'])} vs "
                f"{_ms(u['median_first'])} median; solved {a['solved']} vs {u['solved']} of {r['problems']} within "
                f"the budget{_both_solved(r)}), plan pushes' mean variance {a['plan_variance']:.1e} vs "
                f"{u['plan_variance']:.1e}; model calls {a['model_share_anytime']:.0%} of active's anytime planning "
                f"time vs {u['model_share_anytime']:.0%} of uniform's{_floor(r)}; {load}")
    else:
        raise ValueError(f"not a bench this table has a row for: {name!r}")
    return f"| `activepusher bench {name}` | {text.rstrip('; ')} |"


def _run_benches() -> list[dict[str, Any]]:
    from orchestration.cli.main import main

    out = []
    for name in BENCHES:
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main(["bench", name, "--json"])
        if rc != 0:
            raise RuntimeError(f"bench {name} exited {rc}")
        out.append(json.loads(buf.getvalue().strip().splitlines()[-1]))
    return out


def _ms(seconds: float) -> str:
    """A median time to first solution; unsolved problems count as never, so it may be none."""
    return f"{seconds * 1000:.0f} ms" if math.isfinite(seconds) else "none: most unsolved"


def _row_pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"^\| `activepusher bench {name}` \|.*\|$", re.M)


def replace_rows(text: str, rows: list[str]) -> str:
    """The table's text with each `| \\`activepusher bench NAME\\` | … |` row replaced by its new one."""
    for new in rows:
        name = re.match(r"\| `activepusher bench (\w+)`", new).group(1)  # type: ignore[union-attr]
        pattern = _row_pattern(name)
        if not pattern.search(text):
            raise ValueError(f"the measured-figures table has no row for `activepusher bench {name}`")
        def verbatim(_: re.Match[str], row: str = new) -> str:  # the row verbatim, no escapes
            return row

        text = pattern.sub(verbatim, text, count=1)
    return text


def _check_table(path: Path) -> None:
    """Before any bench runs: --write can write `path` and finds a row there for every bench."""
    from orchestration.cli.errors import UsageError

    try:
        paths.check_output(path, "--table", folder=False)
        text = path.read_text(encoding="utf-8")
    except (paths.PathError, OSError, UnicodeDecodeError) as e:
        raise UsageError(f"--write: {e}") from None
    missing = [name for name in BENCHES if not _row_pattern(name).search(text)]
    if missing:
        raise UsageError(f"--write: {path} has no row for " + ", ".join(f"`activepusher bench {n}`" for n in missing))


def run(args: argparse.Namespace) -> int:
    from orchestration.cli.errors import UsageError

    if args.write:
        _check_table(args.table)
    if args.from_file is not None:
        try:
            lines = args.from_file.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as e:
            raise UsageError(f"--from {args.from_file}: not readable as text ({e})") from None
        results = []
        for i, line in enumerate(lines, 1):
            if line.strip():
                try:
                    result = json.loads(line)
                except (json.JSONDecodeError, RecursionError):
                    raise UsageError(f"--from {args.from_file}: line {i} is not JSON") from None
                if not isinstance(result, dict):
                    raise UsageError(f"--from {args.from_file}: line {i} is not a bench's JSON object")
                results.append(result)
    else:
        results = _run_benches()
    try:
        last = {r["bench"]: r for r in results if r.get("bench") in BENCHES}  # a bench run twice: its last run
        rows = [row(last[name]) for name in BENCHES if name in last]
    except KeyError as e:
        raise UsageError(f"bench JSON without the field {e}: rerun the benches with this version's --json") from None
    except (TypeError, ValueError) as e:
        raise UsageError(f"bench JSON with a field of the wrong kind ({e}): rerun the benches with --json") from None
    if not rows:
        raise UsageError("no uncertainty, bait, train or plan bench results in the input")
    print("\n".join(rows))
    if args.write:
        args.table.write_text(replace_rows(args.table.read_text(), rows))
        print(f"wrote {len(rows)} rows into {args.table}")
    return 0
