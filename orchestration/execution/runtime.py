"""Execution backends for actors: `local` (in-process, the same classes, for tests and laptops)
and `ray` (a local Ray sized to the machine, or a cluster joined by address).

A small general API, used by data collection and the sweep driver alike:

    with make_runtime("ray", address=None) as rt:
        a = rt.start_actor(SimulatorActor, cfg, num_cpus=1)
        calls = [rt.submit(a, SimulatorActor.run_pushes, batch) for batch in ...]
        for done in rt.as_completed(calls):
            if done.actor_died:            # the process is gone: its work must be redone
                a2 = rt.restart(done.call.actor, retries)
                ...
            elif done.error: raise done.error
            else: use(done.value)

Why our own layer: Ray's `local_mode` was removed, and tests must run the real actor code
without a cluster; the same calls then run unchanged on Ray. A dead actor is reported as a
result (`Done.actor_died`), not an exception, so the caller decides what to redo (with the one
`orchestration.execution.restart.RestartPolicy`, through `orchestration.execution.pool.WorkerPool`).

Methods are passed by reference (`SimulatorActor.run_pushes`), never by name: `submit` checks
that the method belongs to the actor's class and binds the arguments to its signature before
anything is sent, so a renamed method or a changed signature fails at the call site, and mypy
checks the arguments and the result type (`Call[R]`, `Done[R]`).
"""

from __future__ import annotations

import inspect
import itertools
import logging
import os
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from typing import Any, Concatenate, Generic, Literal, ParamSpec, TypeVar, get_args

from components.errors import ActivePusherError, UserError
from orchestration.execution.restart import Cause, Retries

Backend = Literal["local", "ray"]  # in-process, or Ray (a local one sized to the machine, or a cluster)
BACKENDS: tuple[Backend, ...] = get_args(Backend)
STALL_NOTICE_S = 60.0  # seconds without any result before the ray runtime says what it waits for
PLACEMENT_POLL_S = 2.0  # how often a new actor's start checks that the cluster still has a CPU for it


class ActorDiedError(ActivePusherError, RuntimeError):
    """The actor's process ended (killed, crashed, node lost) before the call returned. Its message
    is one line; `cause` is what killed it, read from Ray's report (a paragraph) when it came in."""

    def __init__(self, message: str, cause: Cause | None = None) -> None:
        super().__init__(message)
        self.cause = cause


class NoCapacityError(ActorDiedError):
    """A new actor cannot get a CPU: the runtime's own actors hold every CPU the cluster has left."""


class RuntimeConfigError(UserError):
    """A backend that cannot be started as asked (unknown name, unreachable address)."""


T = TypeVar("T")
R = TypeVar("R")
P = ParamSpec("P")


@dataclass(eq=False)
class Actor(Generic[T]):
    """A handle to one actor of class `cls`; `restart` gives a new handle built with the same
    arguments. `pid` is its process id once it runs (`start_running`): tests kill workers by it."""

    id: int
    cls: type[T]
    args: tuple[Any, ...]
    kwargs: dict[str, Any]
    num_cpus: float
    handle: Any = field(repr=False, default=None)
    alive: bool = True
    placed: bool = False  # a call of it has returned: it got its CPU and started
    pid: int | None = None


@dataclass(eq=False)
class Call(Generic[R]):
    """One submitted method call of `actor`, returning an R."""

    id: int
    actor: Actor[Any]
    method: Callable[..., R]
    args: tuple[Any, ...]
    kwargs: dict[str, Any]
    name: str  # the method's attribute name on the class (what Ray's handle is called with)
    ref: Any = field(repr=False, default=None)


@dataclass(eq=False)
class Done(Generic[R]):
    """A finished call: `value` on success, otherwise `error` (ActorDiedError if the actor died)."""

    call: Call[R]
    value: R | None = None
    error: BaseException | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def actor_died(self) -> bool:
        return isinstance(self.error, ActorDiedError)


@dataclass(eq=False)
class Launch(Generic[T]):
    """An actor started and asked for its pid (`Runtime.launch`), not yet known to run."""

    actor: Actor[T]
    call: Call[int]


class Runtime(ABC):
    """Start actors, call their methods, collect results as they complete."""

    name: str = "?"

    def __init__(self) -> None:
        self._ids = itertools.count()
        self.actors: list[Actor] = []

    @property
    @abstractmethod
    def num_cpus(self) -> int:
        """CPUs this runtime can use (the cluster's, for Ray)."""

    @property
    def available_cpus(self) -> int:
        """CPUs not held by running actors right now (what new one-CPU actors can get)."""
        return self.num_cpus

    @abstractmethod
    def _create(self, actor: Actor[Any]) -> Any: ...

    @abstractmethod
    def _submit(self, call: Call[Any]) -> Any: ...

    @abstractmethod
    def as_completed(self, calls: Iterable[Call[R]], timeout: float | None = None) -> Iterator[Done[R]]:
        """Yield a Done for each call, in completion order."""

    @abstractmethod
    def _kill(self, actor: Actor[Any]) -> None: ...

    def start_actor(self, cls: type[T], *args: Any, num_cpus: float = 1.0, **kwargs: Any) -> Actor[T]:
        try:
            inspect.signature(cls).bind(*args, **kwargs)
        except TypeError as e:
            raise TypeError(f"{cls.__name__}{inspect.signature(cls)} cannot take these arguments: {e}") from None
        actor: Actor[T] = Actor(next(self._ids), cls, args, kwargs, num_cpus)
        actor.handle = self._create(actor)
        self.actors.append(actor)
        return actor

    def launch(self, cls: type[T], *args: Any, num_cpus: float = 1.0, **kwargs: Any) -> Launch[T]:
        """Start an actor and ask it for its pid, without waiting: actors launched one after
        another load at the same time (a worker's imports take seconds), and `running` then waits
        for each. The class must have a `pid()` method (`orchestration.execution.actors.Worker`
        gives one)."""
        pid_method: Callable[[Any], int] | None = getattr(cls, "pid", None)
        if pid_method is None or not callable(pid_method):
            raise TypeError(f"{cls.__name__} has no pid() method: starting it needs it to see the actor run")
        actor = self.start_actor(cls, *args, num_cpus=num_cpus, **kwargs)
        return Launch(actor, self.submit(actor, pid_method))

    def running(self, launch: Launch[T], retries: Retries, attempts: int | None = None) -> Actor[T]:
        """Wait until a launched actor runs (it answers `pid()`, stored as `actor.pid`).

        An actor placed on a node that is going away dies before it starts: it is replaced, up
        to `attempts` times in all, after the pauses of `retries`' policy (the caller's: the pool's), so a
        lost node costs a retry instead of the cell it was meant for.
        An actor killed for the node's memory as it starts raises ActorDiedError at once: that
        pressure lasts, and the caller pauses the unit of work it was for (`WorkerPool.fault`)
        without holding up the rest, as for a worker killed mid-run.
        An actor that cannot get a CPU because this runtime's own actors hold all the cluster has
        (fewer CPUs than when they were started: a node was lost) raises NoCapacityError instead
        of waiting for ever: the caller frees one or waits for one of its calls to finish.
        `attempts` defaults to the policy's `max_faults`."""
        attempts = retries.policy.max_faults if attempts is None else attempts
        first, launches = launch.actor, [launch]

        def attempt() -> Actor[T]:
            la = launches.pop() if launches else self.launch(first.cls, *first.args, num_cpus=first.num_cpus,
                                                             **first.kwargs)
            return self._await_pid(la)

        return retries.starts(attempts).redo(("start", first.id), attempt, _died_starting)

    def _await_pid(self, launch: Launch[T]) -> Actor[T]:
        """The launched actor, once it answered its pid; its error (it is stopped) if it died first."""
        actor, call = launch.actor, launch.call
        waited = 0.0
        while True:
            try:
                done = next(iter(self.as_completed([call], timeout=PLACEMENT_POLL_S)))
                break
            except TimeoutError:
                waited += PLACEMENT_POLL_S
                held = sum(a.num_cpus for a in self.actors if a is not actor and a.alive)
                if held + actor.num_cpus > self.num_cpus:
                    self.kill(actor)
                    raise NoCapacityError(
                        f"no CPU for a new {actor.cls.__name__}: this job's {len(self.actors)} actors hold "
                        f"{held:g} of the cluster's {self.num_cpus} CPUs") from None
                if waited % STALL_NOTICE_S < PLACEMENT_POLL_S:
                    self._stall_notice([call], waited)
        if done.error is not None:
            self.kill(actor)
            raise done.error
        actor.pid = done.value
        return actor

    def start_running(self, cls: type[T], *args: Any, retries: Retries, num_cpus: float = 1.0,
                      attempts: int | None = None, **kwargs: Any) -> Actor[T]:
        """Start an actor and wait until it runs (`launch`, then `running` under `retries`)."""
        return self.running(self.launch(cls, *args, num_cpus=num_cpus, **kwargs), retries, attempts)

    def _stall_notice(self, calls: list[Call[Any]], waited: float) -> None:  # noqa: B027 (a hook, a no-op but on Ray)
        """Say on stderr what a long wait is waiting for (Ray only)."""

    def submit(self, actor: Actor[T], method: Callable[Concatenate[T, P], R], *args: P.args,
               **kwargs: P.kwargs) -> Call[R]:
        """Call `method` (a function of the actor's class, e.g. `LearnerActor.run_learning`) on
        `actor` with these arguments; TypeError at once if it is not the class's method or the
        arguments do not fit its signature."""
        name = _method_name(actor.cls, method)
        try:
            inspect.signature(method).bind(None, *args, **kwargs)
        except TypeError as e:
            raise TypeError(f"{actor.cls.__name__}.{name}{inspect.signature(method)}: {e}") from None
        call: Call[R] = Call(next(self._ids), actor, method, args, kwargs, name)
        call.ref = self._submit(call)
        return call

    def put(self, value: Any) -> Any:
        """`value` in the runtime's object store, for passing to many calls without copying it
        into each (`ray.put` on Ray, where a reference passed as an argument arrives as the value;
        the value itself in-process)."""
        return value

    def call(self, actor: Actor[T], method: Callable[Concatenate[T, P], R], *args: P.args, **kwargs: P.kwargs) -> R:
        """Submit one call and wait for its value (raising its error)."""
        done = next(iter(self.as_completed([self.submit(actor, method, *args, **kwargs)])))
        if done.error is not None:
            raise done.error
        return done.value  # type: ignore[return-value]  # no error: the method's value

    def kill(self, actor: Actor[Any]) -> None:
        if actor.alive:
            actor.alive = False
            self._kill(actor)
        if actor in self.actors:
            self.actors.remove(actor)

    def restart(self, actor: Actor[T], retries: Retries) -> Actor[T]:
        """Replace an actor (dead or alive) by a fresh, running one built with the same arguments."""
        self.kill(actor)
        return self.start_running(actor.cls, *actor.args, retries=retries, num_cpus=actor.num_cpus, **actor.kwargs)

    def shutdown(self) -> None:
        for a in list(self.actors):
            self.kill(a)

    def __enter__(self) -> Runtime:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.shutdown()


def _died_starting(error: BaseException) -> bool:
    """A start worth trying again: the actor died before it ran, neither for the node's memory
    (that pressure lasts: the caller pauses its work) nor for want of a CPU (none will come by
    starting again)."""
    return isinstance(error, ActorDiedError) and not isinstance(error, NoCapacityError) and not Cause.of(error).memory


def _method_name(cls: type, method: Callable[..., Any]) -> str:
    """The attribute name under which `method` is a method of `cls` (TypeError if it is not one);
    by identity, so a method replaced on the class (a test's monkeypatch) is found as well."""
    name = getattr(method, "__name__", None)
    if name is not None and getattr(cls, name, None) is method:
        return str(name)
    for attr in dir(cls):
        if getattr(cls, attr, None) is method:
            return attr
    raise TypeError(f"{getattr(method, '__qualname__', method)!r} is not a method of {cls.__name__}")


class LocalRuntime(Runtime):
    """In-process: actors are plain instances; a call runs when its result is asked for, in
    submission order. Exceptions come back as `Done.error`, exactly as on Ray."""

    name = "local"

    @property
    def num_cpus(self) -> int:
        return 1

    def _create(self, actor: Actor[Any]) -> Any:
        return actor.cls(*actor.args, **actor.kwargs)

    def _submit(self, call: Call[Any]) -> Any:
        return None

    def as_completed(self, calls: Iterable[Call[R]], timeout: float | None = None) -> Iterator[Done[R]]:
        for call in list(calls):
            if not call.actor.alive:
                yield Done(call, error=ActorDiedError(f"actor {call.actor.id} was killed"))
                continue
            try:
                # looked up on the instance at call time, like Ray does (a patched method is seen)
                value = getattr(call.actor.handle, call.name)(*call.args, **call.kwargs)
            except Exception as e:  # noqa: BLE001 - handed to the caller, like Ray does
                yield Done(call, error=e)
            else:
                yield Done(call, value=value)

    def _kill(self, actor: Actor[Any]) -> None:
        actor.handle = None


class RayRuntime(Runtime):
    """Ray: joins `address` (or RAY_ADDRESS) if given, else starts a local Ray sized to the
    machine (or `num_cpus`). Shuts Ray down on exit only if it started it."""

    name = "ray"

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        super().__init__()
        import ray  # orchestration only; components never import ray

        self._ray = ray
        address = address or os.environ.get("RAY_ADDRESS") or None
        self._owns = False
        if not ray.is_initialized():
            if address:
                _probe(address)
            try:
                if address:
                    # a cluster whose nodes are on 127.0.0.1 (the tests', or `ray start --head
                    # --node-ip-address 127.0.0.1`) is joined as such; any other keeps Ray's behaviour
                    with loopback_node() if _loopback_cluster(address) else nullcontext(), sigterm_kept():
                        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
                else:
                    # "local": a new Ray of our own, whatever an earlier (killed) Ray left in
                    # RAY_TMPDIR's ray_current_cluster; without it ray.init would try to join that
                    # stale address and refuse num_cpus
                    with loopback_node(), sigterm_kept():
                        ray.init(address="local", num_cpus=num_cpus or os.cpu_count() or 1,
                                 include_dashboard=False, logging_level=logging.WARNING, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as e:
                raise RuntimeConfigError(f"could not start or join Ray (address={address!r}): {e}") from e
            self._owns = True
        self._remote_classes: dict[type, Any] = {}

    @property
    def num_cpus(self) -> int:
        return int(self._ray.cluster_resources().get("CPU", 1))

    @property
    def available_cpus(self) -> int:
        return int(self._ray.available_resources().get("CPU", 0))

    def _create(self, actor: Actor[Any]) -> Any:
        remote = self._remote_classes.get(actor.cls)
        if remote is None:
            remote = self._remote_classes[actor.cls] = self._ray.remote(actor.cls)
        return remote.options(num_cpus=actor.num_cpus, max_restarts=0, max_task_retries=0).remote(
            *actor.args, **actor.kwargs
        )

    def _submit(self, call: Call[Any]) -> Any:
        return getattr(call.actor.handle, call.name).remote(*call.args, **call.kwargs)

    def put(self, value: Any) -> Any:
        return self._ray.put(value)

    def as_completed(self, calls: Iterable[Call[R]], timeout: float | None = None) -> Iterator[Done[R]]:
        """As the base class; a result lost with its node counts as a dead actor (the work is redone).

        Waits in slices of `STALL_NOTICE_S`: when nothing completes for that long and the cluster
        has no free CPU, it says so on stderr (which calls wait, on how many CPUs), instead of
        waiting silently for resources that may never come."""
        ray = self._ray
        pending = {c.ref: c for c in calls}
        t_last = time.monotonic()
        while pending:
            left = None if timeout is None else max(0.0, timeout - (time.monotonic() - t_last))
            slice_s = STALL_NOTICE_S if left is None else min(left, STALL_NOTICE_S)
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=slice_s)
            if not ready:
                if left is not None and slice_s >= left:
                    raise TimeoutError(f"no result within {timeout} s ({len(pending)} calls pending)")
                self._stall_notice(list(pending.values()), time.monotonic() - t_last)
                continue
            t_last = time.monotonic()
            call = pending.pop(ready[0])
            try:
                value = ray.get(ready[0])
            except (ray.exceptions.RayActorError, ray.exceptions.ActorUnavailableError,
                    ray.exceptions.ObjectLostError, ray.exceptions.OutOfMemoryError,
                    ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError) as e:
                # ObjectLostError: the call finished but its result lived on a node that is gone;
                # OutOfMemoryError: Ray's memory monitor killed the worker (the machine's fault, not the work's)
                call.actor.alive = False
                cause = Cause.of(e)  # Ray's paragraph, said in one line from here on
                yield Done(call, error=ActorDiedError(
                    f"actor {call.actor.id} ({call.actor.cls.__name__}) died: {cause.describe()}", cause))
            except ray.exceptions.RayTaskError as e:
                call.actor.placed = True
                yield Done(call, error=e.as_instanceof_cause())
            else:
                call.actor.placed = True
                yield Done(call, value=value)

    def _stall_notice(self, calls: list[Call[Any]], waited: float) -> None:
        unplaced = {c.actor.id for c in calls if not c.actor.placed}
        if not unplaced:
            return  # every actor asked is running: a long round is not a stall
        try:
            total, free = self.num_cpus, self.available_cpus
        except Exception:  # noqa: BLE001 - the notice must never break the wait
            return
        if free > 0:
            return
        print(f"ray: {len(unplaced)} new actor(s) waited {waited:.0f} s for a CPU: the cluster has {total} CPUs, none "
              "free (a node lost? another job's actors?)", file=sys.stderr, flush=True)

    def _kill(self, actor: Actor[Any]) -> None:
        try:
            self._ray.kill(actor.handle, no_restart=True)
        except Exception:  # noqa: BLE001 - already gone is fine
            pass

    def shutdown(self) -> None:
        super().shutdown()
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()


LOCAL_ONLY_ENV = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"  # Ray's switch for a machine-local Ray (its macOS default)


@contextmanager
def loopback_node() -> Iterator[None]:
    """While Ray starts a node of its own: give it the address 127.0.0.1, so every process it
    starts (gcs_server, raylet, workers, the driver's core worker, dashboard agent, monitor,
    runtime-env agent) binds its ports to loopback only.

    `ray.init(_node_ip_address="127.0.0.1")` alone does not do it: Ray turns a loopback address
    into the machine's network address unless clusters are switched off, which is what Ray does on
    macOS and Windows (the `RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0` setting, read when Ray is
    imported, hence also set on Ray's constant for a process that imported Ray already). The
    processes Ray starts inherit the setting; it is put back afterwards, so a later join of a
    cluster in this process keeps Ray's behaviour. A head for real multi-machine use is started
    with `ray start --head --node-ip-address=LAN_IP` instead (README)."""
    from ray._private import ray_constants

    saved_env, saved = os.environ.get(LOCAL_ONLY_ENV), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[LOCAL_ONLY_ENV] = "0"
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = saved
        if saved_env is None:
            os.environ.pop(LOCAL_ONLY_ENV, None)
        else:
            os.environ[LOCAL_ONLY_ENV] = saved_env


@contextmanager
def sigterm_kept() -> Iterator[None]:
    """While Ray starts: `ray.init` replaces SIGTERM's handler with its own (`sys.exit`, and its
    core worker's stack dump); a handler the program had set is put back afterwards, so the
    program decides how it stops (`activepusher` unwinds as on Ctrl-C: orchestration/cli/signals.py)."""
    import signal
    import threading

    main = threading.current_thread() is threading.main_thread()  # handlers are the main thread's to set
    previous = signal.getsignal(signal.SIGTERM) if main else None
    try:
        yield
    finally:
        if callable(previous):
            signal.signal(signal.SIGTERM, previous)


def _loopback_cluster(address: str, timeout: float = 2.0) -> bool:
    """Whether `address` ('host:port' or 'auto') is a cluster that listens on loopback only: its
    host is a loopback address and its port does not answer on this machine's network address.
    Ray would turn the loopback host into that network address when joining, and find nothing."""
    import ipaddress
    import socket

    if "://" in address:  # ray:// (Ray client) and the like: Ray's own behaviour
        return False
    hostport = address
    if hostport == "auto":
        try:
            from ray._private.utils import read_ray_address

            hostport = read_ray_address() or ""
        except Exception:  # noqa: BLE001 - no file: Ray's own resolution decides
            return False
    host, _, port = hostport.rpartition(":")
    try:
        loopback = host == "localhost" or ipaddress.ip_address(host.strip("[]")).is_loopback
        port_n = int(port)
    except ValueError:
        return False
    if not loopback:
        return False
    try:
        from ray._private.services import node_ip_address_from_perspective

        lan = node_ip_address_from_perspective()
    except Exception:  # noqa: BLE001 - no network address: only loopback exists
        return True
    if ipaddress.ip_address(lan).is_loopback:
        return True
    try:
        with socket.create_connection((lan, port_n), timeout=timeout):
            return False  # it answers on the network too: a head started Ray's default way
    except OSError:
        return True


def _probe(address: str, timeout: float = 5.0) -> None:
    """Fail fast on an unreachable 'host:port' (ray.init would retry for minutes)."""
    import socket

    hostport = address.split("://", 1)[-1]
    if hostport == "auto" or ":" not in hostport:
        return
    host, _, port = hostport.rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except (OSError, ValueError) as e:
        raise RuntimeConfigError(f"cannot reach a Ray cluster at {address!r}: {e}") from None


def attach(backend: str) -> Runtime:
    """The runtime a worker uses to call actors that another process (the driver) started and
    handed to it as `Actor`s: in-process for 'local'; for 'ray' the Ray the worker already runs
    in (it starts nothing, and shutting it down stops only actors it started itself: none)."""
    if backend == "local":
        return LocalRuntime()
    if backend == "ray":
        import ray

        if not ray.is_initialized():
            raise RuntimeError("attach('ray') is for code running inside a Ray worker or driver")
        return RayRuntime()
    raise RuntimeConfigError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")


def make_runtime(backend: str, address: str | None = None, num_cpus: int | None = None) -> Runtime:
    """The named backend; `address` only makes sense for ray."""
    if backend == "local":
        if address:
            raise RuntimeConfigError("--address needs --backend ray")
        return LocalRuntime()
    if backend == "ray":
        return RayRuntime(address=address, num_cpus=num_cpus)
    raise RuntimeConfigError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
