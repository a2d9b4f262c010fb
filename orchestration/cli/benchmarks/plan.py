"""`activepusher bench plan`: SST speed with uniform against active control sampling, same
process, same problems, same model.

Reports propagations per second (SST iterations: one control sampled, propagated and checked
each) and the median time to the first solution over a fixed, seeded problem set. The model
is a small residual network fitted for the benchmark to pushes labelled by the analytical
model (speed does not depend on what the labels are); active sampling pays for the NTK
posterior variance of b candidates per control, batched. The model's uncertainty is
conditioned once for the model and its training set and reused for every problem (the same
`learned_predictor` the planning workers use); the share of planning time spent in model calls
is reported for both samplers (`model_share`), so the cost of active sampling is visible.
The anytime rate is also given per CPU-second of the planning thread (`props_ratio_anytime_cpu`):
on a shared machine wall seconds include the time the process waited for a core.

The floor: the same OMPL SST on the same problems (the uniform planner's anytime searches, run
again with every callback's returns recorded) with callbacks that only return those recorded
values in order (`floor_run`): the search depends on nothing else, so it grows the same tree.
Its propagations/s is what OMPL and the Python callbacks' crossing cost on their own; `fraction_of_floor` is uniform's anytime
propagations/s over the floor's (1 would mean our per-propagation work — control draw, pose composition,
validity along the motion, goal test — costs nothing), in wall and in CPU seconds.
The bench plans without a horizon (`planner.horizon: null`): a propagation the horizon cuts off
has no callback to record and replay, so with it the floor would count fewer propagations than
the planner it is compared with.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import itertools
import json
import math
import os
import statistics
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from components import budget
from components.learning.models import TrainingConfig
from components.planning.tasks import PlannerConfig, Task
from orchestration.cli import options
from orchestration.cli.benchmarks._limits import usable_device

if TYPE_CHECKING:  # the planner and OMPL's adapter are imported when the bench runs, not when the CLI starts
    from components.planning.ompl_adapter import SSTParams, SSTProblem, SSTResult
    from components.planning.planner import Planner
    from components.planning.sampling import Sampler

ANYTIME_PROBLEMS = 3  # problems of the anytime phase (each sampler's, and the floor's recorded and replayed)
MODEL_EPOCHS = 100  # of the benchmark model's fit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="SST propagations/s and time to first solution, uniform vs active sampling")
    p.add_argument("--task", default="push_to_region")
    p.add_argument("--problems", type=options.count("--problems"), default=10,
                   help="fixed seeded problems (default 10; more than a week or the memory available is refused "
                        "up front with the estimate)")
    p.add_argument("--time-limit", type=options.config_value(PlannerConfig, "time_limit", "--time-limit"), default=3.0,
                   help="seconds per problem (default 3)")
    p.add_argument("--anytime", type=options.number("--anytime", low=0), default=1.0,
                   help="seconds of anytime refinement per problem for the steady-state rate (default 1; 0 skips)")
    p.add_argument("--train-size", type=options.count("--train-size"), default=50,
                   help="training pushes of the benchmark model")
    p.add_argument("--seed", type=options.seed(), default=0)
    p.add_argument("--device", default="cpu", help="torch device of the model (default cpu)")
    p.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    p.set_defaults(func=run)


def _model(task: Task, n: int, seed: int) -> tuple[torch.nn.Module, np.ndarray]:
    from components import push as push_mod
    from components.learning import models
    from components.physics import push_physics

    u = push_mod.sample(n, np.random.default_rng(seed))
    y = push_physics(torch.as_tensor(u), task.size_xy).numpy()
    model = models.build_model("residual", task.size_xy, seed=seed)
    models.fit(model, u, y, models.TrainingConfig(epochs=MODEL_EPOCHS), seed=seed)
    return model, u


_CALLBACKS = ("is_valid", "propagate", "sample_control", "sample_state", "goal_distance")
# one SST problem the planner solved, its parameters and each callback's returns in call order
Recorded = tuple["SSTProblem", "SSTParams", dict[str, list[Any]]]


@contextlib.contextmanager
def recorded_problems(out: list[Recorded]) -> Iterator[None]:
    """Inside the block, every SST problem the planner solves records what each of its callbacks
    returned, in call order: (problem, params, {callback: returns}) per problem, appended to
    `out`. The planner
    builds its problem inside `Planner.plan`, so the adapter's entry point is wrapped for the block."""
    from components.planning import ompl_adapter as oa

    real = oa.solve_sst

    def recording(problem: SSTProblem, params: SSTParams) -> SSTResult:
        rec: dict[str, list[Any]] = {name: [] for name in _CALLBACKS}
        out.append((problem, params, rec))

        def wrap(name: str) -> Callable[..., Any]:
            fn, log = getattr(problem, name), rec[name].append

            def call(*a: Any) -> Any:
                r = fn(*a)
                log(r)
                return r
            return call
        wrapped: dict[str, Any] = {name: wrap(name) for name in _CALLBACKS}
        return real(dataclasses.replace(problem, **wrapped), params)

    oa.solve_sst = recording
    try:
        yield
    finally:
        oa.solve_sst = real


def floor_run(problem: SSTProblem, rec: Mapping[str, list[Any]], params: SSTParams
              ) -> tuple[int, float, float, SSTResult]:
    """The same SST on the same problem with callbacks that only return, in order, what the real
    callbacks returned (`recorded_problems`): OMPL's search depends on nothing else, so it grows
    the same tree, with none of our per-propagation work. Returns the recorded propagations and
    the wall and CPU seconds the replay took to reach the end of them (then it idles to the
    time limit on the last values), and the replay's SSTResult."""
    from components.planning import ompl_adapter as oa

    done: list[tuple[float, float]] = []

    def then_repeat(name: str) -> Iterator[Any]:
        last = rec[name][-1] if rec[name] else None
        if name == "propagate":
            done.append((time.perf_counter(), time.thread_time()))
        while True:
            yield last

    its = {name: itertools.chain(rec[name], then_repeat(name)) for name in _CALLBACKS}
    nv, pr, sc, ss, gd = (its[n].__next__ for n in _CALLBACKS)
    replay = dataclasses.replace(problem, is_valid=lambda pose: nv(), propagate=lambda pose, i: pr(),
                                 sample_control=sc, sample_state=ss, goal_distance=lambda pose: gd())
    t, c = time.perf_counter(), time.thread_time()
    res = oa.solve_sst(replay, params)
    end_t, end_c = done[0] if done else (time.perf_counter(), time.thread_time())
    return len(rec["propagate"]), end_t - t, end_c - c, res


def estimate(args: argparse.Namespace, samplers: int) -> budget.Estimate:
    """The least the bench takes: the benchmark model's fit and its training kernel; a planner call
    per sampler per problem (and a warm-up each); the anytime phase's searches, each planning for
    its whole limit (every sampler's, then the uniform one's recorded and replayed)."""
    n = args.train_size
    fit = budget.train_estimate("", 1, n, MODEL_EPOCHS, TrainingConfig().batch_size)
    kernel = budget.compute_estimate("", n**3 / 3, 8 * 2 * n * n)
    first = budget.planner_calls_estimate("", samplers * (args.problems + 1))
    k = min(ANYTIME_PROBLEMS, args.problems) if args.anytime > 0 else 0
    anytime = budget.planner_calls_estimate("", (samplers + 2) * k, args.anytime)
    return budget.combine(f"--problems {args.problems} --train-size {n}"
                          + (f" --anytime {args.anytime:g}" if k else ""), fit, kernel, first, anytime)


@dataclass
class _Tally:
    """One sampler's searches summed over the problems, per phase: the first-solution searches
    (`first` per problem, inf when unsolved) and the anytime ones (`any_*`)."""

    first: list[float] = field(default_factory=list)
    props: int = 0
    solve: float = 0.0
    solved: int = 0
    var: list[float] = field(default_factory=list)
    model: float = 0.0
    any_props: int = 0
    any_time: float = 0.0
    any_model: float = 0.0
    any_cpu: float = 0.0

    def row(self) -> dict[str, float]:
        """The sampler's row of the table (nan where its phase did not run)."""
        nan = float("nan")
        return {"props_per_s": self.props / self.solve if self.solve else nan,
                "anytime_props_per_s": self.any_props / self.any_time if self.any_time else nan,
                "anytime_props_per_cpu_s": self.any_props / self.any_cpu if self.any_cpu else nan,
                "median_first": statistics.median(self.first),
                "solved": self.solved,
                "plan_variance": float(np.nanmean(self.var)) if not np.isnan(self.var).all() else nan,
                "model_share_first": self.model / self.solve if self.solve else nan,
                "model_share_anytime": self.any_model / self.any_time if self.any_time else nan}


def _first_solutions(planners: Mapping[Sampler, Planner], starts: np.ndarray, seed: int, time_limit: float,
                     tallies: Mapping[Sampler, _Tally]) -> None:
    """Each sampler's search to its first solution on every problem; the samplers alternate
    problem by problem, so a machine whose load drifts slows both alike."""
    from components.planning.evaluation import problem_seed

    for i, s in enumerate(starts):
        for name, planner in planners.items():
            p = planner.plan(s, problem_seed(seed, i), time_limit=time_limit, mode="first")
            r = tallies[name]
            r.first.append(p.planning_time if p.solved else float("inf"))
            r.props += p.propagations
            r.solve += p.planning_time
            r.solved += p.solved
            r.var.append(p.mean_variance)
            r.model += p.model_time


def _anytime(planners: Mapping[Sampler, Planner], starts: np.ndarray, seed: int, seconds: float,
             tallies: Mapping[Sampler, _Tally]) -> tuple[float, float]:
    """Each sampler's anytime searches on the first problems, then the floor: the uniform
    planner's anytime searches again, recorded, then replayed. Returns the floor's
    propagations per wall and per CPU second."""
    from components.planning.evaluation import problem_seed

    for i, s in enumerate(starts[:ANYTIME_PROBLEMS]):
        for name, planner in planners.items():
            cpu = time.thread_time()  # this thread's CPU seconds: what a busy machine does not inflate
            p = planner.plan(s, problem_seed(seed, i), time_limit=seconds, mode="anytime")
            tallies[name].any_cpu += time.thread_time() - cpu
            tallies[name].any_props += p.propagations
            tallies[name].any_time += p.planning_time
            tallies[name].any_model += p.model_time
    records: list[Recorded] = []
    with recorded_problems(records):
        for i, s in enumerate(starts[:ANYTIME_PROBLEMS]):
            planners["uniform"].plan(s, problem_seed(seed, i), time_limit=seconds, mode="anytime")
    props, wall, cpu_s = 0, 0.0, 0.0
    for problem, params, rec in records:
        n, w, c, _ = floor_run(problem, rec, params)
        props, wall, cpu_s = props + n, wall + w, cpu_s + c
    return props / wall, props / cpu_s


def _ratios(rows: Mapping[Sampler, Mapping[str, float]], tallies: Mapping[Sampler, _Tally],
            floor: tuple[float, float] | None) -> dict[str, float]:
    """Active against uniform, and uniform against the floor (when the anytime phase ran)."""
    u, a = rows["uniform"], rows["active"]
    ratios = {"props_ratio_first": a["props_per_s"] / u["props_per_s"],
              "props_ratio_anytime": a["anytime_props_per_s"] / u["anytime_props_per_s"],
              "props_ratio_anytime_cpu": a["anytime_props_per_cpu_s"] / u["anytime_props_per_cpu_s"],
              "first_solution_ratio": a["median_first"] / u["median_first"]}
    # the same on the problems both samplers solved: the speed of a search that succeeds, apart
    # from how many searches succeed within the budget (the median above is inf when most fail)
    both = [(x, y) for x, y in zip(tallies["active"].first, tallies["uniform"].first) if math.isfinite(x + y)]
    ratios["both_solved"] = len(both)
    ratios["first_solution_ratio_both_solved"] = (statistics.median(x for x, _ in both)
                                                  / statistics.median(y for _, y in both)) if both else float("nan")
    if floor is not None:
        floor_wall, floor_cpu = floor
        ratios["floor_props_per_s"] = floor_wall
        ratios["floor_props_per_cpu_s"] = floor_cpu
        ratios["fraction_of_floor"] = float(u["anytime_props_per_s"]) / floor_wall
        ratios["fraction_of_floor_cpu"] = float(u["anytime_props_per_cpu_s"]) / floor_cpu
    return ratios


def _print_table(args: argparse.Namespace, task: Task, threads: int, rows: Mapping[Sampler, Mapping[str, float]],
                 ratios: Mapping[str, float]) -> None:
    print(f"bench plan: task {task.name}, {args.problems} problems, first-solution budget {args.time_limit} s, "
          f"residual model on {args.train_size} pushes, b = {task.cfg.planner.candidates}, "
          f"batch {task.cfg.planner.batch_size}, model calls on {threads} torch thread(s)")
    print(f"{'sampler':>8} | {'solved':>6} | {'median t_first [s]':>18} | {'props/s (first)':>15} | "
          f"{'props/s (anytime)':>17} | {'mean var of plan pushes':>23} | {'model share (anytime)':>21}")
    for row_name, r in rows.items():
        print(f"{row_name:>8} | {r['solved']:>3}/{args.problems:<2} | {r['median_first']:>18.4f} | {r['props_per_s']:>15.0f} | "
              f"{r['anytime_props_per_s']:>17.0f} | {r['plan_variance']:>23.4g} | {r['model_share_anytime']:>21.1%}")
    print(f"active/uniform: propagations/s ×{ratios['props_ratio_first']:.2f} (first), "
          f"×{ratios['props_ratio_anytime']:.2f} (anytime; ×{ratios['props_ratio_anytime_cpu']:.2f} per CPU-second); "
          f"median time to first solution ×{ratios['first_solution_ratio']:.2f} "
          f"(×{ratios['first_solution_ratio_both_solved']:.2f} on the {ratios['both_solved']} problems both solved)"
          f"   (load {os.getloadavg()[0]:.2f})")
    if "fraction_of_floor" in ratios:
        print(f"floor (the same SST, callbacks that only return precomputed values): {ratios['floor_props_per_s']:.0f} "
              f"propagations/s → uniform runs at {ratios['fraction_of_floor']:.0%} of it "
              f"({ratios['fraction_of_floor_cpu']:.0%} per CPU-second)")


def run(args: argparse.Namespace) -> int:
    from components.planning.planner import Planner
    from components.planning.predictors import learned_predictor
    from components.planning.sampling import SAMPLERS
    from components.planning.tasks import load_task

    task = load_task(args.task, ["planner.horizon=null"])  # see the docstring: the floor replays every propagation
    device = usable_device(args.device)
    budget.check(estimate(args, len(SAMPLERS)), allow_long=None)  # before the model is fitted
    model, train_u = _model(task, args.train_size, args.seed)
    model = model.to(device)
    predictor = learned_predictor(model, train_u, task.cfg.planner.sigma)
    starts = task.problems(args.problems, args.seed)
    planners = {name: Planner(task, predictor, name) for name in SAMPLERS}
    tallies = {name: _Tally() for name in SAMPLERS}
    for planner in planners.values():
        planner.plan(starts[0], seed=1, time_limit=0.2)  # warm-up: imports, first allocations
    _first_solutions(planners, starts, args.seed, args.time_limit, tallies)
    floor = _anytime(planners, starts, args.seed, args.anytime, tallies) if args.anytime > 0 else None
    rows = {name: r.row() for name, r in tallies.items()}
    ratios = _ratios(rows, tallies, floor)
    if args.json:
        print(json.dumps({"bench": "plan", "task": task.name, "problems": args.problems, "train_size": args.train_size,
                          "device": str(device), "load_average_1min": round(os.getloadavg()[0], 2),
                          "samplers": rows, **{k: round(v, 3) for k, v in ratios.items()}}))
    else:
        _print_table(args, task, predictor.threads, rows, ratios)
    return 0
