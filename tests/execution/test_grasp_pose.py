"""Grasp poses from a part's cloud and carrying clear of the scene: geometric properties."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.errors import GeometryError
from geomanip.execution.clearance import carry_waypoints
from geomanip.execution.grasp_pose import (
    GraspCandidate,
    completed_cloud,
    fingers_clear,
    top_down_candidates,
    top_down_rotation,
)
from geomanip.geometry.pose import Pose

RNG = np.random.default_rng(0)
DOWN = top_down_rotation(np.array([0.0, 1.0, 0.0]))


def _box(centre: tuple[float, float, float], half: tuple[float, float, float], n: int = 3000,
         yaw: float = 0.0) -> np.ndarray:
    p = RNG.uniform(-1.0, 1.0, size=(n, 3)) * np.asarray(half)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return p @ R.T + np.asarray(centre)


def _ring(centre: tuple[float, float, float], radius: float, height: float, n: int = 3000) -> np.ndarray:
    a = RNG.uniform(0.0, 2 * np.pi, n)
    z = RNG.uniform(0.0, height, n)
    return np.stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), centre[2] + z], 1)


@pytest.mark.parametrize("yaw", [0.0, 0.4, 1.2, 2.0])
def test_body_grasp_closes_across_the_narrow_width(yaw: float) -> None:
    P = _box((0.1, 0.2, 0.05), (0.02, 0.06, 0.05), yaw=yaw)
    cands = top_down_candidates(P, np.array([0.1, 0.2, 0.05]), current_binormal=np.array([0.0, 1.0, 0.0]),
                                shoulder=np.array([-0.6, 0.0, 0.3]))
    best = cands[0]
    assert best.kind == "body"
    narrow = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    assert abs(float(best.rotation[:, 1] @ narrow)) > np.cos(np.deg2rad(10.0))
    assert best.width_m == pytest.approx(0.04, abs=0.01)
    R = best.rotation
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) == pytest.approx(1.0)
    assert np.allclose(R[:, 2], [0.0, 0.0, -1.0])
    # the grasp height stays inside the part: below its top, above its bottom
    assert 0.0 < best.point[2] < 0.1


def test_a_wide_part_is_taken_by_its_rim_with_a_radial_binormal() -> None:
    P = _ring((0.0, 0.0, 0.0), 0.07, 0.05)
    cands = top_down_candidates(P, np.zeros(3), current_binormal=np.array([1.0, 0.0, 0.0]),
                                shoulder=np.array([-0.6, 0.0, 0.3]))
    assert cands and all(c.kind == "rim" for c in cands)
    first = cands[0]
    radial = first.point[:2] / np.linalg.norm(first.point[:2])
    assert abs(float(first.rotation[:2, 1] @ radial)) > 0.99
    assert first.point[0] < 0.0  # the side nearer the shoulder first
    assert first.point[2] == pytest.approx(0.05 - 0.025, abs=0.01)


def test_the_binormal_sign_nearer_the_current_one_comes_first() -> None:
    P = _box((0.0, 0.0, 0.05), (0.02, 0.06, 0.05))
    for now in (np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.0])):
        best = top_down_candidates(P, np.array([0.0, 0.0, 0.05]), current_binormal=now,
                                   shoulder=np.array([-0.6, 0.0, 0.3]))[0]
        assert float(best.rotation[:, 1] @ now) > 0.9


def test_completion_mirrors_the_hidden_back() -> None:
    """The camera sees the front half of a 6 cm can: the completed cloud is the whole width,
    so the visible depth (3 cm) is never taken as the narrowest width."""
    full = _ring((0.0, 0.0, 0.0), 0.03, 0.1)
    cam = np.array([1.0, 0.0, 0.5])
    front = full[full[:, 0] > 0.0]
    done = completed_cloud(front, np.zeros(3), cam)
    depth = np.percentile(done[:, 0], 98) - np.percentile(done[:, 0], 2)
    assert depth == pytest.approx(0.06, abs=0.006)
    cands = top_down_candidates(front, np.zeros(3), current_binormal=np.array([0.0, 1.0, 0.0]),
                                shoulder=np.array([-0.6, 0.0, 0.3]), camera_position=cam)
    assert cands[0].width_m > 0.05


def test_fingers_clear_rejects_a_wall_beside_a_finger() -> None:
    cand = GraspCandidate(np.array([0.0, 0.0, 0.1]), DOWN, 0.01, "rim")
    wall = _box((0.0, 0.02, 0.1), (0.05, 0.003, 0.05))
    far = _box((0.0, 0.2, 0.1), (0.05, 0.003, 0.05))
    assert not fingers_clear(cand, wall)
    assert fingers_clear(cand, far)
    assert fingers_clear(cand, np.zeros((0, 3)))


def test_an_empty_cloud_is_an_error() -> None:
    with pytest.raises(GeometryError):
        top_down_candidates(np.zeros((0, 3)), np.zeros(3), current_binormal=np.array([0.0, 1.0, 0.0]),
                            shoulder=np.zeros(3))


def test_carry_goes_straight_when_clear_and_over_an_obstacle_when_not() -> None:
    start = Pose(DOWN, np.array([0.0, 0.0, 0.30]))
    goal = Pose(DOWN, np.array([0.4, 0.0, 0.15]))
    held = _box((0.0, 0.0, 0.25), (0.04, 0.04, 0.03), n=500)  # bottom 8 cm below the hand
    floor = _box((0.2, 0.0, 0.0), (0.3, 0.3, 0.001), n=2000)
    wps, _info = carry_waypoints(start, goal, held, floor)
    assert wps == [goal]
    wall = _box((0.2, 0.0, 0.15), (0.01, 0.2, 0.15), n=2000)  # 30 cm high, between
    wps, info = carry_waypoints(start, goal, held, np.concatenate([floor, wall]))
    assert len(wps) == 3 and wps[-1] == goal
    safe = wps[1].translation[2]
    bottom = safe - (0.30 - float(held[:, 2].min()))  # the held object's bottom up there
    assert bottom >= float(wall[:, 2].max()) + 0.025 - 1e-6  # clears the wall's top
    assert info["safe_height_m"] == pytest.approx(safe, abs=1e-4)
    assert np.allclose(wps[1].translation[:2], goal.translation[:2])


def test_carry_ignores_the_goal_support() -> None:
    """The plate under the goal is where the object goes: it never forces a detour."""
    start = Pose(DOWN, np.array([0.0, 0.0, 0.30]))
    goal = Pose(DOWN, np.array([0.4, 0.0, 0.10]))
    held = _box((0.0, 0.0, 0.27), (0.04, 0.04, 0.02), n=500)
    plate = _box((0.4, 0.0, 0.05), (0.08, 0.08, 0.01), n=1000)
    wps, _info = carry_waypoints(start, goal, held, plate)
    assert wps == [goal]


def test_a_rim_circle_is_fitted_and_noise_is_refused() -> None:
    from geomanip.execution.grasp_pose import fit_circle

    a = RNG.uniform(0.3, 2.6, 200)  # two thirds of a ring, as a camera sees a mug's rim
    xy = np.stack([0.1 + 0.045 * np.cos(a), -0.2 + 0.045 * np.sin(a)], 1) + RNG.normal(0, 0.001, (200, 2))
    fit = fit_circle(xy)
    assert fit is not None
    centre, r = fit
    assert np.linalg.norm(centre - [0.1, -0.2]) < 0.003 and r == pytest.approx(0.045, abs=0.003)
    assert fit_circle(RNG.uniform(-0.1, 0.1, (200, 2))) is None  # a filled square is no rim
    assert fit_circle(xy[:5]) is None


def test_the_palm_must_miss_a_neighbour_of_a_body_grasp() -> None:
    """A flat box's grasp whose hand, 3.5 cm over the pads, would meet the jar beside it along
    the binormal is refused; turned 90° (the jar off the hand's length) it is not."""
    along_y = GraspCandidate(np.array([0.0, 0.0, 0.01]), top_down_rotation(np.array([0.0, 1.0, 0.0])),
                             0.045, "body")
    across = GraspCandidate(np.array([0.0, 0.0, 0.01]), top_down_rotation(np.array([1.0, 0.0, 0.0])),
                            0.045, "body")
    jar = _box((0.0, -0.08, 0.04), (0.03, 0.01, 0.04), n=800)  # 8 cm tall, 8 cm away along y
    assert not fingers_clear(along_y, jar)
    assert fingers_clear(across, jar)
    rim = GraspCandidate(along_y.point, along_y.rotation, 0.01, "rim")
    assert fingers_clear(rim, jar)  # a rim grasp's hand is above the part's own top
