"""The reply checks a learner applies to a robot's labels: the displacement bound is derived
from the push and the object, so no push the simulator executes exceeds it, while a reply off by
a metre (or in millimetres) does; poses that are not finite are refused with the reason."""

from __future__ import annotations

import numpy as np
import pytest

from components import push
from components.learning.label_checks import displacement_bound, effect, label_problem
from components.learning.labeller_protocol import LabelRequest, Measurement, Pose
from components.objects import load_object
from components.outcomes import Status
from components.simulation import PushSimulator, SimConfig


@pytest.mark.parametrize("name", ["cracker_box", "mustard_bottle"])
def test_no_simulated_push_moves_the_object_beyond_the_bound(name: str) -> None:
    obj = load_object(name)
    sim = PushSimulator(obj)
    pushes = np.vstack([push.sample(24, 1), [[s, o, 0.3] for s in range(4) for o in (-0.4, 0.4)]])
    ratios = []
    for u in pushes:
        r = sim.push(np.zeros(3), u)
        if r.status != Status.OK:
            continue
        moved = float(np.linalg.norm(r.end_pose[:2] - r.start_pose[:2]))
        bound = displacement_bound(u, obj.size_xy, obj.friction, SimConfig().pusher_radius, tolerance=0.0)
        ratios.append(moved / bound)
        assert label_problem(u, r.start_pose, r.end_pose, obj.size_xy, obj.friction, 0.01, 0.0) is None
    assert len(ratios) >= 20 and max(ratios) < 1.0


def test_impossible_or_not_finite_replies_are_refused_with_their_reason() -> None:
    size, u = (0.16, 0.21), np.array([0.0, 0.0, 0.1])
    start = np.array([0.1, -0.2, 0.3])
    assert label_problem(u, start, start + [0.05, 0.0, 0.1], size, 0.2, 0.01, 0.01) is None
    far = label_problem(u, start, start + [1.0, 0.0, 0.0], size, 0.2, 0.01, 0.01)
    assert far is not None and "moved 1.000 m" in far
    mm = label_problem(u, start * 1000, (start + [0.05, 0.0, 0.0]) * 1000, size, 0.2, 0.01, 0.01)
    assert mm is not None and "moved" in mm  # a robot reporting millimetres
    assert "not finite" in (label_problem(u, start, np.array([np.nan, 0, 0]), size, 0.2, 0.01, 0.01) or "")
    assert "no end pose" in (label_problem(u, start, None, size, 0.2, 0.01, 0.01) or "")
    # a longer push can move it further; zero friction bounds nothing (it may slide on)
    assert displacement_bound([0, 0, 0.3], size, 0.2, 0.01, 0) > displacement_bound([0, 0, 0.1], size, 0.2, 0.01, 0)
    assert displacement_bound([0, 0, 0.1], size, 0.0, 0.01, 0) == float("inf")


def test_effect_is_the_simulators_delta() -> None:
    r = PushSimulator(load_object("cracker_box")).push(np.array([0.1, 0.0, 0.5]), np.array([1, 0.2, 0.15]))
    np.testing.assert_array_equal(effect(r.start_pose, r.end_pose), r.delta)


def test_protocol_models() -> None:
    m = Measurement.coerce(((0, 0, 0), [0.1, 0.0, 0.2]))
    assert m.status == "ok" and m.end == Pose(x=0.1, y=0.0, theta=0.2)
    with pytest.raises(TypeError, match="Measurement or a"):
        Measurement.coerce({"start": 1})
    assert not Pose(x=float("nan"), y=0, theta=0).finite
    with pytest.raises(ValueError, match="same \\(push_id, attempt\\) twice"):
        LabelRequest(run="r", pushes=[{"push_id": 1, "side": 0, "offset": 0, "distance": 0.1}] * 2)
    with pytest.raises(ValueError):
        LabelRequest(run="no spaces", pushes=[{"push_id": 1, "side": 0, "offset": 0, "distance": 0.1}])


def test_a_commands_rod_path_is_the_simulators() -> None:
    from components.learning.labeller_protocol import PushCommand

    obj, cfg = load_object("cracker_box"), SimConfig()
    sim = PushSimulator(obj)
    start = np.array([0.1, -0.05, 0.7])
    for side, offset, distance in [(0, 0.3, 0.2), (1, -0.4, 0.05), (2, 0.0, 0.3), (3, 0.25, 0.1)]:
        cmd = PushCommand(push_id=0, side=side, offset=offset, distance=distance)
        path = cmd.rod_path(start, obj.size_xy, cfg.pusher_radius, cfg.clearance)
        p0, ref, _ = sim.reference_path(start, cmd.u())
        np.testing.assert_allclose(path.start, p0, atol=1e-12)
        np.testing.assert_allclose(path.end, ref[sim.n_approach + sim.n_push - 1], atol=1e-9)
        np.testing.assert_allclose(np.linalg.norm(path.end - path.contact), distance, atol=1e-12)
