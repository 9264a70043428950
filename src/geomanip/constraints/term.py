"""The cost-term protocol shared by the constraint compiler and the solvers.

Decision variable (both solvers, sub-goal and path): ``x = [tx, ty, tz, wx, wy, wz]`` with the
gripper pose

    T(x) = (R(x), t(x)),   R(x) = exp([w]×) · R0,   t(x) = (tx, ty, tz)   (metres, radians)

where ``R0`` is the gripper orientation when the stage began (the paper's R₀). Parametrising
the rotation as a rotation vector about R0 keeps the optimum free of gimbal lock near the start.

A part that moves with the gripper is stored once in the gripper frame at the stage start,
``p_g = R0ᵀ (p − t0)``; at a pose it is ``R(x) p_g + t(x)``. This is the paper's
``R R0⁻¹ (P − t0) + t``.

A translation-only solve (MetaWorld) is the same problem with ``w`` fixed at 0.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

POSE_DIM = 6
"""Length of the decision vector ``x``."""


@runtime_checkable
class CostTerm(Protocol):
    """A cost ≥ 0 of the gripper pose, 0 exactly when its constraint holds.

    Attributes:
        name: a human-readable label (normally the constraint's description).
    """

    name: str

    def value(self, x: NDArray[np.float64]) -> float:
        """The cost at decision vector ``x`` (shape (6,))."""
        ...

    def value_and_grad(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """The cost and its exact gradient d cost / d x (shape (6,)) at ``x``."""
        ...
