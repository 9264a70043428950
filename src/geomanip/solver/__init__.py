"""geomanip.solver: the sub-goal solver (paper eq. 1), the path solver and the published-style
baseline they are measured against.

Public API: :class:`SolverConfig`, :func:`solve_subgoal`, :func:`solve_path`,
:func:`solve_stage`, :class:`SolveResult`, :class:`PathResult`, :class:`StageSolution`.
The baseline lives in :mod:`geomanip.solver.baseline` (import it explicitly).
"""

from geomanip.solver.config import SolverConfig
from geomanip.solver.path import solve_path
from geomanip.solver.result import PathResult, SolveResult
from geomanip.solver.stage import StageSolution, solve_stage
from geomanip.solver.subgoal import solve_subgoal

__all__ = [
    "PathResult",
    "SolveResult",
    "SolverConfig",
    "StageSolution",
    "solve_path",
    "solve_stage",
    "solve_subgoal",
]
