"""MODEL-STRATEGY names: built and split in one place, with the shape checked."""

from __future__ import annotations

import pytest

from components.method import Method


def test_a_method_reads_back_from_its_name():
    m = Method("residual", "bait")
    assert str(m) == "residual-bait"
    assert Method.parse(str(m)) == m
    assert f"learn/mug/{m}/seed0" == "learn/mug/residual-bait/seed0"


@pytest.mark.parametrize("text", ["residual", "residual-", "-bait", "a-b-c", ""])
def test_a_name_of_another_shape_says_which_shape(text: str):
    with pytest.raises(ValueError, match="MODEL-STRATEGY"):
        Method.parse(text)


def test_a_part_with_the_separator_is_refused():
    with pytest.raises(ValueError, match="without '-'"):
        Method("res-idual", "bait")
