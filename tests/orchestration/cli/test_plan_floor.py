"""`bench plan`'s floor replays the uniform planner's search with callbacks that only return what
the real ones returned: OMPL grows the same tree, so a recorded first-solution search replays to
the same solution (no timing asserted)."""

import numpy as np

from components.planning import load_task
from components.planning.planner import Planner
from components.planning.predictors import physics_predictor
from orchestration.cli.benchmarks import plan as bench_plan


def test_the_floor_replays_the_same_search():
    task = load_task("push_to_region", ["planner.mode=first", "planner.horizon=null"])  # as bench plan runs it
    planner = Planner(task, physics_predictor(task.size_xy))
    records: list = []
    with bench_plan.recorded_problems(records):
        plan = planner.plan(task.problems(1, 5)[0], seed=11, time_limit=60)
    assert plan.solved and len(records) == 1
    problem, params, rec = records[0]
    assert len(rec["propagate"]) == plan.propagations and len(rec["sample_control"]) == plan.propagations
    n, wall, cpu, res = bench_plan.floor_run(problem, rec, params)
    assert res.exact and n == plan.propagations and res.propagations == plan.propagations
    np.testing.assert_array_equal(np.array(res.states), plan.states)
    assert wall > 0 and cpu > 0
