"""The one labeller protocol: the pool's effects, a callable on pushes and the live labellers
(simulators, a robot) are all asked by pool row; a run asks for exactly the rows it chose; a live
labeller counts what it delivered and finds the rows of the pushes it is handed."""

import numpy as np
import pytest

from components.learning import models as mdl
from components.learning import rounds as learning
from components.learning.labellers import Labeller, LiveLabeller, PoolLabeller, PushLabeller, as_labeller

POOL = np.array([[0, 0.0, 0.05], [1, 0.1, 0.04], [2, -0.1, 0.03], [3, 0.0, 0.02], [0, 0.2, 0.01]])


class Echo(LiveLabeller):
    """A live labeller whose "execution" is the push id in every column; status by parity."""

    def label(self, rows: np.ndarray) -> np.ndarray:
        ids = self.pool_push_id[rows]
        self.delivered("ok" if i % 2 == 0 else "fell_off" for i in ids)
        return np.repeat(ids[:, None].astype(np.float64), 3, axis=1)


def test_every_labeller_of_the_project_keeps_the_protocol() -> None:
    from orchestration.execution.learners import SimulatorLabeller
    from orchestration.execution.remote_labeller import RemoteLabeller

    for cls in (PoolLabeller, PushLabeller, SimulatorLabeller, RemoteLabeller):
        assert issubclass(cls, Labeller), cls
    assert issubclass(SimulatorLabeller, LiveLabeller) and issubclass(RemoteLabeller, LiveLabeller)


def test_a_runs_labeller_is_made_from_what_it_is_given() -> None:
    effects = np.arange(15, dtype=np.float64).reshape(5, 3)
    pool = as_labeller(effects, POOL)
    assert isinstance(pool, PoolLabeller)
    np.testing.assert_array_equal(pool.label(np.array([3, 1])), effects[[3, 1]])
    seen = []
    pushes = as_labeller(lambda u: seen.append(u) or np.zeros((len(u), 3)), POOL)
    assert isinstance(pushes, PushLabeller)
    pushes.label(np.array([4, 0]))
    np.testing.assert_array_equal(seen[0], POOL[[4, 0]])
    seen[0][:] = 9  # a copy: the labeller cannot write into the run's pool
    assert POOL[4, 2] == 0.01
    with pytest.raises(ValueError, match=r"returned shape \(2,\) for 2 pushes"):
        as_labeller(lambda u: np.zeros(len(u)), POOL).label(np.array([0, 1]))
    live = Echo(POOL, np.zeros((5, 3)), [10, 11, 12, 13, 14])
    assert as_labeller(live, POOL) is live
    with pytest.raises(ValueError, match="pool effects"):
        as_labeller(np.zeros((4, 3)), POOL)  # one effect short of the pool


def test_a_live_labeller_counts_what_it_delivered_and_finds_rows_of_pushes() -> None:
    live = Echo(POOL, np.zeros((5, 3)), [10, 11, 12, 13, 14])
    np.testing.assert_array_equal(live.rows_of(POOL[[2, 4]]), [2, 4])
    got = live(POOL[[2, 1, 4]])  # called on pushes: labelled by their rows
    np.testing.assert_array_equal(got[:, 0], [12, 11, 14])
    assert live.labelled == 3 and live.statuses == {"ok": 2, "fell_off": 1}
    with pytest.raises(ValueError, match="live labelling got a push that is not a pool row"):
        live(np.array([[0, 0.3, 0.05]]))
    assert live.labelled == 3


def test_a_run_asks_its_labeller_for_exactly_the_rows_it_chose(synthetic) -> None:
    u, y = synthetic(70, seed=2)
    pool_u, pool_y, test_u, test_y = u[:50], y[:50], u[50:], y[50:]
    asked: list[list[int]] = []

    class Rows:
        def label(self, rows: np.ndarray) -> np.ndarray:
            asked.append(rows.tolist())
            return pool_y[rows]

    cfg = learning.LearningConfig(initial_size=6, rounds=2, batch_size=3, training=mdl.TrainingConfig(epochs=5))
    data = learning.LearningData(pool_u, test_u, test_y)
    spec = learning.RunSpec(object_name="mug", size_xy=synthetic.size_xy, kind="mlp", strategy="random", config=cfg)
    recs = learning.run(data, Rows(), spec, seed=1)
    assert asked == [r.chosen for r in recs]
    by_array = learning.run(data, pool_y, spec, seed=1)  # the pool's own effects: the same run
    assert [r.chosen for r in by_array] == asked and [r.test_se2 for r in by_array] == [r.test_se2 for r in recs]
