"""A scene's side words: the paper's axes by default, the scene's inside side_directions."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.errors import GeometryError
from geomanip.geometry.features import Side, side_directions


def test_default_is_the_papers_axes_and_a_scene_overrides_them() -> None:
    assert np.allclose(Side.RIGHT.vector, [1, 0, 0]) and np.allclose(Side.FRONT.vector, [0, 1, 0])
    with side_directions({"right": (0, 1, 0), "front": (1, 0, 0)}):
        assert np.allclose(Side.RIGHT.vector, [0, 1, 0])
        assert np.allclose(Side.FRONT.vector, [1, 0, 0])
        assert np.allclose(Side.TOP.vector, [0, 0, 1])  # not given: the paper's
    assert np.allclose(Side.RIGHT.vector, [1, 0, 0])  # restored after the block
    with side_directions(None):
        assert np.allclose(Side.LEFT.vector, [-1, 0, 0])


def test_a_bad_side_is_refused() -> None:
    with pytest.raises(GeometryError, match="unknown side 'starboard'"), side_directions({"starboard": (0, 1, 0)}):
        pass
    with pytest.raises(GeometryError, match="unit 3-vector"), side_directions({"right": (0, 2, 0)}):
        pass


def test_a_right_of_relation_follows_the_scene() -> None:
    """'A is to the right of B' reads the scene's right inside the block."""
    from geomanip.constraints.relations import parse_description

    rel = parse_description("the center of the cup is to the right of the center of the plate by 10 cm")
    assert getattr(rel, "side", None) is Side.RIGHT
    with side_directions({"right": (0, 1, 0)}):
        assert np.allclose(rel.side.vector, [0, 1, 0])
