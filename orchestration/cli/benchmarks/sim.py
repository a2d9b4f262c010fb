"""`activepusher bench sim`: simulated pushes per second, against the physical limit of the same
scene measured in the same process.

- limit: raw `mj_step` rate (time spent inside mj_step alone, over the same push episodes)
  divided by the steps one push takes; no implementation stepping MuJoCo can beat it on one core.
- one core: `PushSimulator.push` (one `mujoco.rollout` call for the fixed phases, a few for
  settling); ratio to the limit.
- python loop: the same episodes stepped one `mj_step` call per step from Python, the obvious
  implementation, for comparison.
- two workers: two simulator actors on Ray labelling pushes in shards, as `collect` does
  (after start-up), alternated block by block with one actor doing the same: speed-up.
- timestep alternative: speed and accuracy (SE(2) difference of the effects) at another step.
- geometry alternative: the same pushes on the object's other shape (YCB mesh vs primitives):
  pushes/s ratio and the SE(2) difference of the effects.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from components import budget, se2
from components.objects import ObjectConfig, known_objects, load_object
from components.simulation import PushSimulator, SimConfig
from orchestration.cli import options
from orchestration.execution.collection import CollectJob, push_plan


def register(targets: argparse._SubParsersAction) -> None:
    p = targets.add_parser("sim", help="simulated pushes/s: one core, two workers, vs the raw mj_step limit")
    p.add_argument("--object", default="cracker_box", help=f"one of {', '.join(known_objects())}")
    p.add_argument("--pushes", type=options.count("--pushes"), default=100,
                   help="pushes per measurement (a number that would take more than a week, or more memory than "
                        "is available, is refused up front with the estimate)")
    p.add_argument("--alt-timestep", type=options.zero_or(options.config_value(SimConfig, "timestep", "--alt-timestep")),
                   default=0.002, help="another timestep to compare (default 0.002 s, the default before 0.005 s; 0: skip)")
    p.add_argument("--geometry", choices=["mesh", "primitives"], default=None,
                   help="the shape to measure (default: the object config's); the other one is compared")
    p.add_argument("--no-geometry-compare", action="store_true", help="skip the mesh-vs-primitives comparison")
    p.add_argument("--no-ray", action="store_true", help="skip the two-worker measurement")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=run)


def _plan(obj: ObjectConfig, n: int) -> tuple[np.ndarray, np.ndarray]:
    job = CollectJob(obj=obj, n=n, seed=12345, out=Path("unused.parquet"))
    return push_plan(job, np.arange(n))


def raw_step_rate(sim: PushSimulator, pushes: np.ndarray, starts: np.ndarray) -> float:
    """Steps/s of mj_step itself over the same push episodes: each step is timed alone and only
    the time inside mj_step counts (no control updates, no bookkeeping). Measured on real
    episodes because a step costs ~2.5x more while the object slides than while it rests."""
    s = sim.sim
    m, d = sim.model, sim.data
    inside, steps = 0.0, 0
    clock = time.perf_counter
    for u, start in zip(pushes, starts):
        p0, ref, vel = sim.reference_path(start, u)
        sim.place(start, pusher_xy=p0)
        ctrl = ref + (s.pusher_kv / s.pusher_kp) * vel
        for k in range(len(ctrl)):
            d.ctrl[:] = ctrl[k]
            t = clock()
            mujoco.mj_step(m, d)
            inside += clock() - t
        for _ in range(sim.n_window):  # one settle window, as every push has at least one
            t = clock()
            mujoco.mj_step(m, d)
            inside += clock() - t
        steps += len(ctrl) + sim.n_window
    return steps / inside


def python_loop_push(sim: PushSimulator, start: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The same episode stepped from Python one step at a time (baseline implementation)."""
    s = sim.sim
    p0, ref, vel = sim.reference_path(start, u)
    sim.place(start, pusher_xy=p0)
    m, d = sim.model, sim.data
    ctrl = ref + (s.pusher_kv / s.pusher_kp) * vel
    for k in range(len(ctrl)):
        d.ctrl[:] = ctrl[k]
        mujoco.mj_step(m, d)
    q = d.qpos
    for _ in range(sim.n_settle_max // sim.n_window):
        before = q[:3].copy()
        for _ in range(sim.n_window):
            mujoco.mj_step(m, d)
        if np.abs(q[:2] - before[:2]).max() < s.settle_linear_speed * s.settle_window:
            break
    return sim.object_pose()


def _rate(fn: Callable[[np.ndarray, np.ndarray], Any], pushes: np.ndarray, starts: np.ndarray) -> tuple[float, list]:
    t = time.perf_counter()
    out = [fn(s, u) for u, s in zip(pushes, starts)]
    return len(pushes) / (time.perf_counter() - t), out


def two_workers(obj: ObjectConfig, pushes: np.ndarray, starts: np.ndarray, shard: int = 2,
                rounds: int = 3) -> tuple[float, float]:
    """(pushes/s with two Ray simulator actors, pushes/s with one), measured alternately on the
    same pushes in the same Ray session, so both see the same machine load. Shards go to
    whichever actor is idle, as `collect` hands them out: dealt round-robin instead, the actor
    dealt the costlier shards (a push that slides takes ~2.5× the steps of one that rests) or one
    shard more finishes last, and the other waits for it. Shards of 2 pushes: at the end of each
    block one worker idles for at most the other's last shard (`collect`'s shards of 50 pushes
    over thousands have the same tail, relatively far smaller), and a call costs ~1 ms of a
    push's ~20."""
    from orchestration.execution.actors import SimulatorActor
    from orchestration.execution.requests import PushBatch
    from orchestration.execution.runtime import make_runtime

    with make_runtime("ray", num_cpus=2) as rt:
        actors = [rt.start_actor(SimulatorActor, obj, num_cpus=1) for _ in range(2)]
        for a in actors:  # warm up: import, build the model
            rt.call(a, SimulatorActor.run_pushes, PushBatch([0], pushes[:1], starts[:1]))
        t_by = {1: 0.0, 2: 0.0}
        n_by = {1: 0, 2: 0}
        for block in np.array_split(np.arange(len(pushes)), rounds):
            for k in (1, 2):
                chunks = [block[j : j + shard] for j in range(0, len(block), shard)]
                t = time.perf_counter()
                n_by[k] += _to_idle_actors(rt, actors[:k], chunks, pushes, starts)
                t_by[k] += time.perf_counter() - t
        return n_by[2] / t_by[2], n_by[1] / t_by[1]


def _to_idle_actors(rt: Any, actors: list[Any], chunks: list[np.ndarray], pushes: np.ndarray,
                    starts: np.ndarray) -> int:
    """Run the chunks of pushes on the actors, each chunk on the first actor to be idle; the pushes
    simulated."""
    from orchestration.execution.actors import SimulatorActor
    from orchestration.execution.requests import PushBatch

    todo, on, simulated = list(reversed(chunks)), {}, 0  # on: call -> the actor it runs on

    def give(actor: Any) -> None:
        if todo:
            c = todo.pop()
            on[rt.submit(actor, SimulatorActor.run_pushes, PushBatch(c.tolist(), pushes[c], starts[c]))] = actor

    for actor in actors:
        give(actor)
    while on:
        done = next(iter(rt.as_completed(list(on))))
        simulated += len(done.value or ())
        give(on.pop(done.call))
    return simulated


def _difference(results: list, other: list) -> dict:
    both = [(a, b) for a, b in zip(results, other) if a.ok and b.ok]
    diff = [float(se2.se2_error(a.delta, b.delta)) for a, b in both]
    return {"se2_difference_mean": float(np.mean(diff)) if diff else float("nan"),
            "se2_difference_median": float(np.median(diff)) if diff else float("nan"),
            "se2_difference_max": float(np.max(diff)) if diff else float("nan"),
            "status_changes": int(sum(a.status != b.status for a, b in zip(results, other)))}


def measure(obj_name: str, n: int, alt_timestep: float, with_ray: bool, geometry: str | None = None,
            compare_geometry: bool = True) -> dict:
    obj = load_object(obj_name, [f"geometry={geometry}"] if geometry else [])
    sim = PushSimulator(obj)
    pushes, starts = _plan(obj, n)
    sim.push(starts[0], pushes[0])  # warm caches
    # interleave the three measurements block by block over the same pushes, so load from other
    # processes on a shared machine hits them alike and the ratios stay meaningful
    t_one = t_raw = t_loop = 0.0
    n_raw_steps = n_loop = 0
    results = []
    for block in np.array_split(np.arange(n), max(1, min(5, n))):
        t = time.perf_counter()
        results += [sim.push(starts[i], pushes[i]) for i in block]
        t_one += time.perf_counter() - t
        rate = raw_step_rate(sim, pushes[block], starts[block])
        steps_block = sum(r.steps for r in results[-len(block):])
        t_raw += steps_block / rate
        n_raw_steps += steps_block
        half = block[: max(1, len(block) // 2)]
        t = time.perf_counter()
        for i in half:
            python_loop_push(sim, starts[i], pushes[i])
        t_loop += time.perf_counter() - t
        n_loop += len(half)
    one = n / t_one
    steps = float(np.mean([r.steps for r in results]))
    raw = n_raw_steps / t_raw
    limit = raw / steps
    loop = n_loop / t_loop
    out = {
        "object": obj_name, "geometry": obj.geometry, "pushes": n, "timestep": sim.sim.timestep, "steps_per_push": steps,
        "raw_mj_step_per_s": raw, "limit_pushes_per_s": limit,
        "one_core_pushes_per_s": one, "one_core_vs_limit": one / limit,
        "python_loop_pushes_per_s": loop, "one_core_vs_python_loop": one / loop,
    }
    if with_ray:
        two, one_actor = two_workers(obj, pushes, starts)
        out.update({"two_workers_pushes_per_s": two, "one_worker_pushes_per_s": one_actor,
                    "two_workers_vs_one_worker": two / one_actor, "two_workers_vs_one_core": two / one})
    if alt_timestep > 0:
        alt = PushSimulator(obj, sim=SimConfig(timestep=alt_timestep))
        alt.push(starts[0], pushes[0])
        rate_alt, res_alt = _rate(alt.push, pushes, starts)
        out["alt_timestep"] = {"timestep": alt_timestep, "pushes_per_s": rate_alt, "vs_one_core": rate_alt / one,
                               **_difference(results, res_alt)}
    if compare_geometry and obj.mesh is not None:
        other = "primitives" if obj.uses_mesh else "mesh"
        osim = PushSimulator(load_object(obj_name, [f"geometry={other}"]))
        osim.push(starts[0], pushes[0])
        # alternate blocks with the measured shape, so both see the same machine load
        t_a = t_b = 0.0
        res_b: list = []
        for block in np.array_split(np.arange(n), max(1, min(5, n))):
            t = time.perf_counter()
            [sim.push(starts[i], pushes[i]) for i in block]
            t_a += time.perf_counter() - t
            t = time.perf_counter()
            res_b += [osim.push(starts[i], pushes[i]) for i in block]
            t_b += time.perf_counter() - t
        out["alt_geometry"] = {"geometry": other, "pushes_per_s": n / t_b, "this_pushes_per_s": n / t_a,
                               "vs_this": t_a / t_b, **_difference(results, res_b)}
    return out


def estimate(args: argparse.Namespace) -> budget.Estimate:
    """The least the measurements take: every push simulated on one core, its steps again for the
    raw rate and half of them in the Python loop; with Ray, on one and then two workers; with the
    geometry comparison, on both shapes again; at the other timestep once more."""
    obj = load_object(args.object, [f"geometry={args.geometry}"] if args.geometry else [])
    geometry = not args.no_geometry_compare and obj.mesh is not None
    passes = 2.5 + (0 if args.no_ray else 1.5) + (2 if geometry else 0)
    parts = [budget.simulate_estimate("", args.pushes, passes, SimConfig().timestep, kept=1 + geometry)]
    if args.alt_timestep > 0:
        parts.append(budget.simulate_estimate("", args.pushes, 1, args.alt_timestep, kept=1))
    alt = f" with --alt-timestep {args.alt_timestep:g}" if args.alt_timestep > 0 else ""
    return budget.combine(f"--pushes {args.pushes}{alt}", *parts)


def run(args: argparse.Namespace) -> int:
    budget.check(estimate(args), allow_long=None)  # before any simulation
    out = measure(args.object, args.pushes, args.alt_timestep, not args.no_ray, args.geometry, not args.no_geometry_compare)
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"bench sim: {out['object']} ({out['geometry']}), {out['pushes']} pushes, timestep {out['timestep']} s, "
          f"{out['steps_per_push']:.0f} steps/push")
    print(f"  raw mj_step            {out['raw_mj_step_per_s']:10.0f} steps/s  -> limit {out['limit_pushes_per_s']:.1f} pushes/s")
    print(f"  one core (rollout)     {out['one_core_pushes_per_s']:10.1f} pushes/s  = {out['one_core_vs_limit']:.2f} x limit")
    print(f"  python step loop       {out['python_loop_pushes_per_s']:10.1f} pushes/s  "
          f"(rollout is {out['one_core_vs_python_loop']:.2f} x)")
    if "two_workers_pushes_per_s" in out:
        print(f"  one worker (Ray)       {out['one_worker_pushes_per_s']:10.1f} pushes/s")
        print(f"  two workers (Ray)      {out['two_workers_pushes_per_s']:10.1f} pushes/s  "
              f"= {out['two_workers_vs_one_worker']:.2f} x one worker"
              f" (measured alternately), {out['two_workers_vs_one_core']:.2f} x one core in-process")
    if "alt_timestep" in out:
        a = out["alt_timestep"]
        print(f"  timestep {a['timestep']} s        {a['pushes_per_s']:10.1f} pushes/s  = {a['vs_one_core']:.2f} x; "
              f"SE(2) difference mean {a['se2_difference_mean']:.4f}, max {a['se2_difference_max']:.4f}, "
              f"status changes {a['status_changes']}")
    if "alt_geometry" in out:
        a = out["alt_geometry"]
        print(f"  geometry {a['geometry']:<10}    {a['pushes_per_s']:10.1f} pushes/s  = {a['vs_this']:.2f} x {out['geometry']} "
              f"({a['this_pushes_per_s']:.1f}/s, alternated); same pushes: SE(2) difference mean {a['se2_difference_mean']:.4f}, "
              f"median {a['se2_difference_median']:.4f}, max {a['se2_difference_max']:.4f}, status changes {a['status_changes']}")
    return 0
