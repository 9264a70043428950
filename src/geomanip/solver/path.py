"""The path solver: control points between the start and the sub-goal pose, each optimised
under the path constraints with the same objective as the sub-goal solve.

Control point ``k = 1…K`` starts at the interpolated pose at ``s = k / (K + 1)``:

    t(s) = (1 − s) t_start + s t_goal,   R(s) = R_start exp(s log(R_startᵀ R_goal))   (slerp)

and minimises

    (1/P) Σ_p c_p(x) + α_path ‖t − t(s)‖₂ + β_path ‖euler(R R(s)⁻¹)‖₁,

i.e. eq. 1 with the path terms and the interpolated pose as the reference — the regulariser is
the smoothness term that keeps each point near its place on the interpolation. Without path
terms nothing is optimised. The path (start, control points, goal) is then densified by the
same interpolation so consecutive waypoints are at most ``densify_step_m`` and
``densify_step_deg`` apart.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from geomanip.constraints.term import CostTerm
from geomanip.errors import SolverError
from geomanip.geometry.pose import Pose, pose_from_x, so3_exp, so3_log
from geomanip.solver.config import SolverConfig
from geomanip.solver.engine import check_start, minimize_from_starts, workspace_bounds
from geomanip.solver.objective import decision_vector, term_names, term_tolerance
from geomanip.solver.result import PathResult
from geomanip.solver.subgoal import make_objective


def interpolate(a: Pose, b: Pose, s: float) -> Pose:
    """The pose at fraction ``s`` ∈ [0, 1] from ``a`` to ``b`` (lerp + slerp)."""
    w = so3_log(a.rotation.T @ b.rotation)
    return Pose(a.rotation @ so3_exp(s * w), (1.0 - s) * a.translation + s * b.translation)


def pose_distance(a: Pose, b: Pose) -> tuple[float, float]:
    """(translation distance in metres, rotation angle in radians) between two poses."""
    dt = float(np.linalg.norm(a.translation - b.translation))
    ang = float(np.linalg.norm(so3_log(a.rotation.T @ b.rotation)))
    return dt, ang


def densify(poses: Sequence[Pose], step_m: float, step_deg: float) -> tuple[Pose, ...]:
    """Insert interpolated poses so consecutive poses are ≤ ``step_m`` and ``step_deg`` apart."""
    if not poses:
        return ()
    out = [poses[0]]
    step_rad = math.radians(step_deg)
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        dt, ang = pose_distance(a, b)
        n = max(1, math.ceil(dt / step_m - 1e-9), math.ceil(ang / step_rad - 1e-9))
        out.extend(interpolate(a, b, i / n) for i in range(1, n))
        out.append(b)
    return tuple(out)


def solve_path(
    terms: Sequence[CostTerm],
    start_pose: Pose,
    goal_pose: Pose,
    config: SolverConfig | None = None,
) -> PathResult:
    """Control points and dense waypoints from ``start_pose`` to ``goal_pose``.

    Args:
        terms: path cost terms over ``x = [t, w]`` about ``R0 = start_pose.rotation``.
        start_pose: the gripper pose at the stage start.
        goal_pose: the solved sub-goal pose (in translation-only mode its rotation must equal
            the start's).
        config: solver settings; ``n_control_points``, ``path_alpha``, ``path_beta`` and the
            densify steps are the path's own. A control point is polished only when a path
            term is above tolerance (``polish="always"`` acts as ``"unsatisfied"`` here: the
            smoothness term is meant to hold it on the interpolation).

    Returns:
        The :class:`PathResult`; its first and last control points are exactly the start and
        goal poses.

    Raises:
        SolverError: a non-finite pose, a start outside the workspace box, or (translation-only)
            a goal rotation that differs from the start's.
    """
    cfg = config or SolverConfig()
    pcfg = replace(cfg, polish="unsatisfied" if cfg.polish != "never" else "never")
    t_start = time.perf_counter()
    R0 = np.array(start_pose.rotation)
    low, high = workspace_bounds(np.array(start_pose.translation), cfg)
    check_start(np.array(start_pose.translation), R0, low, high)
    if not (np.all(np.isfinite(goal_pose.translation)) and np.all(np.isfinite(goal_pose.rotation))):
        raise SolverError(f"goal pose is not finite: t = {goal_pose.translation.tolist()}")
    if cfg.translation_only and not np.allclose(goal_pose.rotation, R0, atol=1e-9):
        raise SolverError(
            "translation-only path: the goal rotation differs from the start rotation; "
            "a translation-only goal keeps R = R0"
        )
    K = cfg.n_control_points
    interp = [interpolate(start_pose, goal_pose, k / (K + 1)) for k in range(1, K + 1)]
    names = term_names(terms)
    tols = [term_tolerance(t, cfg.default_tolerance) for t in terms]

    def costs_at(pose: Pose) -> dict[str, float]:
        x = decision_vector(pose, R0, cfg.translation_only)
        return {n: float(t.value(x)) for n, t in zip(names, terms, strict=True)}

    iterations = evaluations = 0
    controls: list[Pose] = []
    optimized = bool(terms) and K > 0
    for ref in interp:
        if not optimized:
            controls.append(ref)
            continue
        obj = make_objective(terms, R0, ref, cfg, cfg.path_alpha, cfg.path_beta)
        x_ref = decision_vector(ref, R0, cfg.translation_only)
        out = minimize_from_starts(obj, [x_ref], low, high, pcfg)
        iterations += out.iterations
        evaluations += obj.evaluations
        controls.append(pose_from_x(out.x, R0))
    all_points = (start_pose, *controls, goal_pose)
    control_costs: list[Mapping[str, float]] = [costs_at(p) for p in all_points]
    inner = control_costs[1:-1]
    satisfied = all(c[n] < tol for c in inner for n, tol in zip(names, tols, strict=True))
    waypoints = densify(all_points, cfg.densify_step_m, cfg.densify_step_deg)
    return PathResult(
        control_points=all_points,
        waypoints=waypoints,
        control_costs=tuple(control_costs),
        satisfied=satisfied,
        optimized=optimized,
        iterations=iterations,
        evaluations=evaluations,
        wall_time_s=time.perf_counter() - t_start,
    )
