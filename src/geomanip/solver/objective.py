"""The one objective both solvers minimise (paper eq. 1), over a full or reduced variable.

    f(x) = (1/K) Σ_k c_k(x) + α ‖t − t_ref‖₂ + β ‖euler(R R_ref⁻¹)‖₁

with the K cost terms ``c_k`` (the :class:`~geomanip.constraints.term.CostTerm` protocol),
``x = [t, w]`` and ``R = exp([w]×) R0``. The sub-goal solve uses ``(t_ref, R_ref) = (t0, R0)``;
a path control point uses its interpolated pose, so the same regulariser is its smoothness term.

In translation-only mode the optimiser sees ``z = t`` (3 variables) and ``x = [z, 0]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from geomanip.constraints.term import POSE_DIM, CostTerm
from geomanip.errors import SolverError
from geomanip.geometry.pose import Pose, x_from_pose
from geomanip.solver.regularizer import Regularizer


def decision_vector(pose: Pose, R0: NDArray[np.float64], translation_only: bool) -> NDArray[np.float64]:
    """The 6-vector ``x = [t, w]`` of ``pose`` about ``R0``; ``w = 0`` in translation-only mode
    (the rotation is not a variable there)."""
    x = x_from_pose(pose, R0)
    if translation_only:
        x[3:] = 0.0
    return x


def term_tolerance(term: CostTerm, default: float) -> float:
    """A term's ``tolerance`` attribute, or ``default`` when it has none."""
    tol = getattr(term, "tolerance", None)
    return float(default if tol is None else tol)


def term_names(terms: Sequence[CostTerm]) -> tuple[str, ...]:
    """Unique display names: repeated names get ``" #2"``, ``" #3"``… appended."""
    seen: dict[str, int] = {}
    out = []
    for t in terms:
        n = seen.get(t.name, 0) + 1
        seen[t.name] = n
        out.append(t.name if n == 1 else f"{t.name} #{n}")
    return tuple(out)


@dataclass
class Objective:
    """Mean of cost terms plus the regulariser, with evaluation counting.

    Attributes:
        terms: the cost terms (may be empty: the objective is then the regulariser alone).
        regularizer: the α/β regulariser about the reference pose.
        translation_only: the optimiser's variable is ``t`` only (``w ≡ 0``).
        evaluations: number of ``value_and_grad`` calls so far.
    """

    terms: tuple[CostTerm, ...]
    regularizer: Regularizer
    translation_only: bool
    evaluations: int = field(default=0)

    @property
    def dim(self) -> int:
        """Number of optimiser variables (3 or 6)."""
        return 3 if self.translation_only else POSE_DIM

    def full(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        """The 6-vector ``x`` of optimiser variable ``z``."""
        if self.translation_only:
            return np.concatenate([z, np.zeros(3)])
        return np.asarray(z, dtype=np.float64)

    def reduce(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """The optimiser variable of a 6-vector ``x``."""
        return np.array(x[:3] if self.translation_only else x, dtype=np.float64)

    def value_and_grad(self, z: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """``f`` and ``∂f/∂z``; raises :class:`SolverError` on a non-finite value."""
        self.evaluations += 1
        x = self.full(z)
        val, grad = self.regularizer.value_and_grad(x, with_rotation=not self.translation_only)
        if self.terms:
            inv_k = 1.0 / len(self.terms)
            csum = 0.0
            gsum = np.zeros(POSE_DIM)
            for term in self.terms:
                c, g = term.value_and_grad(x)
                csum += float(c)
                gsum += g
            val += inv_k * csum
            grad += inv_k * gsum
        # NaN or inf anywhere makes the sum non-finite
        if not math.isfinite(val) or not math.isfinite(float(grad.sum())):
            raise SolverError(
                f"the objective is not finite at x = {np.round(x, 6).tolist()} "
                f"(value {val}); every cost term must return finite values and gradients"
            )
        return val, (grad[:3] if self.translation_only else grad)

    def term_costs(self, x: NDArray[np.float64]) -> dict[str, float]:
        """Each term's cost at 6-vector ``x``, by unique name."""
        return {n: float(t.value(x)) for n, t in zip(term_names(self.terms), self.terms, strict=True)}
