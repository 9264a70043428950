"""solve_stage: the sub-goal pose, then a path that ends there."""

from __future__ import annotations

from geomanip.bench.solver_problems import knife_chop
from geomanip.constraints.compile import compile_stage
from geomanip.solver import SolverConfig, solve_stage


def test_knife_chop_stage_is_solved_end_to_end() -> None:
    p = knife_chop(0, 500)
    cs = compile_stage(p.stage, p.clouds, p.start_pose, p.grasped)
    sol = solve_stage(cs, SolverConfig())
    assert sol.satisfied and sol.path.optimized
    assert sol.path.control_points[-1] == sol.subgoal.pose
    assert sol.path.waypoints[0] == cs.start_pose
    assert sol.path.max_cost < min(t.tolerance for t in cs.path)
