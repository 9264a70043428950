"""Compiled stages solved by the sub-goal solver end with every term below tolerance."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.constraints.compile import compile_stage
from geomanip.solver.subgoal import solve_subgoal
from tests.constraints.test_compile import BALL, CLOUDS, CUP_C, HANDLE, START, _stage

PROBLEMS = [
    (
        BALL,
        (
            "the center of the body of the ball is directly above the center of the body of the cup by 10 cm",
            "the heading direction of the gripper approach of the robot is parallel to the normal of the surface of the table",
        ),
    ),
    (HANDLE, ("the area of the handle of the teapot rotates around the normal of the handle of the teapot by 30 degrees",)),
    (
        None,
        (
            "the heading direction of the gripper approach of the robot colinear with the center of the body of the cup",
            "the distance between the center of the gripper of the robot and the center of the body of the cup is around 20 cm",
            "the heading direction of the gripper binormal of the robot is perpendicular to the heading direction of the handle of the teapot",
        ),
    ),
]


@pytest.mark.parametrize(("grasped", "descs"), PROBLEMS, ids=["above+approach", "rotate", "colinear+distance+binormal"])
def test_solved_pose_satisfies_every_term(grasped, descs) -> None:
    cs = compile_stage(_stage(*descs), CLOUDS, START, grasped)
    res = solve_subgoal(list(cs.subgoal), START)
    assert res.satisfied, res.costs
    for term in cs.subgoal:
        assert term.value(res.x) < term.tolerance


def test_solution_is_physically_right_for_directly_above() -> None:
    cs = compile_stage(_stage(PROBLEMS[0][1][0]), CLOUDS, START, BALL)
    res = solve_subgoal(list(cs.subgoal), START)
    ball = res.pose.apply(START.inverse().apply(CLOUDS.get(BALL))).mean(axis=0)
    np.testing.assert_allclose(ball, CUP_C + np.array([0.0, 0.0, 0.1]), atol=2e-3)


def test_cost_matrix_matches_single_evaluations() -> None:
    cs = compile_stage(_stage(*PROBLEMS[2][1]), CLOUDS, START, None)
    X = np.random.default_rng(0).normal(size=(5, 6))
    C = cs.cost_matrix(X)
    assert C.shape == (5, 3)
    for k in range(5):
        for j, t in enumerate(cs.terms):
            assert C[k, j] == t.value(X[k])
