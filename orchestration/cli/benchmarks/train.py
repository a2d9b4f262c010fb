"""`activepusher bench train`: one fit of the paper's training (Adam 1e-3, mini-batch 20, 1000
epochs, plateau schedule, SE(2) loss) on 100 pushes, three ways in the same process:
  baseline  the plain PyTorch loop: TensorDataset + DataLoader(shuffle), model(u) (encoding and
            physics recomputed each step), autograd, torch.optim.Adam, ReduceLROnPlateau;
  autograd  `models.fit(engine='autograd')`: features and physics precomputed once, index
            tensors for minibatches, autograd + torch.optim.Adam;
  fused     `models.fit` default: hand-written backward and one Adam update on a flat
            parameter vector.
Reports seconds and the final training loss of each (the same algorithm, so similar losses), and
the untrained model's loss they all start from.
Then training fused across seeds: `--seeds` fits (each its own seed, init and data set of the
same size, as the learning cells of one (object, model, strategy) at one round have) one by one
with `models.fit`, against `models.fit_seeds` training them as one batched network, in the same
process: the seconds of both, the speedup, and the largest difference between a seed's weights
fitted together and alone (float rounding)."""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from components import budget, push
from components.learning.models import ModelConfig, PushModel, TrainingConfig, build_model, fit, fit_seeds
from components.physics import push_physics
from components.se2 import se2_error
from orchestration.cli import options
from orchestration.cli.benchmarks._limits import add_object_arg, add_threads_arg, object_size, usable_device


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("train", help="1000 epochs on 100 pushes: fused vs autograd vs a DataLoader loop")
    p.add_argument("--pushes", type=options.count("--pushes"), default=100, help="training pushes (default 100)")
    p.add_argument("--epochs", type=options.config_value(TrainingConfig, "epochs", "--epochs"), default=1000,
                   help="epochs of each fit (default 1000; fits that would take more than a week are refused up front)")
    p.add_argument("--model", default="residual", choices=["mlp", "residual"])
    add_object_arg(p)
    add_threads_arg(p, default=1, help="torch threads (small nets run best on one)")
    p.add_argument("--noise-seeds", type=options.count("--noise-seeds", low=0), default=3,
                   help="extra fused fits with other seeds: the spread of the final loss, the noise it is judged in")
    p.add_argument("--seeds", type=options.count("--seeds", low=0), default=5,
                   help="seeds fitted one by one and then together as one batched network (default 5; 0 skips)")
    p.add_argument("--device", default="cpu", help="torch device of the fit engines, e.g. cpu or cuda (default cpu)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=run)


def dataloader_fit(model: PushModel, u: np.ndarray, y: np.ndarray, cfg: TrainingConfig, seed: int) -> tuple[float, float]:
    """The obvious implementation, for comparison."""
    ut, yt = torch.as_tensor(u, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
    loader = torch.utils.data.DataLoader(torch.utils.data.TensorDataset(ut, yt), batch_size=cfg.batch_size,
                                         shuffle=True, generator=torch.Generator().manual_seed(seed))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, factor=cfg.plateau_factor, patience=cfg.plateau_patience)
    t = time.perf_counter()
    for _ in range(cfg.epochs):
        total = 0.0
        for ub, yb in loader:
            loss = se2_error(model(ub), yb, cfg.w_o).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(ub)
        sched.step(total / len(ut))
    return time.perf_counter() - t, total / len(ut)


def seeds_fused(args: argparse.Namespace, size: tuple[float, float], cfg: TrainingConfig,
                device: torch.device) -> dict:
    """`--seeds` fits one by one (`fit`) against the same fits together (`fit_seeds`)."""
    data = []
    for s in range(args.seeds):
        u = push.sample(args.pushes, 1000 + s)
        y = push_physics(torch.as_tensor(u), size, c_ratio=0.03).numpy()
        data.append((u, y + np.random.default_rng(1000 + s).normal(0, 0.002, y.shape)))
    seeds = list(range(args.seeds))

    def fresh() -> list:
        return [build_model(args.model, size, ModelConfig(), seed=s).to(device) for s in seeds]

    alone = fresh()
    t = time.perf_counter()
    for m, (u, y), s in zip(alone, data, seeds):
        fit(m, u, y, cfg, seed=s)
    one_by_one = time.perf_counter() - t
    together = fresh()
    t = time.perf_counter()
    fit_seeds(together, data, seeds, cfg)
    fused = time.perf_counter() - t
    diff = max(float((pa - pt).detach().abs().max()) for a, b in zip(alone, together)
               for pa, pt in zip(a.parameters(), b.parameters()))
    return {"seeds": args.seeds, "seeds_one_by_one_s": round(one_by_one, 3), "seeds_fused_s": round(fused, 3),
            "seeds_speedup": round(one_by_one / fused, 2), "seeds_max_weight_difference": diff,
            "seeds_load_average_1min": round(os.getloadavg()[0], 2)}


def estimate(args: argparse.Namespace) -> budget.Estimate:
    """The least the bench takes: its fits one after another (the DataLoader loop, both engines, the
    noise seeds, then the seeds one by one and together), each at least the fused fit's steps."""
    fits = 3 + args.noise_seeds + 2 * args.seeds
    return budget.train_estimate(f"--epochs {args.epochs} --pushes {args.pushes} --seeds {args.seeds} --noise-seeds "
                                 f"{args.noise_seeds}", fits, args.pushes, args.epochs, TrainingConfig().batch_size)


def run(args: argparse.Namespace) -> int:
    device = usable_device(args.device)
    budget.check(estimate(args), allow_long=None)  # before the first fit
    torch.set_num_threads(args.threads)
    size = object_size(args.object)
    u = push.sample(args.pushes, 0)
    rng = np.random.default_rng(0)
    y = push_physics(torch.as_tensor(u), size, c_ratio=0.03).numpy() + rng.normal(0, 0.002, (len(u), 3))
    cfg = TrainingConfig(epochs=args.epochs)
    with torch.no_grad():  # the loss every loop starts from (seed 0): a loop that learned ends well below it
        ut, yt = torch.as_tensor(u, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
        untrained = float(se2_error(build_model(args.model, size, ModelConfig(), seed=0)(ut), yt, cfg.w_o).mean())
    base_s, base_loss = dataloader_fit(build_model(args.model, size, ModelConfig(), seed=0), u, y, cfg, 0)
    res = {"bench": "train", "pushes": args.pushes, "epochs": args.epochs, "model": args.model,
           "threads": torch.get_num_threads(),
           "dataloader_s": round(base_s, 3), "dataloader_final_loss": base_loss, "device": str(device),
           "untrained_loss": untrained,
           "load_average_1min": round(os.getloadavg()[0], 2)}
    for engine in ("autograd", "fused"):
        h = fit(build_model(args.model, size, ModelConfig(), seed=0).to(device), u, y, cfg, seed=0, engine=engine)
        res[f"{engine}_s"] = round(h["seconds"], 3)
        res[f"{engine}_final_loss"] = h["loss"][-1]
        res[f"{engine}_speedup"] = round(base_s / h["seconds"], 1)
    # the noise: final losses of the same fit with other seeds (init and minibatch order)
    noise = [fit(build_model(args.model, size, ModelConfig(), seed=s).to(device), u, y, cfg, seed=s)["loss"][-1]
             for s in range(1, 1 + max(0, args.noise_seeds))]
    losses = noise + [res["fused_final_loss"]]
    res["fused_final_loss_range_over_seeds"] = [min(losses), max(losses)]
    if args.seeds > 0:
        res.update(seeds_fused(args, size, cfg, device))
    if args.json:
        print(json.dumps(res))
    else:
        steps = args.epochs * -(-args.pushes // cfg.batch_size)
        print(f"training {args.model}: {args.pushes} pushes, {args.epochs} epochs, mini-batch {cfg.batch_size} "
              f"({steps} Adam steps), {res['threads']} thread(s)")
        print(f"  untrained model                       loss {untrained:.5f}")
        print(f"  DataLoader loop (baseline) {base_s:7.2f} s   final loss {base_loss:.5f}")
        for engine in ("autograd", "fused"):
            print(f"  fit engine={engine:<9}      {res[engine + '_s']:7.2f} s   final loss {res[engine + '_final_loss']:.5f}"
                  f"   {res[engine + '_speedup']}× the baseline's speed")
        lo, hi = res["fused_final_loss_range_over_seeds"]
        print(f"  final loss of the fused fit over {len(losses)} seeds: {lo:.5f} … {hi:.5f} (the noise)   "
              f"load {res['load_average_1min']}")
        if args.seeds > 0:
            print(f"  {args.seeds} seeds, each its own data: one by one {res['seeds_one_by_one_s']:7.2f} s, together as one "
                  f"batched network {res['seeds_fused_s']:7.2f} s → {res['seeds_speedup']}×; largest weight difference "
                  f"{res['seeds_max_weight_difference']:.1e} (float rounding)   load {res['seeds_load_average_1min']}")
    return 0
