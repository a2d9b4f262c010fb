"""Executors: what actually pushes the object behind a robot server.

An executor is any class with one method, `push(command: PushCommand)`, that executes one push on
the object as it lies now and returns the poses measured before and after
(`components.learning.labeller_protocol.Measurement`, or a `(start, end)` pair of (x, y, θ)). It may raise
`PushFailed(reason)` (the push could not be done or measured) or `TryAgain` (not ready yet,
nothing moved). An optional `reset(pose)` puts the object at `pose` (None: its home) and returns
the pose measured there. `activepusher robot serve --executor module:Class` loads one with
`Class(**options)`; `--executor sim` is `SimExecutor`, the project's MuJoCo simulator.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import inspect
import os
import sys
import time
from types import ModuleType
from typing import Annotated, Any

import numpy as np
from pydantic import Field

from components.config import ConfigError, StrictModel, validate
from components.learning.labeller_protocol import OK, Measurement, Pose, PushCommand
from components.objects import load_object
from components.outcomes import Status
from components.simulation.config import SimConfig

SIM = "sim"
HOME = np.zeros(3)  # the sim's home pose: the table's centre, unrotated


class SimExecutor:
    """The MuJoCo simulator of `learning.labels=simulator` (one `PushSimulator` per server, built as
    a simulator actor builds its own: the object, the default table, no obstacles, `simulation`),
    standing in for a robot.

    A push runs from its order's start hint when there is one — the pose the dataset recorded for
    it, exactly as live simulator labels replay a pool push — else from where the last push left
    the object (at home after a push that did not end on the table top). `pace` seconds of wall
    time per push make it as slow as a robot, for demonstrations and for tests that stop it
    mid-round."""

    def __init__(self, object: str, simulation: dict[str, Any] | None = None, pace: float = 0.0) -> None:  # noqa: A002
        from components.simulation import PushSimulator

        self.object = load_object(object)
        self.sim_config = validate(SimConfig, simulation or {}, source="simulation settings")
        self.sim = PushSimulator(self.object, sim=self.sim_config)
        self.pace = float(pace)
        self.pose = HOME.copy()

    def push(self, command: PushCommand) -> Measurement:
        start = command.start_hint.array() if command.start_hint is not None else self.pose
        t0 = time.monotonic()
        r = self.sim.push(start, command.u())
        ok = r.status == Status.OK
        self.pose = r.end_pose.copy() if r.status == Status.OK or r.status == Status.NOT_SETTLED else HOME.copy()
        if self.pace > 0:
            time.sleep(max(0.0, self.pace - (time.monotonic() - t0)))
        end = Pose.of(r.end_pose) if np.isfinite(r.end_pose).all() else None
        return Measurement(start=Pose.of(r.start_pose), end=end, status=OK if ok else str(r.status),
                           reason="" if ok else f"the simulator measured {r.status}")

    def reset(self, pose: Pose | None) -> Pose:
        target = HOME.copy() if pose is None else pose.array()
        self.sim.check_start_pose(target)  # StartPoseError (a UserError) for a pose off the table
        self.pose = target
        return Pose.of(target)


class SimOptions(StrictModel):
    """`--option`s of `--executor sim` (StrictModel: a pace of NaN or text is refused)."""

    pace: Annotated[float, Field(ge=0, le=3600)] = 0.0  # s of wall time per push
    simulation: dict[str, Any] = Field(default_factory=dict)  # SimConfig keys, checked by SimExecutor


def load_executor(spec: str, options: dict[str, Any], object_name: str | None) -> Any:
    """The executor `spec` names ('sim' or 'module:Class'), built with `options`; ConfigError
    (one line) for anything that cannot be one."""
    if spec == SIM:
        if not object_name:
            raise ConfigError("--executor sim needs --object NAME (the object the simulator pushes)")
        unknown = set(options) - set(SimOptions.model_fields)
        if unknown:
            raise ConfigError(f"--executor sim takes the options pace=SECONDS and simulation.KEY=VALUE; "
                              f"got {', '.join(sorted(unknown))}")
        sim = validate(SimOptions, options, source="--option")
        return SimExecutor(object_name, sim.simulation, sim.pace)
    module_name, sep, cls_name = spec.partition(":")
    if not sep or not module_name or not cls_name:
        raise ConfigError(f"--executor {spec!r} must be 'sim' or 'module:Class' (e.g. my_robot:UR10Pusher)")
    if not all(part.isidentifier() for part in module_name.split(".")) or not cls_name.isidentifier():
        raise ConfigError(f"--executor {spec!r}: {module_name!r}:{cls_name!r} is not a module and class name "
                          "(absolute, dotted: my_robot:Pusher, lab.robots:Pusher)")
    module = _import(spec, module_name)
    cls = getattr(module, cls_name, None)
    if cls is None or not inspect.isclass(cls):
        raise ConfigError(f"--executor {spec!r}: {module_name!r} has no class {cls_name!r}")
    if not callable(getattr(cls, "push", None)):
        raise ConfigError(f"--executor {spec!r}: {cls_name} has no push(command) method")
    try:
        return cls(**options)
    except (Exception, SystemExit) as e:  # noqa: BLE001 - the user's constructor: any failure is theirs to fix
        raise ConfigError(f"--executor {spec!r}: {cls_name}(**{options}) raised {describe(e)}") from None


def _import(spec: str, module_name: str) -> ModuleType:
    """The user's module, from the folder the server was started in if it is there, else as
    installed. The folder is never put first on sys.path: a stray `uvicorn.py` beside the user's
    file must not replace the server's own. It is appended (after everything installed), so the
    module's own imports of files beside it still work."""
    top = module_name.split(".")[0]
    here = os.getcwd()
    found = importlib.machinery.PathFinder.find_spec(top, [here])
    try:
        if found is not None and found.loader is not None:
            loaded = sys.modules.get(top)
            if loaded is not None and getattr(loaded, "__file__", None) != found.origin:
                raise ConfigError(f"--executor {spec!r}: {found.origin} has the name of a module the server itself "
                                  f"uses ({top!r}); rename the file")
            if loaded is None:
                module = importlib.util.module_from_spec(found)
                sys.modules[top] = module
                try:
                    found.loader.exec_module(module)
                except BaseException:
                    del sys.modules[top]
                    raise
        if here not in sys.path:
            sys.path.append(here)
        return importlib.import_module(module_name)
    except ConfigError:
        raise
    except ModuleNotFoundError as e:
        if e.name and (module_name == e.name or module_name.startswith(e.name + ".")):
            raise ConfigError(f"--executor {spec!r}: cannot import {module_name!r}: no module {e.name!r} in {here} "
                              "nor installed") from None
        raise ConfigError(f"--executor {spec!r}: importing {module_name!r} raised {describe(e)}") from None
    except SyntaxError as e:
        raise ConfigError(f"--executor {spec!r}: {e.filename}, line {e.lineno}: SyntaxError: {e.msg}") from None
    except (Exception, SystemExit) as e:  # noqa: BLE001 - the user's module: any failure is theirs to fix
        raise ConfigError(f"--executor {spec!r}: importing {module_name!r} raised {describe(e)}") from None


def describe(e: BaseException) -> str:
    """`Type: message`, or the type alone when the message is empty (`MemoryError`, not `MemoryError: `)."""
    return f"{type(e).__name__}: {e}" if str(e) else type(e).__name__


def can_reset(executor: Any) -> bool:
    return callable(getattr(executor, "reset", None))
