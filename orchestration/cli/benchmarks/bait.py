"""`activepusher bench bait`: one BAIT batch (10 from a 9,000 pool, 100 training pushes, the
paper's network), forward–backward (default) and forward only, against random selection and
against the plain way of evaluating BAIT's greedy step (recompute the exact objective
Σ_u k[T ∪ S ∪ {c}](u, u) for every candidate c) timed on a small subset and extrapolated.

The limit: BAIT needs every pool × (train ∪ pool) posterior-kernel entry once (the row norms,
symmetric: |P|²/2 + |P||T| entries at 2·(packed factor width + |T|) FLOPs each) plus, per greedy
step, one kernel matvec in gradient space (2·(|P| + |X|)·parameters); at this machine's float32
matmul rate (measured here) that is the fastest any implementation of this algorithm could run."""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np
import torch

from components import push
from components.acquisition import select
from components.models import ModelConfig, build_model, mlp_layers
from components.uncertainty import UncertaintyModel, packed_layout
from orchestration.cli.benchmarks.uncertainty import matmul_gflops


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("bait", help="one BAIT batch from a 9,000 pool: forward-backward, forward, vs random")
    p.add_argument("--pool", type=int, default=9000)
    p.add_argument("--train", type=int, default=100)
    p.add_argument("--batch", type=int, default=10)
    p.add_argument("--model", default="residual", choices=["mlp", "residual"])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda (default cpu)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=run)


def _median_s(fn, repeats: int) -> tuple[float, np.ndarray]:
    times: list[float] = []
    out: Any = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), out


def naive_step_seconds(model, u_train: np.ndarray, u_pool: np.ndarray, n_candidates: int = 5) -> float:
    """Seconds per candidate of the textbook greedy step: condition on T ∪ {c} and sum the posterior
    variance over train ∪ pool, for one candidate at a time (timed on a few, per candidate)."""
    x_all = np.concatenate([u_train, u_pool])
    t = time.perf_counter()
    for c in range(n_candidates):
        UncertaintyModel(model, np.concatenate([u_train, u_pool[c : c + 1]])).variance(x_all).sum()
    return (time.perf_counter() - t) / n_candidates


def bait_flops(model, n_train: int, n_pool: int, n_select: int) -> float:
    """FLOPs of the row norms (symmetric pool tiles + the train block) and the greedy matvecs."""
    layers = mlp_layers(model.net)
    assert layers is not None
    height, _ = packed_layout(layers)
    per_entry = 2 * (height + n_train)
    entries = n_pool * (n_pool + 1) / 2 + n_pool * n_train
    params = sum(p.numel() for p in model.parameters())
    return entries * per_entry + n_select * 2 * (2 * n_pool + n_train) * params


def run(args: argparse.Namespace) -> int:
    from orchestration.cli.errors import UsageError

    try:
        device = torch.device(args.device)
        torch.empty(0, device=device)
    except (RuntimeError, AssertionError) as e:
        raise UsageError(f"--device {args.device!r} is not usable here: {str(e).splitlines()[0]}") from None
    if args.threads:
        torch.set_num_threads(args.threads)
    model = build_model(args.model, (0.1636, 0.2138), ModelConfig(), seed=0).to(device)
    u_train, u_pool = push.sample(args.train, 1), push.sample(args.pool, 2)
    fb_s, idx = _median_s(lambda: select("bait", model, u_train, u_pool, args.batch), args.repeats)
    f_s, idx_f = _median_s(lambda: select("bait", model, u_train, u_pool, args.batch, mode="forward"), args.repeats)
    r_s, _ = _median_s(lambda: select("random", model, u_train, u_pool, args.batch), args.repeats)
    per_cand = naive_step_seconds(model, u_train, u_pool)
    naive_total = per_cand * args.pool * args.batch  # every candidate, every greedy step (forward only)

    # objective reached: total posterior variance over train ∪ pool after adding the batch
    x_all = np.concatenate([u_train, u_pool])
    def objective(sel: np.ndarray) -> float:
        um = UncertaintyModel(model, u_train)  # scale fixed by the training set, as the selection sees it
        fa, fs = um.factors(x_all), um.factors(np.concatenate([u_train, u_pool[sel]]))
        k_as = um.prior_kernel(fa, fs)
        a = um.prior_kernel(fs, fs) + um.sigma**2 * torch.eye(k_as.shape[1], dtype=torch.float64, device=k_as.device)
        from components.uncertainty import kernel_diag
        return float(kernel_diag(fa).double().sum() * um.scale - torch.trace(k_as @ torch.linalg.solve(a, k_as.t())))
    n_sel = int(round(2.0 * args.batch))
    flops = bait_flops(model, args.train, args.pool, n_sel)
    rate32 = matmul_gflops(torch.float32, device)
    limit_s = flops / (rate32 * 1e9)
    rng = np.random.default_rng(0)
    rand_obj = float(np.mean([objective(rng.choice(args.pool, args.batch, replace=False)) for _ in range(5)]))
    res = {"bench": "bait",
        "pool": args.pool, "train": args.train, "batch": args.batch, "model": args.model,
        "threads": torch.get_num_threads(),
        "bait_forward_backward_s": round(fb_s, 3), "bait_forward_s": round(f_s, 3), "random_s": round(r_s, 5),
        "naive_greedy_estimate_s": round(naive_total, 1), "speedup_vs_naive": round(naive_total / fb_s, 1),
        "gflop_forward_backward": round(flops / 1e9, 2), "matmul_gflops_float32": round(rate32, 1),
        "limit_s": round(limit_s, 3), "fraction_of_limit": round(limit_s / fb_s, 4), "device": str(device),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "objective_before": objective(np.zeros(0, dtype=np.int64)),
        "objective_bait_fb": objective(idx), "objective_bait_forward": objective(idx_f),
        "objective_random_mean5": rand_obj,
    }
    if args.json:
        print(json.dumps(res))
    else:
        print(f"BAIT batch of {args.batch} from a pool of {args.pool}, {args.train} training pushes, "
              f"{args.model} net, {res['threads']} threads (median of {args.repeats})")
        print(f"  forward-backward (2B → B)  {fb_s:8.3f} s")
        print(f"  forward only               {f_s:8.3f} s")
        print(f"  random                     {r_s:8.5f} s")
        print(f"  limit: {res['gflop_forward_backward']} GFLOP at this machine's float32 matmul rate {rate32:.1f} GFLOP/s "
              f"= {limit_s:.3f} s → forward-backward runs at {res['fraction_of_limit']:.0%} of the limit "
              f"(load {res['load_average_1min']} on {os.cpu_count()} CPUs)")
        print(f"  naive greedy (exact objective per candidate, extrapolated) {naive_total:8.1f} s  "
              f"→ {res['speedup_vs_naive']}× slower than forward-backward")
        print(f"  total posterior variance over train ∪ pool: before {res['objective_before']:.4f}, "
              f"BAIT-FB {res['objective_bait_fb']:.4f}, BAIT-F {res['objective_bait_forward']:.4f}, "
              f"random (mean of 5) {rand_obj:.4f}")
    return 0
