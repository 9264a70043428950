"""Motion targets: Kabsch, rotation about a line, keypoint and move residuals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.constraints.motion import (
    kabsch_rotation,
    keypoint_fn,
    keypoints,
    move_direction,
    move_fn,
    rotate_about_line,
)
from geomanip.constraints.units import Band
from geomanip.errors import RelationError
from geomanip.geometry.pose import so3_exp

rotvecs = st.tuples(*[st.floats(-2.0, 2.0) for _ in range(3)]).map(np.array)


@settings(max_examples=50, deadline=None)
@given(rotvecs)
def test_kabsch_recovers_a_rotation_of_tracked_points(w) -> None:
    rng = np.random.default_rng(0)
    P = rng.normal(size=(30, 3))
    R = so3_exp(w)
    np.testing.assert_allclose(kabsch_rotation(P, P @ R.T + 0.3), R, atol=1e-9)


def test_kabsch_is_identity_for_equal_planar_or_unmatched_clouds() -> None:
    xs, ys = np.meshgrid(np.linspace(0, 1, 5), np.linspace(0, 0.5, 4))
    plane = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    np.testing.assert_allclose(kabsch_rotation(plane, plane), np.eye(3), atol=1e-12)
    np.testing.assert_allclose(kabsch_rotation(plane, plane[:-1]), np.eye(3))


def test_rotate_about_line_keeps_points_on_the_line() -> None:
    c, u = np.array([1.0, 2.0, 0.0]), np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(rotate_about_line(c + 0.3 * u, c, u, 1.0), c + 0.3 * u)
    np.testing.assert_allclose(rotate_about_line(c + np.array([1.0, 0, 0]), c, u, math.pi / 2), c + np.array([0, 1.0, 0]), atol=1e-12)


def test_keypoint_cost_zero_at_target_positive_off_it() -> None:
    k = keypoints(np.array([0.1, 0.2, 0.3]), np.eye(3))
    fn = keypoint_fn(k)
    world = [tuple(float(c) for c in p) for p in k]
    assert fn(world)[0] == 0.0
    moved = [(p[0] + 0.02, p[1], p[2]) for p in world]
    assert fn(moved)[0] > 0.015
    R = so3_exp(np.array([0.0, 0.0, math.radians(5)]))
    turned = [tuple(float(c) for c in (k[0] + R @ (p - k[0]))) for p in k]
    assert 0.03 < fn(turned)[0] < 0.09  # ≈ 5° in radians


def test_move_residual_and_direction() -> None:
    a0, b0 = np.zeros(3), np.array([1.0, 0.0, 0.0])
    u = move_direction(a0, b0, toward=False)
    np.testing.assert_allclose(u, [-1.0, 0.0, 0.0])
    fn = move_fn(a0, u, Band.exactly(0.3))
    assert fn([(-0.3, 0.0, 0.0)])[0] == pytest.approx(0.0, abs=1e-15)
    assert fn([(-0.3, 0.05, 0.0)])[0] > 0.04
    with pytest.raises(RelationError, match="coincide"):
        move_direction(a0, a0, toward=True)
