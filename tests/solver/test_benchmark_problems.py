"""The sub-goal solver recovers known satisfying poses on a fast subset of the benchmark."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.bench import solver_problems as sp
from geomanip.constraints.compile import compile_stage
from geomanip.geometry.pose import x_from_pose
from geomanip.solver.config import SolverConfig
from geomanip.solver.path import solve_path
from geomanip.solver.subgoal import solve_subgoal

FAST = (
    sp.knife_above_carrot(0, 500),
    sp.grasp_handle(1, 500),
    sp.block_above(2, 500),
    sp.door_rotate(0, 500),
    sp.orbit(0, 500),
    sp.teapot_tilt(0, 500),
    sp.drawer_pull(1, 500),
    sp.button_colinear(0, 500),
)


def _x(p, pose):
    x = x_from_pose(pose, p.start_pose.rotation)
    if p.translation_only:
        x[3:] = 0.0
    return x


@pytest.mark.parametrize("p", FAST, ids=lambda p: p.name)
def test_recovers_a_satisfying_pose(p) -> None:
    cs = compile_stage(p.stage, p.clouds, p.start_pose, p.grasped)
    # the scene is built right: the known pose satisfies every term, the start does not
    assert all(t.value(_x(p, p.known_pose)) < t.tolerance for t in cs.subgoal)
    assert not all(t.value(_x(p, p.start_pose)) < t.tolerance for t in cs.subgoal)
    res = solve_subgoal(cs.subgoal, cs.start_pose, SolverConfig(translation_only=p.translation_only))
    assert res.satisfied, dict(res.costs)
    for t in cs.subgoal:
        assert t.value(res.x) < t.tolerance
    if p.translation_only:
        np.testing.assert_array_equal(res.pose.rotation, p.start_pose.rotation)
        # a translation-only problem here has one satisfying translation: the known one
        np.testing.assert_allclose(res.pose.translation, p.known_pose.translation, atol=0.01)


@pytest.mark.parametrize("p", [q for q in FAST if q.has_path], ids=lambda p: p.name)
def test_path_control_points_satisfy_path_constraints(p) -> None:
    cs = compile_stage(p.stage, p.clouds, p.start_pose, p.grasped)
    cfg = SolverConfig(translation_only=p.translation_only)
    goal = solve_subgoal(cs.subgoal, cs.start_pose, cfg).pose
    path = solve_path(cs.path, cs.start_pose, goal, cfg)
    assert path.optimized and path.satisfied
    assert path.control_points[0] == cs.start_pose and path.control_points[-1] == goal
    for pose in path.control_points[1:-1]:
        x = _x(p, pose)
        assert all(t.value(x) < t.tolerance for t in cs.path)


def test_all_problems_are_well_formed() -> None:
    probs = sp.all_problems()
    assert len(probs) >= 24 and len({p.name for p in probs}) == len(probs)
    assert any(p.translation_only for p in probs) and any(not p.translation_only for p in probs)
    assert sum(p.has_path for p in probs) >= 3
    assert all(500 <= p.n_points <= 5000 for p in probs)
