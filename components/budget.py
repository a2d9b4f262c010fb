"""What a request will cost, estimated before it starts, so that one that cannot finish in any
sensible time, disk or memory is refused up front with the estimate, instead of growing until
the kernel kills it (and, on a shared machine, the processes next to it).

The estimates are lower bounds from constants measured on one core of the 2-core development
machine (noted at each constant): a real run takes at least this long and this much space, so a
refusal is never a false alarm on a slower machine, and on a faster one the thresholds below
are still orders of magnitude away from any request a person means.

Thresholds, and why:
- time: more than `LONG_RUN_SECONDS` (a week) of work for one command is refused unless the
  user passes the command's --allow-long. A week is past what anyone waits for at a terminal and
  is where a typo (an extra three zeros) lands; a deliberate long run is one flag away.
- disk: more than the free space where the output goes is refused, with no override: the run
  would fail when the disk fills, after all that work.
- memory: more than the memory available now (MemAvailable) is refused, with no override: the
  kernel would kill the run, and on a shared machine other processes with it.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from components.errors import UserError

LONG_RUN_SECONDS = 7 * 24 * 3600.0
# One simulated push at the default 0.002 s timestep: (23.4 s − 6.1 s) / 290 pushes = 0.059 s on one
# core (`collect --object cracker_box --n 300` less `--n 10`, each timed whole), rounded down.
PUSH_SECONDS = 0.05
PUSH_TIMESTEP = 0.002  # the timestep PUSH_SECONDS was measured at; the cost scales with the steps
# Bytes per push row on disk: (45 949 B − 9 663 B) / 290 rows, the same two files.
PUSH_ROW_BYTES = 125.0
# A collection holds its rows twice on disk at the end (the shards and the merged file).
COLLECT_DISK_COPIES = 2
# One planning problem: `first` mode stops at the first plan, then executes at least one push:
# at least one simulated push (PUSH_SECONDS) is the floor; `anytime` mode plans for its whole limit.
PROBLEM_FLOOR_SECONDS = PUSH_SECONDS
# One problem's result held in memory until the results table is written: its ProblemRecord, its
# dict and its row in the table (tracemalloc over 20 000 records and their DataFrame: 2.7 kB).
PROBLEM_BYTES = 2700.0


class TooLargeError(UserError):
    """A request refused up front: its estimated time, disk or memory is beyond what can be had."""


@dataclass(frozen=True)
class Estimate:
    """The least a request will take: wall seconds, bytes written to disk, bytes held in memory."""

    what: str  # the request as the user wrote it, e.g. "--n 1000000000"
    seconds: float = 0.0
    disk_bytes: float = 0.0
    memory_bytes: float = 0.0
    basis: str = ""  # how the time was estimated, e.g. "0.05 s per push on 2 workers"


def duration(seconds: float) -> str:
    """A duration for a message: 45 s, 12 min, 5.3 h, 12 days, 31.7 years."""
    for unit, size in (("years", 365 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= 2 * size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.0f} s"


def size(nbytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} B"


def free_disk(path: str | Path) -> float:
    """Free bytes on the filesystem where `path` is or would be created."""
    p = Path(path).absolute()
    while not p.exists():
        p = p.parent
    return float(shutil.disk_usage(p).free)


def available_memory() -> float:
    """Bytes of memory available to a new allocation now (Linux MemAvailable; else free pages)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024
    except OSError:
        pass
    return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def check(estimate: Estimate, *, out: str | Path | None = None, allow_long: bool = False) -> None:
    """Refuse `estimate` (TooLargeError, one line with the whole estimate) when it needs more disk
    than is free at `out`, more memory than is available, or more than a week without `allow_long`."""
    e = estimate
    over: list[str] = []
    figures = [f"at least {duration(e.seconds)} ({e.basis})"] if e.seconds else []
    if out is not None and e.disk_bytes:
        free = free_disk(out)
        figures.append(f"{size(e.disk_bytes)} of disk ({size(free)} free there)")
        if e.disk_bytes > free:
            over.append("more disk than is free")
    if e.memory_bytes:
        avail = available_memory()
        figures.append(f"{size(e.memory_bytes)} of memory ({size(avail)} available)")
        if e.memory_bytes > avail:
            over.append("more memory than is available")
    long = e.seconds > LONG_RUN_SECONDS
    if long and not allow_long:
        over.append(f"more than {duration(LONG_RUN_SECONDS)}")
    if over:
        hint = "; ask for fewer" + (", or pass --allow-long to run it anyway" if long and len(over) == 1 and not
                                    allow_long else "")
        raise TooLargeError(f"{e.what} is refused: it needs {' and '.join(over)}: estimated {', '.join(figures)}{hint}")


def collect_estimate(what: str, n_new: int, workers: int, timestep: float = PUSH_TIMESTEP) -> Estimate:
    """Collecting `n_new` pushes on `workers` simulators at `timestep` (time, disk; memory is the
    collector's own business: it streams shards)."""
    per_push = PUSH_SECONDS * PUSH_TIMESTEP / timestep
    workers = max(1, workers)
    return Estimate(what, seconds=n_new * per_push / workers, disk_bytes=n_new * PUSH_ROW_BYTES * COLLECT_DISK_COPIES,
                    basis=f"{per_push:.2g} s per push on {workers} worker{'s' if workers > 1 else ''}")


def plan_estimate(what: str, problems: int, time_limit: float, mode: str) -> Estimate:
    """Planning and executing `problems` one after another, each within `time_limit` s in `mode`."""
    per = time_limit if mode == "anytime" else PROBLEM_FLOOR_SECONDS
    basis = f"{per:g} s per problem" + (" planning to the limit" if mode == "anytime" else " at the least")
    return Estimate(what, seconds=problems * per, memory_bytes=problems * PROBLEM_BYTES, basis=basis)
