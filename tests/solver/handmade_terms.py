"""Small hand-made cost terms (the CostTerm protocol) for the solver tests.

Each is a pure function of ``x = [t, w]`` with ``R = exp([w]×) R0`` and an exact gradient.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from geomanip.solver.regularizer import dexp


def _point(x: NDArray[np.float64], R0: NDArray[np.float64], p_g: NDArray[np.float64]):
    """A gripper-fixed point ``p = exp(w) R0 p_g + t`` and ``∂p/∂x`` (3, 6)."""
    E, dE = dexp(x[3:6])
    q = R0 @ p_g
    J = np.zeros((3, 6))
    J[:, :3] = np.eye(3)
    for k in range(3):
        J[:, 3 + k] = dE[k] @ q
    return E @ q + x[:3], J


@dataclass
class PointAt:
    """``‖p − target‖²`` for a gripper-fixed point ``p`` (m²)."""

    name: str
    R0: NDArray[np.float64]
    p_g: NDArray[np.float64]
    target: NDArray[np.float64]
    tolerance: float = 1e-6

    def value(self, x):
        return self.value_and_grad(x)[0]

    def value_and_grad(self, x):
        p, J = _point(np.asarray(x, float), self.R0, self.p_g)
        d = p - self.target
        return float(d @ d), 2.0 * d @ J


@dataclass
class AxisAlign:
    """``1 − (a·n)²`` (parallel) or ``(a·n)²`` (perpendicular) for gripper axis ``a = R e_col``."""

    name: str
    R0: NDArray[np.float64]
    col: int
    n: NDArray[np.float64]
    parallel: bool = True
    tolerance: float = 1e-6

    def value(self, x):
        return self.value_and_grad(x)[0]

    def value_and_grad(self, x):
        x = np.asarray(x, float)
        E, dE = dexp(x[3:6])
        b = self.R0[:, self.col]
        d = float((E @ b) @ self.n)
        g = np.zeros(6)
        for k in range(3):
            g[3 + k] = 2.0 * d * float((dE[k] @ b) @ self.n)
        if self.parallel:
            return 1.0 - d * d, -g
        return d * d, g


@dataclass
class DistanceTo:
    """``(‖t − c‖ − r)²``: the gripper centre stays at distance ``r`` from ``c``."""

    name: str
    c: NDArray[np.float64]
    r: float
    tolerance: float = 1e-6

    def value(self, x):
        return self.value_and_grad(x)[0]

    def value_and_grad(self, x):
        d = np.asarray(x[:3], float) - self.c
        nd = float(np.linalg.norm(d))
        g = np.zeros(6)
        g[:3] = 2.0 * (nd - self.r) * d / nd
        return (nd - self.r) ** 2, g


@dataclass
class NanTerm:
    """Returns NaN: an invalid term."""

    name: str = "nan"
    calls: list[int] = field(default_factory=list)

    def value(self, x):
        return float("nan")

    def value_and_grad(self, x):
        return float("nan"), np.zeros(6)
