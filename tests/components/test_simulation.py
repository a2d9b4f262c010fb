"""The MuJoCo push simulator behaves like a push: directions, symmetry, isotropy, outcomes."""

import numpy as np
import pytest

from components import se2
from components.config import ConfigError
from components.errors import UserError
from components.objects import ObjectConfig, known_objects, load_object
from components.push import InvalidPushError
from components.scene import ObstacleConfig, TableConfig
from components.simulation import SKIPPED, PushSimulator, SimConfig, StartPoseError


@pytest.fixture(scope="module")
def box_sim():
    # the ideal box: these tests check the simulator's mechanics (symmetry, isotropy, outcomes);
    # the YCB mesh's coarse convex pieces rest on a few uneven points (tests/components/test_assets.py)
    return PushSimulator(load_object("cracker_box", ["geometry=primitives"]))


def test_centred_push_from_plus_x_moves_box_towards_minus_x_by_the_distance(box_sim):
    r = box_sim.push(np.array([0.1, -0.05, 0.3]), np.array([0, 0.0, 0.1]))
    assert r.status == "ok"
    assert r.delta[0] == pytest.approx(-0.1, abs=0.005)
    assert abs(r.delta[1]) < 0.003 and abs(r.delta[2]) < 0.02
    assert r.tracking_error < 0.003  # the rod follows the commanded path within a few mm


@pytest.mark.parametrize("side,axis,sign", [(1, 1, -1), (2, 0, 1), (3, 1, 1)])
def test_each_side_pushes_along_its_inward_normal(box_sim, side, axis, sign):
    r = box_sim.push(np.zeros(3), np.array([side, 0.0, 0.08]))
    assert r.ok
    assert sign * r.delta[axis] == pytest.approx(0.08, abs=0.005)
    assert abs(r.delta[1 - axis]) < 0.003


def test_opposite_offsets_mirror_dy_and_dtheta_on_the_symmetric_box(box_sim):
    a = box_sim.push(np.zeros(3), np.array([0, 0.25, 0.15]))
    b = box_sim.push(np.zeros(3), np.array([0, -0.25, 0.15]))
    assert a.ok and b.ok
    assert abs(a.delta[2]) > 0.1  # an off-centre push turns the box
    assert a.delta[0] == pytest.approx(b.delta[0], abs=1e-3)
    assert a.delta[1] == pytest.approx(-b.delta[1], abs=1e-3)
    assert a.delta[2] == pytest.approx(-b.delta[2], abs=0.01)
    assert np.sign(a.delta[2]) == 1  # pushing −x at +y offset turns counter-clockwise


def test_same_push_from_two_start_poses_gives_the_same_effect(box_sim):
    u = np.array([1, 0.3, 0.2])
    a = box_sim.push(np.array([-0.2, 0.05, 0.3]), u)
    b = box_sim.push(np.array([0.25, -0.08, -2.4]), u)
    assert a.ok and b.ok
    assert se2.position_error(a.delta, b.delta) < 0.003
    assert se2.rotation_error(a.delta, b.delta) < 0.02


def test_a_push_is_deterministic(box_sim):
    u, s = np.array([3, -0.3, 0.12]), np.array([0.05, 0.02, 1.0])
    np.testing.assert_array_equal(box_sim.push(s, u).end_pose, box_sim.push(s, u).end_pose)


@pytest.mark.parametrize("name", known_objects())
def test_each_object_rests_where_placed_with_its_mass(name):
    obj = load_object(name)
    sim = PushSimulator(obj)
    assert sim.model.body_mass[sim.index.obj_body] == pytest.approx(obj.mass)
    r = sim.push(np.array([0.0, 0.0, 0.7]), np.array([0, 0.0, 0.0]))  # zero-distance push: only approach
    assert r.status == "ok"
    assert np.abs(r.delta).max() < 2e-3  # resting: z from its geometry, nothing moves it
    assert r.min_distance > -sim.sim.max_penetration


def test_primitive_mustard_bottle_mass_sits_towards_the_cap_end():
    # the primitive model's density_scale; the mesh's uniform density puts it the other way (test_assets)
    sim = PushSimulator(load_object("mustard_bottle", ["geometry=primitives"]))
    com = sim.model.body_ipos[sim.index.obj_body]
    assert com[1] > 0.01 and abs(com[0]) < 1e-9
    # so a centred push on the +x face turns it: the centre of mass is not on the push line
    r = sim.push(np.zeros(3), np.array([0, 0.0, 0.1]))
    assert r.ok and r.delta[2] < -0.05


def test_pushing_over_the_edge_falls_off():
    sim = PushSimulator(load_object("cracker_box"))
    hx = sim.table.size[0] / 2
    r = sim.push(np.array([hx - 0.09, 0.0, 0.0]), np.array([2, 0.0, 0.3]))
    assert r.status == "fell_off"


def test_tilt_beyond_the_threshold_is_tipped():
    strict = PushSimulator(load_object("mug"), sim=SimConfig(tip_angle=1e-4))
    r = strict.push(np.zeros(3), np.array([0, 0.3, 0.1]))
    assert r.max_tilt > 1e-4 and r.status == "tipped"


def test_obstacle_in_the_way_is_hit_and_stops_the_object():
    obj = load_object("cracker_box")
    blocked = PushSimulator(obj, obstacles=[ObstacleConfig(x=-0.17, y=0.0, radius=0.04)])
    free = PushSimulator(obj, obstacles=[ObstacleConfig(x=0.0, y=0.3, radius=0.04)])
    u = np.array([0, 0.0, 0.2])
    rb, rf = blocked.push(np.zeros(3), u), free.push(np.zeros(3), u)
    assert rb.hit_obstacle and not rf.hit_obstacle
    assert not rb.pusher_hit_obstacle and not rf.pusher_hit_obstacle
    behind = PushSimulator(obj, obstacles=[ObstacleConfig(x=0.12, y=0.0, radius=0.02)])  # where the rod starts
    rp = behind.push(np.zeros(3), u)
    assert rp.pusher_hit_obstacle and not rp.hit_obstacle
    assert rf.delta[0] == pytest.approx(-0.2, abs=0.005)
    assert rb.delta[0] > -0.1  # the obstacle (surface at x = −0.13) held it back


def test_sequence_runs_each_push_from_the_measured_pose(box_sim):
    pushes = np.array([[0, 0.1, 0.1], [1, -0.2, 0.08], [2, 0.3, 0.05]])
    seq = box_sim.execute_sequence(np.array([0.0, 0.0, 0.4]), pushes)
    assert seq.ok and seq.n_executed == 3 and seq.poses.shape == (4, 3)
    for k, r in enumerate(seq.results):
        np.testing.assert_allclose(r.start_pose, seq.poses[k])
        np.testing.assert_allclose(r.end_pose, seq.poses[k + 1])
    one = box_sim.push(seq.poses[1], pushes[1])
    np.testing.assert_allclose(one.end_pose, seq.poses[2], atol=1e-9)


def test_sequence_stops_at_the_first_failed_push(box_sim):
    hx = box_sim.table.size[0] / 2
    pushes = np.array([[2, 0.0, 0.05], [2, 0.0, 0.3], [0, 0.0, 0.1]])
    seq = box_sim.execute_sequence(np.array([hx - 0.2, 0.0, 0.0]), pushes)
    assert seq.statuses == ["ok", "fell_off", SKIPPED]
    assert seq.stopped_early and seq.n_executed == 2
    assert np.isnan(seq.poses[3]).all() and np.isfinite(seq.poses[2]).all()


def test_bad_input_is_refused_before_simulating(box_sim):
    with pytest.raises(StartPoseError, match="off the"):
        box_sim.push(np.array([0.77, 0.0, 0.0]), np.array([0, 0.0, 0.1]))
    with pytest.raises(StartPoseError, match="finite"):
        box_sim.push(np.array([0.0, np.nan, 0.0]), np.array([0, 0.0, 0.1]))
    with pytest.raises(InvalidPushError, match="offset"):
        box_sim.push(np.zeros(3), np.array([0, 0.6, 0.1]))
    with pytest.raises(InvalidPushError, match="side"):
        box_sim.execute_sequence(np.zeros(3), np.array([[0, 0.0, 0.1], [7, 0.0, 0.1]]))
    # a bad start is the user's to fix (one line, exit 2) but not a configuration
    assert isinstance(StartPoseError("x"), UserError) and not isinstance(StartPoseError("x"), ConfigError)


def test_object_geometry_must_match_its_extents():
    from components.config import validate

    with pytest.raises(ConfigError, match="span"):  # a shape that cannot be stretched to the box
        load_object("banana", ["size_xy=[0.1, 0.1]"])
    with pytest.raises(ConfigError, match="centred"):
        validate(ObjectConfig, {"name": "x", "size_xy": [0.1, 0.2], "height": 0.05, "mass": 0.1,
                                "geoms": [{"type": "box", "pos": [0.01, 0, 0], "half_size": [0.05, 0.1, 0.025]}]})
    banana = load_object("banana", ["geometry=primitives"])
    lo, hi = banana.bounds()
    np.testing.assert_allclose(hi - lo, [*banana.size_xy, banana.height], atol=1e-4)


def test_a_size_override_resizes_the_simulated_box():
    big = load_object("cracker_box", ["geometry=primitives", "size_xy=[0.2, 0.3]"])
    sim = PushSimulator(big)
    np.testing.assert_allclose(sim.model.geom("object_0").size, [0.1, 0.15, big.height / 2])
    r = sim.push(np.zeros(3), np.array([1, 0.0, 0.1]))  # the rod starts outside the larger +y face
    assert r.ok and r.delta[1] == pytest.approx(-0.1, abs=0.005)


def test_an_overhanging_but_supported_start_is_allowed_and_rests(box_sim):
    hx = box_sim.table.size[0] / 2
    start = np.array([hx - 0.05, 0.0, 0.0])  # 3 cm of the box beyond the edge
    r = box_sim.push(start, np.array([2, 0.0, 0.0]))
    assert r.status == "ok" and np.abs(r.delta).max() < 2e-3


def test_table_size_comes_from_config():
    small = PushSimulator(load_object("cracker_box"), table=TableConfig(size=(0.5, 0.5)))
    with pytest.raises(StartPoseError):
        small.push(np.array([0.3, 0.0, 0.0]), np.array([0, 0.0, 0.1]))  # on the default table, not this one
    assert small.push(np.array([0.0, 0.0, 0.0]), np.array([2, 0.0, 0.3])).status == "fell_off"
