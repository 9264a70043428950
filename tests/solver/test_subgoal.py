"""The sub-goal solver on hand-made terms with known satisfying poses."""

from __future__ import annotations

import numpy as np
import pytest

from geomanip.errors import SolverError
from geomanip.geometry.pose import Pose, so3_exp
from geomanip.solver.config import SolverConfig
from geomanip.solver.subgoal import solve_subgoal
from tests.solver.handmade_terms import AxisAlign, NanTerm, PointAt

R0 = so3_exp(np.array([0.3, -0.2, 0.5]))
START = Pose(R0, np.array([0.1, -0.2, 0.4]))
Z = np.array([0.0, 0.0, 1.0])


def _knife_like_terms():
    """Approach parallel to −z (up to sign), binormal ⟂ x, a gripper point 10 cm above a target."""
    return [
        AxisAlign("approach parallel to z", R0, 2, Z, parallel=True),
        AxisAlign("binormal perpendicular to x", R0, 1, np.array([1.0, 0, 0]), parallel=False),
        PointAt("tip above target", R0, np.array([0.0, 0.0, 0.05]), np.array([0.3, 0.1, 0.2])),
    ]


def test_recovers_a_satisfying_pose() -> None:
    terms = _knife_like_terms()
    res = solve_subgoal(terms, START)
    assert res.satisfied
    for t in terms:
        assert t.value(res.x) < t.tolerance
    a = res.pose.rotation[:, 2]
    assert abs(abs(a @ Z) - 1.0) < 1e-5
    assert abs(res.pose.rotation[:, 1] @ np.array([1.0, 0, 0])) < 1e-3
    np.testing.assert_allclose(res.pose.apply(np.array([0, 0, 0.05])), [0.3, 0.1, 0.2], atol=2e-3)


def test_same_input_gives_same_pose() -> None:
    a = solve_subgoal(_knife_like_terms(), START)
    b = solve_subgoal(_knife_like_terms(), START)
    assert a.pose == b.pose
    np.testing.assert_array_equal(a.x, b.x)


def test_translation_only_leaves_rotation_unchanged() -> None:
    terms = [PointAt("tip at target", R0, np.array([0.0, 0.0, 0.05]), np.array([0.3, 0.1, 0.2]))]
    res = solve_subgoal(terms, START, SolverConfig(translation_only=True))
    np.testing.assert_array_equal(res.pose.rotation, START.rotation)
    np.testing.assert_array_equal(res.x[3:], np.zeros(3))
    assert res.satisfied
    np.testing.assert_allclose(res.pose.apply(np.array([0, 0, 0.05])), [0.3, 0.1, 0.2], atol=2e-3)


def test_bounds_are_respected() -> None:
    target = np.array([2.0, 0.0, 0.4])  # outside the box
    terms = [PointAt("centre at far target", R0, np.zeros(3), target)]
    cfg = SolverConfig(workspace_low=(-0.5, -0.5, 0.0), workspace_high=(0.5, 0.5, 1.0))
    res = solve_subgoal(terms, START, cfg)
    assert not res.satisfied
    t = res.pose.translation
    assert np.all(t >= np.array(cfg.workspace_low) - 1e-9)
    assert np.all(t <= np.array(cfg.workspace_high) + 1e-9)
    assert abs(t[0] - 0.5) < 1e-4  # pushed against the wall toward the target
    assert np.all(np.abs(res.x[3:]) <= np.pi + 1e-9)


def test_result_fields_are_consistent() -> None:
    terms = _knife_like_terms()
    res = solve_subgoal(terms, START)
    assert set(res.costs) == {t.name for t in terms} == set(res.tolerances)
    assert res.objective == pytest.approx(
        np.mean(list(res.costs.values())) + res.regularizer_translation + res.regularizer_rotation
    )
    assert res.satisfied == all(res.costs[n] < res.tolerances[n] for n in res.costs)
    np.testing.assert_allclose(res.pose.rotation, so3_exp(res.x[3:]) @ R0, atol=1e-12)
    np.testing.assert_array_equal(res.pose.translation, res.x[:3])
    assert res.iterations >= 1 and res.evaluations >= res.iterations
    assert 1 <= res.restarts_used <= SolverConfig().max_restarts
    assert res.wall_time_s > 0
    assert res.regularizer_translation > 0 and res.regularizer_rotation > 0
    with pytest.raises(ValueError):
        res.x[0] = 1.0  # read-only


def test_restarts_escape_a_start_where_the_gradient_vanishes() -> None:
    # At the start the approach is exactly ⟂ the target direction: the "parallel" cost has a
    # zero gradient there (a saddle), so only another start can reach a satisfying pose.
    n = R0[:, 0]
    term = AxisAlign("approach parallel to start x axis", R0, 2, n, parallel=True)
    assert term.value(np.zeros(6)) == pytest.approx(1.0)
    res = solve_subgoal([term], START)
    assert res.satisfied and res.restarts_used > 1


def test_without_terms_returns_the_start_pose() -> None:
    res = solve_subgoal([], START)
    assert res.pose == START and res.satisfied and res.restarts_used == 0 and res.objective == 0.0


def test_invalid_problems_raise() -> None:
    cfg = SolverConfig(workspace_low=(0.5, 0.5, 0.5), workspace_high=(1.0, 1.0, 1.0))
    with pytest.raises(SolverError, match="outside the workspace"):
        solve_subgoal(_knife_like_terms(), START, cfg)
    with pytest.raises(SolverError, match="not finite"):
        solve_subgoal([NanTerm()], START)
    with pytest.raises(SolverError, match="not finite"):
        solve_subgoal(_knife_like_terms(), Pose(R0, np.array([np.nan, 0, 0])))


def test_stops_at_the_first_satisfying_start() -> None:
    res = solve_subgoal(_knife_like_terms(), START)
    assert res.satisfied and res.restarts_used == 1


def test_a_candidate_start_is_tried_second() -> None:
    n = R0[:, 0]
    term = AxisAlign("approach parallel to start x axis", R0, 2, n, parallel=True)
    # a candidate whose approach already points along n: the second start satisfies
    good = Pose(so3_exp(np.cross(R0[:, 2], n) * (np.pi / 2)) @ R0, START.translation)
    res = solve_subgoal([term], START, candidates=[good])
    assert res.satisfied and res.restarts_used == 2


def test_polish_drives_smooth_costs_below_the_regularised_optimum() -> None:
    terms = [PointAt("tip at target", R0, np.array([0.0, 0.0, 0.05]), np.array([0.3, 0.1, 0.2]))]
    never = solve_subgoal(terms, START, SolverConfig(polish="never", translation_only=True))
    always = solve_subgoal(terms, START, SolverConfig(polish="always", translation_only=True))
    assert never.costs["tip at target"] > 0.0
    assert always.costs["tip at target"] < never.costs["tip at target"]


class _NoToleranceTerm:
    """A term without a ``tolerance`` attribute: the default tolerance applies."""

    name = "centre at target"

    def __init__(self) -> None:
        self.inner = PointAt(self.name, R0, np.zeros(3), np.array([0.2, 0.0, 0.3]))

    def value(self, x):
        return self.inner.value(x)

    def value_and_grad(self, x):
        return self.inner.value_and_grad(x)


def test_a_term_without_tolerance_gets_the_default() -> None:
    cfg = SolverConfig(default_tolerance=1e-5)
    res = solve_subgoal([_NoToleranceTerm()], START, cfg)
    assert res.tolerances["centre at target"] == 1e-5
    assert res.satisfied and res.costs["centre at target"] < 1e-5
