"""The collect job: label N pushes of one object in simulation, spread over simulator actors.

Guarantees, and how:
- Push i of seed S is the same push from the same start pose whatever the number of workers or
  N: each is drawn from its own generator seeded (S, i), and every push starts from a fresh scene.
- Shards are written as work completes (atomic parquet files in `OUT.shards/`), so an
  interrupted run loses at most the shards in flight; re-running the same command skips the
  push ids already on disk and merges everything into OUT (then removes the shards).
- A worker that dies mid-shard returns nothing for that shard: the shard is resubmitted to a
  restarted actor after the pause of the one restart policy (`WorkerPool.fault`), and a shard
  is only ever written whole, so every push id appears exactly once (the merge checks it).
- A file or shard folder made with another object, seed or settings is never appended to.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from components import dataset
from components import push as push_mod
from components.errors import UserError
from components.objects import ObjectConfig
from components.scene import TableConfig
from components.simulation.config import SimConfig
from orchestration.execution.actors import SimulatorActor
from orchestration.execution.pool import SIMULATOR, WorkerKind, WorkerPool
from orchestration.execution.requests import DatasetRow, PushBatch
from orchestration.execution.runtime import Actor, ActorDiedError, Call, NoCapacityError, Runtime


class CollectError(UserError):
    """The collect job cannot run as asked (bad size, unwritable output, mismatching file)."""


@dataclass(frozen=True)
class CollectJob:
    obj: ObjectConfig
    n: int
    seed: int
    out: Path
    table: TableConfig = field(default_factory=TableConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    bounds: push_mod.PushBounds = push_mod.DEFAULT_BOUNDS
    margin: float = 0.1  # m kept free between the object's circumcircle and the table edge at the start
    shard_size: int = 50

    def __post_init__(self) -> None:
        if not isinstance(self.n, int) or self.n <= 0:
            raise CollectError(f"number of pushes must be a positive integer, got {self.n}")
        if self.shard_size <= 0:
            raise CollectError(f"shard size must be positive, got {self.shard_size}")
        if self.seed < 0:
            raise CollectError(f"seed must be ≥ 0, got {self.seed}")
        start_region(self.obj, self.table, self.margin)

    @property
    def shard_dir(self) -> Path:
        return self.out.with_name(self.out.name + ".shards")


@dataclass
class CollectReport:
    path: Path
    n_total: int
    n_new: int
    statuses: dict[str, int]
    restarts: int
    shards_written: int


def start_region(obj: ObjectConfig, table: TableConfig, margin: float) -> tuple[float, float]:
    """Half-extents (hx, hy) of the box of start positions: the object's circumcircle plus
    `margin` stays on the table at any yaw."""
    if not (math.isfinite(margin) and margin >= 0):
        raise CollectError(f"--margin {margin}: the free space around the start must be a distance ≥ 0 m")
    r = obj.circumradius() + margin
    hx, hy = table.size[0] / 2 - r, table.size[1] / 2 - r
    if hx <= 0 or hy <= 0:
        raise CollectError(
            f"no room for start poses: the {obj.name} (circumradius {obj.circumradius():.3f} m) plus a margin of "
            f"{margin} m does not fit on the {table.size[0]} × {table.size[1]} m table"
        )
    return hx, hy


def push_plan(job: CollectJob, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pushes (len, 3) and start poses (len, 3) of the given push ids, each from its own
    generator seeded (seed, id): independent of how the ids are split between workers."""
    hx, hy = start_region(job.obj, job.table, job.margin)
    pushes = np.empty((len(ids), 3))
    starts = np.empty((len(ids), 3))
    for k, i in enumerate(ids):
        rng = np.random.default_rng([job.seed, int(i)])
        pushes[k] = push_mod.sample(1, rng, job.bounds)[0]
        starts[k] = [rng.uniform(-hx, hx), rng.uniform(-hy, hy), rng.uniform(-math.pi, math.pi)]
    return pushes, starts


def package_version() -> str:
    try:
        return version("activepusher")
    except PackageNotFoundError:
        return "unknown"


def identity(job: CollectJob) -> dict[str, Any]:
    """What must match for two runs to write into the same dataset."""
    return {
        "object": job.obj.name,
        "object_config": job.obj.model_dump(mode="json"),
        "seed": job.seed,
        "table": job.table.model_dump(mode="json"),
        "sim": job.sim.model_dump(mode="json"),
        "bounds": {"offset_max": job.bounds.offset_max, "distance_max": job.bounds.distance_max},
        "start_margin": job.margin,
    }


def _mismatch(found: dict[str, Any], want: dict[str, Any], where: Path) -> None:
    diff = [k for k in want if found.get(k) != want[k]]
    if diff:
        head = f"{where} was made with "
        if "object" in diff or "seed" in diff:
            head += f"object {found.get('object')!r} and seed {found.get('seed')!r}"
        else:
            head += "other settings"
        raise CollectError(
            f"{head} (differs in: {', '.join(diff)}); asked for object {want['object']!r}, seed {want['seed']}. "
            f"Not appending: choose another --out or delete the file."
        )


def check_output(job: CollectJob) -> None:
    """Before any simulation: the output folder is writable and any existing file or shard
    folder belongs to this very job."""
    out = job.out
    if out.exists() and not out.is_file():
        raise CollectError(f"output path {out} exists and is not a file")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        probe = out.parent / f".{out.name}.probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise CollectError(f"cannot write the output {out}: {e.strerror or e}") from None
    want = identity(job)
    if out.is_file():
        try:
            meta = dataset.read_metadata(out)
        except Exception as e:  # noqa: BLE001 - any unreadable file is a clear error
            raise CollectError(f"{out} exists but is not a readable dataset: {e}") from None
        _mismatch(meta, want, out)
    manifest = job.shard_dir / "manifest.json"
    if manifest.is_file():
        _mismatch(json.loads(manifest.read_text()), want, job.shard_dir)


def _done_ids(job: CollectJob) -> tuple[pd.DataFrame | None, list[pd.DataFrame]]:
    final = dataset.read(job.out) if job.out.is_file() else None
    shards = [pd.read_parquet(p) for p in sorted(job.shard_dir.glob("shard-*.parquet"))] if job.shard_dir.is_dir() else []
    return final, shards


def _merge(job: CollectJob, final: pd.DataFrame | None, shards: list[pd.DataFrame]) -> pd.DataFrame:
    parts = ([final] if final is not None else []) + shards
    df = pd.concat(parts, ignore_index=True).sort_values("push_id", ignore_index=True)
    meta = dataset.DatasetMeta(**identity(job), n=int(len(df)), package_version=package_version(),
                               statuses={s: int((df["status"] == s).sum()) for s in dataset.STATUSES})
    dataset.write(df, job.out, meta)
    return df


def collect(
    job: CollectJob,
    runtime: Runtime,
    workers: int | None = None,
    progress: bool = True,
    on_shard: Callable[[dict[str, Any]], None] | None = None,
    max_shards: int | None = None,
) -> CollectReport:
    """Run (or resume) the job on `runtime` with `workers` simulator actors.

    `on_shard(info)` is called after each shard is written (info: actor, actor_pids, shards_done);
    `max_shards` stops after that many new shards without merging (an interrupted run, for tests).
    """
    check_output(job)
    final, shards = _done_ids(job)
    done: set[int] = set()
    for part in ([final] if final is not None else []) + shards:
        done.update(int(i) for i in part["push_id"])
    todo = np.array([i for i in range(job.n) if i not in done], dtype=np.int64)
    if len(todo) == 0:
        df = _merge(job, final, shards) if shards else (final if final is not None else None)
        if shards:
            shutil.rmtree(job.shard_dir)
        return _report(job, df, 0, 0, 0)

    job.shard_dir.mkdir(parents=True, exist_ok=True)
    (job.shard_dir / "manifest.json").write_text(json.dumps(identity(job), sort_keys=True, indent=1))
    chunks = [todo[k : k + job.shard_size] for k in range(0, len(todo), job.shard_size)]
    queue = list(range(len(chunks)))
    not_before: dict[int, float] = {}  # shard -> when its retry may start (after a worker death)
    # one CPU per simulator actor: more actors than free CPUs would wait for resources forever
    free = max(1, runtime.available_cpus)
    if workers is not None and workers > free:
        print(f"collect: {workers} workers asked, {free} CPUs free; using {free}", file=sys.stderr)
    n_workers = max(1, min(workers or free, free, len(chunks)))
    pool = WorkerPool(runtime)
    ctor: tuple[Any, ...] = (job.obj.model_dump(mode="json"), job.table.model_dump(mode="json"), [],
                             job.sim.model_dump(mode="json"))
    pool.add_kind(WorkerKind(SIMULATOR, SimulatorActor, ctor, limit=n_workers))
    in_flight: dict[Call[list[DatasetRow]], int] = {}
    bar = tqdm(total=job.n, initial=len(done), unit="push", desc=f"collect {job.obj.name}", disable=not progress,
               smoothing=0.1)
    written = n_new = 0
    pids: dict[int, int] = {}

    def submit_ready() -> None:
        """Give each idle simulator the next shard whose pause (if any) is over."""
        now = time.monotonic()
        for actor in list(pool.idle[SIMULATOR]):
            k = next((k for k in queue if not_before.get(k, 0.0) <= now), None)
            if k is None:
                return
            queue.remove(k)
            ids = chunks[k]
            pushes, starts = push_plan(job, ids)
            in_flight[pool.run(actor, SimulatorActor.run_pushes, PushBatch(ids.tolist(), pushes, starts))] = k

    def shard_fault(k: int, error: BaseException | None, actor: Actor[Any] | None) -> None:
        """Shard k's worker died (or a replacement could not start): redo the whole shard (nothing
        of it was written) after the policy's pause, on a fresh worker if the cluster still has a
        CPU for one (a lost node has none: a replacement would wait for it forever; the live
        workers take over its shards)."""
        retry = pool.fault(("shard", k), error, actor, what=f"shard {k} of {job.obj.name}")
        if retry is None:
            raise RuntimeError(f"shard {k} lost its worker {pool.faults.of(('shard', k))} times; giving up") \
                from error
        if k not in queue:
            queue.insert(0, k)
        not_before[k] = retry.not_before
        live = pool.live(SIMULATOR)
        if live and len(live) >= runtime.num_cpus:
            bar.set_postfix_str(f"lost a worker ({pool.restarts}); {len(live)} left")
            return
        if not live:  # no worker left to take the shard: wait out the pause before starting one
            time.sleep(max(0.0, retry.not_before - time.monotonic()))
        try:
            fresh = pool.acquire(SIMULATOR)
        except NoCapacityError:
            if not live:
                raise
            bar.set_postfix_str(f"lost a worker ({pool.restarts}); {len(live)} left")
        except ActorDiedError as e:  # the replacement died as it started (the pressure goes on)
            if live:
                return
            shard_fault(k, e, None)
        else:
            pool.release(fresh)
            pids[fresh.id] = int(fresh.pid or 0)
            bar.set_postfix_str(f"restarted a dead worker ({pool.restarts})")

    try:
        for a in pool.start(SIMULATOR, n_workers):  # all at once: they load in parallel
            pids[a.id] = int(a.pid or 0)
        while queue or in_flight:
            submit_ready()
            if not in_flight:  # every shard left waits for its pause after a worker death
                time.sleep(max(0.0, min(not_before.get(k, 0.0) for k in queue) - time.monotonic()))
                continue
            now = time.monotonic()
            paused = [not_before[k] - now for k in queue if not_before.get(k, 0.0) > now]
            try:  # wake up when a paused shard may start on an idle worker
                result = pool.wait(in_flight, timeout=min(paused) if paused and pool.idle[SIMULATOR] else None)
            except TimeoutError:
                continue
            k = in_flight.pop(result.call)
            actor = result.call.actor
            if result.actor_died:
                shard_fault(k, result.error, actor)
                continue
            if result.error is not None or result.value is None:
                raise result.error or RuntimeError(f"shard {k} came back empty")
            rows = pd.DataFrame(result.value)
            dataset.check_frame(rows, f"shard {k}")
            ids = chunks[k]
            dataset.write(rows, job.shard_dir / f"shard-{int(ids[0]):07d}-{int(ids[-1]):07d}.parquet")
            written += 1
            n_new += len(rows)
            bar.update(len(rows))
            pool.release(actor)
            if on_shard is not None:
                on_shard({"actor": actor, "actor_pids": dict(pids), "shards_done": written})
            if max_shards is not None and written >= max_shards:
                return _report(job, None, n_new, pool.restarts, written)
    finally:
        bar.close()
        pool.shutdown()  # only ours: the runtime may hold other actors (a sweep driver's)
    restarts = pool.restarts
    final, shards = _done_ids(job)
    df = _merge(job, final, shards)
    shutil.rmtree(job.shard_dir)
    return _report(job, df, n_new, restarts, written)


def _report(job: CollectJob, df: pd.DataFrame | None, n_new: int, restarts: int, written: int) -> CollectReport:
    statuses = {s: int((df["status"] == s).sum()) for s in dataset.STATUSES} if df is not None else {}
    return CollectReport(job.out, int(len(df)) if df is not None else 0, n_new, statuses, restarts, written)
