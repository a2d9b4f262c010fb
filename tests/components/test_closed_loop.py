"""The closed loop's two policies (one executor), the one validity rule a measured pose and a
replanning start share, the authors' small scoring settings, and starts that lie in the goal.
Deterministic worlds where the claim is about the loop (no MuJoCo, no timing); SST for the
claim that a start is planned from."""

import numpy as np
import pytest

from components.outcomes import Failure, PushResult, Status
from components.planning import geometry as geo
from components.planning import load_task
from components.planning.evaluation import ModelWorld, evaluate_problem, execute, plan_and_evaluate
from components.planning.planner import Plan, Planner
from components.planning.predictors import Predictor, physics_predictor

FIRST = ["planner.mode=first"]
# first-solution SST with a budget it never reaches is reproducible per seed, whatever the load
AUTHORS_LOOP = [*FIRST, "planner.closed_loop_policy=authors_once", "planner.time_limit=30", "planner.replan_time=30",
                "planner.plan_failures=resolve", "planner.resolve_attempts=5"]


class _Counting(Planner):
    """The real planner, counting its calls and where each started."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.starts: list[np.ndarray] = []

    def plan(self, start, *args, **kwargs):
        self.starts.append(np.asarray(start, dtype=np.float64))
        return super().plan(start, *args, **kwargs)


class _FallsOff:
    """Every push ends with the object off the table."""

    def push(self, pose, u):
        return PushResult(u=np.asarray(u), start_pose=np.asarray(pose), end_pose=np.array([5.0, 0.0, 0.0]),
                          delta=np.zeros(3), status=Status.FELL_OFF, hit_obstacle=False)


def _region(extra=()):
    """The region task under the authors' closed loop, planning to a looser target (the loop is
    under test, not SST's reach of the tight one)."""
    task = load_task("push_to_region", [*AUTHORS_LOOP, "target.half_size=[0.04,0.04]", "target.yaw_tolerance=3.1",
                                         *extra])
    return task, physics_predictor(task.size_xy)


def test_the_authors_closed_loop_replans_once_from_the_final_pose_of_a_valid_plan_short_of_the_goal():
    task, pred = _region()
    short = ModelWorld(task, Predictor(lambda u: 0.3 * pred.effects(u), name="short"))  # every plan ends short
    for i, start in enumerate(task.problems(2, 1)):
        planner = _Counting(task, pred)
        out = evaluate_problem(task, planner, short, start, seed=i, closed_loop=True)
        first, *rest = out.plans
        assert out.execution.reached_at is None or out.execution.reached_at > first.n_pushes  # short of it first
        assert out.record.replans == 1 and len(rest) == 1  # once, however short the replan ends
        # the whole first plan ran before the replan, which started where it left the object
        assert out.execution.n_pushes >= first.n_pushes
        after_first = out.execution.executed[first.n_pushes]
        assert np.allclose(rest[0].start, after_first) and np.allclose(planner.starts[-1], after_first)
        if rest[0].solved:  # the replan ran (to its end or the goal), an unsolved one did not
            assert first.n_pushes < out.record.pushes_used <= first.n_pushes + rest[0].n_pushes
        else:
            assert out.record.pushes_used == first.n_pushes and out.record.failure == Failure.PLAN_FAILED
        assert out.record.closed_loop_policy == ""  # filled by plan_and_evaluate, not here
    # the same world under ours replans after every push
    ours = load_task("push_to_region", FIRST)
    out = evaluate_problem(ours, Planner(ours, pred), short, task.problems(1, 1)[0], seed=0, closed_loop=True)
    assert out.record.replans >= out.record.pushes_used - 1 >= 1


def test_the_authors_closed_loop_never_replans_a_plan_that_reached_the_goal_or_ended_invalid():
    task, pred = _region()
    start = task.problems(1, 2)[0]
    exact = evaluate_problem(task, _Counting(task, pred), ModelWorld(task, pred), start, seed=0, closed_loop=True)
    assert exact.record.success and exact.record.replans == 0  # the model is the world: the plan reaches the goal
    planner = _Counting(task, pred)
    fell = evaluate_problem(task, planner, _FallsOff(), start, seed=0, closed_loop=True)
    assert fell.record.failure == Failure.FELL_OFF and fell.record.invalid
    assert fell.record.replans == 0 and fell.record.pushes_used == 1
    assert all(np.allclose(s, start) for s in planner.starts)  # no plan from anywhere else


def test_the_authors_preset_selects_their_closed_loop_and_records_name_the_policy():
    authors = load_task("push_to_region", ["planner.protocol=authors"]).cfg.planner
    assert (authors.closed_loop_policy, authors.replan_time, authors.replan_obstacle_margin,
            authors.plan_failures) == ("authors_once", 3.0, 0.0, "resolve")
    ours = load_task("push_to_region").cfg.planner
    assert (ours.closed_loop_policy, ours.replan_time, ours.max_pushes) == ("every_push", 1.0, 10)
    task = load_task("push_to_region", [*FIRST, "planner.time_limit=0.5"])
    closed = plan_and_evaluate(task, "physics", problems=1, seed=0, world="model", closed_loop=True,
                               repetition=3, model_seed=2, data_size=50, strategy="bait")
    opened = plan_and_evaluate(task, "physics", problems=1, seed=0, world="model")
    assert closed[0].closed_loop_policy == "every_push" and opened[0].closed_loop_policy == ""
    assert (closed[0].repetition, closed[0].model_seed, closed[0].data_size, closed[0].strategy) == (3, 2, 50, "bait")


@pytest.fixture(scope="module")
def edge():
    return load_task("push_to_edge", FIRST)


def _beside_obstacle(task, clearance):
    """A pose of the box `clearance` m from the first obstacle, its −x face towards it, yaw 0."""
    ox, oy, r = task.obstacles[0]
    return np.array([ox - r - clearance - task.size_xy[0] / 2, oy, 0.0])


@pytest.mark.parametrize("pose", ["near_obstacle", "over_goal_edge", "over_side_edge"])
def test_a_pose_execution_accepts_is_a_replanning_start_sst_plans_from(edge, pose):
    hx, hy = edge.table_half
    start = {"near_obstacle": _beside_obstacle(edge, 0.004),  # inside the planner's 0.01 m margin
             "over_goal_edge": np.array([hx - edge.size_xy[0] / 2 + 0.03, 0.25, 0.0]),  # 3 cm over +x
             "over_side_edge": np.array([0.3, -(hy - edge.size_xy[1] / 2) - 0.01, 0.0])}[pose]  # 1 cm over −y
    assert not edge.valid(start[None])[0] or pose == "over_goal_edge"  # the planner's margins refuse it
    assert edge.refusal(start) == Failure.NONE  # execution accepts it
    edge.check_start(start)
    plan = Planner(edge, physics_predictor(edge.size_xy)).plan(start, seed=0, time_limit=1.0)
    # SST took it as a start (with the task's margins unrelaxed, OMPL answers 'Invalid start')
    assert plan.extra["ompl_status"] != "Invalid start" and np.allclose(plan.states[0], start)


def test_a_pose_is_a_planning_start_exactly_when_execution_accepts_it(edge):
    """The one rule, both ways, on poses around the obstacles and the table's edges."""
    from components.planning.tasks import StartNotPlannableError

    rng = np.random.default_rng(0)
    hx, hy = edge.table_half
    poses = np.stack([rng.uniform(0.2, hx + 0.05, 3000), rng.uniform(-hy - 0.05, hy + 0.05, 3000),
                      rng.uniform(-np.pi, np.pi, 3000)], axis=1)
    poses[:1000, :2] = edge.obstacles[rng.integers(2, size=1000), :2] + rng.uniform(-0.16, 0.16, (1000, 2))
    kinds = set()
    for p in poses:
        why = edge.refusal(p)
        kinds.add(why)
        try:
            edge.check_start(p)
            planned = True
        except StartNotPlannableError:
            planned = False
        assert planned == (why == Failure.NONE), (p, why)
        if planned:  # and SST's validity checker takes it with the margins relaxed for it
            margin, inside = edge.planning_margins(p)
            is_valid, _ = geo.pose_checks(edge.size_xy, edge.table_half, edge.obstacles, margin, edge.goal, inside)
            assert is_valid(*p), p
    assert kinds == {Failure.NONE, Failure.FELL_OFF, Failure.HIT_OBSTACLE}


class _Steps:
    """Pushes move the object by a fixed step; one push (1-based) ends a scripted pose."""

    def __init__(self, step, to=None, at=1):
        self.step, self.to, self.at, self.n = np.asarray(step, dtype=np.float64), to, at, 0

    def push(self, pose, u):
        self.n += 1
        end = np.asarray(self.to, dtype=np.float64) if self.n == self.at and self.to is not None \
            else np.asarray(pose) + self.step
        return PushResult(u=np.asarray(u), start_pose=np.asarray(pose), end_pose=end, delta=np.zeros(3),
                          status=Status.OK, hit_obstacle=False)


def test_our_closed_loop_replans_from_a_pose_within_the_margin_of_an_obstacle(edge):
    """The push that left the box 4 mm from an obstacle was valid; the replan starts there
    instead of ending the problem as 'replan_start_invalid'."""
    near = _beside_obstacle(edge, 0.004)
    start = near - [0.1, 0.0, 0.0]
    planner = _Counting(edge, physics_predictor(edge.size_xy))
    out = evaluate_problem(edge, planner, _Steps([0.0, 0.0, 0.0], to=near), start, seed=0, closed_loop=True)
    assert out.record.failure != Failure.REPLAN_START_INVALID
    assert any(np.allclose(s, near) for s in planner.starts[1:]) and out.record.replans >= 1


def _line_plan(start, step, k):
    states = np.array([start + i * np.asarray(step) for i in range(k + 1)])
    return Plan(start=start, states=states, pushes=np.tile([0.0, 0.0, 0.1], (k, 1)), effects=np.tile(step, (k, 1)),
                solved=True, status="exact", goal_distance=0.0, planning_time=0.0, propagations=0, path_length=0.1 * k)


def test_the_authors_scoring_runs_the_whole_plan_past_the_goal_and_tracks_every_planned_push():
    start, step = np.array([-0.2, 0.0, 0.0]), np.array([0.1, 0.0, 0.0])  # enters the goal at the 2nd of 3 pushes
    ours = load_task("push_to_region")
    authors = load_task("push_to_region", ["planner.protocol=authors"])
    drift = np.array([0.1, 0.01, 0.0])
    a = execute(ours, _line_plan(start, step, 3), _Steps(drift))
    b = execute(authors, _line_plan(start, step, 3), _Steps(drift))
    assert (a.reached_at, a.n_pushes) == (2, 2) and (b.reached_at, b.n_pushes) == (2, 3)
    assert len(b.predicted) == 3  # the authors' tracking error averages over all 3 planned pushes


def test_the_authors_edge_success_needs_a_corner_0025_beyond_the_edge_ours_003():
    ours, authors = load_task("push_to_edge"), load_task("push_to_edge", ["planner.protocol=authors"])
    assert (ours.goal.overhang, authors.goal.overhang) == (0.03, 0.025)
    hx = ours.table_half[0]
    pose = np.array([hx - ours.size_xy[0] / 2 + 0.027, 0.0, 0.0])  # a corner 2.7 cm beyond the edge
    assert bool(authors.in_goal(pose)) and not bool(ours.in_goal(pose))


def test_a_start_in_the_goal_is_counted_as_such():
    task = load_task("push_to_region", ["planner.redraw_starts_in_goal=false", "planner.time_limit=0.5", *FIRST])
    starts = np.array([[0.01, -0.02, 1.0], [0.3, 0.1, 0.0]])
    recs = plan_and_evaluate(task, "physics", problems=starts, seed=0, world="model")
    assert [r.start_in_goal for r in recs] == [True, False]
    assert recs[0].success and recs[0].pushes_used == 0 and recs[0].planned_pushes == 0
    assert recs[1].pushes_used >= 1 or not recs[1].success
    drawn = load_task("push_to_region", ["planner.protocol=authors"]).problems(200, 0)  # the authors keep them
    task = load_task("push_to_region", ["planner.protocol=authors"])
    assert 0 < int(task.in_goal(drawn).sum()) < 40


def test_the_authors_closed_loop_succeeds_wherever_their_open_loop_does_problem_by_problem():
    """Its first plan is the open loop's (same seed; first-solution SST is reproducible), so closing
    the loop can only add successes: closed-loop success below open loop is impossible under it."""
    task, pred = _region()
    world = ModelWorld(task, Predictor(lambda u: 0.5 * pred.effects(u), name="half"))  # every plan ends short
    opened, closed = [], []
    for i, start in enumerate(task.problems(4, 5)):
        o = evaluate_problem(task, Planner(task, pred), world, start, seed=i)
        c = evaluate_problem(task, Planner(task, pred), world, start, seed=i, closed_loop=True)
        assert np.array_equal(o.plans[0].pushes, c.plans[0].pushes)
        np.testing.assert_allclose(c.execution.poses[: o.execution.n_pushes + 1], o.execution.poses)
        opened.append(o.record.success)
        closed.append(c.record.success)
    assert all(c >= o for o, c in zip(opened, closed)) and sum(closed) > sum(opened)
