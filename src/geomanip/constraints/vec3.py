"""Plain-float 3-vector arithmetic for the cost hot path.

A term's evaluation works on a handful of 3-vectors; numpy's per-call overhead (about a
microsecond per operation, tens for ``np.cross``) dominates at that size, so the costs use
tuples of Python floats instead. ``V3`` is ``tuple[float, float, float]``; ``M3`` a row-major
tuple of three ``V3`` rows.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

V3 = tuple[float, float, float]
M3 = tuple[V3, V3, V3]

ZERO: V3 = (0.0, 0.0, 0.0)


def v3(a: Iterable[Any]) -> V3:
    """A ``V3`` from any length-3 sequence (numpy arrays included)."""
    x, y, z = (float(c) for c in a)
    return (x, y, z)


def m3(a: Any) -> M3:
    """An ``M3`` from any (3, 3) nested sequence."""
    return (v3(a[0]), v3(a[1]), v3(a[2]))


def add(a: V3, b: V3) -> V3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: V3, b: V3) -> V3:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s: float, a: V3) -> V3:
    return (s * a[0], s * a[1], s * a[2])


def axpy(s: float, a: V3, b: V3) -> V3:
    """``s a + b``."""
    return (s * a[0] + b[0], s * a[1] + b[1], s * a[2] + b[2])


def neg(a: V3) -> V3:
    return (-a[0], -a[1], -a[2])


def dot(a: V3, b: V3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: V3, b: V3) -> V3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a: V3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def matvec(M: M3, a: V3) -> V3:
    r0, r1, r2 = M
    return (
        r0[0] * a[0] + r0[1] * a[1] + r0[2] * a[2],
        r1[0] * a[0] + r1[1] * a[1] + r1[2] * a[2],
        r2[0] * a[0] + r2[1] * a[1] + r2[2] * a[2],
    )


def matTvec(M: M3, a: V3) -> V3:
    """``Mᵀ a``."""
    r0, r1, r2 = M
    return (
        r0[0] * a[0] + r1[0] * a[1] + r2[0] * a[2],
        r0[1] * a[0] + r1[1] * a[1] + r2[1] * a[2],
        r0[2] * a[0] + r1[2] * a[1] + r2[2] * a[2],
    )


def matmul(A: M3, B: M3) -> M3:
    cols = tuple(zip(*B, strict=True))
    return (
        (dot(A[0], cols[0]), dot(A[0], cols[1]), dot(A[0], cols[2])),
        (dot(A[1], cols[0]), dot(A[1], cols[1]), dot(A[1], cols[2])),
        (dot(A[2], cols[0]), dot(A[2], cols[1]), dot(A[2], cols[2])),
    )


def exp_and_left_jacobian(w: V3) -> tuple[M3, M3]:
    """``(exp([w]×), J_l(w))`` in floats (same formulas as :mod:`geomanip.geometry.so3_jac`)."""
    wx, wy, wz = w
    th2 = wx * wx + wy * wy + wz * wz
    if th2 < 1e-8:
        s = 1.0 - th2 / 6.0
        a = 0.5 - th2 / 24.0
        b = 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        sn = math.sin(th)
        s = sn / th
        a = (1.0 - math.cos(th)) / th2
        b = (th - sn) / (th2 * th)
    # [w]×² = w wᵀ − θ² I
    xx, yy, zz = wx * wx - th2, wy * wy - th2, wz * wz - th2
    xy, xz, yz = wx * wy, wx * wz, wy * wz
    E = (
        (1.0 + a * xx, -s * wz + a * xy, s * wy + a * xz),
        (s * wz + a * xy, 1.0 + a * yy, -s * wx + a * yz),
        (-s * wy + a * xz, s * wx + a * yz, 1.0 + a * zz),
    )
    J = (
        (1.0 + b * xx, -a * wz + b * xy, a * wy + b * xz),
        (a * wz + b * xy, 1.0 + b * yy, -a * wx + b * yz),
        (-a * wy + b * xz, a * wx + b * yz, 1.0 + b * zz),
    )
    return E, J
