"""The sub-goal solver (paper eq. 1).

    min_{t, w}  (1/K) Σ_k c_k(x) + α ‖t − t₀‖₂ + β ‖euler(R R₀⁻¹)‖₁,   x = [t, w],
                R = exp([w]×) R₀,

subject to a box on ``t`` (the workspace) and ``|w_i| ≤ π``, solved with SLSQP on exact
gradients (cost terms' own, the regulariser's analytic one) from a fixed sequence of starts
instead of the paper's dual annealing: the start pose, the caller's candidate poses, then
deterministic perturbations (see :func:`~geomanip.solver.engine.restart_pattern`). The first
start that brings every term below its tolerance ends the search. Same input ⇒ same pose.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from geomanip.constraints.term import CostTerm
from geomanip.geometry.pose import Pose, pose_from_x
from geomanip.solver.config import SolverConfig
from geomanip.solver.engine import (
    check_start,
    minimize_from_starts,
    restart_pattern,
    workspace_bounds,
)
from geomanip.solver.objective import Objective, decision_vector, term_names, term_tolerance
from geomanip.solver.regularizer import Regularizer
from geomanip.solver.result import SolveResult


def make_objective(
    terms: Sequence[CostTerm],
    R0: np.ndarray,
    ref: Pose,
    config: SolverConfig,
    alpha: float,
    beta: float,
) -> Objective:
    """The objective of ``terms`` regularised toward pose ``ref`` (``x`` is about ``R0``)."""
    reg = Regularizer(
        t_ref=np.array(ref.translation),
        Q=R0 @ ref.rotation.T,
        alpha=alpha,
        beta=beta,
        eps_m=config.smoothing_m,
        eps_rad=config.smoothing_rad,
    )
    return Objective(terms=tuple(terms), regularizer=reg, translation_only=config.translation_only)


def solve_subgoal(
    terms: Sequence[CostTerm],
    start_pose: Pose,
    config: SolverConfig | None = None,
    *,
    candidates: Sequence[Pose] = (),
) -> SolveResult:
    """Find the gripper pose that satisfies the sub-goal ``terms``.

    Args:
        terms: sub-goal cost terms over ``x = [t, w]`` about ``R0 = start_pose.rotation``.
        start_pose: the gripper pose when the stage begins (``t₀``, ``R₀``).
        config: solver settings (defaults: the paper's α, β).
        candidates: extra starting poses tried right after the start pose (e.g. poses near the
            features); in translation-only mode only their translations are used.

    Returns:
        The :class:`SolveResult`. Without terms it is the start pose, satisfied, 0 restarts.

    Raises:
        SolverError: non-finite start, a start outside the workspace box, an empty box, or a
            term that returns a non-finite value.
    """
    cfg = config or SolverConfig()
    t_start = time.perf_counter()
    R0 = np.array(start_pose.rotation)
    t0 = np.array(start_pose.translation)
    low, high = workspace_bounds(t0, cfg)
    check_start(t0, R0, low, high)
    objective = make_objective(terms, R0, start_pose, cfg, cfg.alpha, cfg.beta)
    x0 = np.concatenate([t0, np.zeros(3)])
    if not objective.terms:
        tr, rot = objective.regularizer.parts(x0)
        return SolveResult(
            pose=start_pose, x=x0, costs={}, tolerances={}, regularizer_translation=tr,
            regularizer_rotation=rot, objective=tr + rot, iterations=0, evaluations=0,
            wall_time_s=time.perf_counter() - t_start, satisfied=True, restarts_used=0,
        )
    extra = [decision_vector(c, R0, cfg.translation_only) for c in candidates]
    outcome = minimize_from_starts(objective, restart_pattern(x0, cfg, extra), low, high, cfg)
    return _result(objective, outcome.x, R0, cfg, outcome.iterations, outcome.starts_used, t_start)


def _result(
    objective: Objective,
    x: np.ndarray,
    R0: np.ndarray,
    cfg: SolverConfig,
    iterations: int,
    starts: int,
    t_start: float,
) -> SolveResult:
    costs = objective.term_costs(x)
    names = term_names(objective.terms)
    tols = {n: term_tolerance(t, cfg.default_tolerance) for n, t in zip(names, objective.terms, strict=True)}
    tr, rot = objective.regularizer.parts(x)
    mean_cost = float(np.mean(list(costs.values()))) if costs else 0.0
    return SolveResult(
        pose=pose_from_x(x, R0),
        x=x,
        costs=costs,
        tolerances=tols,
        regularizer_translation=tr,
        regularizer_rotation=rot,
        objective=mean_cost + tr + rot,
        iterations=iterations,
        evaluations=objective.evaluations,
        wall_time_s=time.perf_counter() - t_start,
        satisfied=all(costs[n] < tols[n] for n in costs),
        restarts_used=starts,
    )
