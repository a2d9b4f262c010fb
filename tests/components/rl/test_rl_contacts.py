"""HACMan's critic map points are pushes of our skill: index <-> (side, offset) both ways."""

from __future__ import annotations

import numpy as np
import pytest

from components import push as push_mod
from components.rl.contacts import ContactGrid

SIZE = (0.0958, 0.1914)  # the mustard bottle's footprint


def test_every_point_is_a_push_of_the_skill_and_maps_back_to_itself() -> None:
    grid = ContactGrid(SIZE, per_side=9)
    index = np.arange(grid.n_points)
    side, offset = grid.side_offset(index)
    assert grid.n_points == 36
    assert set(side.tolist()) == {0.0, 1.0, 2.0, 3.0}
    assert offset.min() == pytest.approx(-0.4) and offset.max() == pytest.approx(0.4)
    np.testing.assert_array_equal(grid.index(side, offset), index)
    pushes = grid.pushes(index, 0.17)
    np.testing.assert_array_equal(push_mod.validate(pushes), pushes)  # within the skill's bounds
    assert (pushes[:, 2] == 0.17).all()


def test_points_lie_on_the_face_the_pusher_touches_with_outward_normals() -> None:
    grid = ContactGrid(SIZE, per_side=5)
    points, normals = grid.points()
    side, offset = grid.side_offset(np.arange(grid.n_points))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0)
    half = np.where(side % 2 == 0, SIZE[0] / 2, SIZE[1] / 2)
    np.testing.assert_allclose((points * normals).sum(axis=1), half)  # on the face, normal pointing out
    # side 0 is the +x face; offset runs along t = (-sin, cos) = +y, as a fraction of the face's length
    on_plus_x = side == 0
    np.testing.assert_allclose(points[on_plus_x, 0], SIZE[0] / 2)
    np.testing.assert_allclose(points[on_plus_x, 1], offset[on_plus_x] * SIZE[1])
    # the simulator starts the pusher at this point: the same geometry as components.push
    u = np.stack([side, offset, np.zeros_like(side)], axis=1)
    np.testing.assert_allclose(points, push_mod.contact_point(u, SIZE))


def test_an_offset_between_grid_points_goes_to_the_nearest_and_bad_indices_are_refused() -> None:
    grid = ContactGrid(SIZE, per_side=9)  # offsets every 0.1
    assert int(grid.index(2, 0.13)) == 2 * 9 + 5  # 0.1 is the sixth offset of side 2
    assert int(grid.index(3, -0.4)) == 27
    with pytest.raises(ValueError, match="index"):
        grid.side_offset(36)
    with pytest.raises(ValueError, match="side"):
        grid.index(4, 0.0)
