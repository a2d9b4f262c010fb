"""Control sampling for SST: pushes are drawn in large batches, their effects predicted (and
for `active`, the candidates' posterior variances computed) in one model call per batch, and
each drawn push carries a cache index, so the propagator looks its motion up instead of
calling the network.

`uniform`: pushes uniform over the bounds (side continuous in [0, 4), floored).
`active`: each push is the lowest-variance of `candidates` uniform ones (the paper's b = 5).
Either can draw from a predefined list of pushes (e.g. a dataset's pool) instead.
Batches start small and double up to `batch_size`, so a 1 s replan does not wait on a full
batch while long runs still amortize the model calls. An active batch costs b posterior
variances per push, so it starts smaller (`FIRST_ACTIVE_BATCH` pushes): easy problems are solved
within the first few dozen propagations, and the first solution should not wait on thousands of
candidates' variances. Active batches also stop doubling at `ACTIVE_MAX_BATCH` pushes: the
pushes of the last batch that the planner does not use before its deadline are wasted, and with
doubling that was up to half of all candidates' variances (a 1 s anytime plan of ~4,100
propagations drew a batch of 4,096 pushes to use one); at 1,024 pushes a call's fixed cost is
~10% of its work. Candidates are ranked with the predictor's `rank_variance` (float32: the
order of b candidates, not the variance itself, is what matters here), each group's lowest and
its effect in one pass (`Predictor.lowest_variance`).
"""

from __future__ import annotations

import time
from typing import Literal, get_args

import numpy as np

from components import push as push_mod
from components.planning import geometry as geo
from components.planning.predictors import Predictor
from components.planning.tasks import PlannerConfig

Sampler = Literal["uniform", "active"]  # how SST draws pushes (not an acquisition strategy)
SAMPLERS: tuple[Sampler, ...] = get_args(Sampler)
FIRST_BATCH = 1000
FIRST_ACTIVE_BATCH = 64
ACTIVE_MAX_BATCH = 1024  # pushes (5,120 candidates at b = 5): see the module docstring


class ControlCache:
    """Drawn pushes, their predicted effects and the relative poses along their motion.

    Its batch size, candidates per active push, motion checks and push bounds are the planner
    config's (`settings`; None: its defaults), so they have one default, the config's."""

    def __init__(
        self,
        predictor: Predictor,
        rng: np.random.Generator,
        strategy: Sampler = "uniform",
        settings: PlannerConfig | None = None,
        controls: np.ndarray | None = None,
        size_xy: geo.XY | None = None,
        rod: tuple[float, float] | None = None,
    ) -> None:
        if strategy not in SAMPLERS:
            raise ValueError(f"unknown sampler {strategy!r}; choose one of {', '.join(SAMPLERS)}")
        if strategy == "active" and not predictor.has_variance:
            predictor.variance(np.zeros((0, 3)))  # raises the clear PlanningModelError
        s = settings if settings is not None else PlannerConfig()
        self.predictor, self.rng, self.strategy = predictor, rng, strategy
        self.batch_size, self.candidates, self.motion_checks = s.batch_size, s.candidates, s.motion_checks
        self.bounds = s.push_bounds
        if rod is not None and size_xy is None:
            raise ValueError("the pusher rod's path needs the object's size_xy")
        self.size_xy, self.rod = size_xy, rod  # rod: (radius, clearance of its approach start)
        self._rod = np.zeros((0, self.motion_checks + 2, 2))
        self.controls = None if controls is None else push_mod.validate(controls, self.bounds)
        self._control_var: np.ndarray | None = None
        self._pushes = np.zeros((0, 3))  # canonical pushes handed out by index
        self._sides = np.zeros(0)  # their continuous side in [0, 4)
        self._effects = np.zeros((0, 3))
        self._motion = np.zeros((0, self.motion_checks, 3))  # per index: K relative poses (x, y, θ)
        # the same as plain Python values, for the planner's per-propagation calls (numpy's
        # scalar indexing and `tolist` per call cost more than the arithmetic they feed)
        self._controls: list[tuple[float, float, float, int]] = []
        self._motion_lists: list[list[list[float]]] = []
        self._rod_lists: list[list[list[float]]] = []
        self._next = 0  # index of the next push to hand out
        self.model_time = 0.0  # seconds spent in model calls (effects and variance)

    # --- filling ----------------------------------------------------------------------------
    def _uniform(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        side = self.rng.uniform(0.0, push_mod.N_SIDES, n)
        side = np.minimum(side, np.nextafter(push_mod.N_SIDES, 0))
        off = self.rng.uniform(-self.bounds.offset_max, self.bounds.offset_max, n)
        dist = self.rng.uniform(0.0, self.bounds.distance_max, n)
        cont = np.stack([side, off, dist], axis=1)
        return push_mod.from_continuous(cont), side

    def _draw_batch(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """n pushes, their continuous sides and, where the draw already predicted them, effects."""
        b = self.candidates if self.strategy == "active" else 1
        if self.controls is not None:
            rows = self.rng.integers(0, len(self.controls), n * b)
            if b > 1:
                if self._control_var is None:
                    t0 = time.perf_counter()
                    self._control_var = self.predictor.rank_variance(self.controls)
                    self.model_time += time.perf_counter() - t0
                pick = self._control_var[rows].reshape(n, b).argmin(axis=1)
                rows = rows.reshape(n, b)[np.arange(n), pick]
            pushes = self.controls[rows]
            return pushes, pushes[:, 0] + self.rng.uniform(0.0, 1.0, n) * 0.999, None
        pushes, side = self._uniform(n * b)
        if b > 1:  # the predictor's one pass: lowest variance of each b and its effect
            t0 = time.perf_counter()
            rows, effects = self.predictor.lowest_variance(pushes, b)
            self.model_time += time.perf_counter() - t0
            return pushes[rows], side[rows], effects
        return pushes, side, None

    def _refill(self) -> None:
        size = len(self._sides)
        active = self.strategy == "active" and self.controls is None
        first = FIRST_ACTIVE_BATCH if active else FIRST_BATCH
        n = min(self.batch_size, ACTIVE_MAX_BATCH if active else self.batch_size, max(first, size))
        pushes, side, effects = self._draw_batch(n)
        if effects is None:
            t0 = time.perf_counter()
            effects = self.predictor.effects(pushes)
            self.model_time += time.perf_counter() - t0
        self._pushes = np.concatenate([self._pushes, pushes])
        self._sides = np.concatenate([self._sides, side])
        self._effects = np.concatenate([self._effects, effects])
        motion = geo.motion_steps(effects, self.motion_checks)
        self._motion = np.concatenate([self._motion, motion])
        start = len(self._controls)
        self._controls.extend(zip(side.tolist(), pushes[:, 1].tolist(), pushes[:, 2].tolist(),
                                  range(start, start + len(pushes))))
        self._motion_lists.extend(motion.tolist())
        if self.rod is not None:
            rod = self._rod_points(pushes, motion)
            self._rod = np.concatenate([self._rod, rod])
            self._rod_lists.extend(rod.tolist())

    def _rod_points(self, pushes: np.ndarray, motion: np.ndarray) -> np.ndarray:
        """Rod centres (N, K + 2, 2) in the push's start frame: where its approach starts
        (`clearance` off the face), at contact, then riding the contact point as the object
        moves (sticking contact, the model's assumption) at each checked step."""
        assert self.rod is not None  # called only with a rod
        radius, clearance = self.rod
        side = pushes[:, 0]
        normal = np.stack([np.cos(side * np.pi / 2), np.sin(side * np.pi / 2)], axis=1)
        contact = push_mod.contact_point(pushes, self.size_xy)
        at_face = contact + normal * radius
        approach = contact + normal * (radius + clearance)
        c, s = np.cos(motion[..., 2]), np.sin(motion[..., 2])  # (N, K)
        px, py = at_face[:, None, 0], at_face[:, None, 1]
        riding = np.stack([motion[..., 0] + c * px - s * py, motion[..., 1] + s * px + c * py], axis=-1)
        return np.concatenate([approach[:, None], at_face[:, None], riding], axis=1)

    # --- use --------------------------------------------------------------------------------
    def draw(self) -> tuple[float, float, float, int]:
        """The next push as a planner control (side continuous, offset, distance, cache index)."""
        if self._next >= len(self._controls):
            self._refill()
        i = self._next
        self._next += 1
        return self._controls[i]

    def motion(self, index: int) -> list[list[float]]:
        """Relative poses (K × (x, y, θ)) along the push's predicted motion, the last its ΔT, as
        plain lists: the propagator's scalar arithmetic on them beats numpy for one push."""
        return self._motion_lists[index]

    def rod_path(self, index: int) -> list[list[float]]:
        """The rod centres along push `index` (start frame), as plain lists; needs `rod`."""
        return self._rod_lists[index]

    def push(self, index: int) -> np.ndarray:
        return self._pushes[index]

    def effect(self, index: int) -> np.ndarray:
        return self._effects[index]

    @property
    def drawn(self) -> int:
        return self._next

    def drawn_pushes(self) -> np.ndarray:
        """Canonical pushes handed out so far (n, 3), in order."""
        return self._pushes[: self._next]
