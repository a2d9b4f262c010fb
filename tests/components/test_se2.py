import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from components import se2

coord = st.floats(-5, 5, allow_nan=False, allow_infinity=False)
angle = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
pose = st.tuples(coord, coord, angle).map(lambda t: np.array(t, dtype=np.float64))


def close(a, b, tol=1e-9):
    a, b = np.asarray(a), np.asarray(b)
    assert np.allclose(a[..., :2], b[..., :2], atol=tol)
    assert np.allclose(np.abs(se2.wrap_angle(a[..., 2] - b[..., 2])), 0.0, atol=tol)


@given(pose)
def test_compose_with_inverse_is_identity(a):
    close(se2.compose(a, se2.inverse(a)), np.zeros(3))
    close(se2.compose(se2.inverse(a), a), np.zeros(3))


@given(pose, pose, pose)
def test_composition_is_associative(a, b, c):
    close(se2.compose(se2.compose(a, b), c), se2.compose(a, se2.compose(b, c)), tol=1e-8)


@given(pose, pose)
def test_relative_pose_inverts_composition(a, d):
    close(se2.relative(a, se2.compose(a, d)), d, tol=1e-8)
    close(se2.compose(a, se2.relative(a, d)), d, tol=1e-8)


@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_wrap_angle_range_and_equivalence(t):
    w = se2.wrap_angle(np.array(t))
    assert -math.pi < w <= math.pi
    assert math.isclose(math.cos(w), math.cos(t), abs_tol=1e-6) and math.isclose(math.sin(w), math.sin(t), abs_tol=1e-6)


def test_wrap_angle_boundaries():
    assert se2.wrap_angle(np.array(math.pi)) == pytest.approx(math.pi)
    assert se2.wrap_angle(np.array(-math.pi)) == pytest.approx(math.pi)
    assert float(se2.wrap_angle(torch.tensor(-math.pi, dtype=torch.float64))) == pytest.approx(math.pi)


@settings(max_examples=50)
@given(st.lists(pose, min_size=1, max_size=8), st.lists(pose, min_size=1, max_size=8))
def test_torch_and_numpy_agree_batched(xs, ys):
    n = min(len(xs), len(ys))
    a, b = np.stack(xs[:n]), np.stack(ys[:n])
    ta, tb = torch.as_tensor(a), torch.as_tensor(b)
    close(se2.compose(ta, tb).numpy(), se2.compose(a, b))
    close(se2.inverse(ta).numpy(), se2.inverse(a))
    np.testing.assert_allclose(se2.se2_error(ta, tb).numpy(), se2.se2_error(a, b), atol=1e-12)


def test_se2_error_is_distance_plus_weighted_geodesic_angle():
    a = np.array([0.0, 0.0, math.pi - 0.1])
    b = np.array([0.3, 0.4, -math.pi + 0.1])  # 0.2 rad apart across the wrap
    assert se2.se2_error(a, b) == pytest.approx(0.5 + 0.2 * 0.2)
    assert se2.se2_error(a, b, w_o=1.0) == pytest.approx(0.5 + 0.2)


def test_se2_error_gradient_is_finite_at_zero_and_correct_elsewhere():
    p = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    o = torch.tensor([[0.0, 0.0, 0.0], [0.3, 0.4, 0.1]], dtype=torch.float64)
    se2.se2_error(p, o).sum().backward()
    assert torch.isfinite(p.grad).all()
    np.testing.assert_allclose(p.grad[1].numpy(), [-0.6, -0.8, -0.2], atol=1e-12)


def test_exp_twist_pure_translation_and_quarter_circle():
    d = se2.exp_twist(np.array([1.0, 0.0, 0.0]), np.array(0.2))
    np.testing.assert_allclose(d, [0.2, 0.0, 0.0], atol=1e-12)
    # unit forward speed turning at 1 rad/m for π/2 m: a quarter circle of radius 1
    q = se2.exp_twist(np.array([1.0, 0.0, 1.0]), np.array(math.pi / 2))
    np.testing.assert_allclose(q, [1.0, 1.0, math.pi / 2], atol=1e-12)
    # the series branch joins the exact branch smoothly
    small = se2.exp_twist(torch.tensor([1.0, 0.5, 1e-3], dtype=torch.float64), torch.tensor(0.09, dtype=torch.float64))
    big = se2.exp_twist(torch.tensor([1.0, 0.5, 2e-3], dtype=torch.float64), torch.tensor(0.09, dtype=torch.float64))
    assert torch.allclose(small, big, atol=1e-4)


@given(pose, st.lists(st.tuples(coord, coord), min_size=1, max_size=5))
def test_transform_points_matches_compose(a, pts):
    p = np.array(pts)
    as_poses = np.concatenate([p, np.zeros((len(p), 1))], axis=1)
    expect = se2.compose(np.broadcast_to(a, as_poses.shape), as_poses)[:, :2]
    np.testing.assert_allclose(se2.transform_points(a, p), expect, atol=1e-9)


@given(st.tuples(coord, coord, st.floats(-3.1, 3.1)).map(np.array))
def test_log_twist_inverts_exp_twist(d):
    np.testing.assert_allclose(se2.exp_twist(se2.log_twist(d), np.array(1.0)), d, atol=1e-9)
