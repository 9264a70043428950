"""Solver settings: one frozen value shared by the sub-goal and path solvers.

The defaults are the paper's (α = 0.02, β = 0.075, SLSQP). Everything else is ours and is
documented field by field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from geomanip.errors import ConfigError

DEFAULT_TOLERANCE = 1e-4
"""Cost below which a term counts as satisfied when the term has no ``tolerance`` attribute."""
POLISH_MODES = ("always", "unsatisfied", "never")
"""Valid values of :attr:`SolverConfig.polish`."""


@dataclass(frozen=True)
class SolverConfig:
    """Settings of :func:`~geomanip.solver.subgoal.solve_subgoal` and
    :func:`~geomanip.solver.path.solve_path`.

    Attributes:
        alpha: weight of the translation regulariser ``α ‖t − t₀‖₂`` (per metre).
        beta: weight of the rotation regulariser ``β ‖euler(R R₀⁻¹)‖₁`` (per radian).
        smoothing_m: ε of the smoothed norm ``sqrt(‖d‖² + ε²) − ε`` used for ``‖t − t₀‖₂``
            (metres); it makes the regulariser differentiable at the start pose.
        smoothing_rad: ε of the smoothed absolute value ``sqrt(e² + ε²) − ε`` applied to each
            Euler angle (radians).
        translation_only: optimise ``t`` only, with ``w`` fixed at 0 (MetaWorld moves only the
            hand's position); the problem has 3 variables.
        workspace_low: lower corner of the box on ``t`` (metres, world frame); ``None`` means
            ``t₀ − workspace_radius_m`` per axis.
        workspace_high: upper corner of the box on ``t``; ``None`` means
            ``t₀ + workspace_radius_m``.
        workspace_radius_m: half side of the default box around the start translation.
        rotation_bound_rad: bound on each component of the rotation vector ``w``
            (``|w_i| ≤ π`` by default; a box, so ``‖w‖`` may exceed π in a corner, which only
            re-describes a rotation ``exp`` already reaches).
        max_restarts: number of starts tried at most (the first is the start pose), in a fixed
            pattern; stops early once a start satisfies every term.
        restart_seed: seed of the fixed pseudo-random perturbation pattern.
        restart_translation_m: standard deviation of the translation perturbation (metres).
        restart_rotation_rad: magnitude of the rotation perturbations (radians).
        max_iter: SLSQP iterations per start.
        ftol: SLSQP's tolerance on the objective.
        polish: after a start's SLSQP run, continue from its end once with the regulariser
            scaled by ``polish_scale``: ``"always"`` (the regulariser otherwise holds the smoothed
            costs a little above 0, ~1e-6; the polish moves the pose by micrometres and drives
            them to ~0), ``"unsatisfied"`` (only when some term is still above tolerance; the
            path solver's mode) or ``"never"`` (eq. 1's optimum exactly).
        polish_scale: factor on α and β during the polish.
        default_tolerance: the tolerance of a term that has no ``tolerance`` attribute.
        n_control_points: path control points strictly between the start and the sub-goal.
        path_alpha: weight that keeps a control point's translation near its interpolated one.
        path_beta: weight that keeps a control point's rotation near its interpolated one.
        densify_step_m: the largest translation between consecutive waypoints (metres).
        densify_step_deg: the largest rotation between consecutive waypoints (degrees).
    """

    alpha: float = 0.02
    beta: float = 0.075
    smoothing_m: float = 1e-3
    smoothing_rad: float = 1e-3
    translation_only: bool = False
    workspace_low: tuple[float, float, float] | None = None
    workspace_high: tuple[float, float, float] | None = None
    workspace_radius_m: float = 1.5
    rotation_bound_rad: float = math.pi
    max_restarts: int = 8
    restart_seed: int = 0
    restart_translation_m: float = 0.15
    restart_rotation_rad: float = math.pi / 2
    max_iter: int = 200
    ftol: float = 1e-8
    polish: str = "always"
    polish_scale: float = 0.0
    default_tolerance: float = DEFAULT_TOLERANCE
    n_control_points: int = 8
    path_alpha: float = 0.02
    path_beta: float = 0.075
    densify_step_m: float = 0.01
    densify_step_deg: float = 5.0

    def __post_init__(self) -> None:
        for name in ("alpha", "beta", "path_alpha", "path_beta", "polish_scale"):
            if not getattr(self, name) >= 0.0:
                raise ConfigError(f"SolverConfig.{name} must be ≥ 0, got {getattr(self, name)}")
        for name in (
            "smoothing_m",
            "smoothing_rad",
            "workspace_radius_m",
            "rotation_bound_rad",
            "ftol",
            "default_tolerance",
            "densify_step_m",
            "densify_step_deg",
        ):
            if not getattr(self, name) > 0.0:
                raise ConfigError(f"SolverConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.polish not in POLISH_MODES:
            raise ConfigError(
                f"SolverConfig.polish must be one of {', '.join(POLISH_MODES)}, got {self.polish!r}"
            )
        for name in ("max_restarts", "max_iter"):
            if getattr(self, name) < 1:
                raise ConfigError(f"SolverConfig.{name} must be ≥ 1, got {getattr(self, name)}")
        if self.n_control_points < 0:
            raise ConfigError(f"SolverConfig.n_control_points must be ≥ 0, got {self.n_control_points}")
        for name in ("workspace_low", "workspace_high"):
            v = getattr(self, name)
            if v is not None and len(v) != 3:
                raise ConfigError(f"SolverConfig.{name} must have 3 numbers (x, y, z), got {v}")
