"""A sweep expanded into cells: the units of work the driver schedules, records and resumes.

A cell has a stable key (its identity across reruns: `learn/mug/residual-bait/seed0`), a kind,
the fully resolved config that determines its result (logged as MLflow params and hashed into
`config_hash`), and the keys of the cells whose results it needs.

  data/OBJ                                       the object's dataset (collected if missing)
  baseline/OBJ                                   the analytical model scored on the test set
  learn/OBJ/MODEL-STRATEGY/seedS                 one active-learning run
  plan/TASK/SAMPLER/MODEL-STRATEGY/nN/repR       planning + execution of the task's problems
  plan/TASK/SAMPLER/MODEL-STRATEGY/nN/closed/repR  the same, closed loop (planning.closed_loop_data_sizes)

Planning repetition r uses the learning run of seed `seeds[r % len(seeds)]` at N labelled
pushes, and problem seed r, so uniform and active sampling (and the two models) are compared
on the same problems.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any

from orchestration.sweep_config import SweepConfig, load_task_config, task_object


@dataclass(frozen=True)
class Cell:
    key: str
    kind: str  # data | baseline | learn | plan
    config: dict[str, Any]
    deps: tuple[str, ...] = field(default=())

    @property
    def config_hash(self) -> str:
        blob = json.dumps(self.config, sort_keys=True, separators=(",", ":"), default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]

    @property
    def slug(self) -> str:
        """The key as a folder name."""
        return self.key.replace("/", "__")


def learn_key(obj: str, model: str, strategy: str, seed: int) -> str:
    return f"learn/{obj}/{model}-{strategy}/seed{seed}"


def expand(cfg: SweepConfig) -> list[Cell]:
    """All cells of a sweep, dependencies before dependents."""
    data = cfg.data
    lg = cfg.learning
    cells: list[Cell] = []
    for obj in cfg.objects:
        data_cfg = {"object": obj, "seed": data.seed, "n": data.n_collect, "n_pool": data.n_pool,
                    "n_test": data.n_test, "path": str(data.path_for(obj)), "simulation": data.simulation}
        cells.append(Cell(f"data/{obj}", "data", data_cfg))
    for obj in cfg.objects:
        common = {"object": obj, "data_seed": data.seed, "n_pool": data.n_pool, "n_test": data.n_test,
                  "dataset": str(data.path_for(obj))}
        if lg.physics_baseline:
            cells.append(Cell(f"baseline/{obj}", "baseline", {**common, "model": "physics",
                                                                "model_config": lg.model},
                              (f"data/{obj}",)))
        for model in lg.models:
            for strategy in lg.strategies:
                for seed in lg.seeds:
                    c = {**common, "model": model, "strategy": strategy, "seed": seed, "initial": lg.initial,
                         "rounds": lg.rounds, "batch": lg.batch, "labels": lg.labels,
                         "training": lg.training, "model_config": lg.model, "options": lg.options,
                         "simulation": data.simulation if lg.labels == "simulator" else {}}
                    cells.append(Cell(learn_key(obj, model, strategy, seed), "learn", c, (f"data/{obj}",)))
    pg = cfg.planning
    if pg.enabled:
        # the plan-failure protocol in force, resolved (the report groups by it)
        protocol = {t: load_task_config(t, pg.planner).cfg.planner.plan_failures for t in pg.tasks}
        runs = [(n, pg.closed_loop, "") for n in pg.data_sizes]
        runs += [(n, True, "/closed") for n in pg.closed_loop_data_sizes]
        for task in pg.tasks:
            obj = task_object(task)
            for sampler in pg.samplers:
                for m in pg.models:
                    model, strategy = m.split("-")
                    for n, closed, tag in runs:
                        for rep in range(pg.repetitions):
                            seed = lg.seeds[rep % len(lg.seeds)]
                            dep = learn_key(obj, model, strategy, seed)
                            c = {"task": task, "object": obj, "sampler": sampler, "model": model,
                                 "strategy": strategy, "data_size": n, "repetition": rep, "learn_seed": seed,
                                 "problem_seed": rep, "problems": pg.problems, "closed_loop": closed,
                                 "planner": pg.planner, "learn_cell": dep,
                                 # executions run under the dataset's physics, checked against this
                                 "simulation": data.simulation,
                                 "plan_failures": protocol[task]}
                            key = f"plan/{task}/{sampler}/{m}/n{n}{tag}/rep{rep}"
                            cells.append(Cell(key, "plan", c, (dep,)))
    return _chain_hashes(cells)


def _chain_hashes(cells: list[Cell]) -> list[Cell]:
    """Put each dependency's config hash into the dependent's config, so changing how a model
    is learned (or its data collected) also reruns the planning that used it."""
    hashes: dict[str, str] = {}
    out = []
    for c in cells:
        if c.deps:
            c = Cell(c.key, c.kind, {**c.config, "upstream": {d: hashes[d] for d in c.deps}}, c.deps)
        hashes[c.key] = c.config_hash
        out.append(c)
    return out


def count_by_kind(cells: list[Cell]) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in cells:
        out[c.kind] = out.get(c.kind, 0) + 1
    return out
