"""Simulation settings: physics options, the pusher's servo, the push episode's phases and the
thresholds that classify its outcome. No MuJoCo import here, so configs can be validated and
logged without building a scene."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from components.config import StrictModel
from components.push import PUSH_DURATION

Positive = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


class SimConfig(StrictModel):
    """Everything numeric about a simulated push. Durations are converted to integer step
    counts (`steps(...)`), never handled with float `//` and `%`."""

    # the authors' scene steps at 0.005 s; against 0.002 s on the same 1,000 pushes of each object
    # the effects differ by 0.0018-0.0066 SE(2) on average (no status changed), 4.5-9x below the
    # best learned models' final test error (docs/reproduction/timestep.md), at ~1.9x the pushes/s
    timestep: Annotated[float, Field(gt=0, le=0.01)] = 0.005
    integrator: Literal["implicitfast", "implicit", "Euler", "RK4"] = "implicitfast"
    cone: Literal["elliptic", "pyramidal"] = "elliptic"  # pyramidal over-rotates (~75% on one push)
    solver_iterations: Annotated[int, Field(ge=1)] = 50
    # pusher rod: a vertical capsule on x/y slide joints with stiff position servos
    pusher_radius: Positive = 0.01
    pusher_bottom: Positive = 0.012  # z of the lower end's centre: the rod never touches the table
    pusher_top: Positive = 0.15
    pusher_mass: Positive = 1.0
    pusher_kp: Positive = 2e4
    pusher_kv: Positive = 400.0
    # episode phases
    clearance: Positive = 0.02  # gap between the rod and the face before the approach (m)
    approach_gap: NonNeg = 0.001  # the approach stops this far short of the face (m)
    approach_time: Positive = 0.3
    push_time: Positive = PUSH_DURATION  # τ
    retreat_distance: Positive = 0.02
    retreat_time: Positive = 0.2
    # settling: at rest when every step of a window is below both speed thresholds
    settle_window: Positive = 0.05
    settle_max_time: Positive = 2.0
    settle_linear_speed: Positive = 2e-3  # m/s
    settle_angular_speed: Positive = 2e-2  # rad/s
    # outcome classification
    tip_angle: Annotated[float, Field(gt=0, lt=3.1416)] = 0.35  # rad of roll/pitch: 'tipped'
    max_penetration: Positive = 0.005  # m of interpenetration: 'unstable'
    max_speed: Positive = 5.0  # m/s of the object: 'unstable'
    fall_drop: Positive = 0.02  # m below its resting height: 'fell_off'
    path_every: Annotated[int, Field(ge=1)] = 10  # keep every k-th step of the pusher/object paths

    @model_validator(mode="after")
    def _durations_fit_timestep(self) -> SimConfig:
        for name in ("approach_time", "push_time", "retreat_time", "settle_window", "settle_max_time"):
            if getattr(self, name) < self.timestep:
                raise ValueError(f"{name} = {getattr(self, name)} s is shorter than one timestep ({self.timestep} s)")
        if self.settle_max_time < self.settle_window:
            raise ValueError("settle_max_time must be at least settle_window")
        if self.pusher_top <= self.pusher_bottom:
            raise ValueError("pusher_top must be above pusher_bottom")
        return self

    def steps(self, duration: float) -> int:
        """A duration as a whole number of steps (rounded; at least one)."""
        return max(1, int(round(duration / self.timestep)))

    @property
    def episode_steps(self) -> int:
        """Steps of the fixed part of an episode: approach, push and retreat."""
        return self.steps(self.approach_time) + self.steps(self.push_time) + self.steps(self.retreat_time)
