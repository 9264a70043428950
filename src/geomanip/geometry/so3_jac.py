"""Jacobians of the rotation-vector parametrisation ``R(w) = exp([w]×) R0``.

Left Jacobian of SO(3), θ = ‖w‖:

    J_l(w) = I + (1 − cos θ)/θ² [w]× + (θ − sin θ)/θ³ [w]×²

so that ``exp([w + δ]×) ≈ exp([J_l(w) δ]×) exp([w]×)`` for small δ. Hence for a body vector
``v`` with world image ``u = R(w) v``:

    ∂u/∂w = −[u]× J_l(w)

and for a scalar ``c(u)`` with gradient ``g = ∂c/∂u``: ``∂c/∂w = J_l(w)ᵀ (u × g)``.
Near θ = 0 the coefficients use their Taylor series (1/2 − θ²/24, 1/6 − θ²/120).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from geomanip.geometry.pose import hat


def left_jacobian(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """``J_l(w)`` (3, 3) of SO(3) at rotation vector ``w`` (radians)."""
    w = np.asarray(w, dtype=np.float64)
    th2 = float(w @ w)
    K = hat(w)
    if th2 < 1e-8:
        a = 0.5 - th2 / 24.0
        b = 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        a = (1.0 - math.cos(th)) / th2
        b = (th - math.sin(th)) / (th2 * th)
    return np.eye(3) + a * K + b * (K @ K)


def exp_and_left_jacobian(w: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(exp([w]×), J_l(w))`` sharing one evaluation of the trigonometric coefficients."""
    w = np.asarray(w, dtype=np.float64)
    th2 = float(w @ w)
    K = hat(w)
    K2 = K @ K
    if th2 < 1e-8:
        s = 1.0 - th2 / 6.0  # sin θ / θ
        a = 0.5 - th2 / 24.0  # (1 − cos θ)/θ²
        b = 1.0 / 6.0 - th2 / 120.0  # (θ − sin θ)/θ³
    else:
        th = math.sqrt(th2)
        s = math.sin(th) / th
        a = (1.0 - math.cos(th)) / th2
        b = (th - math.sin(th)) / (th2 * th)
    eye = np.eye(3)
    return eye + s * K + a * K2, eye + a * K + b * K2


def rotated_vector_jacobian(u: NDArray[np.float64], J: NDArray[np.float64]) -> NDArray[np.float64]:
    """``∂(R(w) v)/∂w = −[u]× J_l(w)`` given the rotated vector ``u = R(w) v`` and ``J = J_l(w)``."""
    return -hat(np.asarray(u, dtype=np.float64)) @ J
