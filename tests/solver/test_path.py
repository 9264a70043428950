"""The path solver: endpoints, path constraints at the control points, waypoint spacing."""

from __future__ import annotations

import math

import numpy as np

from geomanip.geometry.pose import Pose, so3_exp
from geomanip.solver.config import SolverConfig
from geomanip.solver.path import densify, interpolate, pose_distance, solve_path
from tests.solver.handmade_terms import AxisAlign, DistanceTo

R0 = np.eye(3)
PIVOT = np.array([0.0, 0.0, 0.3])
START = Pose(R0, np.array([0.2, 0.0, 0.3]))
GOAL = Pose(so3_exp(np.array([0, 0, math.pi / 2])), np.array([0.0, 0.2, 0.3]))


def test_control_points_satisfy_the_path_constraint_and_end_at_the_poses() -> None:
    # Orbit: the centre keeps 20 cm from the pivot; a straight-line interpolation would cut
    # the corner (14 cm at the midpoint).
    term = DistanceTo("distance to pivot remains 20 cm", PIVOT, 0.2)
    res = solve_path([term], START, GOAL)
    assert res.optimized and res.satisfied
    assert res.control_points[0] == START and res.control_points[-1] == GOAL
    assert res.waypoints[0] == START and res.waypoints[-1] == GOAL
    assert len(res.control_points) == SolverConfig().n_control_points + 2
    for p, c in zip(res.control_points[1:-1], res.control_costs[1:-1], strict=True):
        assert abs(np.linalg.norm(p.translation - PIVOT) - 0.2) < 1e-3
        assert c[term.name] < term.tolerance
    mid = interpolate(START, GOAL, 0.5)
    assert term.value(np.concatenate([mid.translation, np.zeros(3)])) > 1e-3  # it had work to do


def test_waypoints_are_dense() -> None:
    res = solve_path([DistanceTo("r", PIVOT, 0.2)], START, GOAL, SolverConfig())
    for a, b in zip(res.waypoints[:-1], res.waypoints[1:], strict=True):
        dt, ang = pose_distance(a, b)
        assert dt <= 0.01 + 1e-9 and ang <= math.radians(5) + 1e-9


def test_without_path_terms_it_interpolates() -> None:
    res = solve_path([], START, GOAL)
    assert not res.optimized and res.iterations == 0
    K = SolverConfig().n_control_points
    for k, p in enumerate(res.control_points[1:-1], start=1):
        q = interpolate(START, GOAL, k / (K + 1))
        np.testing.assert_allclose(p.translation, q.translation)
        np.testing.assert_allclose(p.rotation, q.rotation)


def test_translation_only_path_keeps_rotation() -> None:
    goal = Pose(R0, np.array([0.0, 0.2, 0.3]))
    term = DistanceTo("distance to pivot remains 20 cm", PIVOT, 0.2)
    keep = AxisAlign("approach stays along z", R0, 2, np.array([0, 0, 1.0]))
    res = solve_path([term, keep], START, goal, SolverConfig(translation_only=True))
    assert res.satisfied
    for p in res.waypoints:
        np.testing.assert_array_equal(p.rotation, R0)


def test_densify_keeps_the_given_poses() -> None:
    poses = [START, GOAL]
    dense = densify(poses, 0.05, 30.0)
    assert dense[0] == START and dense[-1] == GOAL and len(dense) >= 4
