"""A small synthetic per-problem table shaped like a sweep's `planning_problems.csv`: the paper's
three configurations on both tasks, under both protocols, at three data sizes and a few model
seeds, open loop and the two closed loops, with known effects (active sampling succeeds more,
plans longer and tracks better; two region starts lie in the goal)."""

from __future__ import annotations

import numpy as np
import pandas as pd

TASKS = ("push_to_region", "push_to_edge")
PROTOCOLS = {"authors": "authors_once", "simulation": "every_push"}
SIZES = (10, 50, 100)
CONFIGS = (("mlp-random", "uniform"), ("residual-bait", "uniform"), ("residual-bait", "active"))
GOAL_STARTS = (0, 1)  # region problems whose start lies in the goal


def problems_table(seeds: int = 3, problems: int = 20, rng_seed: int = 0, active_gain: float = 0.15,
                   length_gain: float = 0.11) -> pd.DataFrame:
    rng = np.random.default_rng(rng_seed)
    rows = []
    for protocol, policy in PROTOCOLS.items():
        for task in TASKS:
            for seed in range(seeds):
                for size in SIZES:
                    base_p = 0.3 + 0.4 * size / 100
                    for problem in range(problems):
                        difficulty = rng.uniform(-0.2, 0.2)
                        u_len = rng.uniform(3, 7)
                        for model, sampler in CONFIGS:
                            gain = active_gain if sampler == "active" else (-0.1 if model == "mlp-random" else 0.0)
                            goal = task == "push_to_region" and problem in GOAL_STARTS
                            p = np.clip(base_p + difficulty + gain, 0, 1)
                            solved = bool(rng.random() < 0.9)
                            scale = 1 + length_gain if sampler == "active" else 1.0
                            rows.append({
                                "task": task, "object": "mustard_bottle" if task == "push_to_region" else "cracker_box",
                                "model": model, "sampler": sampler, "protocol": protocol, "closed_loop": False,
                                "closed_loop_policy": "", "loop": "open", "problem": problem, "model_seed": seed,
                                "data_size": size, "repetition": 0, "start_in_goal": goal,
                                "success": goal or bool(rng.random() < p), "plan_solved": solved,
                                "planned_pushes": float(round(u_len * scale)) if solved else np.nan,
                                "path_length": u_len * 0.1 * scale * rng.uniform(0.95, 1.05) if solved else np.nan,
                                "tracking_error_push": rng.uniform(0.01, 0.03) * (0.7 if sampler == "active" else 1.0),
                                "tracking_error_state": rng.uniform(0.02, 0.05) * (0.8 if sampler == "active" else 1.0),
                            })
                for model, sampler in (("mlp-random", "uniform"), ("residual-bait", "active")):
                    for problem in range(problems):
                        goal = task == "push_to_region" and problem in GOAL_STARTS
                        good = model == "residual-bait" and task == "push_to_region"
                        rows.append({
                            "task": task, "object": "", "model": model, "sampler": sampler, "protocol": protocol,
                            "closed_loop": True, "closed_loop_policy": policy, "loop": "closed", "problem": problem,
                            "model_seed": seed, "data_size": 100, "repetition": 0, "start_in_goal": goal,
                            "success": goal or good or bool(rng.random() < 0.7), "plan_solved": True,
                            "planned_pushes": 4.0, "path_length": 0.4, "tracking_error_push": 0.02,
                            "tracking_error_state": 0.03,
                        })
    return pd.DataFrame(rows)


def hacman_curves(region_at: int = 20_000, edge_best: float = 0.5) -> pd.DataFrame:
    """HACMan reaching 100 % on region at `region_at` interactions, edge never above `edge_best`."""
    rows = []
    for task in TASKS:
        for seed in range(2):
            for interactions in (1_000, 2_000, 5_000, 10_000, 20_000, 50_000, 100_000):
                if task == "push_to_region":
                    s = 1.0 if interactions >= region_at else 0.2 + 0.5 * interactions / region_at
                else:
                    s = edge_best * interactions / 100_000
                rows.append({"task": task, "seed": seed, "interactions": interactions, "success": s, "n_problems": 20})
    return pd.DataFrame(rows)
