"""Back-projection: the pinhole model inverted, invalid depth dropped, voxel downsampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from geomanip.envs.base import CameraIntrinsics
from geomanip.errors import PerceptionError
from geomanip.geometry.pose import so3_exp
from geomanip.perception.backproject import backproject, voxel_downsample

K = CameraIntrinsics(fx=200.0, fy=210.0, cx=31.5, cy=23.5, width=64, height=48)


def pose(w: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = so3_exp(w)
    T[:3, 3] = t
    return T


@settings(max_examples=30, deadline=None)
@given(
    u=st.integers(0, 63),
    v=st.integers(0, 47),
    d=st.floats(0.1, 5.0),
    w=st.tuples(*[st.floats(-2, 2)] * 3),
    t=st.tuples(*[st.floats(-1, 1)] * 3),
)
def test_projecting_a_backprojected_pixel_gives_the_pixel(u: int, v: int, d: float, w: tuple, t: tuple) -> None:
    T = pose(np.array(w), np.array(t))
    mask = np.zeros((48, 64), bool)
    mask[v, u] = True
    depth = np.full((48, 64), d, np.float32)
    (p,) = backproject(mask, depth, K, T)
    p_cam = T[:3, :3].T @ (p - T[:3, 3])
    assert p_cam[2] == pytest.approx(float(np.float32(d)), rel=1e-6)
    uv = (K.K @ (p_cam / p_cam[2]))[:2]
    np.testing.assert_allclose(uv, [u, v], atol=1e-6)


def test_a_fronto_parallel_plane_stays_a_plane() -> None:
    T = pose(np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.1, 1.0]))
    depth = np.full((48, 64), 2.0, np.float32)
    points = backproject(np.ones((48, 64), bool), depth, K, T)
    normal = T[:3, :3][:, 2]  # optical axis in world
    heights = (points - T[:3, 3]) @ normal
    np.testing.assert_allclose(heights, 2.0, atol=1e-6)
    assert len(points) == 48 * 64


def test_invalid_depth_is_dropped() -> None:
    depth = np.ones((48, 64), np.float32)
    depth[0, 0] = 0.0
    depth[0, 1] = np.inf
    depth[0, 2] = np.nan
    depth[0, 3] = 100.0  # far plane
    depth[0, 4] = -1.0
    points = backproject(np.ones((48, 64), bool), depth, K, np.eye(4))
    assert len(points) == 48 * 64 - 5
    assert np.all(np.isfinite(points))


def test_shape_mismatches_are_refused() -> None:
    with pytest.raises(PerceptionError, match="same"):
        backproject(np.ones((48, 64), bool), np.ones((48, 63)), K, np.eye(4))
    with pytest.raises(PerceptionError, match="intrinsics"):
        backproject(np.ones((10, 10), bool), np.ones((10, 10)), K, np.eye(4))
    with pytest.raises(PerceptionError, match="4, 4"):
        backproject(np.ones((48, 64), bool), np.ones((48, 64)), K, np.eye(3))


def test_voxel_downsample_keeps_one_mean_point_per_voxel() -> None:
    rng = np.random.default_rng(0)
    points = rng.uniform(0, 0.1, size=(2000, 3))
    out = voxel_downsample(points, 0.02)
    keys = np.floor(out / 0.02).astype(int)
    assert len(np.unique(keys, axis=0)) == len(out) <= 125
    assert len(out) < len(points)
    # each output is the mean of its voxel's points
    k0 = keys[0]
    members = points[np.all(np.floor(points / 0.02).astype(int) == k0, axis=1)]
    np.testing.assert_allclose(out[0], members.mean(axis=0))
    np.testing.assert_array_equal(voxel_downsample(points, 0.0), points)
