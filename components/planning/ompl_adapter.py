"""The one module that talks to OMPL. Everything else in the project sees plain Python
callables and numpy arrays, so a later OMPL (2.x with SST bindings) replaces only this file.

Why the details below:
- The OMPL 1.7.0 wheel ctypes-loads a second copy of libompl from `ompl.util`, and the two
  copies double-free at interpreter exit (every process exits with SIGSEGV). Replacing
  `ompl.dll_loader` with a no-op before the submodules are imported avoids it; the extension
  modules already find their bundled library (see shared/notes/dependencies.md).
- OMPL's global RNG can be seeded only before its first use, so a per-problem seed cannot go
  through `ou.RNG.setSeed`. Instead every random choice the search makes — state samples,
  goal-biased samples and controls — comes from Python callables driven by a per-problem
  numpy generator, and OMPL's own goal bias is set to 0 (the caller's state sampler applies
  the goal bias). With one push per edge (control duration 1) nothing else in SST is random.
- SST ignores "stop at the first exact solution"; a cost threshold no path can miss
  (first-solution mode) or none can meet (anytime mode) decides when it stops.
- The planning horizon: SST propagates only from states already in its tree, and a propagated
  state is copied into the tree value for value, so a node's depth (pushes from the start) is
  kept by its pose; a propagation from a node at the horizon returns an invalid state, so SST
  discards it and no path grows longer than the horizon.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import ompl

ompl.dll_loader = lambda *args, **kwargs: None  # see module docstring: keep one libompl

from ompl import base as ob  # noqa: E402
from ompl import control as oc  # noqa: E402
from ompl import util as ou  # noqa: E402

ou.RNG.setSeed(12345)  # before any OMPL object draws numbers; the search itself is seeded per problem
ou.setLogLevel(ou.LOG_ERROR)

Pose = tuple[float, float, float]
CONTROL_DIM = 4  # side (continuous), offset, distance, and the index of the push in the caller's cache
_INVALID = float("nan")  # x of a propagated state whose motion was found invalid on the way


@dataclass(frozen=True)
class SSTParams:
    """SST settings and when to stop; no defaults here: the task's PlannerConfig owns them."""

    selection_radius: float
    pruning_radius: float
    time_limit: float
    first_solution: bool
    rotation_weight: float  # weight of the SO(2) part in OMPL's SE(2) metric
    horizon: int | None  # no tree node is extended deeper than this many pushes (None: unbounded)


@dataclass(frozen=True)
class SSTProblem:
    """A planning problem as plain callables.

    `propagate(pose, index)` returns the pose reached by the cached push `index` from `pose`,
    or None when the motion on the way is invalid (the end pose itself is checked by
    `is_valid`). `sample_control()` returns (side in [0, 4), offset, distance, index).
    `sample_state()` returns a pose to steer toward (goal bias included by the caller).
    `goal_distance(pose)` is 0 exactly on the goal and positive elsewhere.
    """

    bounds_xy: tuple[tuple[float, float], tuple[float, float]]
    control_bounds: tuple[tuple[float, float], tuple[float, float], tuple[float, float]]
    start: Pose
    is_valid: Callable[[Pose], bool]
    propagate: Callable[[Pose, int], Pose | None]
    sample_control: Callable[[], tuple[float, float, float, int]]
    sample_state: Callable[[], Pose]
    goal_distance: Callable[[Pose], float]


@dataclass
class SSTResult:
    """What came out: `exact` only when the path ends in the goal."""

    status: str  # OMPL's status string, e.g. 'Exact solution', 'Approximate solution', 'Timeout'
    exact: bool
    states: list[Pose] = field(default_factory=list)
    control_indices: list[int] = field(default_factory=list)
    solve_time: float = 0.0
    propagations: int = 0


class _SE2State(Protocol):
    """The part of an OMPL SE(2) state (its Python binding) the adapter reads and writes."""

    def getX(self) -> float: ...  # noqa: N802 (OMPL's names)
    def getY(self) -> float: ...  # noqa: N802
    def getYaw(self) -> float: ...  # noqa: N802
    def setX(self, x: float) -> None: ...  # noqa: N802
    def setY(self, y: float) -> None: ...  # noqa: N802
    def setYaw(self, yaw: float) -> None: ...  # noqa: N802


class _Control(Protocol):
    """An OMPL real-vector control: its values by index."""

    def __getitem__(self, i: int) -> float: ...
    def __setitem__(self, i: int, value: float) -> None: ...


def _pose(s: _SE2State) -> Pose:
    return (s.getX(), s.getY(), s.getYaw())


def _set_pose(s: _SE2State, pose: Pose) -> None:
    s.setX(pose[0])
    s.setY(pose[1])
    s.setYaw(pose[2])


def _bounds(limits: list[tuple[float, float]]) -> ob.RealVectorBounds:
    bounds = ob.RealVectorBounds(len(limits))
    for i, (lo, hi) in enumerate(limits):
        bounds.setLow(i, lo)
        bounds.setHigh(i, hi)
    return bounds


class _StateSampler(ob.StateSampler):
    """Every state SST samples is the problem's `sample_state()`: the per-problem RNG, goal bias included."""

    def __init__(self, space: ob.StateSpace, sample_state: Callable[[], Pose]) -> None:
        super().__init__(space)
        self._sample_state = sample_state

    def sampleUniform(self, s: _SE2State) -> None:  # noqa: N802 (OMPL's names)
        _set_pose(s, self._sample_state())

    def sampleUniformNear(self, s: _SE2State, near: _SE2State, distance: float) -> None:  # noqa: N802
        self.sampleUniform(s)

    def sampleGaussian(self, s: _SE2State, mean: _SE2State, stddev: float) -> None:  # noqa: N802
        self.sampleUniform(s)


class _ControlSampler(oc.ControlSampler):
    """Every control SST samples is the problem's `sample_control()`, its cache index the last value."""

    def __init__(self, space: oc.ControlSpace, sample_control: Callable[[], tuple[float, float, float, int]]) -> None:
        super().__init__(space)
        self._sample_control = sample_control

    def sample(self, c: _Control) -> None:
        side, offset, distance, index = self._sample_control()
        c[0] = side
        c[1] = offset
        c[2] = distance
        c[3] = float(index)


class _Goal(ob.GoalRegion):
    """The problem's goal test as OMPL's goal region: distance 0 exactly on the goal."""

    def __init__(self, si: oc.SpaceInformation, goal_distance: Callable[[Pose], float]) -> None:
        super().__init__(si)
        self.setThreshold(1e-12)
        self._goal_distance = goal_distance

    def distanceGoal(self, s: _SE2State) -> float:  # noqa: N802
        x = s.getX()
        return math.inf if x != x else float(self._goal_distance((x, s.getY(), s.getYaw())))


class _Propagation:
    """SST's state propagator over `problem.propagate`: counts its calls and keeps each tree
    state's depth, so no node is extended past the horizon (see the module docstring)."""

    def __init__(self, problem: SSTProblem, horizon: int | None) -> None:
        self.calls = 0
        self._propagate, self._horizon = problem.propagate, horizon
        self._depth: dict[Pose, int] = {problem.start: 0}  # pushes from the start, per tree state

    def __call__(self, start: _SE2State, control: _Control, duration: float, result: _SE2State) -> None:
        self.calls += 1
        here, horizon = _pose(start), self._horizon
        if horizon is None:
            end = self._propagate(here, int(control[3]))
        else:
            depth = self._depth
            d = depth.get(here, 0) + 1
            end = self._propagate(here, int(control[3])) if d <= horizon else None
            if end is not None and d < depth.get(end, d + 1):
                depth[end] = d
        _set_pose(result, (_INVALID, 0.0, 0.0) if end is None else end)


def _spaces(problem: SSTProblem, params: SSTParams,
            keep: list[object]) -> tuple[ob.SE2StateSpace, oc.RealVectorControlSpace]:
    """The SE(2) state space and the push control space, sampling through the problem's callables.
    OMPL holds raw pointers to the Python samplers: `keep` holds them alive for the search."""
    space = ob.SE2StateSpace()
    space.setSubspaceWeight(1, params.rotation_weight)
    space.setBounds(_bounds(list(problem.bounds_xy)))

    def state_sampler(sp: ob.StateSpace) -> _StateSampler:
        keep.append(sampler := _StateSampler(sp, problem.sample_state))
        return sampler

    space.setStateSamplerAllocator(ob.StateSamplerAllocator(state_sampler))
    cspace = oc.RealVectorControlSpace(space, CONTROL_DIM)
    cspace.setBounds(_bounds([*problem.control_bounds, (0.0, 2.0**52)]))

    def control_sampler(cs: oc.ControlSpace) -> _ControlSampler:
        keep.append(sampler := _ControlSampler(cs, problem.sample_control))
        return sampler

    cspace.setControlSamplerAllocator(oc.ControlSamplerAllocator(control_sampler))
    return space, cspace


def _setup(problem: SSTProblem, params: SSTParams, propagation: _Propagation, keep: list[object]) -> oc.SimpleSetup:
    """SST on `problem`, set up and ready to solve; the objects OMPL refers to are kept in `keep`."""
    space, cspace = _spaces(problem, params, keep)
    ss = oc.SimpleSetup(cspace)
    is_valid = problem.is_valid

    def valid(s: _SE2State) -> bool:
        x = s.getX()
        return x == x and is_valid((x, s.getY(), s.getYaw()))

    ss.setStateValidityChecker(ob.StateValidityCheckerFn(valid))
    ss.setStatePropagator(oc.StatePropagatorFn(propagation))
    si = ss.getSpaceInformation()
    si.setPropagationStepSize(1.0)
    si.setMinMaxControlDuration(1, 1)  # one push per tree edge
    goal = _Goal(si, problem.goal_distance)
    start = ob.State(space)
    _set_pose(start(), problem.start)
    ss.setStartState(start)  # start and goal before setup(): setup() without them can crash
    ss.setGoal(goal)
    objective = ob.PathLengthOptimizationObjective(si)
    objective.setCostThreshold(ob.Cost(math.inf if params.first_solution else 0.0))
    ss.setOptimizationObjective(objective)
    planner = oc.SST(si)
    planner.setSelectionRadius(params.selection_radius)
    planner.setPruningRadius(params.pruning_radius)
    planner.setGoalBias(0.0)  # applied by problem.sample_state, from the per-problem RNG
    ss.setPlanner(planner)
    ss.setup()
    keep.extend([space, cspace, si, goal, start, objective, planner])
    return ss


def solve_sst(problem: SSTProblem, params: SSTParams) -> SSTResult:
    """Run SST once on `problem` within `params.time_limit` seconds; never retries."""
    keep: list[object] = []
    propagation = _Propagation(problem, params.horizon)
    ss = _setup(problem, params, propagation, keep)
    t0 = time.perf_counter()
    status = ss.solve(params.time_limit)
    elapsed = time.perf_counter() - t0
    result = SSTResult(status=status.asString(), exact=False, solve_time=elapsed, propagations=propagation.calls)
    pdef = ss.getProblemDefinition()
    if pdef.hasSolution():
        result.exact = bool(pdef.hasExactSolution())
        path = ss.getSolutionPath()
        result.states = [_pose(path.getState(i)) for i in range(path.getStateCount())]
        result.control_indices = [int(path.getControl(i)[3]) for i in range(path.getControlCount())]
    return result
