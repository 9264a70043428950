"""Typed, frozen results of the sub-goal and path solvers."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from geomanip.geometry.pose import Pose


def _ro(a: NDArray[np.float64]) -> NDArray[np.float64]:
    arr = np.array(a, dtype=np.float64, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class SolveResult:
    """The outcome of one sub-goal solve (paper eq. 1).

    Attributes:
        pose: the solved gripper pose ``(exp([w]×) R0, t)``.
        x: the decision vector ``[t, w]`` (6,), read-only; ``w = 0`` in translation-only mode.
        costs: each sub-goal term's cost at ``x``, by (unique) term name.
        tolerances: each term's tolerance, by the same names.
        regularizer_translation: ``α ‖t − t₀‖₂`` at ``x`` (smoothed, as optimised).
        regularizer_rotation: ``β ‖euler(R R₀⁻¹)‖₁`` at ``x`` (smoothed, as optimised).
        objective: ``mean(costs) + regularizer_translation + regularizer_rotation``.
        iterations: SLSQP iterations over all starts.
        evaluations: objective evaluations (value and gradient) over all starts.
        wall_time_s: wall-clock time of the solve (seconds).
        satisfied: every term's cost is below its tolerance.
        restarts_used: starts tried (1 = the start pose only; 0 = nothing to solve).
    """

    pose: Pose
    x: NDArray[np.float64]
    costs: Mapping[str, float]
    tolerances: Mapping[str, float]
    regularizer_translation: float
    regularizer_rotation: float
    objective: float
    iterations: int
    evaluations: int
    wall_time_s: float
    satisfied: bool
    restarts_used: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", _ro(self.x))
        object.__setattr__(self, "costs", MappingProxyType(dict(self.costs)))
        object.__setattr__(self, "tolerances", MappingProxyType(dict(self.tolerances)))

    @property
    def mean_cost(self) -> float:
        """Mean of the term costs (0 without terms)."""
        return float(np.mean(list(self.costs.values()))) if self.costs else 0.0

    @property
    def max_violation(self) -> float:
        """The largest ``cost − tolerance`` (≤ 0 when satisfied; −inf without terms)."""
        if not self.costs:
            return float("-inf")
        return max(self.costs[n] - self.tolerances[n] for n in self.costs)


@dataclass(frozen=True)
class PathResult:
    """The outcome of a path solve from the start pose to the sub-goal pose.

    Attributes:
        control_points: the start pose, the optimised control points, the sub-goal pose.
        waypoints: the densified path (start and sub-goal included); consecutive waypoints are
            at most ``densify_step_m`` and ``densify_step_deg`` apart.
        control_costs: per control point (same order as ``control_points``), each path
            term's cost by name.
        satisfied: every path term is below its tolerance at every control point.
        optimized: whether control points were optimised (False without path terms).
        iterations: SLSQP iterations over all control points.
        evaluations: objective evaluations over all control points.
        wall_time_s: wall-clock time (seconds).
    """

    control_points: tuple[Pose, ...]
    waypoints: tuple[Pose, ...]
    control_costs: tuple[Mapping[str, float], ...]
    satisfied: bool
    optimized: bool
    iterations: int
    evaluations: int
    wall_time_s: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "control_costs", tuple(MappingProxyType(dict(c)) for c in self.control_costs)
        )

    @property
    def max_cost(self) -> float:
        """The largest path cost over the optimised control points — the start and the goal
        excluded, the start need not satisfy a path constraint (0 without path terms)."""
        vals = [v for c in self.control_costs[1:-1] for v in c.values()]
        return max(vals) if vals else 0.0
