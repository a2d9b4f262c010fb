"""`activepusher bench rl`: HACMan's interactions/s (simulation) and updates/s (learning), each
against the simulator's own pushes/s measured in the same run, and what the paper's budget
(10⁵ interactions a task) costs at those rates.

- simulator: `PushSimulator.push` alone, the task's object among its obstacles, from the
  training episodes' own starts and pushes (one core, in this process): the baseline.
- interactions/s: training rounds before learning starts (random pushes, every episode's
  bookkeeping, a new obstacle layout per episode), on `--workers` simulator actors of the chosen
  backend; the ratio to the simulator says what the environment and the actors cost (above 1
  with several workers).
- updates/s: HACMan's gradient steps (critic every step, actor and targets every
  `actor_update_interval`) on batches from that replay buffer, on one thread; the ratio to the
  simulator says whether learning or simulation bounds a training (HACMan makes
  `updates_per_interaction` updates per interaction).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

from orchestration.cli import options


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("rl", help="HACMan's interactions/s and updates/s against the simulator's pushes/s")
    p.add_argument("--task", default="push_to_edge", help="planning task (default push_to_edge: obstacles)")
    p.add_argument("--interactions", type=options.count("--interactions"), default=200,
                   help="training interactions measured (default 200)")
    p.add_argument("--updates", type=options.count("--updates"), default=100, help="gradient updates measured (default 100)")
    p.add_argument("--backend", choices=["local", "ray"], default="ray")
    p.add_argument("--workers", type=options.count("--workers"), default=2, help="simulator actors (default 2)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="HACMan settings (configs/rl/hacman.yaml)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def measure(args: argparse.Namespace) -> dict[str, Any]:
    from components.planning.tasks import load_task
    from components.rl.config import load_hacman_config
    from components.rl.env import LayoutWorlds, PushRequest, layout_of
    from components.rl.network import distance_of
    from components.rl.training import Trainer
    from components.threads import torch_threads
    from orchestration.cli.errors import UsageError
    from orchestration.execution.rl_rollouts import ActorExecutor
    from orchestration.execution.runtime import make_runtime

    task = load_task(args.task)
    cfg = load_hacman_config([*args.overrides, f"envs={args.workers}", "eval_problems=1"])
    if args.interactions % cfg.envs:
        raise UsageError(f"--interactions {args.interactions}: must be a multiple of --workers {args.workers}")
    cfg = cfg.model_copy(update={"learning_starts": args.interactions + cfg.envs})
    with make_runtime(args.backend, num_cpus=args.workers) as runtime:
        executor = ActorExecutor(runtime, task.name, workers=args.workers)
        try:
            trainer = Trainer(task, cfg, 0, executor, None)
            trainer.run(0)  # the first evaluation (1 problem) out of the timing
            t0 = time.perf_counter()
            trainer.run(args.interactions)
            sim_time = time.perf_counter() - t0
        finally:
            executor.close()
    n = trainer.buffer.size() * trainer.buffer.n_envs
    # the simulator alone on the same pushes from the same poses, among the same obstacle layouts
    obs, acts = trainer.buffer.observations[: trainer.buffer.size()], trainer.buffer.actions[: trainer.buffer.size()]
    fixed = layout_of(task.cfg.obstacles)
    requests = []
    for o, a in zip(obs.reshape(-1, obs.shape[-1]), acts.reshape(-1, 2)):
        layout = tuple((float(x), float(y), float(r), h[3]) for (x, y, r), h in zip(o[6:].reshape(-1, 3), fixed))
        requests.append(PushRequest(layout, o[:3], trainer.grid.pushes(int(a[0]), float(distance_of(a[1])))))
    worlds = LayoutWorlds(task)
    for r in requests[:2]:
        worlds.push(r)  # scenes built; their build is counted below as in training
    t0 = time.perf_counter()
    for r in requests:
        worlds.push(r)
    push_time = time.perf_counter() - t0
    batches = [trainer.buffer.sample(cfg.batch_size) for _ in range(min(args.updates, 20))]
    with torch_threads(1):
        trainer.agent.update(batches[0])
        t0 = time.perf_counter()
        for i in range(args.updates):
            trainer.agent.update(batches[i % len(batches)])
        update_time = time.perf_counter() - t0
    pushes_s, inter_s, upd_s = n / push_time, n / sim_time, args.updates / update_time
    budget = 100_000
    return {"task": task.name, "backend": args.backend, "workers": args.workers, "interactions": n,
            "simulator_pushes_per_s": round(pushes_s, 1), "interactions_per_s": round(inter_s, 1),
            "interactions_vs_simulator": round(inter_s / pushes_s, 2), "updates_per_s": round(upd_s, 1),
            "updates_vs_simulator": round(upd_s / pushes_s, 2), "updates_per_interaction": cfg.updates_per_interaction,
            "budget_hours": round((budget / inter_s + budget * cfg.updates_per_interaction / upd_s) / 3600, 2),
            "load_average_1min": round(os.getloadavg()[0], 2)}


def run(args: argparse.Namespace) -> int:
    r = measure(args)
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"bench rl ({r['task']}, {r['backend']}, {r['workers']} workers, {r['interactions']} interactions, "
          f"load {r['load_average_1min']}):")
    print(f"  simulator alone   {r['simulator_pushes_per_s']:8.1f} pushes/s (one core)")
    print(f"  interactions      {r['interactions_per_s']:8.1f} /s = {r['interactions_vs_simulator']:.2f} x the simulator")
    print(f"  updates           {r['updates_per_s']:8.1f} /s = {r['updates_vs_simulator']:.2f} x the simulator's pushes/s "
          f"({r['updates_per_interaction']:g} per interaction)")
    print(f"  10^5 interactions ~ {r['budget_hours']:.1f} h here (simulation and updates one after the other, "
          "evaluations not counted)")
    return 0
