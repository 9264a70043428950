"""Point-cloud features: PCA directions, sign rule, extremes, degenerate inputs, words."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from geomanip.errors import GeometryError
from geomanip.geometry.features import (
    FeatureKind,
    Side,
    apply_sign_rule,
    axis,
    binormal,
    center,
    compute_feature,
    extreme_point,
    geometry_kind,
    geometry_side,
    known_geometry_words,
    normal,
    plane,
    symmetry_axis,
)
from geomanip.geometry.pose import quat_wxyz_to_matrix

quats = st.tuples(*[st.floats(-1, 1) for _ in range(4)]).filter(
    lambda q: sum(c * c for c in q) > 0.1
)


def cylinder(length: float = 0.3, radius: float = 0.02) -> np.ndarray:
    """A symmetric grid on a cylinder along +z (so its covariance is exactly diagonal)."""
    zs = np.linspace(-length / 2, length / 2, 31)
    th = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    Z, T = np.meshgrid(zs, th)
    return np.stack([radius * np.cos(T).ravel(), radius * np.sin(T).ravel(), Z.ravel()], axis=1)


def slab(a: float = 0.2, b: float = 0.1) -> np.ndarray:
    """A flat rectangular grid in the xy plane, longer along x."""
    xs, ys = np.meshgrid(np.linspace(-a / 2, a / 2, 21), np.linspace(-b / 2, b / 2, 11))
    return np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)


def _sign_margin(v: np.ndarray) -> float:
    a = np.sort(np.abs(v))
    return float(a[-1] - a[-2])


def _obeys_sign_rule(v: np.ndarray) -> bool:
    return bool(v[int(np.argmax(np.abs(v)))] > 0)


@settings(max_examples=60, deadline=None)
@given(quats, st.tuples(*[st.floats(-1, 1) for _ in range(3)]))
def test_axis_of_rotated_cylinder_is_rotated_axis(q, shift) -> None:
    """The axis of a rotated cylinder is R·ẑ, up to the sign rule."""
    R = quat_wxyz_to_matrix(np.array(q))
    pts = cylinder() @ R.T + np.array(shift)
    expected = R[:, 2]
    assume(_sign_margin(expected) > 1e-4)
    got = axis(pts)
    np.testing.assert_allclose(got, apply_sign_rule(expected), atol=1e-7)
    np.testing.assert_allclose(center(pts), shift, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(quats)
def test_normal_binormal_of_rotated_slab(q) -> None:
    """A rotated flat slab: normal = R·ẑ, axis = R·x̂, binormal = R·ŷ (sign rule each)."""
    R = quat_wxyz_to_matrix(np.array(q))
    pts = slab() @ R.T
    for got, col in ((normal(pts), 2), (axis(pts), 0), (binormal(pts), 1)):
        assume(_sign_margin(R[:, col]) > 1e-4)
        np.testing.assert_allclose(got, apply_sign_rule(R[:, col]), atol=1e-7)
    pl = plane(pts)
    np.testing.assert_allclose(pl.normal, normal(pts))
    np.testing.assert_allclose(pl.point, center(pts), atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_features_invariant_to_point_order(seed) -> None:
    """Shuffling the points changes no feature (beyond rounding)."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(200, 3)) * np.array([0.3, 0.1, 0.02])
    perm = rng.permutation(len(pts))
    for word in ("center", "axis", "normal", "binormal", "plane", "left edge", "top", "front point"):
        a = compute_feature(pts, word)
        b = compute_feature(pts[perm], word)
        np.testing.assert_allclose(a.point, b.point, atol=1e-12)
        if a.direction is not None:
            assert b.direction is not None
            np.testing.assert_allclose(a.direction, b.direction, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_sign_rule_holds_for_every_direction(seed) -> None:
    """The largest-magnitude component of an axis / normal / binormal is positive; unit norm."""
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(50, 3)) @ rng.normal(size=(3, 3))
    for fn in (axis, normal, binormal):
        v = fn(pts)
        assert _obeys_sign_rule(v)
        assert abs(np.linalg.norm(v) - 1.0) < 1e-12


def test_sign_rule_flips_negative_vectors() -> None:
    np.testing.assert_allclose(apply_sign_rule(np.array([0.1, -2.0, 0.5])), np.array([-0.1, 2.0, -0.5]) / np.linalg.norm([0.1, 2.0, 0.5]))
    with pytest.raises(GeometryError):
        apply_sign_rule(np.zeros(3))


def test_extreme_points_are_band_means() -> None:
    """Left / right / top … are the mean of the points in a band at the extreme."""
    xs = np.linspace(0.0, 1.0, 101)
    pts = np.stack([xs, np.zeros_like(xs), xs * 0.5], axis=1)
    left = extreme_point(pts, Side.LEFT)
    right = extreme_point(pts, Side.RIGHT)
    # band = 10 % of the extent: x ∈ [0, 0.1] → mean 0.05; x ∈ [0.9, 1] → mean 0.95.
    assert left[0] == pytest.approx(0.05, abs=1e-9)
    assert right[0] == pytest.approx(0.95, abs=1e-9)
    assert extreme_point(pts, Side.TOP)[2] == pytest.approx(0.475, abs=1e-9)
    assert extreme_point(pts, Side.BOTTOM)[2] == pytest.approx(0.025, abs=1e-9)
    assert compute_feature(pts, "left edge").kind is FeatureKind.POINT
    np.testing.assert_allclose(compute_feature(pts, "left edge").point, left)


def test_single_point_has_a_center_but_no_direction() -> None:
    p = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_allclose(center(p), p[0])
    with pytest.raises(GeometryError, match="at least 3"):
        axis(p)


@pytest.mark.parametrize(
    ("points", "fn", "match"),
    [
        (np.zeros((0, 3)), center, "empty"),
        (np.zeros((5, 2)), center, "shape"),
        (np.array([[0.0, 0, 0], [1, 1, 1]]), axis, "at least 3"),
        (np.array([[0.0, 0, 0], [np.nan, 0, 0], [1, 2, 3]]), center, "NaN"),
        (np.array([[0.0, 0, 0], [np.inf, 0, 0], [1, 2, 3]]), axis, "NaN or inf"),
        (np.ones((10, 3)), axis, "coincide"),
        (np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]), normal, "collinear"),
        (np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]), binormal, "collinear"),
        (np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0]), plane, "collinear"),
    ],
)
def test_degenerate_inputs_raise(points, fn, match) -> None:
    with pytest.raises(GeometryError, match=match):
        fn(points)


def test_collinear_cloud_still_has_an_axis() -> None:
    pts = np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0])
    np.testing.assert_allclose(axis(pts), np.array([1.0, 2, 3]) / np.linalg.norm([1.0, 2, 3]), atol=1e-12)


@pytest.mark.parametrize(
    ("word", "kind"),
    [
        ("center", FeatureKind.POINT),
        ("centre", FeatureKind.POINT),
        ("area", FeatureKind.POINT),
        ("tip", FeatureKind.POINT),
        ("edge", FeatureKind.POINT),
        ("left edge", FeatureKind.POINT),
        ("right point", FeatureKind.POINT),
        ("top", FeatureKind.POINT),
        ("axis", FeatureKind.DIRECTION),
        ("heading direction", FeatureKind.DIRECTION),
        ("heading", FeatureKind.DIRECTION),
        ("direction", FeatureKind.DIRECTION),
        ("normal", FeatureKind.DIRECTION),
        ("binormal", FeatureKind.DIRECTION),
        ("plane", FeatureKind.PLANE),
        ("surface", FeatureKind.PLANE),
        ("The Plane", FeatureKind.PLANE),
    ],
)
def test_geometry_words_map_to_kinds(word, kind) -> None:
    assert geometry_kind(word) is kind


def test_side_words() -> None:
    assert geometry_side("left edge") is Side.LEFT
    assert geometry_side("rightmost point") is Side.RIGHT
    assert geometry_side("bottom") is Side.BOTTOM
    assert geometry_side("center") is None


def test_unknown_geometry_word_lists_known_words() -> None:
    with pytest.raises(GeometryError) as info:
        geometry_kind("wobble")
    msg = str(info.value)
    assert "wobble" in msg
    for w in ("center", "axis", "normal", "plane", "left edge"):
        assert w in msg
    assert "center" in known_geometry_words()


def test_axis_of_a_fat_object_is_its_thin_direction() -> None:
    """A disc's axis is its normal; a long rod's and a tall can's axis is the long one."""
    th = np.linspace(0, 2 * np.pi, 36, endpoint=False)
    rings = [np.stack([r * np.cos(th), r * np.sin(th), np.full_like(th, z)], axis=1)
             for r in (0.03, 0.06) for z in (-0.005, 0.005)]
    disc = np.concatenate(rings)
    np.testing.assert_allclose(symmetry_axis(disc), [0.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(compute_feature(disc, "axis").direction, [0.0, 0.0, 1.0], atol=1e-9)
    # "heading direction" always takes the largest spread, even on a disc
    assert abs(compute_feature(disc, "heading direction").direction[2]) < 1e-9
    rod = cylinder()
    np.testing.assert_allclose(symmetry_axis(rod), [0.0, 0.0, 1.0], atol=1e-9)
    can = cylinder(length=0.12, radius=0.03)
    np.testing.assert_allclose(symmetry_axis(can), [0.0, 0.0, 1.0], atol=1e-9)
    blade = slab(0.2, 0.04)
    np.testing.assert_allclose(symmetry_axis(blade), [1.0, 0.0, 0.0], atol=1e-9)
