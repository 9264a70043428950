"""The published-style baseline: its costs on full clouds, and its solve."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from geomanip.bench.solver_problems import all_problems, block_above, knife_above_carrot
from geomanip.constraints.relations import parse_relation
from geomanip.errors import SolverError
from geomanip.solver.baseline import (
    BaselineConfig,
    _PublishedObjective,
    moving_parts,
    published_cost,
    solve_stage_baseline,
)


def _objective(p):
    costs = [published_cost(parse_relation(c)) for c in p.stage.subgoals]
    cfg = BaselineConfig(translation_only=p.translation_only)
    return _PublishedObjective(costs, p.clouds, moving_parts(p.clouds, p.grasped), p.start_pose, cfg)


def _x(p, pose):
    rel = pose.rotation @ p.start_pose.rotation.T
    x = np.concatenate([pose.translation, Rotation.from_matrix(rel).as_euler("xyz")])
    return x[:3] if p.translation_only else x


@pytest.mark.parametrize("p", all_problems(), ids=lambda p: p.name)
def test_published_costs_vanish_at_the_known_pose_and_not_at_the_start(p) -> None:
    obj = _objective(p)
    assert obj.mean_cost(_x(p, p.known_pose)) < 1e-9
    assert obj.mean_cost(_x(p, p.start_pose)) > 1e-3


def test_first_solve_lowers_the_cost_and_warm_solve_keeps_it() -> None:
    p = block_above(2, 500)  # translation-only, one term
    cfg = BaselineConfig(translation_only=True, annealing_maxiter=30)
    first = solve_stage_baseline(p.stage, p.clouds, p.start_pose, p.grasped, cfg)
    assert first.annealed and first.cost < 0.01
    np.testing.assert_array_equal(first.pose.rotation, p.start_pose.rotation)
    warm = solve_stage_baseline(p.stage, p.clouds, p.start_pose, p.grasped, cfg, warm_start=first.pose)
    assert not warm.annealed and warm.cost <= first.cost + 1e-9
    assert warm.evaluations < first.evaluations


def test_moving_parts_are_the_grasped_object_and_the_robot() -> None:
    p = knife_above_carrot(0, 500)
    moving = moving_parts(p.clouds, p.grasped)
    assert {m.obj for m in moving} == {"kitchen knife", "robot"}


def test_unsupported_relation_is_refused() -> None:
    from geomanip.constraints.relation_types import Intersect
    from geomanip.program.ir import GeometricRef

    g = GeometricRef("center", "body", "a")
    with pytest.raises(SolverError, match="supports"):
        published_cost(Intersect(g, g))
