"""`activepusher bench uncertainty`: NTK posterior variance of 10,000 candidate pushes given 100
training pushes with the paper's network, layer-factorized (`components.uncertainty`, what the
planner and BAIT use) against the materialized-Jacobian way (per-sample gradients with
torch.func, then the same GP algebra) in the same process. The paper reports 8.1 ms on an
RTX 4070 Ti Super GPU. Also the agreement of the two (max |difference|) and the one-off cost
of conditioning on the training set (UncertaintyModel construction)."""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any, Callable

import numpy as np
import torch

from components import push
from components.models import ModelConfig, build_model
from components.uncertainty import UncertaintyModel


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("uncertainty", help="NTK posterior variance: layer-factorized vs materialized Jacobian")
    p.add_argument("--candidates", type=int, default=10_000, help="query pushes (default 10,000)")
    p.add_argument("--train", type=int, default=100, help="training pushes (default 100)")
    p.add_argument("--model", default="residual", choices=["mlp", "residual"])
    p.add_argument("--repeats", type=int, default=20, help="timed repeats of the fast path (median reported)")
    p.add_argument("--baseline-repeats", type=int, default=3, help="timed repeats of the Jacobian baseline")
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def median_ms(fn: Callable[[np.ndarray], Any], queries: list[np.ndarray]) -> tuple[float, float, Any]:
    """Median wall and CPU (this process) milliseconds of fn over fresh query sets (so nothing
    is served from the residual model's physics cache), after one warm-up call."""
    out = fn(queries[0])
    wall, cpu = [], []
    for q in queries[1:]:
        t, c = time.perf_counter(), time.process_time()
        fn(q)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return 1000 * float(np.median(wall)), 1000 * float(np.median(cpu)), out


def run(args: argparse.Namespace) -> int:
    if args.threads:
        torch.set_num_threads(args.threads)
    model = build_model(args.model, (0.1636, 0.2138), ModelConfig(), seed=0)
    u_train, u_query = push.sample(args.train, 1), push.sample(args.candidates, 2)
    t = time.perf_counter()
    fast = UncertaintyModel(model, u_train)
    setup_ms = 1000 * (time.perf_counter() - t)
    slow = UncertaintyModel(model, u_train, method="jacobian")
    queries = [u_query] + [push.sample(args.candidates, 100 + i) for i in range(args.repeats)]
    fast_ms, fast_cpu, v_fast = median_ms(fast.variance, queries)
    slow_ms, slow_cpu, v_slow = median_ms(slow.variance, queries[: args.baseline_repeats + 1])
    res = {
        "candidates": args.candidates, "train": args.train, "model": args.model,
        "parameters": sum(p.numel() for p in model.parameters()), "threads": torch.get_num_threads(),
        "layer_factorized_ms": round(fast_ms, 2), "materialized_jacobian_ms": round(slow_ms, 1),
        "layer_factorized_cpu_ms": round(fast_cpu, 2), "materialized_jacobian_cpu_ms": round(slow_cpu, 1),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "speedup": round(slow_ms / fast_ms, 1), "paper_gpu_ms": 8.1, "ratio_to_paper_gpu": round(fast_ms / 8.1, 2),
        "conditioning_setup_ms": round(setup_ms, 2),
        "max_abs_difference": float((v_fast.double() - v_slow.double()).abs().max()),
        "median_variance": float(v_fast.median()),
    }
    if args.json:
        print(json.dumps(res))
    else:
        print(f"posterior variance, {args.candidates} candidates | {args.train} training pushes | "
              f"{args.model} net, {res['parameters']} parameters, {res['threads']} threads")
        print(f"  layer-factorized NTK   {fast_ms:9.2f} ms wall, {fast_cpu:8.2f} ms CPU (median of {args.repeats})")
        print(f"  materialized Jacobian  {slow_ms:9.1f} ms wall, {slow_cpu:8.1f} ms CPU (median of {args.baseline_repeats})"
              f"  → {res['speedup']}× faster (wall)")
        print(f"  paper (RTX 4070 Ti S)  {8.1:9.2f} ms  → ours / paper = {res['ratio_to_paper_gpu']}")
        print(f"  conditioning on the training set (once per model): {setup_ms:.2f} ms")
        print(f"  machine load average (1 min) {res['load_average_1min']} on {os.cpu_count()} CPUs")
        print(f"  max |difference| {res['max_abs_difference']:.2e} (median variance {res['median_variance']:.2e})")
    return 0
