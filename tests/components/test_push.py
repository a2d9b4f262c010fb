import math

import numpy as np
import pytest
import torch

from components import push


def test_sampling_is_seeded_and_within_bounds():
    a, b = push.sample(2000, 7), push.sample(2000, 7)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, push.sample(2000, 8))
    push.validate(a)
    assert set(np.unique(a[:, 0])) == {0.0, 1.0, 2.0, 3.0}
    assert a[:, 1].min() < -0.35 and a[:, 1].max() > 0.35
    assert a[:, 2].min() >= 0 and a[:, 2].max() <= 0.3


@pytest.mark.parametrize(
    "bad, word",
    [
        ([5, 0.0, 0.1], "side"),
        ([1.5, 0.0, 0.1], "side"),
        ([0, 0.9, 0.1], "offset"),
        ([0, 0.0, -0.01], "distance"),
        ([0, 0.0, 0.31], "distance"),
        ([0, float("nan"), 0.1], "NaN"),
    ],
)
def test_validation_names_the_problem(bad, word):
    with pytest.raises(push.InvalidPushError, match=word) as e:
        push.validate([[0, 0.0, 0.1], bad])
    assert "push 1" in str(e.value)


def test_validation_rejects_wrong_shape():
    with pytest.raises(push.InvalidPushError, match="shape"):
        push.validate(np.zeros((3, 2)))


def test_contact_point_and_direction_follow_design_conventions():
    size = (0.2, 0.1)
    u = np.array([[0, 0.0, 0.1], [1, 0.0, 0.1], [2, 0.0, 0.1], [3, 0.0, 0.1], [0, 0.25, 0.1], [1, 0.25, 0.1]])
    c = push.contact_point(u, size)
    # faces: +x at x=0.1, +y at y=0.05, −x, −y
    np.testing.assert_allclose(c[:4], [[0.1, 0], [0, 0.05], [-0.1, 0], [0, -0.05]], atol=1e-12)
    # offset along t = (−sin, cos): side 0 → +y (face length 0.1), side 1 → −x (face length 0.2)
    np.testing.assert_allclose(c[4], [0.1, 0.025], atol=1e-12)
    np.testing.assert_allclose(c[5], [-0.05, 0.05], atol=1e-12)
    d = push.push_direction(u[:4, 0])
    np.testing.assert_allclose(d, [[-1, 0], [0, -1], [1, 0], [0, 1]], atol=1e-12)
    # torch gives the same
    np.testing.assert_allclose(push.contact_point(torch.as_tensor(u), size).numpy(), c, atol=1e-12)


def test_pusher_profile_travels_the_distance_with_the_paper_velocity():
    t = np.linspace(0, 2.0, 2001)
    s = push.pusher_travel(t, 0.3)
    assert s[0] == 0 and s[-1] == pytest.approx(0.3)
    v = np.gradient(s, t)
    expect = 0.3 / 2.0 * (np.sin(2 * math.pi * t / 2.0 - math.pi / 2) + 1)
    np.testing.assert_allclose(v[1:-1], expect[1:-1], atol=1e-4)


def test_continuous_side_is_floored():
    u = np.array([[0.0, 0.1, 0.2], [0.999, 0.1, 0.2], [3.9999, 0, 0], [2.5, 0, 0]])
    np.testing.assert_array_equal(push.from_continuous(u)[:, 0], [0, 0, 3, 2])


def test_encoding_is_one_hot_and_scaled():
    x = push.encode(np.array([[2, -0.4, 0.3], [0, 0.2, 0.0]]), "onehot")
    assert x.shape == (2, push.INPUT_WIDTH["onehot"])
    np.testing.assert_allclose(x.numpy(), [[0, 0, 1, 0, -1, 1], [1, 0, 0, 0, 0.5, 0]])


def test_raw_encoding_is_the_authors_three_vector():
    x = push.encode(np.array([[2, -0.4, 0.3], [3, 0.2, 0.0]]), "raw")
    assert x.shape == (2, push.INPUT_WIDTH["raw"])
    np.testing.assert_allclose(x.numpy(), [[0.5, -0.4, 0.3], [0.75, 0.2, 0.0]])
    with pytest.raises(ValueError, match="unknown push encoding"):
        push.encode(np.zeros((1, 3)), "binary")
