"""Voxel downsampling."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.errors import GeometryError
from geomanip.geometry.voxel import voxel_downsample


def test_one_mean_per_occupied_voxel() -> None:
    pts = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.11, 0.0, 0.0], [0.19, 0.0, 0.0]])
    out = voxel_downsample(pts, 0.1)
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out[0], [0.02, 0.02, 0.02])
    np.testing.assert_allclose(out[1], [0.15, 0.0, 0.0])


def test_downsampling_shrinks_and_keeps_the_centre_roughly() -> None:
    rng = np.random.default_rng(1)
    pts = rng.random((20000, 3))
    out = voxel_downsample(pts, 0.1)
    assert len(out) <= 1000
    np.testing.assert_allclose(out.mean(axis=0), pts.mean(axis=0), atol=0.01)


def test_result_does_not_depend_on_point_order() -> None:
    rng = np.random.default_rng(2)
    pts = rng.random((500, 3))
    a = voxel_downsample(pts, 0.2)
    b = voxel_downsample(pts[rng.permutation(500)], 0.2)
    np.testing.assert_allclose(a, b, atol=1e-12)


@pytest.mark.parametrize("size", [0.0, -1.0, float("nan")])
def test_bad_voxel_size_raises(size) -> None:
    with pytest.raises(GeometryError, match="voxel size"):
        voxel_downsample(np.zeros((3, 3)), size)


def test_empty_cloud_raises() -> None:
    with pytest.raises(GeometryError, match="empty"):
        voxel_downsample(np.zeros((0, 3)), 0.1)
