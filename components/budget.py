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
# One Adam step of the fused fit (the paper's network, mini-batch 20): 0.44 ms on one core
# (`bench train`: 2.22 s for 1,000 epochs of 5 steps; 0.5-0.7 ms measured again under load),
# taken at a quarter of that for a faster core or a GPU, where the step is launch-bound.
TRAIN_STEP_SECONDS = 1e-4
# One planner call, set-up to result, even one that stops at once: 4.3 ms at the least (20 calls of
# `Planner.plan(time_limit=0.001)` on push_to_region, uniform, physics model), rounded down.
PLAN_CALL_SECONDS = 1e-3
# A start pose or a push as the benches hold them: 3 float64.
POSE_BYTES = 24.0
# One simulated push's result, held until a bench compares them (tracemalloc over 20: 3.6 kB).
PUSH_RESULT_BYTES = 3500.0
# One sweep cell as the driver holds it from expansion on, and the time to expand it (its spec and
# config hash): 5.0 kB and 6.8 ms (tracemalloc and the clock over the smoke sweep's 404 cells at
# planning.repetitions=200), the time rounded down.
CELL_BYTES = 5000.0
CELL_SECONDS = 1e-3
# Rates no one device of a kind exceeds at the precisions used here (float32/float64 dense
# matmul), so FLOPs ÷ the rate is a floor on its time: a CPU (a two-socket, 192-core server peaks
# near 1.5e13 FLOP/s in float32; this machine measures 1e11), any accelerator (an H100 ~6.7e13 in
# float32, 5e14 in TF32).
FLOPS_CEILING = {"cpu": 3e13, "accelerator": 1e15}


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


def combine(what: str, *parts: Estimate) -> Estimate:
    """One request made of several parts done one after another (a bench's measurements): their
    times, disk and memory added (memory too: a bench holds each part's inputs to the end)."""
    seconds = sum(p.seconds for p in parts)
    return Estimate(what, seconds=seconds, disk_bytes=sum(p.disk_bytes for p in parts),
                    memory_bytes=sum(p.memory_bytes for p in parts),  # the basis of the parts that matter:
                    basis="; ".join(p.basis for p in parts if p.basis and p.seconds >= 0.01 * seconds))


def check(estimate: Estimate, *, out: str | Path | None = None, allow_long: bool | None = False) -> None:
    """Refuse `estimate` (TooLargeError, one line with the whole estimate) when it needs more disk
    than is free at `out`, more memory than is available, or more than a week without `allow_long`
    (None: the command has no --allow-long to offer)."""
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
        hint = "; ask for fewer" + (", or pass --allow-long to run it anyway" if long and len(over) == 1 and
                                    allow_long is False else "")
        raise TooLargeError(f"{e.what} is refused: it needs {' and '.join(over)}: estimated {', '.join(figures)}{hint}")


def push_seconds(timestep: float = PUSH_TIMESTEP) -> float:
    """The least one simulated push takes on one core at `timestep` (the steps scale as 1/timestep)."""
    return PUSH_SECONDS * PUSH_TIMESTEP / timestep


def collect_estimate(what: str, n_new: int, workers: int, timestep: float = PUSH_TIMESTEP) -> Estimate:
    """Collecting `n_new` pushes on `workers` simulators at `timestep` (time, disk; memory is the
    collector's own business: it streams shards)."""
    per_push = push_seconds(timestep)
    workers = max(1, workers)
    return Estimate(what, seconds=n_new * per_push / workers, disk_bytes=n_new * PUSH_ROW_BYTES * COLLECT_DISK_COPIES,
                    basis=f"{per_push:.2g} s per push on {workers} worker{'s' if workers > 1 else ''}")


def plan_estimate(what: str, problems: int, time_limit: float, mode: str) -> Estimate:
    """Planning and executing `problems` one after another, each within `time_limit` s in `mode`."""
    per = time_limit if mode == "anytime" else PROBLEM_FLOOR_SECONDS
    basis = f"{per:g} s per problem" + (" planning to the limit" if mode == "anytime" else " at the least")
    return Estimate(what, seconds=problems * per, memory_bytes=problems * PROBLEM_BYTES, basis=basis)


def simulate_estimate(what: str, pushes: int, passes: float, timestep: float = PUSH_TIMESTEP,
                      kept: int = 0) -> Estimate:
    """Simulating `pushes` pushes `passes` times over on one core, holding the results of `kept`
    of the passes (and the pushes and their start poses) in memory."""
    per_push = push_seconds(timestep)
    return Estimate(what, seconds=pushes * passes * per_push,
                    memory_bytes=pushes * (2 * POSE_BYTES + kept * PUSH_RESULT_BYTES),
                    basis=f"{passes:g} pass{'' if passes == 1 else 'es'} at {per_push:.2g} s per push")


def training_steps(n: float, epochs: float, batch_size: int) -> float:
    """Adam steps of one fit: `epochs` passes over `n` pushes in mini-batches of `batch_size`."""
    return epochs * -(-n // batch_size)


def train_estimate(what: str, fits: float, n: float, epochs: float, batch_size: int) -> Estimate:
    """`fits` fits of `epochs` epochs on `n` pushes each, one after another."""
    steps = fits * training_steps(n, epochs, batch_size)
    return Estimate(what, seconds=steps * TRAIN_STEP_SECONDS, memory_bytes=n * POSE_BYTES * 2,
                    basis=f"{steps:.3g} Adam steps at {TRAIN_STEP_SECONDS * 1e3:g} ms")


def learning_estimate(what: str, runs: int, initial: int, rounds: int, batch: int, epochs: int,
                      train_batch: int, workers: int = 1) -> Estimate:
    """`runs` active-learning runs on `workers` learners: a fit after the initial batch and after
    each of `rounds` rounds of `batch` labels, each of `epochs` epochs over what is labelled then.
    A lower bound: the sum over rounds is taken without the mini-batches' rounding up, and the
    acquisition's own time is left out."""
    # Σ_{r=0..R} (initial + r·batch) / train_batch, in closed form: rounds may be absurd
    pushes = (rounds + 1) * initial + batch * rounds * (rounds + 1) / 2
    steps = runs * epochs * pushes / train_batch
    workers = max(1, workers)
    return Estimate(what, seconds=steps * TRAIN_STEP_SECONDS / workers,
                    basis=f"{steps:.3g} Adam steps at {TRAIN_STEP_SECONDS * 1e3:g} ms on {workers} "
                          f"learner{'s' if workers > 1 else ''}")


def planner_calls_estimate(what: str, calls: int, seconds_each: float = 0.0) -> Estimate:
    """`calls` planner calls one after another, each at least PLAN_CALL_SECONDS or `seconds_each`
    (an anytime search plans for its whole limit)."""
    per = max(PLAN_CALL_SECONDS, seconds_each)
    return Estimate(what, seconds=calls * per, memory_bytes=calls * POSE_BYTES,
                    basis=f"{calls:,} planner calls at {per:g} s")


def compute_estimate(what: str, flops: float, memory_bytes: float, device: str = "cpu") -> Estimate:
    """A computation of `flops` floating-point operations holding `memory_bytes` at its peak, on a
    `device` ('cpu', or the type of an accelerator: 'cuda', 'mps', …)."""
    kind = "cpu" if device == "cpu" else "accelerator"
    rate = FLOPS_CEILING[kind]
    return Estimate(what, seconds=flops / rate, memory_bytes=memory_bytes,
                    basis=f"{flops:.3g} FLOP at {rate:.0e} FLOP/s, above any {'CPU' if kind == 'cpu' else 'accelerator'}")


def cells_estimate(what: str, cells: float) -> Estimate:
    """A sweep of `cells` cells expanded and held before the first runs (e.g.
    planning.repetitions=1000000000: even --dry-run would build them all)."""
    return Estimate(what, seconds=cells * CELL_SECONDS, memory_bytes=cells * CELL_BYTES,
                    basis=f"{cells:.3g} cells at {CELL_SECONDS * 1e3:g} ms each to expand")
