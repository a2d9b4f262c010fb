"""`activepusher bench bait`: one BAIT batch (10 from a 9,000 pool, 100 training pushes, the
paper's network), forward–backward (default) and forward only, against random selection and
against the plain way of evaluating BAIT's greedy step (recompute the exact objective
Σ_u k[T ∪ S ∪ {c}](u, u) for every candidate c) timed on a small subset and extrapolated.

The limit is a roofline per phase (`_limits.roofline`): each phase's FLOPs at this machine's
float32 GEMM rate and its compulsory bytes at its memory bandwidth (both measured here, on the
selection's thread count), the larger of the two, summed over the phases (`bait_phases`): the
pool's factor pass, its whitening against the training set, the row norms (every pool ×
(train ∪ pool) posterior-kernel entry once, symmetric: |P|²/2 + |P||T| entries at 2·(packed
factor width + |T|) FLOPs each) and the greedy steps (per step one kernel column and one kernel
matvec in gradient space, 2·(|P| + |X|)·parameters, each a pass over the pool's factors, which
do not fit in cache). On one thread the selection is also timed in CPU seconds against rates
timed alike (`fraction_of_limit_cpu`: what waiting for a core on a shared machine does not
inflate), and call by call against a GEMM rate measured just before each call
(`fraction_of_limit_paired`)."""

from __future__ import annotations

import argparse
import json
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from components import budget, push
from components.learning.acquisition import select
from components.learning.models import ModelConfig, PushModel, build_model, mlp_layers
from components.learning.uncertainty import UncertaintyModel, block_rows, packed_layout, variance_flops
from orchestration.cli import options
from orchestration.cli.benchmarks._limits import (
    Phase,
    Rates,
    add_object_arg,
    add_threads_arg,
    object_size,
    paired_fraction,
    phase_lines,
    roofline,
    shaped_gemm_gflops,
    shapes_line,
    usable_device,
)


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("bait", help="one BAIT batch from a 9,000 pool: forward-backward, forward, vs random")
    p.add_argument("--pool", type=options.count("--pool"), default=9000,
                   help="pool pushes (default 9,000; more time or memory than can be had is refused up front)")
    p.add_argument("--train", type=options.count("--train"), default=100, help="training pushes (default 100)")
    p.add_argument("--batch", type=options.count("--batch"), default=10, help="pushes selected (default 10)")
    p.add_argument("--model", default="residual", choices=["mlp", "residual"])
    add_object_arg(p)
    p.add_argument("--repeats", type=options.count("--repeats"), default=3, help="timed repeats (median reported)")
    add_threads_arg(p)
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda (default cpu)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=run)


def _median_s(fn: Callable[[], Any], repeats: int, cpu: list[float] | None = None) -> tuple[float, np.ndarray]:
    """Median wall seconds of fn and its last result; the median of this thread's CPU seconds
    appended to `cpu` if given."""
    times: list[float] = []
    thread: list[float] = []
    out: Any = None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.thread_time()
        out = fn()
        times.append(time.perf_counter() - t)
        thread.append(time.thread_time() - c)
    if cpu is not None:
        cpu.append(float(np.median(thread)))
    return float(np.median(times)), out


def naive_step_seconds(model: PushModel, u_train: np.ndarray, u_pool: np.ndarray, n_candidates: int = 5) -> float:
    """Seconds per candidate of the textbook greedy step: condition on T ∪ {c} and sum the posterior
    variance over train ∪ pool, for one candidate at a time (timed on a few, per candidate)."""
    x_all = np.concatenate([u_train, u_pool])
    t = time.perf_counter()
    for c in range(n_candidates):
        UncertaintyModel(model, np.concatenate([u_train, u_pool[c : c + 1]])).variance(x_all).sum()
    return (time.perf_counter() - t) / n_candidates


def row_norm_gemms(model: PushModel, n_train: int, tile: int = 512) -> list[tuple[int, int, int]]:
    """The (m, k, n) products of one pool × pool tile of the row norms (`PackedPoolKernel.row_sq`):
    −v_sᵀ v_t, then per layer its δ and [h; 1] row blocks."""
    layers = mlp_layers(model.net)
    assert layers is not None
    return [(tile, n_train, tile)] + [(tile, k, tile) for k in block_rows(layers)]


def bait_phases(model: PushModel, n_train: int, n_pool: int, n_select: int) -> list[Phase]:
    """The selection's roofline phases (see the module docstring); float32 factors and kernel
    tiles, float64 whitened vectors and greedy state."""
    layers = mlp_layers(model.net)
    assert layers is not None
    height, _ = packed_layout(layers)
    f = variance_flops(layers, n_train)
    params = sum(p.numel() for p in model.parameters())
    n_x, d_in = n_train + n_pool, layers[0][0].in_features
    entries = n_pool * (n_pool + 1) / 2 + n_pool * n_train
    per_step_flops = 2 * (n_pool + n_x) * params + 2 * n_x * (height + n_train)
    per_step_bytes = 4 * height * (n_pool + 2 * n_x) + 8 * n_x * (n_train + 2 * n_select)
    return [Phase("factors", f["factors"] * n_x, 4 * n_x * (d_in + height)),
            Phase("whitening", (f["kernel"] + f["whitening"]) * n_pool, 4 * n_x * height + 8 * 2 * n_train * n_pool),
            Phase("row_norms", entries * 2 * (height + n_train), 4 * n_pool * height + 8 * n_train * n_x),
            Phase("greedy", n_select * per_step_flops, n_select * per_step_bytes)]


def estimate(args: argparse.Namespace, model: PushModel, device: torch.device) -> budget.Estimate:
    """The least the bench takes: the selection's phases (`bait_phases`) for each forward-backward,
    forward-only and paired call, and the naive step's five conditionings over train ∪ pool; in
    memory the pool's and the training set's packed factors in float64 (the objective holds them)."""
    layers = mlp_layers(model.net)
    assert layers is not None
    height, _ = packed_layout(layers)
    n_x = args.train + args.pool
    select_flops = sum(ph.flops for ph in bait_phases(model, args.train, args.pool, min(args.pool, 2 * args.batch)))
    naive = 5 * n_x * sum(variance_flops(layers, args.train + 1).values())
    memory = 8 * (n_x * height + 3 * n_x + 3 * args.train**2)
    return budget.compute_estimate(f"--pool {args.pool} --train {args.train} --repeats {args.repeats}",
                                   3 * args.repeats * select_flops + naive, memory, device.type)


def run(args: argparse.Namespace) -> int:
    from orchestration.cli.errors import UsageError

    if args.batch > args.pool:
        raise UsageError(f"--batch {args.batch} is larger than --pool {args.pool}")
    device = usable_device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    model = build_model(args.model, object_size(args.object), ModelConfig(), seed=0).to(device)
    budget.check(estimate(args, model, device), allow_long=None)  # before the pool is drawn
    u_train, u_pool = push.sample(args.train, 1), push.sample(args.pool, 2)
    one_thread = device.type == "cpu" and torch.get_num_threads() == 1
    early = Rates.measure(torch.float32, device)  # the rates before the timing, too (`Rates.best`)
    early_cpu = Rates.measure(torch.float32, device, time.thread_time) if one_thread else None
    fb_cpu: list[float] = []
    fb_s, idx = _median_s(lambda: select("bait", model, u_train, u_pool, args.batch), args.repeats, fb_cpu)
    f_s, idx_f = _median_s(lambda: select("bait", model, u_train, u_pool, args.batch, mode="forward"), args.repeats)
    r_s, _ = _median_s(lambda: select("random", model, u_train, u_pool, args.batch), args.repeats)
    per_cand = naive_step_seconds(model, u_train, u_pool)
    naive_total = per_cand * args.pool * args.batch  # every candidate, every greedy step (forward only)

    def objective(sel: np.ndarray) -> float:
        return _objective(model, u_train, u_pool, sel)

    n_sel = min(args.pool, int(round(2.0 * args.batch)))
    phases = bait_phases(model, args.train, args.pool, n_sel)
    flops = sum(ph.flops for ph in phases)
    rates = Rates.measure(torch.float32, device).best(early)
    tile_rate = shaped_gemm_gflops(row_norm_gemms(model, args.train), torch.float32, device)
    roof = roofline(phases, rates)
    limit_s = roof["limit_s"]
    cpu_rates = Rates.measure(torch.float32, device, time.thread_time).best(early_cpu) if one_thread else None
    cpu_limit_s = roofline(phases, cpu_rates)["limit_s"] if cpu_rates is not None else None
    paired = (paired_fraction([lambda: select("bait", model, u_train, u_pool, args.batch)] * args.repeats, phases,
                              torch.float32, device, cpu_rates.gbps) if cpu_rates is not None else 0.0)
    rng = np.random.default_rng(0)
    rand_obj = float(np.mean([objective(rng.choice(args.pool, args.batch, replace=False)) for _ in range(5)]))
    res = {"bench": "bait",
        "pool": args.pool, "train": args.train, "batch": args.batch, "model": args.model,
        "threads": torch.get_num_threads(),
        "bait_forward_backward_s": round(fb_s, 3), "bait_forward_s": round(f_s, 3), "random_s": round(r_s, 5),
        "naive_greedy_estimate_s": round(naive_total, 1), "speedup_vs_naive": round(naive_total / fb_s, 1),
        "gflop_forward_backward": round(flops / 1e9, 2), "matmul_gflops_float32": round(rates.gflops, 1),
        "memory_gbps": round(rates.gbps, 1), "limit_phases": roof["phases"],
        "limit_s": round(limit_s, 3), "fraction_of_limit": round(limit_s / fb_s, 4), "device": str(device),
        "row_norm_tile_gflops_float32": round(tile_rate, 1), "row_norm_tile_rate_fraction": round(tile_rate / rates.gflops, 3),
        **({} if cpu_limit_s is None else {
            "bait_forward_backward_cpu_s": round(fb_cpu[0], 3), "limit_cpu_s": round(cpu_limit_s, 3),
            "fraction_of_limit_cpu": round(cpu_limit_s / fb_cpu[0], 4), "fraction_of_limit_paired": round(paired, 4)}),
        "picks_forward_backward": [int(i) for i in idx],
        "load_average_1min": round(os.getloadavg()[0], 2),
        "objective_before": objective(np.zeros(0, dtype=np.int64)),
        "objective_bait_fb": objective(idx), "objective_bait_forward": objective(idx_f),
        "objective_random_mean5": rand_obj,
    }
    if args.json:
        print(json.dumps(res))
    else:
        _print_table(args, res, roof, rates, tile_rate)
    return 0


def _objective(model: PushModel, u_train: np.ndarray, u_pool: np.ndarray, sel: np.ndarray) -> float:
    """The objective a batch reaches: the total posterior variance over train ∪ pool after adding
    it, the scale fixed by the training set, as the selection sees it."""
    from components.learning.uncertainty import kernel_diag

    um = UncertaintyModel(model, u_train)
    fa, fs = um.factors(np.concatenate([u_train, u_pool])), um.factors(np.concatenate([u_train, u_pool[sel]]))
    k_as = um.prior_kernel(fa, fs)
    a = um.prior_kernel(fs, fs) + um.sigma**2 * torch.eye(k_as.shape[1], dtype=torch.float64, device=k_as.device)
    return float(kernel_diag(fa).double().sum() * um.scale - torch.trace(k_as @ torch.linalg.solve(a, k_as.t())))


def _print_table(args: argparse.Namespace, res: dict[str, Any], roof: dict[str, Any], rates: Rates,
                 tile_rate: float) -> None:
    """The bench's result as text: the timings, the limit and its phases, the objectives."""
    fb_s, f_s, r_s = res["bait_forward_backward_s"], res["bait_forward_s"], res["random_s"]
    limit_s, naive_total = res["limit_s"], res["naive_greedy_estimate_s"]
    print(f"BAIT batch of {args.batch} from a pool of {args.pool}, {args.train} training pushes, "
          f"{args.model} net, {res['threads']} threads (median of {args.repeats})")
    print(f"  forward-backward (2B → B)  {fb_s:8.3f} s")
    print(f"  forward only               {f_s:8.3f} s")
    print(f"  random                     {r_s:8.5f} s")
    print(f"  limit (roofline): {res['gflop_forward_backward']} GFLOP at this machine's float32 GEMM rate "
          f"{rates.gflops:.1f} GFLOP/s, bytes at its memory bandwidth {rates.gbps:.1f} GB/s, per phase the larger "
          f"= {limit_s:.3f} s → forward-backward runs at {res['fraction_of_limit']:.0%} of the limit "
          f"(load {res['load_average_1min']} on {os.cpu_count()} CPUs)")
    print("\n".join(phase_lines(roof, gflop_digits=3, ms_digits=1)))
    print(shapes_line("the row norms' products (a 512 × 512 tile, per layer)", tile_rate, rates))
    if "limit_cpu_s" in res:
        print(f"  in this thread's CPU time (what waiting for a core does not inflate): "
              f"{res['bait_forward_backward_cpu_s']:.3f} s against a limit of {res['limit_cpu_s']:.3f} s → "
              f"{res['fraction_of_limit_cpu']:.0%}; call by call against the rate just before each: "
              f"{res['fraction_of_limit_paired']:.0%}")
    print(f"  naive greedy (exact objective per candidate, extrapolated) {naive_total:8.1f} s  "
          f"→ {res['speedup_vs_naive']}× slower than forward-backward")
    print(f"  total posterior variance over train ∪ pool: before {res['objective_before']:.4f}, "
          f"BAIT-FB {res['objective_bait_fb']:.4f}, BAIT-F {res['objective_bait_forward']:.4f}, "
          f"random (mean of 5) {res['objective_random_mean5']:.4f}")
