"""The sweep's time accounting: buckets add what was measured, the MLflow proxy times every call
and passes results and attributes through, the scheduling remainder is what is left. Time is a
clock the test moves, so every figure is exact."""

import pytest

from components.records import ProblemRecord, RoundRecord
from orchestration.sweep.timing import SweepTiming


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class Store:
    """Stands for the tracker: each call takes 0.25 s on the test's clock."""

    uri = "sqlite:///x"

    def __init__(self, clock: Clock) -> None:
        self.clock = clock

    def log(self, n: int) -> int:
        self.clock.t += 0.25
        return n * 2

    def fail(self) -> None:
        self.clock.t += 0.5
        raise ConnectionError("store gone")


def test_timed_proxy_counts_method_calls_and_passes_everything_through():
    clock = Clock()
    t = SweepTiming(clock)
    s = t.timed(Store(clock), "mlflow")
    assert s.log(21) == 42 and s.uri == "sqlite:///x"
    assert s.log(1) == 2
    assert t.seconds["mlflow"] == 0.5


def test_a_call_that_raises_passes_its_error_on_and_its_seconds_still_count():
    clock = Clock()
    t = SweepTiming(clock)
    s = t.timed(Store(clock), "mlflow")
    with pytest.raises(ConnectionError, match="store gone"):
        s.fail()
    assert t.seconds["mlflow"] == 0.5


def test_rounds_planning_and_the_remainder():
    clock = Clock()
    t = SweepTiming(clock)
    rounds = [RoundRecord(round=r, n_labelled=4, n_failed=0, test_se2=1.0, test_position=1.0, test_rotation=1.0,
                          chosen=[], chosen_effects=[], labelled=[], fit_seconds=fit, select_seconds=select)
              for r, (fit, select) in enumerate([(1.5, 0.25), (2.0, 0.0)])]
    t.learn_rounds(rounds)
    t.planning_cell([ProblemRecord(planning_time=1.0), ProblemRecord(planning_time=2.0)], in_flight_seconds=5.0)
    with t.measure("waiting"):
        clock.t += 0.5
    out = t.summary(wall=10.0, cells=4)
    assert out["time_training_s"] == 3.5 and out["time_acquisition_s"] == 0.25
    assert out["time_planning_s"] == 3.0 and out["time_plan_execution_s"] == 2.0
    assert out["time_waiting_s"] == 0.5
    assert out["cells_per_s"] == 0.4
    assert out["time_scheduling_s"] == 9.5  # wall minus the driver's measured parts
    assert "0.400 cells/s" in SweepTiming.describe(out)
    assert "HACMan" not in SweepTiming.describe(out)  # said only for a sweep that trained it


def test_hacman_training_in_the_driver_is_its_own_part_not_scheduling():
    clock = Clock()
    t = SweepTiming(clock)
    with t.measure("rl_training"):
        clock.t += 7.0
    out = t.summary(wall=10.0, cells=1)
    assert out["time_rl_training_s"] == 7.0 and out["time_scheduling_s"] == 3.0
    assert "HACMan training 7 s" in SweepTiming.describe(out)
