"""`activepusher bench horizon`: plan success with and without SST's planning horizon
(`planner.horizon`) on the same seeded problems, the two alternating problem by problem so a
machine whose load drifts slows both alike. The physics model plans with uniform sampling (no
learning needed); a plan counts as solved when SST's path is exact, and as within the budget
when it also has at most `--horizon` pushes (what a closed loop of that many pushes can run).
Propagations per problem are reported beside it: on a loaded machine they, not the seconds, say
how much search each side had.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from components import budget
from components.planning.tasks import PlannerConfig
from orchestration.cli import options


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("horizon", help="plan success with and without SST's planning horizon, same problems")
    p.add_argument("--task", action="append", default=None, help="task (repeatable; default both)")
    p.add_argument("--problems", type=options.count("--problems"), default=20,
                   help="seeded problems per task (default 20; more than a week is refused up front)")
    p.add_argument("--horizon", type=options.count("--horizon"), default=10,
                   help="the horizon to compare against none (default 10)")
    p.add_argument("--time-limit", type=options.config_value(PlannerConfig, "time_limit", "--time-limit"), default=3.0,
                   help="seconds per problem (default 3, the paper's)")
    p.add_argument("--mode", choices=["first", "anytime"], default="anytime", help="SST mode (default anytime)")
    p.add_argument("--seed", type=options.seed(), default=0)
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from components.planning.evaluation import problem_seed
    from components.planning.planner import Planner
    from components.planning.predictors import physics_predictor
    from components.planning.tasks import known_tasks, load_task
    from orchestration.cli.errors import UsageError

    names = args.task or ["push_to_region", "push_to_edge"]
    for n in names:
        if n not in known_tasks():
            raise UsageError(f"unknown task {n!r}; known tasks: {', '.join(known_tasks())}")
    # every problem planned twice (with and without the horizon); anytime plans for its whole limit
    calls = 2 * len(names) * args.problems
    budget.check(budget.planner_calls_estimate(f"--problems {args.problems} × {len(names)} task(s)", calls,
                                               args.time_limit if args.mode == "anytime" else 0.0), allow_long=None)
    sides = {"horizon": str(args.horizon), "none": "null"}
    out: dict[str, dict] = {}
    for name in names:
        tasks = {k: load_task(name, [f"planner.mode={args.mode}", f"planner.time_limit={args.time_limit}",
                                     f"planner.horizon={v}"]) for k, v in sides.items()}
        planners = {k: Planner(t, physics_predictor(t.size_xy)) for k, t in tasks.items()}
        plans: dict[str, list] = {k: [] for k in sides}
        for i, start in enumerate(tasks["horizon"].problems(args.problems, args.seed)):
            for k in (("horizon", "none") if i % 2 == 0 else ("none", "horizon")):
                plans[k].append(planners[k].plan(start, problem_seed(args.seed, i)))
        for k, ps in plans.items():
            solved = [p for p in ps if p.solved]
            out[f"{name}/{k}"] = {
                "task": name, "horizon": args.horizon if k == "horizon" else None, "problems": len(ps),
                "solved": len(solved), "solved_within_budget": sum(p.n_pushes <= args.horizon for p in solved),
                "mean_pushes_solved": float(np.mean([p.n_pushes for p in solved])) if solved else float("nan"),
                "max_pushes": int(max(p.n_pushes for p in ps)),
                "mean_propagations": float(np.mean([p.propagations for p in ps]))}
    load = round(os.getloadavg()[0], 2)
    if args.json:
        print(json.dumps({"bench": "horizon", "mode": args.mode, "time_limit": args.time_limit,
                          "load_average_1min": load, "rows": list(out.values())}))
        return 0
    print(f"bench horizon: physics model, uniform sampling, {args.mode} SST {args.time_limit} s, "
          f"{args.problems} problems per task, alternating problem by problem (load {load})")
    print(f"{'task':>15} | {'horizon':>7} | {'solved':>7} | {'solved ≤ ' + str(args.horizon) + ' pushes':>17} | "
          f"{'mean pushes':>11} | {'max pushes':>10} | {'propagations':>12}")
    for r in out.values():
        h = "none" if r["horizon"] is None else str(r["horizon"])
        print(f"{r['task']:>15} | {h:>7} | {r['solved']:>3}/{r['problems']:<3} | {r['solved_within_budget']:>17} | "
              f"{r['mean_pushes_solved']:>11.2f} | {r['max_pushes']:>10} | {r['mean_propagations']:>12.0f}")
    return 0
