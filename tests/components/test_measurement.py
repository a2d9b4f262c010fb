"""Reading a push episode's states: the object's and the rod's place in a state, at rest, fallen."""

import mujoco
import numpy as np
import pytest

from components.objects import load_object
from components.simulation import PushSimulator
from components.simulation.measurement import yaw_and_tilt
from components.simulation.simulator import STATE_SPEC


@pytest.fixture(scope="module")
def sim():
    return PushSimulator(load_object("cracker_box", ["geometry=primitives"]))


def _state(sim, pose, pusher_xy=(0.3, 0.2)):
    sim.place(np.asarray(pose, dtype=np.float64), pusher_xy=np.array(pusher_xy))
    state = np.zeros(sim.nstate)
    mujoco.mj_getState(sim.model, sim.data, state, STATE_SPEC)
    return state


def _window(sim, state, n):
    return np.repeat(state[None], n, axis=0)


def test_a_state_gives_back_the_placed_pose_and_the_rod(sim):
    m = sim.measurement
    state = _state(sim, [0.1, -0.05, 0.7], pusher_xy=(0.3, 0.2))
    q = m.object_qpos(state)
    yaw, tilt = yaw_and_tilt(q[3:7])
    assert q[:2] == pytest.approx([0.1, -0.05]) and q[2] == pytest.approx(sim.rest_z)
    assert float(yaw) == pytest.approx(0.7) and float(tilt) == pytest.approx(0.0, abs=1e-12)
    assert m.pusher_xy(state) == pytest.approx([0.3, 0.2])


def test_at_rest_is_judged_by_the_planar_pose_not_by_vertical_chatter(sim):
    m, s = sim.measurement, sim.sim
    n = sim.n_window
    window = _window(sim, _state(sim, [0.0, 0.0, 0.3]), n)
    z = m.object_qpos(window)[:, 2]
    z += 1e-4 * np.sin(np.arange(n))  # a box across the table edge chatters about 0.1 mm,
    vz = 1 + sim.model.nq + sim.index.obj_qvel + 2  # its vertical speed flickering well above the threshold
    window[:, vz] = 5 * s.settle_linear_speed * np.cos(np.arange(n))
    assert m.at_rest(window)
    allowed = s.settle_linear_speed * n * s.timestep  # metres the window may drift
    drift = _window(sim, _state(sim, [0.0, 0.0, 0.3]), n)
    m.object_qpos(drift)[:, 0] += np.linspace(0.0, 2 * allowed, n)
    assert not m.at_rest(drift)
    creep = _window(sim, _state(sim, [0.0, 0.0, 0.3]), n)
    m.object_qpos(creep)[:, 0] += np.linspace(0.0, 0.5 * allowed, n)
    assert m.at_rest(creep)


def test_a_turning_or_broken_window_is_not_at_rest(sim):
    m, s = sim.measurement, sim.sim
    n = sim.n_window
    turn = 2 * s.settle_angular_speed * n * s.timestep
    turning = np.stack([_state(sim, [0.0, 0.0, 0.3 + turn * k / (n - 1)]) for k in range(n)])
    assert not m.at_rest(turning)
    broken = _window(sim, _state(sim, [0.0, 0.0, 0.3]), n)
    m.object_qpos(broken)[-1, 0] = np.nan
    assert not m.at_rest(broken)


def test_fallen_is_a_drop_of_more_than_fall_drop_below_resting_height(sim):
    m = sim.measurement
    state = _state(sim, [0.0, 0.0, 0.0])
    assert not m.fallen(state)
    m.object_qpos(state)[2] = sim.rest_z - 0.5 * sim.sim.fall_drop
    assert not m.fallen(state)
    m.object_qpos(state)[2] = sim.rest_z - 1.5 * sim.sim.fall_drop
    assert m.fallen(state)
