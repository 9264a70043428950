"""Fitting an upright box frame (a shelf) to its points, and the masked median depth filter."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from geomanip.errors import PerceptionError
from geomanip.perception.depth_filter import depth_noise_m, masked_median_depth
from geomanip.perception.frame_fit import (
    MIN_POINTS,
    UprightFrame,
    fit_upright_frame,
    points_in_region,
)

# A shelf in its own frame (origin: bottom centre of the front face; metres): side walls
# 0.02 m thick with outer faces at x = ±0.12, boards 0.02 m thick, back wall at y = 0.18–0.20,
# 0.66 m tall.
HALF_W, DEPTH, HEIGHT, T = 0.12, 0.20, 0.66, 0.02


def _rect(rng: np.random.Generator, n: int, lo: tuple[float, float, float], hi: tuple[float, float, float]) -> NDArray[np.float64]:
    """``n`` points uniform on the axis-aligned rectangle (one extent is zero) lo–hi."""
    return np.asarray(rng.uniform(lo, hi, size=(n, 3)), dtype=np.float64)


def _shelf_local(rng: np.random.Generator) -> NDArray[np.float64]:
    """Points on the faces a camera in front and to the left sees (sampled by area)."""
    density = 60_000  # points per m²
    faces = [
        ((-HALF_W, 0.0, 0.0), (-HALF_W, DEPTH, HEIGHT)),  # left wall, outer face
        ((HALF_W - T, 0.0, 0.0), (HALF_W - T, DEPTH - T, HEIGHT)),  # right wall, inner face
        ((-HALF_W, 0.0, 0.0), (-HALF_W + T, 0.0, HEIGHT)),  # front edges of the walls
        ((HALF_W - T, 0.0, 0.0), (HALF_W, 0.0, HEIGHT)),
        ((-HALF_W, 0.0, HEIGHT - T), (HALF_W, 0.0, HEIGHT)),  # top board's front edge
        ((-HALF_W + T, 0.0, 0.23), (HALF_W - T, 0.0, 0.25)),  # middle board's front edge
        ((-HALF_W + T, 0.0, 0.25), (HALF_W - T, DEPTH - T, 0.25)),  # middle board's top
        ((-HALF_W + T, 0.0, 0.06), (HALF_W - T, DEPTH - T, 0.06)),  # bottom board's top
        ((-HALF_W + T, DEPTH - T, 0.0), (HALF_W - T, DEPTH - T, HEIGHT)),  # back wall
    ]
    parts = []
    for lo, hi in faces:
        ext = sorted(abs(h - lo_) for lo_, h in zip(lo, hi, strict=True))
        parts.append(_rect(rng, max(10, int(density * ext[1] * ext[2])), lo, hi))
    return np.concatenate(parts)


def _placed(local: NDArray[np.float64], yaw_deg: float, origin: NDArray[np.float64]) -> NDArray[np.float64]:
    return UprightFrame(origin=origin, yaw_rad=float(np.radians(yaw_deg)), width_m=0.0, height_m=0.0).to_world(local)


@pytest.mark.parametrize("yaw_deg", [-25.0, -8.0, 0.0, 3.0, 17.0])
@pytest.mark.parametrize("noise_m", [0.0, 0.005])
def test_the_fit_recovers_a_placed_shelfs_frame(yaw_deg: float, noise_m: float) -> None:
    """A shelf placed with a known yaw and origin, its points noisy or not, gives back its
    frame: origin within 4 mm (8 mm with 5 mm noise: the edge quantiles move out by about
    σ), yaw within 0.5°, height within 1 cm."""
    rng = np.random.default_rng(int(yaw_deg * 10) + 1000)
    origin = np.array([0.07, 0.74, 0.0])
    world = _placed(_shelf_local(rng), yaw_deg, origin)
    world = world + rng.normal(0.0, noise_m, size=world.shape)
    frame = fit_upright_frame(world, support_z_m=0.0)
    tol = 0.004 if noise_m == 0.0 else 0.008
    assert np.linalg.norm(frame.origin - origin) < tol, frame.origin - origin
    assert abs(np.degrees(frame.yaw_rad) - yaw_deg) < 0.5
    assert frame.height_m == pytest.approx(HEIGHT, abs=0.01)


def test_without_a_support_the_bottom_is_the_objects_own_lowest_points() -> None:
    """``support_z_m=None``: the origin's height is the low quantile of the object's z (within
    1 cm of its bottom)."""
    rng = np.random.default_rng(3)
    origin = np.array([-0.1, 0.8, 0.02])
    frame = fit_upright_frame(_placed(_shelf_local(rng), 0.0, origin))
    assert frame.origin[2] == pytest.approx(0.02, abs=0.01)


def test_the_fit_is_robust_to_a_few_stray_points() -> None:
    """1 % of the points scattered up to 10 cm around (mixed pixels at the silhouette) move
    the origin by under 3 mm and the yaw by under 0.5° (quantiles, not extremes)."""
    rng = np.random.default_rng(4)
    origin = np.array([0.0, 0.85, 0.0])
    world = _placed(_shelf_local(rng), 5.0, origin)
    stray = world[rng.choice(len(world), len(world) // 100)] + rng.uniform(-0.1, 0.1, size=(len(world) // 100, 3))
    frame = fit_upright_frame(np.concatenate([world, stray]), support_z_m=0.0)
    assert np.linalg.norm(frame.origin - origin) < 0.003
    assert abs(np.degrees(frame.yaw_rad) - 5.0) < 0.5


def test_local_and_world_coordinates_are_inverse() -> None:
    """to_world ∘ to_local is the identity and R is a rotation about +z."""
    rng = np.random.default_rng(5)
    frame = UprightFrame(origin=np.array([0.1, 0.2, 0.3]), yaw_rad=0.4, width_m=0.2, height_m=0.5)
    p = rng.normal(size=(20, 3))
    np.testing.assert_allclose(frame.to_world(frame.to_local(p)), p, atol=1e-12)
    R = frame.rotation
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, 1.0])


def test_points_in_region_is_the_box_in_the_frame() -> None:
    """Local points inside the box (half size shrunk by 1 mm) are in; outside (grown by 1 mm)
    are out, whatever the frame's yaw and origin."""
    rng = np.random.default_rng(6)
    frame = UprightFrame(origin=np.array([0.3, -0.2, 0.1]), yaw_rad=-0.7, width_m=0.2, height_m=0.5)
    centre, half = np.array([0.0, 0.1, 0.3]), np.array([0.11, 0.1, 0.07])
    inside = centre + rng.uniform(-1, 1, size=(200, 3)) * (half - 0.001)
    direction = rng.normal(size=(200, 3))
    axis = np.argmax(np.abs(direction) / half, axis=1)
    outside = centre + rng.uniform(-1, 1, size=(200, 3)) * half
    outside[np.arange(200), axis] = centre[axis] + np.sign(direction[np.arange(200), axis]) * (half[axis] + 0.001)
    region = ((0.0, 0.1, 0.3), (0.11, 0.1, 0.07))
    assert points_in_region(frame, frame.to_world(inside), region).all()
    assert not points_in_region(frame, frame.to_world(outside), region).any()


def test_too_few_or_non_finite_points_say_so() -> None:
    """A cloud too small to fit, or with non-finite points, raises PerceptionError saying why."""
    with pytest.raises(PerceptionError, match=f"at least {MIN_POINTS} points"):
        fit_upright_frame(np.zeros((5, 3)))
    bad = np.ones((100, 3))
    bad[3, 1] = np.nan
    with pytest.raises(PerceptionError, match="non-finite"):
        fit_upright_frame(bad)
    with pytest.raises(PerceptionError, match=r"shape \(N, 3\)"):
        fit_upright_frame(np.zeros((100, 2)))


def test_masked_median_reduces_noise_and_keeps_edges() -> None:
    """On a noisy plane the 5 × 5 masked median leaves < 0.4 σ; beside a far object it takes
    nothing from the other mask's depth; pixels outside the mask keep their depth."""
    rng = np.random.default_rng(8)
    h, w, sigma = 60, 80, 0.01
    depth = np.full((h, w), 1.0) + rng.normal(0.0, sigma, (h, w))
    depth[:, w // 2 :] += 1.0  # a second object 1 m behind, right half
    near = np.zeros((h, w), dtype=bool)
    near[:, : w // 2] = True
    out = masked_median_depth(depth, near, 2)
    assert np.std(out[:, : w // 2] - 1.0) < 0.4 * sigma
    assert np.abs(out[:, : w // 2] - 1.0).max() < 4 * sigma  # the edge column took no far depth
    np.testing.assert_array_equal(out[:, w // 2 :], depth[:, w // 2 :])
    holes = depth.copy()
    holes[::3, ::3] = 0.0  # dropped pixels take no part and stay dropped
    out = masked_median_depth(holes, near, 2)
    assert np.all(out[::3, ::3] == 0.0)
    with pytest.raises(PerceptionError, match="same"):
        masked_median_depth(depth, near[:, :10])


@pytest.mark.parametrize("sigma", [0.0, 0.001, 0.005, 0.01])
def test_depth_noise_estimate_sees_noise_not_slant(sigma: float) -> None:
    """On a steeply slanted plane (depth 1.0–2.5 m across the image) the estimate is the
    added noise's σ within 20 % (under 0.1 mm with none): a plane's slant is not noise."""
    rng = np.random.default_rng(9)
    h, w, f = 120, 160, 150.0
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    # The plane n·p = 1 with n = (0.4, 0.2, 0.7): d = 1 / (n · ((u − cx)/f, (v − cy)/f, 1)).
    depth = 1.0 / (0.4 * (u - w / 2) / f + 0.2 * (v - h / 2) / f + 0.7)
    assert depth.min() > 1.0 and depth.max() < 2.5
    mask = np.ones((h, w), dtype=bool)
    got = depth_noise_m(depth + rng.normal(0.0, sigma, depth.shape), mask)
    assert got == pytest.approx(sigma, rel=0.2, abs=1e-4)
