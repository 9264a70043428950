"""Occlusion by the robot, from the image alone, and where to move the arm to see past it.

A part's visible pixels are found by projecting its cloud (back-projected from those pixels)
into the camera: pixel ``(u, v) = (fx·x/z + cx, fy·y/z + cy)`` of the camera-frame point
``(x, y, z) = T_camera_world · p``. The part is **partly hidden by the robot** when robot
pixels (``Observation.robot_mask``) that are *in front* of it — depth smaller than the
nearest part pixel within ``ring_px`` by more than ``margin_m`` — border its mask: its cloud
is then incomplete (its centre is biased away from the arm). A robot pixel next to the part
but behind it (the part in front of the arm) is no occlusion.

The **look-away pose** is chosen from geometry, not by camera name: the arm is approximated
by a capsule of radius ``radius_m`` around a polyline from the robot's fixed shoulder to the
wrist column above the hand (the gripper points down), down to the fingertips; each candidate hand position in the reachable box is
scored by how many pixels of the region to be seen the projected capsule would cover in
front of it (each sample along the segment is a disc of radius ``f·r/z`` pixels), ties
broken by the distance the hand travels (the step cost: about 1 cm a step).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation, binary_erosion, grey_erosion

from geomanip.envs.base import Observation


@dataclass(frozen=True)
class Occlusion:
    """How much of a part's mask borders the robot in front of it.

    Attributes:
        pixels: the part's visible pixels (its cloud projected into the image).
        border: pixels on the mask's border.
        robot_front: robot pixels within the ring around the mask that are nearer the
            camera than the part there.
        occluded: ``robot_front ≥ min_pixels`` — the cloud is likely incomplete.
    """

    pixels: int
    border: int
    robot_front: int
    occluded: bool


def project(obs: Observation, points: NDArray[np.float64]
            ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64]]:
    """Pixel rows, columns and depths (metres, along the optical axis) of the world
    ``points`` (N, 3) that fall in ``obs``'s image in front of the camera."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    T = np.linalg.inv(np.asarray(obs.T_world_camera, dtype=np.float64))
    C = P @ T[:3, :3].T + T[:3, 3]
    K = obs.intrinsics
    z = C[:, 2]
    ok = z > 1e-6
    C, z = C[ok], z[ok]
    u = np.round(K.fx * C[:, 0] / z + K.cx).astype(np.int64)
    v = np.round(K.fy * C[:, 1] / z + K.cy).astype(np.int64)
    inside = (u >= 0) & (u < K.width) & (v >= 0) & (v < K.height)
    return v[inside], u[inside], z[inside]


def part_mask(obs: Observation, points: NDArray[np.float64]) -> NDArray[np.bool_]:
    """The (H, W) pixels the world ``points`` project to."""
    mask = np.zeros((obs.intrinsics.height, obs.intrinsics.width), dtype=bool)
    r, c, _ = project(obs, points)
    mask[r, c] = True
    return mask


def _valid_depth(obs: Observation) -> NDArray[np.float64]:
    d = np.asarray(obs.depth_m, dtype=np.float64)
    return np.where(np.isfinite(d) & (d > 0), d, np.inf)


def robot_occlusion(obs: Observation, points: NDArray[np.float64], *, ring_px: int = 2,
                    margin_m: float = 0.01, min_pixels: int = 4) -> Occlusion:
    """Whether the part seen as ``points`` (its cloud in this observation) is partly hidden
    by the robot: robot pixels within ``ring_px`` of its mask, nearer than the nearest part
    pixel there by more than ``margin_m``, number at least ``min_pixels``. No robot mask in
    the observation: never occluded."""
    mask = part_mask(obs, points)
    pixels = int(mask.sum())
    if obs.robot_mask is None or pixels == 0:
        return Occlusion(pixels, 0, 0, False)
    robot = np.asarray(obs.robot_mask, dtype=bool)
    border = int((mask & ~binary_erosion(mask)).sum())
    depth = _valid_depth(obs)
    size = 2 * ring_px + 1
    part_depth = np.where(mask, depth, np.inf)
    near_part = grey_erosion(part_depth, size=(size, size), mode="constant", cval=np.inf)
    ring = binary_dilation(mask, structure=np.ones((size, size), dtype=bool)) & ~mask
    front = ring & robot & np.isfinite(near_part) & (depth < near_part - margin_m)
    n = int(front.sum())
    return Occlusion(pixels, border, n, n >= min_pixels)


def hidden_region(obs: Observation, points: NDArray[np.float64] | None, *,
                  reach_px: int = 15) -> NDArray[np.bool_]:
    """The pixels to be seen: the part's mask plus the robot pixels within ``reach_px`` of
    it (where its hidden rest may be); with no cloud (a part never seen), every robot pixel
    (it may be anywhere behind the robot)."""
    robot = (np.asarray(obs.robot_mask, dtype=bool) if obs.robot_mask is not None
             else np.zeros((obs.intrinsics.height, obs.intrinsics.width), dtype=bool))
    if points is None or not len(points):
        return robot.copy()
    mask = part_mask(obs, points)
    size = 2 * reach_px + 1
    near = binary_dilation(mask, structure=np.ones((size, size), dtype=bool))
    return mask | (near & robot)


def arm_polyline(shoulder: NDArray[np.float64], hand: NDArray[np.float64], *,
                 wrist_rise_m: float = 0.3, fingertip_m: float = 0.06) -> NDArray[np.float64]:
    """The arm's axis as a polyline (4, 3), world metres: the fixed ``shoulder``, the wrist
    column above the hand (the gripper points down, so the forearm comes down vertically onto
    it from ``wrist_rise_m`` above), the hand, and its fingertips ``fingertip_m`` below."""
    h = np.asarray(hand, dtype=np.float64)
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([np.asarray(shoulder, dtype=np.float64), h + wrist_rise_m * up, h,
                     h - fingertip_m * up])


def arm_cover(obs: Observation, shoulder: NDArray[np.float64], hand: NDArray[np.float64],
              region: NDArray[np.bool_], *, radius_m: float = 0.06, wrist_rise_m: float = 0.3,
              fingertip_m: float = 0.06, step_m: float = 0.01) -> int:
    """Pixels of ``region`` that the arm's capsule — :func:`arm_polyline` with radius
    ``radius_m`` — covers in the image; a pixel counts when the covering sample is nearer
    than the scene there (the observed depth, plus the radius)."""
    line = arm_polyline(shoulder, hand, wrist_rise_m=wrist_rise_m, fingertip_m=fingertip_m)
    pieces = []
    for a, b in zip(line[:-1], line[1:], strict=True):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step_m)) + 1)
        pieces.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    rows, cols, z = project(obs, np.concatenate(pieces))
    if not len(rows):
        return 0
    ys, xs = np.nonzero(region)
    if not len(ys):
        return 0
    depth = _valid_depth(obs)[ys, xs]
    f = 0.5 * (obs.intrinsics.fx + obs.intrinsics.fy)
    rad = f * radius_m / z
    covered = np.zeros(len(ys), dtype=bool)
    for r, c, zz, rr in zip(rows, cols, z, rad, strict=True):
        hit = (ys - r) ** 2 + (xs - c) ** 2 <= rr * rr
        covered |= hit & (zz < depth + radius_m)
    return int(covered.sum())


def look_away_pose(obs: Observation, region: NDArray[np.bool_], shoulder: NDArray[np.float64],
                   low: NDArray[np.float64], high: NDArray[np.float64],
                   current: NDArray[np.float64], *, radius_m: float = 0.06,
                   per_axis: int = 5, heights: tuple[float, ...] = (0.25, 0.35),
                   px_per_cm: float = 0.5, obstacles: NDArray[np.float64] | None = None,
                   clearance_m: float = 0.05, fingertip_m: float = 0.06
                   ) -> tuple[NDArray[np.float64], int, int]:
    """The hand position in the box ``[low, high]`` (metres) whose arm capsule covers fewest
    pixels of ``region`` (:func:`arm_cover`), the travel from ``current`` breaking near ties:
    score ``covered_px + px_per_cm · travel_cm`` (the hand moves about 1 cm a step).
    Candidates: a ``per_axis × per_axis`` grid in x, y at each of ``heights`` (clipped to
    the box), and ``current`` itself. With ``obstacles`` (world points the camera sees, not
    the robot's), a candidate is kept only when the hand's path to it — straight up to its
    height, then straight across — keeps the hand and its fingertips (``fingertip_m`` below)
    ``clearance_m`` from every obstacle point. Returns the position, its covered pixels and
    the covered pixels at ``current``."""
    lo = np.asarray(low, dtype=np.float64)
    hi = np.asarray(high, dtype=np.float64)
    cur = np.asarray(current, dtype=np.float64)
    now = arm_cover(obs, shoulder, cur, region, radius_m=radius_m)
    best, best_score, best_cover = cur, float(now), now
    tree = None
    if obstacles is not None and len(obstacles):
        from scipy.spatial import cKDTree

        tree = cKDTree(np.asarray(obstacles, dtype=np.float64).reshape(-1, 3))
    for z in heights:
        for x in np.linspace(lo[0], hi[0], per_axis):
            for y in np.linspace(lo[1], hi[1], per_axis):
                p = np.clip(np.array([x, y, z]), lo, hi)
                if tree is not None and not _path_clear(tree, cur, p, clearance_m, fingertip_m):
                    continue
                cover = arm_cover(obs, shoulder, p, region, radius_m=radius_m)
                score = cover + px_per_cm * 100.0 * float(np.linalg.norm(p - cur))
                if score < best_score:
                    best, best_score, best_cover = p, score, cover
    return best, best_cover, now


def _path_clear(tree: object, start: NDArray[np.float64], goal: NDArray[np.float64],
                clearance_m: float, fingertip_m: float, step_m: float = 0.01) -> bool:
    """Whether the hand's path from ``start`` (up to ``goal``'s height when higher, then
    across to ``goal``) keeps the hand and its fingertips ``clearance_m`` from the points
    in ``tree`` (a ``scipy.spatial.cKDTree``)."""
    corner = np.array([start[0], start[1], max(start[2], goal[2])])
    pts = []
    for a, b in ((start, corner), (corner, goal)):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step_m)) + 1)
        pts.append(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
    P = np.concatenate(pts)
    P = np.concatenate([P, P - np.array([0.0, 0.0, fingertip_m])])
    d, _ = tree.query(P)  # type: ignore[attr-defined]
    return bool(np.min(d) >= clearance_m)


def scene_points(obs: Observation, *, max_points: int = 4000) -> NDArray[np.float64]:
    """World points of everything the camera sees except the robot (at most
    ``max_points``, evenly thinned), from the depth image: the obstacles a look-away motion
    must keep clear of."""
    from geomanip.perception.backproject import backproject_observation

    ok = np.ones(np.asarray(obs.depth_m).shape, dtype=bool)
    if obs.robot_mask is not None:
        ok &= ~np.asarray(obs.robot_mask, dtype=bool)
    P = backproject_observation(obs, ok)
    return P[:: max(1, len(P) // max_points)]
