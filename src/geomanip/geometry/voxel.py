"""Voxel-grid downsampling of big point clouds.

Space is cut into cubes of side ``voxel_m`` aligned with the world origin; each occupied cube
is replaced by the mean of its points. The result is sorted by voxel index, so it does not
depend on the input's point order (up to floating-point summation order).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import GeometryError
from geomanip.geometry.features import check_cloud


def voxel_downsample(points: NDArray[np.float64], voxel_m: float) -> NDArray[np.float64]:
    """One point (the mean) per occupied voxel of side ``voxel_m`` metres; shape (M, 3), M ≤ N."""
    if not np.isfinite(voxel_m) or voxel_m <= 0.0:
        raise GeometryError(f"voxel size must be a positive number of metres, got {voxel_m!r}")
    P = check_cloud(points)
    keys = np.floor(P / voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((counts.shape[0], 3))
    np.add.at(sums, inverse, P)
    return sums / counts[:, None]
