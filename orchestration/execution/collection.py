"""The collect job: label N pushes of one object in simulation, spread over simulator actors.

Guarantees, and how:
- Push i of seed S is the same push from the same start pose whatever the number of workers or
  N: each is drawn from its own generator seeded (S, i), and every push starts from a fresh scene.
- Shards are written as work completes (atomic parquet files in `OUT.shards/`), so an
  interrupted run loses at most the shards in flight; re-running the same command skips the
  push ids already on disk and merges everything into OUT (then removes the shards).
- A worker that dies mid-shard returns nothing for that shard: the shard is resubmitted to a
  restarted actor after the pause of the one restart policy (`ActorPool.fault`), and a shard
  is only ever written whole, so every push id appears exactly once (the merge checks it).
- A file or shard folder made with another object, seed or settings is never appended to.
- Bounded memory whatever N is: the ids still to do are made a shard at a time (block k holds
  those in [k·S, (k+1)·S)), and the merge streams the final file and the shards into OUT in id
  order, a row group at a time.
- One writer per output (`orchestration.store.lock`, taken by the callers): a second collection
  into OUT while one runs is refused before it writes anything; a stale shard (its ids already in OUT or another shard)
  is dropped, so it never blocks a later resume or extension.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, TypedDict

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from tqdm import tqdm

from components import dataset
from components import push as push_mod
from components.errors import UserError
from components.objects import ObjectConfig
from components.scene import TableConfig
from components.simulation.config import SimConfig
from orchestration.execution.actors import SimulatorActor
from orchestration.execution.pool import SIMULATOR, ActorPool, WorkerKind
from orchestration.execution.requests import DatasetRow, PushBatch
from orchestration.execution.restart import RestartPolicy, Retry, Waiting
from orchestration.execution.runtime import Actor, ActorDiedError, Call, Done, NoCapacityError, Runtime


class ShardWritten(TypedDict):
    """What `collect`'s `on_shard` is told after each shard it wrote: the actor that simulated it,
    every simulator's process id by actor id (tests kill workers by it), and the shards written."""

    actor: Actor[Any]
    actor_pids: dict[int, int]
    shards_done: int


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


ROW_GROUP = 65_536  # rows per row group of a merged dataset: the most rows the merge holds at once


@dataclass
class _Part:
    """One file of collected rows (the final dataset or a shard): its path and the ids it holds."""

    path: Path
    ids: np.ndarray  # sorted push ids
    statuses: dict[str, int]


def _read_part(path: Path) -> _Part:
    t = pq.read_table(path, columns=["push_id", "status"])
    ids = t.column("push_id").to_numpy()
    order = np.argsort(ids, kind="stable")
    status = t.column("status").to_numpy(zero_copy_only=False)
    return _Part(path, ids[order], {s: int((status == s).sum()) for s in dataset.STATUSES})


def _parts(job: CollectJob) -> list[_Part]:
    """The final dataset (if any) and every shard, each push id in exactly one of them.

    A shard whose ids another file already holds is stale (left by a run killed between its merge
    and its cleanup, or by a second writer before one-writer locks): push i of one job is the
    same push whatever run made it, so the copy is dropped; a shard that holds some new ids is
    rewritten with only those. A shard that cannot be read is set aside (renamed, not deleted) and
    its pushes simulated again. So a stale shard never blocks a resume or an extension."""
    parts = [_read_part(job.out)] if job.out.is_file() else []
    seen = parts[0].ids if parts else np.empty(0, dtype=np.int64)
    shards = sorted(job.shard_dir.glob("shard-*.parquet")) if job.shard_dir.is_dir() else []
    for path in shards:
        try:
            part = _read_part(path)
        except Exception:  # noqa: BLE001 - truncated or not parquet: set it aside, redo its pushes
            path.rename(path.with_name(f".{path.name}.unreadable"))
            print(f"collect: {path} is not a readable shard; its pushes are simulated again", file=sys.stderr)
            continue
        dup = np.isin(part.ids, seen)
        if dup.all():
            path.unlink()
            continue
        if dup.any():
            rows = pd.read_parquet(path)
            dataset.write(rows[~rows["push_id"].isin(part.ids[dup])], path)
            part = _read_part(path)
        parts.append(part)
        seen = np.union1d(seen, part.ids)
    return parts


def _todo_blocks(job: CollectJob, done: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """The push ids still to simulate, block k holding those in [k·S, (k+1)·S) (S the shard size),
    made one at a time: memory stays bounded whatever N is, and shards of one shard size never
    interleave, so the merge can stream them in order."""
    size = job.shard_size
    for k in range(-(-job.n // size)):
        lo, hi = k * size, min((k + 1) * size, job.n)
        a, b = np.searchsorted(done, [lo, hi])
        ids = np.arange(lo, hi, dtype=np.int64)
        if b > a:
            ids = np.setdiff1d(ids, done[a:b], assume_unique=True)
        if len(ids):
            yield k, ids


def _merge(job: CollectJob, parts: list[_Part]) -> tuple[int, dict[str, int]]:
    """Write every part into OUT (sorted by push id, atomically), in bounded memory: the parts are
    streamed in id order, ROW_GROUP rows at a time. Parts whose id ranges interleave (shards of
    another shard size) are merged in memory instead. Returns (rows, status counts)."""
    parts = sorted((p for p in parts if len(p.ids)), key=lambda p: int(p.ids[0]))
    n = sum(len(p.ids) for p in parts)
    statuses = {s: sum(p.statuses.get(s, 0) for p in parts) for s in dataset.STATUSES}
    meta = dataset.DatasetMeta(**identity(job), n=n, package_version=package_version(), statuses=statuses)
    interleaved = any(int(a.ids[-1]) >= int(b.ids[0]) for a, b in zip(parts, parts[1:]))
    if interleaved:
        df = pd.concat([pd.read_parquet(p.path) for p in parts], ignore_index=True)
        dataset.write(df, job.out, meta)
        return n, statuses
    tmp = job.out.with_name(f".{job.out.name}.tmp{os.getpid()}")
    writer: pq.ParquetWriter | None = None
    buffer: list[pa.Table] = []
    held = 0

    def flush() -> None:
        nonlocal writer, buffer, held
        if not buffer:
            return
        table = pa.concat_tables(buffer)
        if writer is None:
            schema = table.schema.with_metadata({dataset.METADATA_KEY: json.dumps(
                {**meta.to_dict(), "format_version": dataset.FORMAT_VERSION}, sort_keys=True).encode()})
            writer = pq.ParquetWriter(tmp, schema)
        writer.write_table(table.cast(writer.schema), row_group_size=ROW_GROUP)
        buffer, held = [], 0

    try:
        for part in parts:
            for batch in pq.ParquetFile(part.path).iter_batches(batch_size=ROW_GROUP):
                table = pa.Table.from_batches([batch]).replace_schema_metadata(None)
                while len(table):
                    take = min(len(table), ROW_GROUP - held)
                    buffer.append(table.slice(0, take))
                    held += take
                    table = table.slice(take)
                    if held == ROW_GROUP:
                        flush()
        flush()
    finally:
        if writer is not None:
            writer.close()
    os.replace(tmp, job.out)
    return n, statuses


Shard = tuple[int, np.ndarray]  # (block k, the push ids of it still to simulate)


def collect(
    job: CollectJob,
    runtime: Runtime,
    workers: int | None = None,
    progress: bool = True,
    on_shard: Callable[[ShardWritten], None] | None = None,
    max_shards: int | None = None,
    policy: RestartPolicy | None = None,
) -> CollectReport:
    """Run (or resume) the job on `runtime` with `workers` simulator actors, redoing the shards
    of workers that died under `policy` (default: the one restart policy).

    One writer per output: the callers (the `collect` command, the sweep's data cells) hold OUT's
    lock (`orchestration.store.lock.output_lock`) around this call. `on_shard(info)` is called after
    each shard is written (info: actor, actor_pids, shards_done); `max_shards` stops after that many
    new shards without merging (an interrupted run, for tests).
    """
    check_output(job)
    parts = _parts(job)
    done = np.unique(np.concatenate([p.ids for p in parts])) if parts else np.empty(0, dtype=np.int64)
    n_done = int(np.searchsorted(done, job.n))  # of the ids this job asks for
    if n_done == job.n:
        return _merged_without_work(job, parts)
    job.shard_dir.mkdir(parents=True, exist_ok=True)
    (job.shard_dir / "manifest.json").write_text(json.dumps(identity(job), sort_keys=True, indent=1))
    n_workers = _worker_count(runtime, workers, job.n - n_done, job.shard_size)
    bar = tqdm(total=job.n, initial=n_done, unit="push", desc=f"collect {job.obj.name}", disable=not progress,
               smoothing=0.1)
    run = _Collection(job, ActorPool(runtime, policy), n_workers, bar)
    try:
        finished = run.until_done(_todo_blocks(job, done), on_shard, max_shards)
    finally:
        bar.close()
        run.pool.shutdown()  # only ours: the runtime may hold other actors (a sweep driver's)
    if not finished:
        return CollectReport(job.out, 0, run.n_new, {}, run.pool.restarts, run.written)
    n_total, statuses = _merge(job, _parts(job))
    shutil.rmtree(job.shard_dir)
    return CollectReport(job.out, n_total, run.n_new, statuses, run.pool.restarts, run.written)


def _merged_without_work(job: CollectJob, parts: list[_Part]) -> CollectReport:
    """Every push asked for is on disk already: the shards (if any) merged into OUT."""
    if any(p.path != job.out for p in parts):
        n_total, statuses = _merge(job, parts)
    else:
        n_total = sum(len(p.ids) for p in parts)
        statuses = parts[0].statuses if parts else {}
    shutil.rmtree(job.shard_dir, ignore_errors=True)  # merged, stale or set aside: nothing left to keep
    return CollectReport(job.out, n_total, 0, statuses, 0, 0)


def _worker_count(runtime: Runtime, asked: int | None, n_todo: int, shard_size: int) -> int:
    """Simulators to start: one CPU each (more actors than free CPUs would wait for resources
    forever), no more than asked, nor than there are shards to do."""
    free = max(1, runtime.available_cpus)
    if asked is not None and asked > free:
        print(f"collect: {asked} workers asked, {free} CPUs free; using {free}", file=sys.stderr)
    return max(1, min(asked or free, free, -(-n_todo // shard_size)))


def _died_starting(error: BaseException) -> bool:
    """A replacement simulator that died as it started (not one that found no CPU)."""
    return isinstance(error, ActorDiedError) and not isinstance(error, NoCapacityError)


class _Collection:
    """The job's remaining shards on a pool of simulators: each idle simulator takes the next
    shard, a redone one first once its pause is over; each reply is written whole as a shard file.
    A shard whose worker died waits out the pool's restart policy (`restart.Waiting`) and is redone
    whole (nothing of it was written), on a fresh worker if the cluster still has a CPU for one (a
    lost node has none: a replacement would wait for it forever; the live workers take over)."""

    def __init__(self, job: CollectJob, pool: ActorPool, n_workers: int, bar: tqdm) -> None:
        self.job, self.pool, self.rt, self.n_workers, self.bar = job, pool, pool.rt, n_workers, bar
        ctor = (job.obj, job.table, (), job.sim)
        self.pool.add_kind(WorkerKind(SIMULATOR, SimulatorActor, ctor, limit=n_workers))
        self.waiting: Waiting[Shard] = Waiting(self.pool.retries.clock)
        self.in_flight: dict[Call[list[DatasetRow]], Shard] = {}
        self.pids: dict[int, int] = {}  # actor id -> its process id (tests kill workers by it)
        self.written = self.n_new = 0

    def until_done(self, blocks: Iterator[Shard], on_shard: Callable[[ShardWritten], None] | None,
                   max_shards: int | None) -> bool:
        """Simulate and write every shard of `blocks`: True once all are written, False when
        stopped after `max_shards`."""
        for a in self.pool.start(SIMULATOR, self.n_workers):  # all at once: they load in parallel
            self.pids[a.id] = int(a.pid or 0)
        while True:
            self._submit_ready(blocks)
            if not self.in_flight:
                pause = self.waiting.due_in()
                if pause is None:
                    return True
                self.pool.retries.sleep(pause)  # every shard left waits for its pause after a worker death
                continue
            # wake up when a paused shard may start on an idle worker
            try:
                done = self.pool.wait(self.in_flight, timeout=self.waiting.due_in() if self.pool.idle[SIMULATOR]
                                      else None)
            except TimeoutError:
                continue
            shard = self.in_flight.pop(done.call)
            if done.actor_died:
                self._fault(shard, done.error, done.call.actor)
                continue
            self._write(shard, done)
            if on_shard is not None:
                on_shard({"actor": done.call.actor, "actor_pids": dict(self.pids), "shards_done": self.written})
            if max_shards is not None and self.written >= max_shards:
                return False

    def _submit_ready(self, blocks: Iterator[Shard]) -> None:
        """Give each idle simulator the next shard: a redone one whose pause is over, else a new one."""
        for actor in list(self.pool.idle[SIMULATOR]):
            shard = self.waiting.take() or next(blocks, None)
            if shard is None:
                return
            pushes, starts = push_plan(self.job, shard[1])
            batch = PushBatch(shard[1].tolist(), pushes, starts)
            self.in_flight[self.pool.run(actor, SimulatorActor.run_pushes, batch)] = shard

    def _write(self, shard: Shard, done: Done[list[DatasetRow]]) -> None:
        k, ids = shard
        if done.error is not None or done.value is None:
            raise done.error or RuntimeError(f"shard {k} came back empty")
        rows = pd.DataFrame(done.value)
        dataset.check_frame(rows, f"shard {k}")
        dataset.write(rows, self.job.shard_dir / f"shard-{int(ids[0]):07d}-{int(ids[-1]):07d}.parquet")
        self.written += 1
        self.n_new += len(rows)
        self.bar.update(len(rows))
        self.pool.release(done.call.actor)

    def _fault(self, shard: Shard, error: BaseException | None, actor: Actor[Any]) -> None:
        """The shard's worker died: the shard waits for its redo, and a fresh worker replaces the
        dead one where the cluster has a CPU for it."""
        key, what = ("shard", shard[0]), f"shard {shard[0]} of {self.job.obj.name}"
        retry = self.pool.fault(key, error, actor, what=what)
        if retry is None:
            raise self._given_up(key) from error
        self.waiting.put(retry, shard)
        live = self.pool.live(SIMULATOR)
        fresh = self._replacement(key, what, retry, live) if len(live) < self.rt.num_cpus else None
        if fresh is None:
            self.bar.set_postfix_str(f"lost a worker ({self.pool.restarts}); {len(live)} left")
            return
        self.pool.release(fresh)
        self.pids[fresh.id] = int(fresh.pid or 0)
        self.bar.set_postfix_str(f"restarted a dead worker ({self.pool.restarts})")

    def _replacement(self, key: tuple[str, int], what: str, retry: Retry, live: list[Actor[Any]]) -> Actor[Any] | None:
        """A fresh simulator for the dead one. With `live` ones left, None when none can start (no
        CPU, or the pressure goes on): they take over. With none left, it starts once the shard's
        pause is over, again after each death, and the shard fails after its own faults."""
        if live:
            try:
                return self.pool.acquire(SIMULATOR)
            except ActorDiedError:  # NoCapacityError too
                return None
        self.pool.retries.pause(retry)
        try:
            return self.pool.retries.redo(key, lambda: self.pool.acquire(SIMULATOR), _died_starting, what)
        except NoCapacityError:
            raise
        except ActorDiedError as e:
            raise self._given_up(key) from e

    def _given_up(self, key: tuple[str, int]) -> RuntimeError:
        return RuntimeError(f"shard {key[1]} lost its worker {self.pool.faults.of(key)} times; giving up")
