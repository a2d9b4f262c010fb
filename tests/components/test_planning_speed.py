"""The planner's per-propagation speedups (plain-Python controls and motions in the control cache,
the state sampler's draws, the scalar validity check) change no search: for a fixed seed SST
makes the same plan as before them, pinned here. A deliberate change of the method (not of its
speed) updates these values."""

import numpy as np
import pytest

from components.planning import load_task
from components.planning.planner import Planner
from components.planning.predictors import physics_predictor

PINNED = {  # task: (propagations to the first solution, its pushes rounded to 1e-6)
    "push_to_region": (1235, [[0.0, 0.022033, 0.065775], [2.0, 0.307258, 0.159651], [0.0, -0.213607, 0.164963]]),
    "push_to_edge": (1246, [[0.0, -0.213238, 0.098438], [2.0, 0.1088, 0.159051], [0.0, 0.061151, 0.139218],
                            [1.0, 0.211245, 0.108826], [0.0, 0.325832, 0.202449], [1.0, -0.024185, 0.207013],
                            [1.0, 0.24767, 0.171292], [1.0, -0.096056, 0.187586]]),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_a_fixed_seed_makes_the_pinned_plan(name):
    task = load_task(name, ["planner.mode=first"])
    plan = Planner(task, physics_predictor(task.size_xy)).plan(task.problems(1, 5)[0], seed=11, time_limit=60)
    propagations, pushes = PINNED[name]
    assert plan.solved and plan.propagations == propagations
    np.testing.assert_allclose(plan.pushes, pushes, atol=1e-6)
