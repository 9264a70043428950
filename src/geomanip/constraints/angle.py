"""Costs of parallel / perpendicular relations between two unit directions.

A plane stands for its normal with the relation flipped (a direction parallel to a plane is
perpendicular to its normal). With unit ``a``, ``b`` and θ the angle between them:

* aligned (parallel lines, either sign): ``c = ‖a × b‖_ε`` ≈ sin θ;
* orthogonal: ``c = |a · b|_ε`` ≈ |cos θ| = sin(θ − 90°).

Both are 0 exactly when the relation holds and grow with slope ≈ 1 per radian, so a cost of
0.0175 is about 1°. Gradients: ``∂c/∂a = b × g``, ``∂c/∂b = g × a`` with ``g = ∂c/∂(a × b)``
for the aligned case; ``∂c/∂a = s b``, ``∂c/∂b = s a`` with ``s = d|x|_ε/dx`` for the other.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from geomanip.constraints.kinematics import ResidualFn
from geomanip.constraints.smooth import smooth_abs, smooth_norm
from geomanip.constraints.vec3 import V3, cross, dot, scale

ANGLE_TOLERANCE = math.sin(math.radians(1.0))
"""Cost of a 1° error: the tolerance of an angle term."""

WORLD_UP = np.array([0.0, 0.0, 1.0])
"""The world vertical (+z) for "vertical" / "horizontal"."""


def aligned_cost(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
    """``‖a × b‖_ε`` over ``(a, b)`` (0 when ``a ∥ b``, either sign)."""
    a, b = world
    c, g = smooth_norm(cross(a, b))
    return c, (cross(b, g), cross(g, a))


def orthogonal_cost(world: Sequence[V3]) -> tuple[float, Sequence[V3]]:
    """``|a · b|_ε`` over ``(a, b)`` (0 when ``a ⟂ b``)."""
    a, b = world
    c, s = smooth_abs(dot(a, b))
    return c, (scale(s, b), scale(s, a))


def angle_fn(want_aligned: bool) -> ResidualFn:
    """The residual of an aligned (True) or orthogonal (False) pair of directions."""
    return aligned_cost if want_aligned else orthogonal_cost
