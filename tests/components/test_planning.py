"""Planning: tasks and their checks, the geometry the planner judges poses by, the batched
control cache, SST on easy problems of both tasks, bounded failure, and active sampling."""

import math
import subprocess
import sys

import numpy as np
import pytest
import torch

from components import push as push_mod
from components import se2
from components.config import ConfigError
from components.physics import push_physics
from components.planning import geometry as geo
from components.planning import load_task
from components.planning.planner import Planner
from components.planning.predictors import PlanningModelError, Predictor, physics_predictor
from components.planning.sampling import ControlCache
from components.planning.tasks import PlannerConfig

FIRST = ["planner.mode=first"]  # stop at the first solution: the tests need plans, not refined ones


@pytest.fixture(scope="module")
def region():
    return load_task("push_to_region", FIRST)


@pytest.fixture(scope="module")
def edge():
    return load_task("push_to_edge", FIRST)


# --- tasks and bad input ----------------------------------------------------------------------


def test_tasks_load_with_the_papers_geometry(region, edge):
    assert region.cfg.object == "mustard_bottle" and region.cfg.goal.size == (0.1, 0.1)
    assert edge.cfg.object == "cracker_box" and len(edge.obstacles) == 2
    assert np.allclose(edge.obstacles[:, 2], 0.04) and edge.cfg.goal.overhang == 0.03


def test_tasks_plan_to_the_authors_targets_and_config_shows_target_and_goal(region, edge, capsys):
    from orchestration.cli.main import main

    assert region.target_box.half == (0.015, 0.015) and region.target_box.yaws == (0.0,)
    assert region.target_box.tolerance == pytest.approx(math.pi / 12)
    hx = edge.table_half[0]
    assert edge.target_box.centre == pytest.approx((hx - 0.04, 0.0)) and edge.target_box.half == (0.015, 0.3)
    assert edge.target_yaw([0.1, 0.0, 1.2]) == pytest.approx(math.pi / 2)
    assert edge.target_yaw([0.1, 0.0, -2.0]) == pytest.approx(-math.pi / 2)
    # at the target's centre the box's long side overhangs the edge by ≈ 0.067 m: inside the goal
    centre = np.array([hx - 0.04, 0.0, math.pi / 2])
    assert geo.overhang(centre, edge.size_xy, edge.table_half, "+x") == pytest.approx(0.067, abs=1e-3)
    assert edge.in_target(centre, centre) and edge.in_goal(centre)
    assert main(["config", "task", "push_to_edge"]) == 0
    shown = capsys.readouterr().out
    assert "goal:" in shown and "overhang: 0.03" in shown and "target:" in shown and "inset: 0.04" in shown


def test_unknown_task_lists_the_known_ones():
    with pytest.raises(ConfigError, match="known tasks: .*push_to_edge.*push_to_region"):
        load_task("push_to_moon")


def test_a_goal_that_cannot_be_met_on_this_table_is_rejected_at_load():
    with pytest.raises(ConfigError, match="cannot be met"):
        load_task("push_to_edge", ["allow_overhang=[]"])  # the goal needs the box over the edge
    with pytest.raises(ConfigError, match="cannot be met"):
        load_task("push_to_edge", ["goal.overhang=0.5"])  # beyond the box's half diagonal
    with pytest.raises(ConfigError, match="cannot be met"):
        load_task("push_to_region", ["goal.centre=[1.5, 0.0]"])  # off the table
    with pytest.raises(ConfigError, match="cannot be met"):  # an obstacle covering the goal square
        load_task("push_to_region", ["obstacles=[{x: 0.0, y: 0.0, radius: 0.2}]"])


def test_bad_config_values_name_the_key():
    with pytest.raises(ConfigError, match="pruning_radius"):
        load_task("push_to_region", ["planner.pruning_radius=0.5"])
    with pytest.raises(ConfigError, match="planner.candidates"):
        load_task("push_to_region", ["planner.candidates=0"])


def test_starts_off_the_table_or_inside_an_obstacle_are_rejected(edge):
    with pytest.raises(ConfigError, match="off the table"):
        edge.check_start([0.9, 0.0, 0.0])
    # what execution accepts is a start: the centre on the table, the footprint over an edge
    edge.check_start([0.0, -0.35, 0.0])  # over the −y edge (supported: the simulator runs it)
    edge.check_start([0.7, -0.25, 0.0])  # over the +x (goal) edge
    with pytest.raises(ConfigError, match="overlaps obstacle 0"):
        edge.check_start([0.45, 0.1, 0.0])
    planner = Planner(edge, physics_predictor(edge.size_xy))
    with pytest.raises(ConfigError, match="overlaps obstacle"):
        planner.plan([0.45, -0.1, 0.3], seed=0)


def test_problems_are_seeded_valid_and_start_outside_the_goal(region, edge):
    for task in (region, edge):
        a, b, c = task.problems(30, 3), task.problems(30, 3), task.problems(30, 4)
        assert a.shape == (30, 3) and np.array_equal(a, b) and not np.array_equal(a, c)
        assert task.valid(a).all() and not task.in_goal(a).any()
    s = region.problems(200, 0)
    assert (np.abs(s[:, :2]) <= 0.2).all()  # the authors' start box, moved into our frame


# --- geometry -----------------------------------------------------------------------------------


def test_obstacle_clearance_of_a_box_and_a_cylinder(edge):
    sx, sy = edge.size_xy
    obs = np.array([[sx / 2 + 0.04 + 0.05, 0.0, 0.04]])
    assert geo.obstacle_clearance(np.zeros(3), edge.size_xy, obs)[0] == pytest.approx(0.05)
    turned = np.array([0.0, 0.0, math.pi / 2])  # now the box's y extent faces the obstacle
    assert geo.obstacle_clearance(turned, edge.size_xy, obs)[0] == pytest.approx(0.05 + sx / 2 - sy / 2)
    assert geo.obstacle_clearance(np.array([obs[0, 0], 0.0, 0.0]), edge.size_xy, obs)[0] < 0


def test_edge_goal_needs_a_corner_beyond_the_edge_with_the_centre_on_the_table(edge):
    hx = edge.table_half[0]
    sx = edge.size_xy[0]
    at = lambda x: np.array([x, 0.0, 0.0])  # noqa: E731
    assert edge.in_goal(at(hx - sx / 2 + 0.031))
    assert not edge.in_goal(at(hx - sx / 2 + 0.029))  # only 0.029 m over
    assert not edge.in_goal(at(hx + 0.01))  # centre off the table
    assert not edge.in_goal(np.array([-hx + sx / 2 - 0.05, 0.0, 0.0]))  # over the wrong edge


@pytest.mark.parametrize("name", ["push_to_region", "push_to_edge"])
def test_scalar_pose_checks_agree_with_the_batched_ones(name):
    task = load_task(name)
    rng = np.random.default_rng(1)
    poses = np.stack([rng.uniform(-0.85, 0.85, 4000), rng.uniform(-0.45, 0.45, 4000),
                      rng.uniform(-math.pi, math.pi, 4000)], axis=1)
    poses[:500, 0] = rng.uniform(0.3, 0.6, 500)  # many near the obstacles
    valid, dist = geo.pose_checks(task.size_xy, task.table_half, task.obstacles, task.cfg.obstacle_margin,
                                  task.cfg.goal, task.contained)
    assert [valid(*p) for p in poses] == task.valid(poses).tolist()
    assert np.allclose([dist(*p) for p in poses], task.goal_distance(poses))


def test_motion_steps_follow_the_push_and_end_at_its_effect(region):
    u = push_mod.sample(200, np.random.default_rng(0))
    delta = push_physics(torch.as_tensor(u), region.size_xy).numpy()
    steps = geo.motion_steps(delta, 8)
    assert np.allclose(steps[:, -1], delta)
    twice = se2.compose(steps[:, 3], steps[:, 3])  # half the motion, twice, is the whole motion
    assert np.allclose(twice, delta, atol=1e-9)
    straight = geo.motion_steps(np.array([-0.1, 0.0, 0.0]), 4)
    assert np.allclose(straight[:, 0], [-0.025, -0.05, -0.075, -0.1]) and np.allclose(straight[:, 1:], 0)


# --- the control cache --------------------------------------------------------------------------


def _counting(predictor: Predictor):
    calls = {"effects": 0, "variance": 0}

    def eff(u):
        calls["effects"] += 1
        return predictor.effects(u)

    var = None
    if predictor.has_variance:
        def var(u):
            calls["variance"] += 1
            return predictor.variance(u)

    return Predictor(eff, var, predictor.name), calls


def test_the_model_is_called_per_batch_never_per_propagation(edge):
    pred, calls = _counting(physics_predictor(edge.size_xy))
    plan = Planner(edge, pred).plan(edge.problems(1, 0)[0], seed=0, time_limit=1.0, mode="anytime")
    assert plan.propagations >= 50 * calls["effects"]  # whatever the machine's speed
    assert calls["effects"] <= 1 + math.ceil(math.log2(plan.controls_drawn / 1000 + 1)) + plan.controls_drawn // 10_000


def test_cache_controls_are_canonical_pushes_with_their_predicted_effect(region):
    pred = physics_predictor(region.size_xy)
    cache = ControlCache(pred, np.random.default_rng(0), settings=PlannerConfig(batch_size=300))
    drawn = [cache.draw() for _ in range(700)]  # spans several batches
    sides = np.array([d[0] for d in drawn])
    assert (sides >= 0).all() and (sides < 4).all()
    idx = [d[3] for d in drawn]
    assert idx == list(range(700))
    pushes = np.array([cache.push(i) for i in idx])
    push_mod.validate(pushes)
    assert np.array_equal(pushes[:, 0], np.floor(sides))
    assert np.allclose([cache.effect(i) for i in idx], pred.effects(pushes))
    assert np.allclose([cache.motion(i)[-1] for i in idx], pred.effects(pushes))


def test_a_push_whose_rod_path_meets_an_obstacle_is_not_propagated(edge):
    """The box's +x face 3 cm from an obstacle: a valid pose, but the rod cannot start its
    approach from that side (it would stand in the obstacle); from the −x face it can."""
    sx = edge.size_xy[0]
    ox, oy, r = edge.obstacles[0]
    pose = (ox - r - 0.03 - sx / 2, oy, 0.0)
    assert edge.valid(np.array(pose))
    pushes = np.array([[0.0, 0.0, 0.001], [2.0, 0.0, 0.001]])
    for check, expect in ((True, (False, True)), (False, (True, True))):
        task = load_task("push_to_edge", [*FIRST, f"planner.check_pusher={str(check).lower()}"])
        planner = Planner(task, physics_predictor(task.size_xy), controls=pushes)
        cache = planner._cache(np.random.default_rng(0))
        propagate = planner.propagator(cache)
        got = {}
        for _ in range(40):
            side, _, _, i = cache.draw()
            got[int(side)] = propagate(pose, i) is not None
        assert (got[0], got[2]) == expect


def test_active_sampling_without_uncertainty_is_a_clear_error(region):
    with pytest.raises(PlanningModelError, match="active sampling needs a learned model"):
        Planner(region, physics_predictor(region.size_xy), "active")


# --- SST ----------------------------------------------------------------------------------------


def _check_plan_follows_the_model(task, plan, predictor):
    assert plan.solved and plan.status == "exact" and plan.goal_distance == 0.0 and plan.target_distance == 0.0
    # the plan ends inside the planning target, which lies inside the success goal
    assert task.in_target(plan.states[-1], plan.start) and task.in_goal(plan.states[-1])
    assert task.valid(plan.states).all()
    assert np.allclose(plan.effects, predictor.effects(plan.pushes))
    pose = plan.start
    for k, d in enumerate(plan.effects):
        along = se2.compose(pose, geo.motion_steps(d, 24))
        assert task.valid(along).all(), f"push {k} passes through an invalid pose"
        pose = se2.compose(pose, d)
        assert np.allclose(pose, plan.states[k + 1], atol=1e-9)


@pytest.mark.parametrize("name", ["push_to_region", "push_to_edge"])
def test_sst_solves_easy_problems_and_the_plan_follows_the_model(name):
    # the authors' protocol (re-solve until exact): the tight region target is not always met in one 3 s call
    task = load_task(name, FIRST + ["planner.plan_failures=resolve", "planner.resolve_attempts=8"])
    pred = physics_predictor(task.size_xy)
    planner = Planner(task, pred)
    for i, start in enumerate(task.problems(3, 0)):
        plan = planner.solve(start, seed=i, time_limit=2.0)  # wall-clock bounded: room for a loaded machine
        _check_plan_follows_the_model(task, plan, pred)
        assert plan.path_length > 0 and plan.propagations >= plan.n_pushes


def test_first_solution_plans_are_reproducible_per_seed(region):
    planner = Planner(region, physics_predictor(region.size_xy))
    start = region.problems(1, 5)[0]
    a, b = planner.plan(start, seed=11), planner.plan(start, seed=11)
    assert a.solved and np.array_equal(a.pushes, b.pushes)


def test_anytime_mode_refines_until_the_deadline_and_is_no_longer(region):
    planner = Planner(region, physics_predictor(region.size_xy))
    start = region.problems(1, 2)[0]
    first = planner.plan(start, seed=3)
    # well past the first solution, even on a loaded machine
    anytime = planner.plan(start, seed=3, time_limit=1.5, mode="anytime")
    assert anytime.solved and anytime.path_length <= first.path_length + 1e-9
    assert anytime.propagations > first.propagations


def test_a_problem_it_cannot_solve_in_its_budget_is_a_recorded_failure(region):
    tiny = np.array([[s, 0.0, 0.002] for s in range(4)])  # 2 mm pushes only: the goal is far out of reach
    planner = Planner(region, physics_predictor(region.size_xy), controls=tiny)
    start = np.array([0.2, 0.2, 0.0])
    plan = planner.plan(start, seed=0, time_limit=0.3)
    assert not plan.solved and plan.status in ("approximate", "none")
    assert plan.goal_distance > 0.1  # recorded distance to the goal of the closest state found
    assert plan.goal_distance == pytest.approx(float(region.goal_distance(plan.states[-1])))


def test_importing_ompl_through_the_adapter_exits_cleanly():
    code = ("from components.planning import load_task; from components.planning.planner import Planner;"
            "from components.planning.predictors import physics_predictor;"
            "t = load_task('push_to_region', ['planner.mode=first', 'planner.plan_failures=resolve']);"
            "p = Planner(t, physics_predictor(t.size_xy)).solve(t.problems(1, 0)[0], seed=0); print(p.solved)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]  # the 1.7.0 wheel alone segfaults at exit
    assert out.stdout.strip() == "True"


# --- active sampling ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(region):
    """A small MLP trained on side-0/1 pushes only, so its uncertainty differs across the push space."""
    from components.learning import models
    from components.planning.predictors import learned_predictor

    rng = np.random.default_rng(0)
    u = push_mod.sample(40, rng)
    u[:, 0] = rng.integers(0, 2, len(u))
    y = push_physics(torch.as_tensor(u), region.size_xy).numpy()
    model = models.build_model("mlp", region.size_xy, config=models.ModelConfig(hidden=[16, 16]), seed=0)
    models.fit(model, u, y, models.TrainingConfig(epochs=100), seed=0)
    return model, u, learned_predictor(model, u, sigma=0.005)


def test_active_pushes_have_lower_posterior_variance_than_uniform(region, trained):
    _, _, pred = trained
    var = {}
    for strategy in ("uniform", "active"):
        cache = ControlCache(pred, np.random.default_rng(1), strategy, PlannerConfig(batch_size=2000, candidates=5))
        for _ in range(2000):
            cache.draw()
        var[strategy] = pred.variance(cache.drawn_pushes()).mean()
    assert var["active"] < 0.7 * var["uniform"]


def test_active_planning_draws_lower_variance_pushes_and_still_solves(region, trained):
    _, _, pred = trained
    # the authors' re-solve until exact, with no horizon (theirs): this weak model's plans run to ~11 pushes
    task = load_task("push_to_region", FIRST + ["planner.plan_failures=resolve", "planner.resolve_attempts=5",
                                                "planner.horizon=null"])
    start = task.problems(1, 0)[0]
    plans = {s: Planner(task, pred, s).solve(start, seed=2, time_limit=3.0, mode="first") for s in ("uniform", "active")}
    drawn = {s: pred.variance(p.extra["drawn_pushes"]).mean() for s, p in plans.items()}
    assert drawn["active"] < drawn["uniform"]
    assert plans["active"].solved and plans["uniform"].solved


def test_active_sampling_from_a_predefined_control_list_keeps_to_the_list(region, trained):
    _, _, pred = trained
    pool = push_mod.sample(300, np.random.default_rng(5))
    cache = ControlCache(pred, np.random.default_rng(0), "active", PlannerConfig(batch_size=500), controls=pool)
    for _ in range(500):
        cache.draw()
    drawn = cache.drawn_pushes()
    assert (np.abs(drawn[:, None, :] - pool[None]).max(axis=2).min(axis=1) == 0).all()
    assert pred.variance(drawn).mean() < pred.variance(pool).mean()


def test_the_uncertainty_model_is_conditioned_once_per_model_and_training_set(region, trained, monkeypatch):
    """Planning many problems (and cells) with one checkpoint conditions the GP once per precision,
    not once per problem; another training set is conditioned anew."""
    from components.learning import uncertainty
    from components.planning import predictors

    model, u, _ = trained
    built = []
    real = uncertainty.UncertaintyModel

    def counting(*a, **k):
        built.append(k.get("precision", "float64"))
        return real(*a, **k)

    monkeypatch.setattr(uncertainty, "UncertaintyModel", counting)
    monkeypatch.setattr(predictors, "_UNCERTAINTY", predictors.OrderedDict())
    planner = Planner(region, predictors.learned_predictor(model, u), "active")
    for i, start in enumerate(region.problems(3, 0)):
        planner.plan(start, seed=i, time_limit=0.3, mode="first")
    predictors.learned_predictor(model, u.copy()).variance(u[:5])  # a new predictor, same model and data
    assert sorted(built) == ["float32", "float64"]
    predictors.learned_predictor(model, u[:-1]).variance(u[:5])
    assert len(built) == 3


def test_active_batches_start_small_and_double(region, trained):
    from components.planning.sampling import FIRST_ACTIVE_BATCH

    _, _, pred = trained
    sizes = []
    counted = Predictor(pred.effects, pred.variance, rank=lambda u: sizes.append(len(u)) or pred.rank_variance(u))
    cache = ControlCache(counted, np.random.default_rng(0), "active", PlannerConfig(batch_size=1000, candidates=5))
    for _ in range(FIRST_ACTIVE_BATCH * 4 + 1):
        cache.draw()
    assert sizes[:4] == [5 * FIRST_ACTIVE_BATCH, 5 * FIRST_ACTIVE_BATCH, 10 * FIRST_ACTIVE_BATCH, 20 * FIRST_ACTIVE_BATCH]


@pytest.mark.parametrize("kind", ["mlp", "residual"])
def test_the_fused_active_step_picks_and_predicts_what_rank_and_effects_do(region, kind):
    """`lowest_variance` in one pass (the learned predictor's `pick`) chooses the same candidate
    of each group as ranking by `rank_variance`, and its effects are `effects` of those pushes."""
    from components.learning import models
    from components.planning.predictors import learned_predictor

    rng = np.random.default_rng(3)
    u = push_mod.sample(30, rng)
    y = push_physics(torch.as_tensor(u), region.size_xy).numpy()
    model = models.build_model(kind, region.size_xy, config=models.ModelConfig(hidden=[16, 16]), seed=0)
    models.fit(model, u, y, models.TrainingConfig(epochs=50), seed=0)
    pred = learned_predictor(model, u, sigma=0.005)
    plain = Predictor(pred.effects, pred.variance, rank=pred.rank_variance)  # no fused pick
    cand = push_mod.sample(5 * 400, np.random.default_rng(4))
    rows, eff = pred.lowest_variance(cand, 5)
    rows_plain, eff_plain = plain.lowest_variance(cand, 5)
    assert np.array_equal(rows, rows_plain) and len(np.unique(rows // 5)) == 400
    np.testing.assert_allclose(eff, eff_plain, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(eff, pred.effects(cand[rows]), rtol=1e-5, atol=1e-7)


def test_active_batches_stop_doubling_at_the_cap(region, trained):
    """Long runs draw active batches of at most ACTIVE_MAX_BATCH pushes (the unused tail of the
    last batch is wasted work); uniform batches still grow to batch_size."""
    from components.planning.sampling import ACTIVE_MAX_BATCH, FIRST_ACTIVE_BATCH

    _, _, pred = trained
    sizes = []
    counted = Predictor(pred.effects, pred.variance, rank=lambda u: sizes.append(len(u)) or pred.rank_variance(u))
    cache = ControlCache(counted, np.random.default_rng(0), "active", PlannerConfig(batch_size=10_000, candidates=5))
    doublings = int(np.log2(ACTIVE_MAX_BATCH // FIRST_ACTIVE_BATCH))
    for _ in range(FIRST_ACTIVE_BATCH * 2**doublings + 2 * ACTIVE_MAX_BATCH + 1):
        cache.draw()
    assert max(sizes) == 5 * ACTIVE_MAX_BATCH and sizes[-3:] == [5 * ACTIVE_MAX_BATCH] * 3
    uniform = ControlCache(pred, np.random.default_rng(0), "uniform", PlannerConfig(batch_size=10_000))
    for _ in range(4001):
        uniform.draw()
    assert len(uniform._sides) == 8000  # 1000, 1000, 2000, 4000: not capped


# --- the planning protocols (issue 17) ---------------------------------------------------------


def test_the_simulation_preset_is_the_planner_configs_defaults_and_authors_sets_theirs():
    from components.planning.protocol import PRESETS

    defaults = PlannerConfig()
    assert defaults.protocol == "simulation"
    assert {k: getattr(defaults, k) for k in PRESETS["simulation"]} == PRESETS["simulation"]
    authors = PlannerConfig.model_validate({"protocol": "authors"})
    assert (authors.controls, authors.execution, authors.validity, authors.plan_failures, authors.target_yaw,
            authors.horizon, authors.redraw_starts_in_goal, authors.repetition_seeds) == \
        ("pool", "lookup", "end_state", "resolve", "authors", None, False, "authors")
    # a field set explicitly wins over the preset
    assert PlannerConfig.model_validate({"protocol": "authors", "horizon": 7}).horizon == 7


def test_lookup_execution_without_pool_controls_is_refused_in_one_line():
    with pytest.raises(ConfigError) as e:
        load_task("push_to_region", ["planner.execution=lookup"])
    problems = [line for line in str(e.value).splitlines() if "planner" in line]
    assert len(problems) == 1 and "planner.execution = lookup" in problems[0] and "planner.controls = pool" in problems[0]


def test_the_authors_edge_yaw_rule_at_the_quadrant_boundaries(edge):
    """Their script ranks ±π/2 by the signed difference (yaw − goal + π) mod 2π − π and takes the
    smallest: the nearer goal in [−π, −π/2) ∪ [0, π/2), the farther one in [−π/2, 0) ∪ [π/2, π)."""
    box, pi, h = edge.target_box, math.pi, math.pi / 2
    expected = {-pi: -h, -h: h, 0.0: h, h: -h, pi: -h}  # the boundaries themselves
    for yaw, want in expected.items():
        assert geo.authors_yaw(box, yaw) == want, yaw
    eps = 1e-6
    for yaw, want in ((-pi + eps, -h), (-h - eps, -h), (-h + eps, h), (-eps, h), (eps, h), (h - eps, h),
                      (h + eps, -h), (pi - eps, -h)):
        assert geo.authors_yaw(box, yaw) == want, yaw
        far = abs(math.remainder(yaw - want, 2 * pi)) > abs(math.remainder(yaw + want, 2 * pi))
        assert far == ((-h <= yaw < 0) or (h <= yaw < pi)), yaw  # farther exactly in those quadrants
        assert geo.nearest_yaw(box, yaw) == (-want if far else want)
    authors = load_task("push_to_edge", ["planner.target_yaw=authors"])
    assert authors.target_yaw([0.15, 0.0, -0.3]) == h and edge.target_yaw([0.15, 0.0, -0.3]) == -h


def test_starts_inside_the_goal_are_kept_only_when_asked(region):
    kept = load_task("push_to_region", ["planner.redraw_starts_in_goal=false", "starts.x=[-0.04,0.04]",
                                        "starts.y=[-0.04,0.04]"])
    assert kept.in_goal(kept.problems(20, 0)).all()
    with pytest.raises(ConfigError, match="outside the goal"):
        load_task("push_to_region", ["starts.x=[-0.04,0.04]", "starts.y=[-0.04,0.04]"]).problems(5, 0)


def test_sst_never_plans_deeper_than_the_horizon(region):
    """Pushes of at most 2 cm: the goal is ~12 pushes away, so a 3-push horizon leaves only
    approximate plans of ≤ 3 pushes, and without one the plans run longer."""
    short = np.array([[s, o, 0.02] for s in range(4) for o in (-0.2, 0.0, 0.2)])
    lengths = {}
    for h in ("3", "null"):
        task = load_task("push_to_region", [*FIRST, f"planner.horizon={h}", "planner.pruning_radius=0.005",
                                            "planner.selection_radius=0.01"])
        plan = Planner(task, physics_predictor(task.size_xy), controls=short).plan(
            np.array([0.0, 0.25, 0.0]), seed=0, time_limit=0.5)
        lengths[h] = plan.n_pushes
    assert 1 <= lengths["3"] <= 3 and lengths["null"] > 3


def test_problems_are_the_same_under_both_protocols_but_for_starts_in_the_goal(region):
    kept = load_task("push_to_region", ["planner.protocol=authors"])
    ours, theirs = region.problems(60, 0), kept.problems(60, 0)
    differ = np.abs(ours - theirs).sum(axis=1) > 0
    assert differ.any() and np.array_equal(differ, kept.in_goal(theirs))  # exactly the authors' in-goal starts
    assert not region.in_goal(ours).any()
    assert np.array_equal(region.problems(7, 0), ours[:7])  # problem i does not depend on how many are drawn
