import math

import numpy as np
import pytest
import torch

from components import se2
from components.physics import contact_travel, push_physics

BOX = (0.1636, 0.2138)  # cracker box footprint
SQUARE = (0.12, 0.12)


def pp(u, size=BOX, dtype=torch.float64):
    return push_physics(torch.as_tensor(np.asarray(u, dtype=np.float64), dtype=dtype), size)


def test_centred_push_moves_by_the_distance_towards_minus_x():
    d = pp([[0, 0.0, 0.2]])[0]
    assert d[0].item() == pytest.approx(-0.2, abs=1e-9)
    assert abs(d[1].item()) < 1e-9 and abs(d[2].item()) < 1e-9


@pytest.mark.parametrize("side", [0, 1, 2, 3])
def test_opposite_offsets_mirror_lateral_motion_and_turn(side):
    a, b = pp([[side, 0.25, 0.15], [side, -0.25, 0.15]])
    axis = 0 if side % 2 == 0 else 1  # along the push
    lateral = 1 - axis
    assert a[axis].item() == pytest.approx(b[axis].item(), abs=1e-9)
    assert a[lateral].item() == pytest.approx(-b[lateral].item(), abs=1e-9)
    assert a[2].item() == pytest.approx(-b[2].item(), abs=1e-9)
    assert abs(a[2].item()) > 0.05


def test_positive_offset_on_plus_x_face_turns_counterclockwise():
    # force along −x applied above the centre: torque about z is +
    assert pp([[0, 0.2, 0.1]])[0, 2].item() > 0


@pytest.mark.parametrize("k", [1, 2, 3])
def test_side_k_is_side_zero_rotated_for_a_square(k):
    rng = np.random.default_rng(k)
    u0 = np.stack([np.zeros(50), rng.uniform(-0.4, 0.4, 50), rng.uniform(0, 0.3, 50)], 1)
    uk = u0.copy()
    uk[:, 0] = k
    d0, dk = pp(u0, SQUARE).numpy(), pp(uk, SQUARE).numpy()
    rot = np.array([0.0, 0.0, k * math.pi / 2])
    # the same push seen in a frame turned by k·π/2: ΔT_k = R ∘ ΔT_0 ∘ R⁻¹
    expect = se2.compose(se2.compose(np.broadcast_to(rot, d0.shape), d0), np.broadcast_to(se2.inverse(rot), d0.shape))
    np.testing.assert_allclose(dk[:, :2], expect[:, :2], atol=1e-9)
    np.testing.assert_allclose(se2.wrap_angle(dk[:, 2] - expect[:, 2]), 0, atol=1e-9)


def test_zero_distance_gives_zero_motion():
    rng = np.random.default_rng(0)
    u = np.stack([rng.integers(0, 4, 20), rng.uniform(-0.4, 0.4, 20), np.zeros(20)], 1)
    assert torch.equal(pp(u).abs().amax(), torch.tensor(0.0, dtype=torch.float64))


@pytest.mark.parametrize("side", [0, 1])
def test_larger_offsets_turn_more(side):
    offsets = np.linspace(0.0, 0.4, 9)
    u = np.stack([np.full(9, side), offsets, np.full(9, 0.05)], 1)
    turn = pp(u)[:, 2].abs().numpy()
    assert np.all(np.diff(turn) > 0)


def test_longer_pushes_move_further_until_contact_ends():
    u = np.stack([np.zeros(7), np.full(7, 0.35), np.linspace(0.0, 0.3, 7)], 1)
    travel = contact_travel(torch.as_tensor(u), torch.as_tensor(BOX, dtype=torch.float64)).numpy()
    d = pp(u).numpy()
    assert np.all(np.diff(travel) >= -1e-12)
    assert travel[-1] < 0.3  # a far off-centre push slides off the face before 0.3 m
    turn = np.abs(d[:, 2])
    assert np.all(np.diff(turn) >= -1e-12) and turn[-1] < math.pi / 2


def test_contact_ends_when_the_corner_crosses_the_pusher_line():
    u = torch.tensor([[0, 0.4, 0.3]], dtype=torch.float64)
    d = push_physics(u, BOX)[0].numpy()
    # the corner on the contact side, moved by ΔT, lies on the pusher's straight line y = y_c
    yc = 0.4 * BOX[1]
    corner = se2.transform_points(d, np.array([[BOX[0] / 2, BOX[1] / 2]]))[0]
    assert corner[1] == pytest.approx(yc, abs=1e-9)


def test_batched_equals_one_at_a_time_and_dtypes_agree():
    rng = np.random.default_rng(3)
    u = np.stack([rng.integers(0, 4, 64), rng.uniform(-0.4, 0.4, 64), rng.uniform(0, 0.3, 64)], 1)
    batch = pp(u).numpy()
    single = np.concatenate([pp(u[i : i + 1]).numpy() for i in range(len(u))])
    np.testing.assert_allclose(batch, single, atol=1e-12)
    f32 = pp(u, dtype=torch.float32)
    assert f32.dtype == torch.float32
    np.testing.assert_allclose(f32.numpy(), batch, atol=1e-5)


def test_differentiable_in_offset_and_distance():
    u = torch.tensor([[0, 0.2, 0.1], [1, -0.1, 0.1], [2, 0.3, 0.05]], dtype=torch.float64, requires_grad=True)
    push_physics(u, BOX).sum().backward()
    assert torch.isfinite(u.grad).all()
    assert (u.grad[:, 1:].abs() > 0).all()

    def f(x):
        return push_physics(torch.cat([u.detach()[:, :1], x], 1), BOX)

    assert torch.autograd.gradcheck(f, (u.detach()[:, 1:].clone().requires_grad_(),))


def test_travel_beyond_the_end_of_contact_changes_nothing():
    u = torch.tensor([[0, 0.4, 0.3]], dtype=torch.float64, requires_grad=True)
    d = push_physics(u, BOX)
    d.sum().backward()
    assert u.grad[0, 2].item() == 0.0
    longer = push_physics(torch.tensor([[0, 0.4, 0.29]], dtype=torch.float64), BOX)
    assert torch.allclose(d, longer)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_cuda_matches_cpu():
    u = torch.tensor([[0, 0.2, 0.1], [3, -0.3, 0.25]], dtype=torch.float32)
    np.testing.assert_allclose(push_physics(u.cuda(), BOX).cpu().numpy(), push_physics(u, BOX).numpy(), atol=1e-6)
