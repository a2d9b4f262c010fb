"""What the benchmarks share: the device check, the object the learning benches size the network
for, and the roofline limit they report their time against.

The limit of a computation on this machine is a roofline per phase: a phase needs its FLOPs
at the machine's dense matmul (GEMM) rate, and it needs its compulsory bytes (each operand read
once from memory, each result written once) at the machine's memory bandwidth; it cannot take
less than the larger of the two. The computation's limit is the sum over its phases. Both rates
are measured in the same process as the timed code, with the same torch thread count, so the
fraction (limit ÷ our time) holds on any machine. A rate measured in a busy moment is too low
and makes the limit too long, which flatters the fraction; so the rates are the best of several
tries, and of a measurement before and one after the timed code (`Rates.best`). On a shared
machine wall time includes the slices the process waited for a core: a one-thread computation
can also be timed, with its rates, in the thread's CPU seconds (`clock=time.thread_time`), which
that waiting does not inflate, and call by call against a rate measured just before each call
(`paired_fraction`), which the load's drift does not skew.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch

from components.objects import known_objects, load_object

BENCH_OBJECT = "cracker_box"  # the object the learning benches size their network for


def add_object_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--object", default=BENCH_OBJECT,
                   help=f"the object whose size_xy the network is built for (default {BENCH_OBJECT}; "
                        f"one of {', '.join(known_objects())})")


COMPUTE_DEVICES = ("cpu", "cuda", "mps", "xpu")  # torch device types that run the benches' kernels
MAX_THREADS = 1024  # torch threads: more than any one machine's cores; a typo of 10⁶ would try to start them


def add_threads_arg(p: argparse.ArgumentParser, default: int = 0, help: str = "torch threads (0: torch's default)") -> None:
    from orchestration.cli import options

    p.add_argument("--threads", type=options.count("--threads", low=0 if default == 0 else 1, high=MAX_THREADS),
                   default=default, help=help)


def usable_device(name: str) -> torch.device:
    """The torch device `--device` names, tried once, so a device this machine lacks (cuda without a
    GPU) is one clear UsageError before any work."""
    from orchestration.cli.errors import UsageError

    try:
        device = torch.device(name)
        torch.empty(0, device=device)
    except (RuntimeError, AssertionError) as e:
        raise UsageError(f"--device {name!r} is not usable here: {str(e).splitlines()[0]}") from None
    if device.type not in COMPUTE_DEVICES:  # e.g. `meta` allocates nothing and computes nothing
        raise UsageError(f"--device {name!r}: not a device that computes; use one of {', '.join(COMPUTE_DEVICES)}")
    return device


def object_size(name: str) -> tuple[float, float]:
    """The object config's footprint `size_xy` (an unknown name is a clear UsageError)."""
    from components.config import ConfigError
    from orchestration.cli.errors import UsageError

    try:
        size = load_object(name).size_xy
    except ConfigError as e:
        raise UsageError(f"--object: {e}") from None
    return float(size[0]), float(size[1])


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


Clock = Callable[[], float]


def _best_seconds(fn: Callable[[], Any], device: torch.device, repeats: int, clock: Clock = time.perf_counter) -> float:
    fn()
    best = float("inf")
    for _ in range(repeats):
        sync(device)
        t = clock()
        fn()
        sync(device)
        best = min(best, clock() - t)
    return max(best, 1e-9)


def matmul_gflops(dtype: torch.dtype, device: torch.device, n: int = 1024, repeats: int = 10,
                  clock: Clock = time.perf_counter) -> float:
    """This machine's dense matmul rate (best of `repeats`, n×n×n), GFLOP/s."""
    a, b = torch.randn(n, n, dtype=dtype, device=device), torch.randn(n, n, dtype=dtype, device=device)
    c = torch.empty(n, n, dtype=dtype, device=device)
    return 2 * n**3 / _best_seconds(lambda: torch.mm(a, b, out=c), device, repeats, clock) / 1e9


def memory_gbps(device: torch.device, mbytes: int = 128, repeats: int = 10, clock: Clock = time.perf_counter) -> float:
    """This machine's memory bandwidth (best of `repeats`): a copy of `mbytes` MB (far larger than
    any cache) reads and writes every byte once, GB/s."""
    n = mbytes * 2**20 // 4
    src, dst = torch.ones(n, dtype=torch.float32, device=device), torch.empty(n, dtype=torch.float32, device=device)
    return 2 * 4 * n / _best_seconds(lambda: dst.copy_(src), device, repeats, clock) / 1e9


@dataclass(frozen=True)
class Phase:
    """One phase of a computation: its FLOPs and its compulsory bytes."""

    name: str
    flops: float
    bytes: float


@dataclass(frozen=True)
class Rates:
    """The machine's rates, measured here: GEMM GFLOP/s in the computation's dtype, memory GB/s."""

    gflops: float
    gbps: float
    threads: int

    @classmethod
    def measure(cls, dtype: torch.dtype, device: torch.device, clock: Clock = time.perf_counter) -> Rates:
        return cls(matmul_gflops(dtype, device, clock=clock), memory_gbps(device, clock=clock), torch.get_num_threads())

    def best(self, other: Rates | None) -> Rates:
        """The faster of two measurements of each rate (e.g. before and after the timed code: a
        busy machine's load drifts, and a rate measured in a busy moment would flatter us)."""
        if other is None:
            return self
        return Rates(max(self.gflops, other.gflops), max(self.gbps, other.gbps), self.threads)


def shaped_gemm_gflops(shapes: list[tuple[int, int, int]], dtype: torch.dtype, device: torch.device,
                       repeats: int = 5) -> float:
    """The matmul rate of a computation's own products, GFLOP/s: each (m, k, n) shape once per
    round, into a preallocated output, best round of `repeats`. `matmul_gflops` measures square
    products, which MKL runs faster than the skinny ones of our layers (an inner dimension of
    tens): the ratio of the two bounds the fraction of the roofline a computation made of these
    products can reach, with all else it does free."""
    ops = [(torch.randn(m, k, dtype=dtype, device=device), torch.randn(k, n, dtype=dtype, device=device),
            torch.empty(m, n, dtype=dtype, device=device)) for m, k, n in shapes]
    flops = sum(2 * m * k * n for m, k, n in shapes)

    def round_() -> None:
        for a, b, c in ops:
            torch.mm(a, b, out=c)

    return flops / _best_seconds(round_, device, repeats) / 1e9


def shapes_line(what: str, rate: float, rates: Rates) -> str:
    return (f"  {what}: this machine's GEMM at their own shapes {rate:.1f} GFLOP/s = {rate / rates.gflops:.0%} of the "
            f"square-product rate the limit assumes: with all else free, at most ~{rate / rates.gflops:.0%} of the limit")


def roofline(phases: list[Phase], rates: Rates) -> dict[str, Any]:
    """The limit in seconds (Σ over phases of max(FLOPs / GEMM rate, bytes / bandwidth)) and,
    per phase, both times and which one bounds it."""
    per: dict[str, Any] = {}
    total = 0.0
    for ph in phases:
        compute, memory = ph.flops / (rates.gflops * 1e9), ph.bytes / (rates.gbps * 1e9)
        per[ph.name] = {"gflop": round(ph.flops / 1e9, 4), "mbytes": round(ph.bytes / 1e6, 2),
                        "compute_ms": round(1000 * compute, 3), "memory_ms": round(1000 * memory, 3),
                        "bound": "compute" if compute >= memory else "memory"}
        total += max(compute, memory)
    return {"limit_s": total, "phases": per, "gemm_gflops": round(rates.gflops, 1),
            "memory_gbps": round(rates.gbps, 1), "rate_threads": rates.threads}


def phase_lines(roof: dict[str, Any], gflop_digits: int = 4, ms_digits: int = 2) -> list[str]:
    """`roofline`'s phases, one printed line each: FLOPs and their time, bytes and theirs, the bound."""
    g, m = gflop_digits, ms_digits
    return [f"    {name:<10} {ph['gflop']:8.{g}f} GFLOP {ph['compute_ms']:8.{m}f} ms | {ph['mbytes']:8.1f} MB "
            f"{ph['memory_ms']:8.{m}f} ms | {ph['bound']}-bound" for name, ph in roof["phases"].items()]


def paired_fraction(calls: list[Callable[[], Any]], phases: list[Phase], dtype: torch.dtype, device: torch.device,
                    gbps: float) -> float:
    """Median over `calls` of limit ÷ time, each call timed in this thread's CPU seconds right
    after a GEMM-rate measurement timed alike, so each call is judged against the machine as it
    was at that moment (on a shared machine the rate drifts within seconds; one thread only).
    The bandwidth is the best measured (`gbps`), the memory-bound phases being small here."""
    fractions = []
    for call in calls:
        rate = matmul_gflops(dtype, device, repeats=2, clock=time.thread_time)
        c = time.thread_time()
        call()
        fractions.append(roofline(phases, Rates(rate, gbps, 1))["limit_s"] / max(time.thread_time() - c, 1e-9))
    return float(sorted(fractions)[len(fractions) // 2])
