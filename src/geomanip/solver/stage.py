"""Solve a compiled stage: the sub-goal pose, then the path to it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from geomanip.constraints.term import CostTerm
from geomanip.geometry.pose import Pose
from geomanip.solver.config import SolverConfig
from geomanip.solver.path import solve_path
from geomanip.solver.result import PathResult, SolveResult
from geomanip.solver.subgoal import solve_subgoal


class CompiledTerms(Protocol):
    """What the solvers need of ``geomanip.constraints.compile.CompiledStage``."""

    @property
    def subgoal(self) -> Sequence[CostTerm]: ...

    @property
    def path(self) -> Sequence[CostTerm]: ...

    @property
    def start_pose(self) -> Pose: ...


@dataclass(frozen=True)
class StageSolution:
    """The sub-goal solve and the path to its pose.

    Attributes:
        subgoal: the sub-goal result (its ``pose`` is the path's end).
        path: the path from the stage's start pose to ``subgoal.pose``.
    """

    subgoal: SolveResult
    path: PathResult

    @property
    def satisfied(self) -> bool:
        """Sub-goal and path constraints all below tolerance."""
        return self.subgoal.satisfied and self.path.satisfied


def solve_stage(
    compiled: CompiledTerms, config: SolverConfig | None = None, *, candidates: Sequence[Pose] = ()
) -> StageSolution:
    """:func:`solve_subgoal` on ``compiled.subgoal``, then :func:`solve_path` on
    ``compiled.path`` from ``compiled.start_pose`` to the solved pose."""
    cfg = config or SolverConfig()
    sub = solve_subgoal(compiled.subgoal, compiled.start_pose, cfg, candidates=candidates)
    path = solve_path(compiled.path, compiled.start_pose, sub.pose, cfg)
    return StageSolution(subgoal=sub, path=path)
