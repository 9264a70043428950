"""Side surfaces, world directions, outward normals and regions of a cloud."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.geometry.features import (
    FeatureKind,
    Side,
    compute_feature,
    geometry_kind,
    geometry_side,
    is_normal_word,
    opening_disk,
    orient_outward,
    region_box,
    world_direction,
)
from geomanip.geometry.pose import so3_exp
from geomanip.program.refs import parse_ref


def box(c: np.ndarray, half: np.ndarray, n: int = 7) -> np.ndarray:
    axes = [np.linspace(-h, h, n) for h in half]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) + c


C = np.array([0.3, -0.1, 0.2])
BOX = box(C, np.array([0.05, 0.04, 0.03]))


@pytest.mark.parametrize(
    ("word", "normal", "offset"),
    [
        ("top surface", (0, 0, 1), (0, 0, 0.03)), ("bottom surface", (0, 0, -1), (0, 0, -0.03)),
        ("upper face", (0, 0, 1), (0, 0, 0.03)), ("front face", (0, 1, 0), (0, 0.04, 0)),
        ("back side", (0, -1, 0), (0, -0.04, 0)), ("left surface", (-1, 0, 0), (-0.05, 0, 0)),
        ("right face", (1, 0, 0), (0.05, 0, 0)),
    ],
)  # fmt: skip
def test_a_side_surface_is_the_plane_of_that_sides_layer_facing_that_side(word, normal, offset) -> None:
    f = compute_feature(BOX, word)
    assert f.kind is FeatureKind.PLANE and geometry_kind(word) is FeatureKind.PLANE
    np.testing.assert_allclose(f.direction, normal, atol=1e-9)
    np.testing.assert_allclose(f.point, C + np.array(offset), atol=1e-9)
    assert geometry_side(word) is not None


@settings(max_examples=40, deadline=None)
@given(st.floats(-3.0, 3.0), st.tuples(*[st.floats(-1.0, 1.0) for _ in range(3)]), st.sampled_from(list(Side)))
def test_a_side_surface_of_a_turned_box_faces_its_side(yaw, w, side) -> None:
    """Turning a box about the vertical keeps its top and bottom faces' normals vertical; any
    turn leaves every side surface's normal a unit vector on its side's half-space."""
    word = f"{side.value} surface"
    Rz = so3_exp(np.array([0.0, 0.0, yaw]))
    f = compute_feature((BOX - C) @ Rz.T + C, word)
    if side in (Side.TOP, Side.BOTTOM):
        np.testing.assert_allclose(f.direction, side.vector, atol=1e-9)
        np.testing.assert_allclose(f.point[:2], C[:2], atol=1e-9)
    g = compute_feature((BOX - C) @ so3_exp(np.array(w)).T + C, word)
    assert g.direction is not None
    assert float(np.linalg.norm(g.direction)) == pytest.approx(1.0)
    assert float(g.direction @ side.vector) >= 0.0


def test_a_side_surface_of_too_few_points_is_the_sides_direction() -> None:
    f = compute_feature(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]), "top surface")
    np.testing.assert_allclose(f.direction, (0, 0, 1))
    np.testing.assert_allclose(f.point, (0, 0, 1))


@pytest.mark.parametrize(
    ("word", "vec"),
    [("vertical axis", (0, 0, 1)), ("z axis", (0, 0, 1)), ("vertical direction", (0, 0, 1)),
     ("up direction", (0, 0, 1)), ("x axis", (1, 0, 0)), ("y axis", (0, 1, 0))],
)  # fmt: skip
def test_world_directions_are_the_worlds_axes_through_the_centre(word, vec) -> None:
    f = compute_feature(BOX, word)
    assert f.kind is FeatureKind.DIRECTION
    np.testing.assert_allclose(f.direction, vec)
    np.testing.assert_allclose(f.point, C, atol=1e-12)
    np.testing.assert_allclose(world_direction(word), vec)


def test_the_horizontal_plane_has_the_vertical_normal() -> None:
    f = compute_feature(BOX @ so3_exp(np.array([0.3, 0.2, 0.0])).T, "horizontal plane")
    assert f.kind is FeatureKind.PLANE
    np.testing.assert_allclose(f.direction, (0, 0, 1))
    assert world_direction("center") is None and world_direction("no such word") is None


def test_new_geometry_words_read_as_geometry_in_references() -> None:
    """ "the top surface of the shelf" is the shelf body's top surface (a geometry), and "the
    vertical axis of the table" the table's vertical axis."""
    assert parse_ref("the top surface of the shelf") == parse_ref("the top surface of the body of the shelf")
    assert parse_ref("the bottom surface of the blue cube").geometry == "bottom surface"
    assert parse_ref("the vertical axis of the table").geometry == "vertical axis"
    assert parse_ref("the surface of the table").part == "surface"  # unchanged


def test_normal_words() -> None:
    assert is_normal_word("normal") and is_normal_word("plane") and is_normal_word("surface")
    assert not is_normal_word("axis") and not is_normal_word("top surface") and not is_normal_word("center")


_V = st.tuples(*[st.floats(-1, 1) for _ in range(3)]).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=100, deadline=None)
@given(_V, _V, _V)
def test_an_outward_normal_points_away_from_the_interior(n, anchor, interior) -> None:
    n = np.array(n) / np.linalg.norm(n)
    out = orient_outward(n, np.array(anchor), np.array(interior))
    np.testing.assert_allclose(np.abs(out), np.abs(n))
    s = float(n @ (np.array(anchor) - np.array(interior)))
    if abs(s) >= 0.005:
        assert float(out @ (np.array(anchor) - np.array(interior))) > 0


def test_outward_falls_back_to_free_space_then_to_the_sign_rule() -> None:
    n, a = np.array([0.0, 1.0, 0.0]), np.zeros(3)
    on_plane = np.array([0.3, 0.0, 0.1])  # the interior is on the surface's own plane
    np.testing.assert_allclose(orient_outward(n, a, on_plane, np.array([0.0, -0.5, 0.0])), -n)
    np.testing.assert_allclose(orient_outward(n, a, on_plane, np.array([0.0, 0.5, 0.0])), n)
    np.testing.assert_allclose(orient_outward(n, a, on_plane, on_plane), n)
    np.testing.assert_allclose(orient_outward(-n, a), -n)


def test_a_region_box_ignores_a_stray_point() -> None:
    pts = np.vstack([BOX, [[5.0, 5.0, 5.0]]])
    b = region_box(pts)
    np.testing.assert_allclose(b.center, C, atol=1e-9)
    np.testing.assert_allclose(b.half, (0.05, 0.04, 0.03), atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(-2, 2) for _ in range(3)]), st.floats(0.02, 0.3))
def test_the_disk_of_a_ring_is_its_centre_axis_and_radius(w, r) -> None:
    R = so3_exp(np.array(w))
    th = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    ring = np.stack([r * np.cos(th), r * np.sin(th), np.zeros(64)], axis=1) @ R.T + C
    d = opening_disk(ring)
    np.testing.assert_allclose(d.center, C, atol=1e-9)
    assert abs(float(d.axis @ R[:, 2])) == pytest.approx(1.0, abs=1e-9)
    assert d.radius == pytest.approx(r, rel=1e-9)


def test_side_enum_is_unchanged() -> None:
    assert Side.TOP.vector.tolist() == [0.0, 0.0, 1.0]


def test_canonical_geometry_word_is_identity_on_known_words() -> None:
    """Every word the vocabulary knows is its own canonical word."""
    from geomanip.geometry.features import canonical_geometry_word, known_geometry_words

    assert all(canonical_geometry_word(w) == w for w in known_geometry_words())


@pytest.mark.parametrize(
    ("word", "canonical"),
    [
        ("bottom board", "bottom surface"), ("top shelf", "top surface"), ("Left Side Panel", "left surface"),
        ("front knob", "front"), ("exact center", "center"), ("pivot axis", "axis"), ("lid centre", "centre"),
        ("gizmo", None), ("very odd thing", None),
    ],
)  # fmt: skip
def test_canonical_geometry_word_of_unknown_phrases(word: str, canonical: str | None) -> None:
    """An unknown phrase maps to the known word it means, or to nothing; a mapped word is known."""
    from geomanip.geometry.features import canonical_geometry_word, is_geometry_word

    got = canonical_geometry_word(word)
    assert got == canonical
    assert got is None or is_geometry_word(got)
