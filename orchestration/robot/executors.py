"""Executors: what actually pushes the object behind a robot server.

An executor is any class with one method, `push(command: PushCommand)`, that executes one push on
the object as it lies now and returns the poses measured before and after
(`components.labeller_protocol.Measurement`, or a `(start, end)` pair of (x, y, θ)). It may raise
`PushFailed(reason)` (the push could not be done or measured) or `TryAgain` (not ready yet,
nothing moved). An optional `reset(pose)` puts the object at `pose` (None: its home) and returns
the pose measured there. `activepusher robot serve --executor module:Class` loads one with
`Class(**options)`; `--executor sim` is `SimExecutor`, the project's MuJoCo simulator.
"""

from __future__ import annotations

import importlib
import inspect
import os
import sys
import time
from typing import Any

import numpy as np

from components.config import ConfigError, validate
from components.labeller_protocol import OK, Measurement, Pose, PushCommand
from components.objects import load_object
from components.outcomes import Status
from components.simulation.config import SimConfig

SIM = "sim"
HOME = np.zeros(3)  # the sim's home pose: the table's centre, unrotated


class SimExecutor:
    """The MuJoCo simulator of `learning.labels=simulator` (`SimulatorActor`, one per server),
    standing in for a robot.

    A push runs from its order's start hint when there is one — the pose the dataset recorded for
    it, exactly as live simulator labels replay a pool push — else from where the last push left
    the object (at home after a push that did not end on the table top). `pace` seconds of wall
    time per push make it as slow as a robot, for demonstrations and for tests that stop it
    mid-round."""

    def __init__(self, object: str, simulation: dict[str, Any] | None = None, pace: float = 0.0) -> None:  # noqa: A002
        from orchestration.execution.actors import SimulatorActor

        self.object = load_object(object)
        self.sim_config = validate(SimConfig, simulation or {}, source="simulation settings")
        self.actor = SimulatorActor(self.object.model_dump(mode="json"), None, None,
                                    self.sim_config.model_dump(mode="json"))
        self.pace = float(pace)
        self.pose = HOME.copy()

    def push(self, command: PushCommand) -> Measurement:
        start = command.start_hint.array() if command.start_hint is not None else self.pose
        t0 = time.monotonic()
        r = self.actor.sim.push(start, command.u())
        ok = r.status == Status.OK
        self.pose = r.end_pose.copy() if r.status == Status.OK or r.status == Status.NOT_SETTLED else HOME.copy()
        if self.pace > 0:
            time.sleep(max(0.0, self.pace - (time.monotonic() - t0)))
        end = Pose.of(r.end_pose) if np.isfinite(r.end_pose).all() else None
        return Measurement(start=Pose.of(r.start_pose), end=end, status=OK if ok else str(r.status),
                           reason="" if ok else f"the simulator measured {r.status}")

    def reset(self, pose: Pose | None) -> Pose:
        target = HOME.copy() if pose is None else pose.array()
        self.actor.sim.check_start_pose(target)  # StartPoseError (a UserError) for a pose off the table
        self.pose = target
        return Pose.of(target)


def load_executor(spec: str, options: dict[str, Any], object_name: str | None) -> Any:
    """The executor `spec` names ('sim' or 'module:Class'), built with `options`; ConfigError
    (one line) for anything that cannot be one."""
    if spec == SIM:
        if not object_name:
            raise ConfigError("--executor sim needs --object NAME (the object the simulator pushes)")
        unknown = set(options) - {"pace", "simulation"}
        if unknown:
            raise ConfigError(f"--executor sim takes the options pace=SECONDS and simulation.KEY=VALUE; "
                              f"got {', '.join(sorted(unknown))}")
        return SimExecutor(object_name, options.get("simulation"), float(options.get("pace", 0.0)))
    module_name, sep, cls_name = spec.partition(":")
    if not sep or not module_name or not cls_name:
        raise ConfigError(f"--executor {spec!r} must be 'sim' or 'module:Class' (e.g. my_robot:UR10Pusher)")
    if os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())  # a module beside where the server is started
    try:
        module = importlib.import_module(module_name)
    except ImportError as e:
        raise ConfigError(f"--executor {spec!r}: cannot import {module_name!r}: {e}") from None
    cls = getattr(module, cls_name, None)
    if cls is None or not inspect.isclass(cls):
        raise ConfigError(f"--executor {spec!r}: {module_name!r} has no class {cls_name!r}")
    if not callable(getattr(cls, "push", None)):
        raise ConfigError(f"--executor {spec!r}: {cls_name} has no push(command) method")
    try:
        return cls(**options)
    except TypeError as e:
        raise ConfigError(f"--executor {spec!r}: {cls_name}(**{options}) failed: {e}") from None


def can_reset(executor: Any) -> bool:
    return callable(getattr(executor, "reset", None))
