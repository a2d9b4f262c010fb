"""The sweep's time accounting: buckets add what was measured, the MLflow proxy times every call
and passes results and attributes through, the scheduling remainder is what is left."""

import time

from orchestration.sweep.timing import SweepTiming


class Store:
    uri = "sqlite:///x"

    def log(self, n):
        time.sleep(0.01)
        return n * 2


def test_timed_proxy_counts_method_calls_and_passes_everything_through():
    t = SweepTiming()
    s = t.timed(Store(), "mlflow")
    assert s.log(21) == 42 and s.uri == "sqlite:///x"
    assert 0.009 < t.seconds["mlflow"] < 1.0


def test_rounds_planning_and_the_remainder():
    t = SweepTiming()
    t.learn_rounds([{"fit_seconds": 1.5, "select_seconds": 0.25}, {"fit_seconds": 2.0, "select_seconds": None}])
    t.planning_cell([{"planning_time": 1.0}, {"planning_time": 2.0}], in_flight_seconds=5.0)
    with t.measure("waiting"):
        time.sleep(0.01)
    out = t.summary(wall=10.0, cells=4)
    assert out["time_training_s"] == 3.5 and out["time_acquisition_s"] == 0.25
    assert out["time_planning_s"] == 3.0 and out["time_plan_execution_s"] == 2.0
    assert out["cells_per_s"] == 0.4
    assert 9.9 < out["time_scheduling_s"] < 10.0  # wall minus the driver's measured parts
    assert "0.400 cells/s" in SweepTiming.describe(out)
