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


def _pose(s: ob.State) -> Pose:
    return (s.getX(), s.getY(), s.getYaw())


def solve_sst(problem: SSTProblem, params: SSTParams) -> SSTResult:
    """Run SST once on `problem` within `params.time_limit` seconds; never retries."""
    space = ob.SE2StateSpace()
    space.setSubspaceWeight(1, params.rotation_weight)
    bounds = ob.RealVectorBounds(2)
    for i, (lo, hi) in enumerate(problem.bounds_xy):
        bounds.setLow(i, lo)
        bounds.setHigh(i, hi)
    space.setBounds(bounds)

    class _StateSampler(ob.StateSampler):
        def sampleUniform(self, s):  # noqa: N802 (OMPL's names)
            x, y, yaw = problem.sample_state()
            s.setX(x)
            s.setY(y)
            s.setYaw(yaw)

        def sampleUniformNear(self, s, near, distance):  # noqa: N802
            self.sampleUniform(s)

        def sampleGaussian(self, s, mean, stddev):  # noqa: N802
            self.sampleUniform(s)

    keep: list = []  # OMPL holds raw pointers to the Python samplers: keep them alive

    def _alloc_state_sampler(sp):
        sampler = _StateSampler(sp)
        keep.append(sampler)
        return sampler

    space.setStateSamplerAllocator(ob.StateSamplerAllocator(_alloc_state_sampler))

    cspace = oc.RealVectorControlSpace(space, CONTROL_DIM)
    cbounds = ob.RealVectorBounds(CONTROL_DIM)
    for i, (lo, hi) in enumerate([*problem.control_bounds, (0.0, 2.0**52)]):
        cbounds.setLow(i, lo)
        cbounds.setHigh(i, hi)
    cspace.setBounds(cbounds)

    class _ControlSampler(oc.ControlSampler):
        def sample(self, c):
            side, offset, distance, index = problem.sample_control()
            c[0] = side
            c[1] = offset
            c[2] = distance
            c[3] = float(index)

    def _alloc_control_sampler(cs):
        sampler = _ControlSampler(cs)
        keep.append(sampler)
        return sampler

    cspace.setControlSamplerAllocator(oc.ControlSamplerAllocator(_alloc_control_sampler))

    ss = oc.SimpleSetup(cspace)
    counter = [0]
    horizon = params.horizon
    depth: dict[Pose, int] = {problem.start: 0}  # pushes from the start, per tree state (see the docstring)

    def _valid(s) -> bool:
        x = s.getX()
        return x == x and problem.is_valid((x, s.getY(), s.getYaw()))

    def _propagate(start, control, duration, result) -> None:
        counter[0] += 1
        here = _pose(start)
        if horizon is None:
            end = problem.propagate(here, int(control[3]))
        else:
            d = depth.get(here, 0) + 1
            end = problem.propagate(here, int(control[3])) if d <= horizon else None
            if end is not None and d < depth.get(end, d + 1):
                depth[end] = d
        if end is None:
            result.setX(_INVALID)
            result.setY(0.0)
            result.setYaw(0.0)
        else:
            result.setX(end[0])
            result.setY(end[1])
            result.setYaw(end[2])

    ss.setStateValidityChecker(ob.StateValidityCheckerFn(_valid))
    ss.setStatePropagator(oc.StatePropagatorFn(_propagate))
    si = ss.getSpaceInformation()
    si.setPropagationStepSize(1.0)
    si.setMinMaxControlDuration(1, 1)  # one push per tree edge

    class _Goal(ob.GoalRegion):
        def __init__(self, si_):
            super().__init__(si_)
            self.setThreshold(1e-12)

        def distanceGoal(self, s):  # noqa: N802
            x = s.getX()
            return math.inf if x != x else float(problem.goal_distance((x, s.getY(), s.getYaw())))

    goal = _Goal(si)
    start = ob.State(space)
    start().setX(problem.start[0])
    start().setY(problem.start[1])
    start().setYaw(problem.start[2])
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

    t0 = time.perf_counter()
    status = ss.solve(params.time_limit)
    elapsed = time.perf_counter() - t0
    result = SSTResult(status=status.asString(), exact=False, solve_time=elapsed, propagations=counter[0])
    pdef = ss.getProblemDefinition()
    if pdef.hasSolution():
        result.exact = bool(pdef.hasExactSolution())
        path = ss.getSolutionPath()
        result.states = [_pose(path.getState(i)) for i in range(path.getStateCount())]
        result.control_indices = [int(path.getControl(i)[3]) for i in range(path.getControlCount())]
    return result
