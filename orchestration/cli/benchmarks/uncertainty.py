"""`activepusher bench uncertainty`: NTK posterior variance of 10,000 candidate pushes given 100
training pushes with the paper's network, and how far that is from this machine's limit.

In the same process:
  fast       `UncertaintyModel.variance` (what the planner and BAIT use): the packed,
             column-batched kernel `components.learning.uncertainty.packed_variance`, float64 throughout,
             on one intra-op thread on CPU (its docstring says why; the limit below is the
             machine's, at torch's thread count);
  plain      the readable formula in float64 (factor lists, `kernel`, L⁻¹), the reference the
             fast path is tested against;
  jacobian   per-sample gradients materialized with torch.func, then the same GP algebra;
  limit      a roofline per phase of the method (`_limits.roofline`): each phase's FLOPs
             (`variance_flops`) at this machine's float64 GEMM rate and its compulsory bytes at
             its memory bandwidth, the larger of the two, summed; both rates measured here on the
             kernel's own thread count (one on CPU). `machine_limit_ms` is the same at torch's
             thread count (every core, where the machine is not shared), and the float32 GEMM
             rate shows what lower precision could buy.
Accuracy: max relative difference, elementwise, against the model's float64 twin (same weights)
through the plain formula; and the posterior's sanity (non-negative, low at the training points).
The paper reports 8.1 ms on an RTX 4070 Ti Super GPU.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from components import budget, push
from components.learning.models import ModelConfig, PushModel, build_model, mlp_layers
from components.learning.uncertainty import (
    Layers,
    UncertaintyModel,
    block_rows,
    check_inputs,
    default_chunk,
    network_inputs,
    packed_layout,
    variance_flops,
)
from components.threads import torch_threads
from orchestration.cli import options
from orchestration.cli.benchmarks._limits import (
    Phase,
    Rates,
    add_object_arg,
    add_threads_arg,
    matmul_gflops,
    object_size,
    paired_fraction,
    phase_lines,
    roofline,
    shaped_gemm_gflops,
    shapes_line,
    sync,
    usable_device,
)

PAPER_GPU_MS = 8.1


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("uncertainty", help="NTK posterior variance: fast path vs plain formula, Jacobian and the limit")
    p.add_argument("--candidates", type=options.count("--candidates"), default=10_000,
                   help="query pushes (default 10,000; more than the memory available is refused up front)")
    p.add_argument("--train", type=options.count("--train"), default=100, help="training pushes (default 100)")
    p.add_argument("--model", default="residual", choices=["mlp", "residual"])
    add_object_arg(p)
    p.add_argument("--repeats", type=options.count("--repeats"), default=20,
                   help="timed repeats of the fast path (median reported)")
    p.add_argument("--baseline-repeats", type=options.count("--baseline-repeats"), default=3,
                   help="timed repeats of the plain and Jacobian baselines")
    add_threads_arg(p)
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda (default cpu)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=run)


def median_ms(fn: Callable[[np.ndarray], Any], queries: list[np.ndarray], device: torch.device,
              best: list[float] | None = None, cpu: list[float] | None = None) -> tuple[float, Any]:
    """Median wall milliseconds of fn over fresh query sets (so nothing is served from the
    residual model's physics cache), after one warm-up call on queries[0]; the fastest call's
    milliseconds appended to `best` if given (on a busy machine the least disturbed call), and
    the median of this thread's CPU milliseconds to `cpu` (what waiting for a core does not inflate)."""
    out = fn(queries[0])
    wall, thread = [], []
    for q in queries[1:]:
        sync(device)
        t, c = time.perf_counter(), time.thread_time()
        fn(q)
        sync(device)
        wall.append(time.perf_counter() - t)
        thread.append(time.thread_time() - c)
    if cpu is not None:
        cpu.append(1000 * float(np.median(thread)))
    if best is not None:
        best.append(1000 * min(wall))
    return 1000 * float(np.median(wall)), out


def variance_phases(layers: Layers, n_train: int, n: int) -> list[Phase]:
    """The posterior variance of n queries as roofline phases (`variance_flops` per query;
    float64 bytes): each phase reads its operands once and writes its result once — the
    factor pass reads the network inputs and writes the packed factors, the kernel reads them
    and the training side's and writes K_Tq, the whitening reads K_Tq and L⁻¹ and writes V, the
    prior diagonal and ‖V‖² read the factors and V and write the variances."""
    height, _ = packed_layout(layers)
    f = variance_flops(layers, n_train)
    b = 8
    d_in = layers[0][0].in_features
    return [Phase("factors", f["factors"] * n, b * n * (d_in + height)),
            Phase("kernel", f["kernel"] * n, b * (n * height + n_train * height + n_train * n)),
            Phase("whitening", f["whitening"] * n, b * (2 * n_train * n + n_train * n_train)),
            Phase("prior", f["prior"] * n, b * (n * height + n_train * n + n))]


def kernel_gemms(layers: Layers, n_train: int) -> list[tuple[int, int, int]]:
    """The (m, k, n) products of one chunk of the kernel phase (`packed_variance`): per layer the
    training side's δ and [h; 1] rows against the chunk's."""
    chunk = default_chunk(torch.float64)
    return [(n_train, k, chunk) for k in block_rows(layers)]


def estimate(args: argparse.Namespace, layers: Layers, device: torch.device) -> budget.Estimate:
    """The least the bench takes: the variance of every query set (fast path), of the baseline
    sets twice (plain, Jacobian) and of the reference once, at `variance_flops`; in memory the
    query sets, one set's packed factors (the plain formula holds them whole) and the training
    kernel."""
    height, _ = packed_layout(layers)
    n, t = args.candidates, args.train
    calls = 1 + args.repeats + 2 * (1 + args.baseline_repeats) + 1
    flops = calls * n * sum(variance_flops(layers, t).values()) + t**3 / 3
    memory = 8 * (3 * n * (args.repeats + 1) + n * height + 3 * t * t)
    return budget.compute_estimate(f"--candidates {n} --train {t} --repeats {args.repeats}", flops, memory,
                                   device.type)


def run(args: argparse.Namespace) -> int:
    device = usable_device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    size = object_size(args.object)
    model = build_model(args.model, size, ModelConfig(), seed=0).to(device)
    layers = mlp_layers(model.net)
    assert layers is not None
    budget.check(estimate(args, layers, device), allow_long=None)  # before any query set is drawn
    twin = build_model(args.model, size, ModelConfig(dtype="float64"), seed=0).to(device)
    twin.load_state_dict({k: v.double() for k, v in model.state_dict().items()})
    u_train, u_query = push.sample(args.train, 1), push.sample(args.candidates, 2)
    queries = [u_query] + [push.sample(args.candidates, 100 + i) for i in range(args.repeats)]
    base_queries = queries[: args.baseline_repeats + 1]

    kernel_threads = 1 if device.type == "cpu" else torch.get_num_threads()
    with torch_threads(kernel_threads if device.type == "cpu" else 0):  # the rates before the timing, too
        early = Rates.measure(torch.float64, device)
        early_cpu = Rates.measure(torch.float64, device, time.thread_time) if kernel_threads == 1 else None
    timed = _Timings.measure(model, u_train, queries, base_queries, device)
    fast, fast_ms, v_fast, inputs_ms, plain_ms, jac_ms = (timed.fast, timed.fast_ms, timed.v_fast, timed.inputs_ms,
                                                          timed.plain_ms, timed.jac_ms)

    ref_um = UncertaintyModel(twin, u_train)
    ref = ref_um.variance_from_factors(ref_um.factors(u_query), exact=True)
    at_train = fast.variance(u_train).double()
    rel = float(((v_fast.double() - ref).abs() / ref.abs().clamp_min(1e-300)).max())

    flops = variance_flops(layers, args.train)
    total_flops = sum(flops.values()) * args.candidates
    phases = variance_phases(layers, args.train, args.candidates)
    with torch_threads(kernel_threads if device.type == "cpu" else 0):
        rates = Rates.measure(torch.float64, device).best(early)
        rate32 = matmul_gflops(torch.float32, device)
        cpu_rates = Rates.measure(torch.float64, device, time.thread_time).best(early_cpu) if kernel_threads == 1 else None
        paired = 0.0
        if cpu_rates is not None:
            qs = queries[1 : 1 + min(args.repeats, 8)]
            paired = paired_fraction([functools.partial(fast.variance, q) for q in qs], phases, torch.float64, device,
                                     cpu_rates.gbps)
        kernel_rate = shaped_gemm_gflops(kernel_gemms(layers, args.train), torch.float64, device)
    roof = roofline(phases, rates)
    limit_ms = 1000 * roof["limit_s"]
    limit32_ms = 1000 * roofline(phases, Rates(rate32, rates.gbps, rates.threads))["limit_s"]  # float64 bytes still
    machine = roofline(phases, Rates.measure(torch.float64, device)) if torch.get_num_threads() != kernel_threads else roof
    res = {"bench": "uncertainty",
        "candidates": args.candidates, "train": args.train, "model": args.model, "device": str(device),
        "parameters": sum(p.numel() for p in model.parameters()), "threads": torch.get_num_threads(),
        "kernel_threads": kernel_threads,
        "fast_ms": round(fast_ms, 2), "network_inputs_ms": round(inputs_ms, 2), "plain_float64_ms": round(plain_ms, 2),
        "materialized_jacobian_ms": round(jac_ms, 1),
        "speedup_vs_plain": round(plain_ms / fast_ms, 2), "speedup_vs_jacobian": round(jac_ms / fast_ms, 1),
        "gflop_per_call": round(total_flops / 1e9, 3), "flops_per_candidate": flops,
        "matmul_gflops_float64": round(rates.gflops, 1), "matmul_gflops_float32": round(rate32, 1),
        "memory_gbps": round(rates.gbps, 1), "limit_phases": roof["phases"],
        "limit_ms": round(limit_ms, 2), "fraction_of_limit": round(limit_ms / fast_ms, 4),
        "fast_best_ms": round(timed.fast_best_ms, 2), "fraction_of_limit_best": round(limit_ms / timed.fast_best_ms, 4),
        **({} if cpu_rates is None else {
            "fast_cpu_ms": round(timed.fast_cpu_ms, 2),
            "limit_cpu_ms": round(1000 * roofline(phases, cpu_rates)["limit_s"], 2),
            "fraction_of_limit_cpu": round(1000 * roofline(phases, cpu_rates)["limit_s"] / timed.fast_cpu_ms, 4),
            "fraction_of_limit_paired": round(paired, 4)}),
        "machine_limit_ms": round(1000 * machine["limit_s"], 2), "machine_threads": torch.get_num_threads(),
        "fraction_of_machine_limit": round(1000 * machine["limit_s"] / fast_ms, 4),
        "limit_if_float32_ms": round(limit32_ms, 2), "kernel_shapes_gflops_float64": round(kernel_rate, 1),
        "kernel_shapes_rate_fraction": round(kernel_rate / rates.gflops, 3),
        "paper_gpu_ms": PAPER_GPU_MS, "ratio_to_paper_gpu": round(fast_ms / PAPER_GPU_MS, 2),
        "conditioning_setup_ms": round(timed.setup_ms, 2),
        "max_rel_difference_vs_float64": rel,
        "min_variance": float(v_fast.min()), "median_variance": float(v_fast.double().median()),
        "max_variance_at_training_points": float(at_train.max()),
        "load_average_1min": round(os.getloadavg()[0], 2), "cpus": os.cpu_count(),
    }
    if args.json:
        print(json.dumps(res))
    else:
        _print_table(args, res, roof, rates, kernel_rate)
    return 0


@dataclass(frozen=True)
class _Timings:
    """The timed calls: conditioning on the training set, the fast path (median, fastest and CPU
    milliseconds, and its variances of the first query set), the network's inputs alone, the
    plain formula and the materialized Jacobian."""

    fast: UncertaintyModel
    setup_ms: float
    fast_ms: float
    fast_best_ms: float
    fast_cpu_ms: float
    v_fast: torch.Tensor
    inputs_ms: float
    plain_ms: float
    jac_ms: float

    @classmethod
    def measure(cls, model: PushModel, u_train: np.ndarray, queries: list[np.ndarray], base_queries: list[np.ndarray],
                device: torch.device) -> _Timings:
        sync(device)
        t = time.perf_counter()
        fast = UncertaintyModel(model, u_train)
        sync(device)
        setup_ms = 1000 * (time.perf_counter() - t)
        fast_best: list[float] = []
        fast_cpu: list[float] = []
        fast_ms, v_fast = median_ms(fast.variance, queries, device, fast_best, fast_cpu)
        # of which: the network's inputs (encoding and, for residual, the physics base: ~100 small
        # tensor ops, no NTK FLOPs, so outside the limit)
        def inputs(q: np.ndarray) -> torch.Tensor:
            model.__dict__.pop("_phys_cache", None)  # as fresh as the timed calls above
            with torch_threads(1 if device.type == "cpu" else 0):  # as `variance` runs them
                return network_inputs(model, check_inputs(model, q, "x_query"))

        inputs_ms, _ = median_ms(inputs, queries, device)
        plain_ms, _ = median_ms(lambda q: fast.variance_from_factors(fast.factors(q), exact=True), base_queries, device)
        jac = UncertaintyModel(model, u_train, method="jacobian")
        jac_ms, _ = median_ms(jac.variance, base_queries, device)
        return cls(fast, setup_ms, fast_ms, fast_best[0], fast_cpu[0], v_fast, inputs_ms, plain_ms, jac_ms)


def _print_table(args: argparse.Namespace, res: dict[str, Any], roof: dict[str, Any], rates: Rates,
                 kernel_rate: float) -> None:
    """The bench's result as text: the timings against the baselines, the limit and its phases,
    the paper's figure, the accuracy."""
    fast_ms, inputs_ms, plain_ms, jac_ms = (res["fast_ms"], res["network_inputs_ms"], res["plain_float64_ms"],
                                            res["materialized_jacobian_ms"])
    kernel_threads, limit_ms, limit32_ms = res["kernel_threads"], res["limit_ms"], res["limit_if_float32_ms"]
    rate32, setup_ms, rel = res["matmul_gflops_float32"], res["conditioning_setup_ms"], res["max_rel_difference_vs_float64"]
    print(f"posterior variance, {args.candidates} candidates | {args.train} training pushes | {args.model} net, "
          f"{res['parameters']} parameters | {res['device']}, {res['threads']} threads | load {res['load_average_1min']} "
          f"on {res['cpus']} CPUs")
    print(f"  fast (packed, float64 kernel, one thread on CPU) {fast_ms:9.2f} ms   (median of {args.repeats}; of which "
          f"{inputs_ms:.2f} ms the network's inputs: encoding, physics)")
    print(f"  plain formula, float64         {plain_ms:9.2f} ms   → fast is {res['speedup_vs_plain']}×")
    print(f"  materialized Jacobian          {jac_ms:9.1f} ms   → fast is {res['speedup_vs_jacobian']}×")
    print(f"  limit (roofline on {kernel_threads} thread(s)): {res['gflop_per_call']} GFLOP at this machine's float64 "
          f"GEMM rate {rates.gflops:.1f} GFLOP/s, bytes at its memory bandwidth {rates.gbps:.1f} GB/s, per phase the "
          f"larger = {limit_ms:.2f} ms → we run at {res['fraction_of_limit']:.0%} of the limit "
          f"(fastest call {res['fast_best_ms']:.2f} ms: {res['fraction_of_limit_best']:.0%})")
    print("\n".join(phase_lines(roof)))
    print(shapes_line("the kernel phase's products (train × layer width × chunk)", kernel_rate, rates))
    if "fast_cpu_ms" in res:
        print(f"  in this thread's CPU time (what waiting for a core does not inflate): {res['fast_cpu_ms']:.2f} ms "
              f"against a limit of {res['limit_cpu_ms']:.2f} ms → {res['fraction_of_limit_cpu']:.0%}; call by call against "
              f"the rate just before each: {res['fraction_of_limit_paired']:.0%}")
    if res["machine_threads"] != kernel_threads:
        print(f"  on every core ({res['machine_threads']} threads): limit {res['machine_limit_ms']:.2f} ms → "
              f"{res['fraction_of_machine_limit']:.0%}")
    print(f"  all-float32 GEMMs: limit {limit32_ms:.2f} ms at {rate32:.1f} GFLOP/s")
    print(f"  paper (RTX 4070 Ti S GPU)      {PAPER_GPU_MS:9.2f} ms   → ours / paper = {res['ratio_to_paper_gpu']}")
    print(f"  conditioning on the training set (once per model and training set): {setup_ms:.2f} ms")
    print(f"  accuracy: max relative difference to the float64 twin {rel:.1e}; min variance {res['min_variance']:.2e} "
          f"(≥ 0), at training points ≤ {res['max_variance_at_training_points']:.2e} vs median {res['median_variance']:.2e}")
