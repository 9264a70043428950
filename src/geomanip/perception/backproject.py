"""Back-projection of masked depth pixels to world-frame point clouds.

A pixel (u, v) — column u, row v, sampled at the pixel centre — with depth d (metres along the
optical axis) is, in the OpenCV camera frame,

    p_cam = ((u − cx) d / fx, (v − cy) d / fy, d),

and in the world ``p_world = R p_cam + t`` with ``T_world_camera = [R t; 0 1]``. Pixel centres
are at integer (u, v) here, matching MuJoCo's ``c = (W/2, H/2)`` convention for its renders.
Pixels with depth ≤ 0, non-finite depth or depth beyond ``max_depth_m`` are dropped.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import CameraIntrinsics, Observation
from geomanip.errors import PerceptionError

DEFAULT_MAX_DEPTH_M = 10.0
"""Depth beyond this is treated as background (MuJoCo reports the far plane there)."""


def backproject(
    mask: NDArray[np.bool_],
    depth_m: NDArray[np.floating],
    intrinsics: CameraIntrinsics,
    T_world_camera: NDArray[np.float64],
    *,
    max_depth_m: float = DEFAULT_MAX_DEPTH_M,
) -> NDArray[np.float64]:
    """World points (N, 3) of the pixels where ``mask`` is set and depth is valid."""
    mask = np.asarray(mask, dtype=bool)
    depth = np.asarray(depth_m, dtype=np.float64)
    if mask.shape != depth.shape or mask.ndim != 2:
        raise PerceptionError(f"mask {mask.shape} and depth {depth.shape} must be the same (H, W) shape")
    if depth.shape != (intrinsics.height, intrinsics.width):
        raise PerceptionError(
            f"depth is {depth.shape} but the intrinsics are for (H, W) = "
            f"({intrinsics.height}, {intrinsics.width})"
        )
    T = np.asarray(T_world_camera, dtype=np.float64)
    if T.shape != (4, 4):
        raise PerceptionError(f"T_world_camera must be (4, 4), got {T.shape}")
    valid = mask & np.isfinite(depth) & (depth > 0.0) & (depth < max_depth_m)
    v, u = np.nonzero(valid)
    d = depth[v, u]
    p_cam = np.stack(
        [(u - intrinsics.cx) * d / intrinsics.fx, (v - intrinsics.cy) * d / intrinsics.fy, d], axis=1
    )
    return np.asarray(p_cam @ T[:3, :3].T + T[:3, 3], dtype=np.float64)


def backproject_observation(
    obs: Observation, mask: NDArray[np.bool_], *, max_depth_m: float = DEFAULT_MAX_DEPTH_M
) -> NDArray[np.float64]:
    """:func:`backproject` with the observation's depth, intrinsics and camera pose."""
    return backproject(mask, obs.depth_m, obs.intrinsics, obs.T_world_camera, max_depth_m=max_depth_m)


def voxel_downsample(points: NDArray[np.float64], voxel_m: float) -> NDArray[np.float64]:
    """One point per occupied voxel of edge ``voxel_m`` (the mean of the points in it),
    ordered by voxel index; ``voxel_m ≤ 0`` returns a copy."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise PerceptionError(f"points must have shape (N, 3), got {pts.shape}")
    if voxel_m <= 0.0 or len(pts) == 0:
        return pts.copy()
    keys = np.floor(pts / voxel_m).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, pts)
    return np.asarray(sums / counts[:, None], dtype=np.float64)
