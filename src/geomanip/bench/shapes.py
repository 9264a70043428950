"""Synthetic part clouds made with numpy: surface samples of cylinders, boxes, planes, spheres.

Every function takes a ``numpy.random.Generator`` so a fixed seed gives fixed clouds. Points are
world-frame, metres, shape ``(n, 3)`` with ``n`` rounded up to a multiple of 8.

Samples are **mirror-symmetric** in the shape's own frame: ``n / 8`` random points are reflected
through its three symmetry planes. The cloud's mean is then exactly the shape's centre and its
covariance is diagonal in the shape's frame, so the PCA features (centre, axis, normal) are
exactly the intended ones and a scene built to satisfy a constraint satisfies it to rounding.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

_SIGNS = np.array([[sx, sy, sz] for sx in (1, -1) for sy in (1, -1) for sz in (1, -1)], dtype=np.float64)


def _mirror(local: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 8 reflections of local points through the coordinate planes, stacked."""
    return (local[None, :, :] * _SIGNS[:, None, :]).reshape(-1, 3)


def _count(n: int) -> int:
    return max(1, -(-n // 8))


def frame_from_axis(axis: NDArray[np.float64]) -> NDArray[np.float64]:
    """A rotation whose third column is ``axis`` (normalised); the other two are arbitrary but
    deterministic."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, a)
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    return np.column_stack([u, v, a])


def cylinder(
    center: NDArray[np.float64],
    axis: NDArray[np.float64],
    radius: float,
    length: float,
    n: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Points on the side surface of a cylinder (``length`` along ``axis``)."""
    F = frame_from_axis(axis)
    m = _count(n)
    phi = rng.uniform(0.0, 2.0 * np.pi, m)
    h = rng.uniform(-length / 2, length / 2, m)
    local = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), h])
    return _mirror(local) @ F.T + np.asarray(center, dtype=np.float64)


def box(
    center: NDArray[np.float64],
    rotation: NDArray[np.float64],
    size: tuple[float, float, float],
    n: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Points on the surface of a box of side lengths ``size`` (its own x, y, z), faces sampled
    in proportion to their area."""
    sx, sy, sz = size
    n = _count(n)
    areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
    face = rng.choice(6, size=n, p=areas / areas.sum())
    u = rng.uniform(-0.5, 0.5, (n, 3)) * np.array([sx, sy, sz])
    axis_of_face = face // 2
    sign = np.where(face % 2 == 0, 0.5, -0.5)
    u[np.arange(n), axis_of_face] = sign * np.array([sx, sy, sz])[axis_of_face]
    return _mirror(u) @ np.asarray(rotation).T + np.asarray(center, dtype=np.float64)


def plane(
    center: NDArray[np.float64],
    normal: NDArray[np.float64],
    size: tuple[float, float],
    n: int,
    rng: np.random.Generator,
    heading: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Points on a flat rectangle through ``center`` with unit ``normal``; side ``size[0]``
    runs along ``heading`` (projected into the plane) when given."""
    F = frame_from_axis(normal)
    if heading is not None:
        nrm = F[:, 2]
        h = np.asarray(heading, dtype=np.float64)
        h = h - (h @ nrm) * nrm
        h /= np.linalg.norm(h)
        F = np.column_stack([h, np.cross(nrm, h), nrm])
    m = _count(n)
    uv = rng.uniform(-0.5, 0.5, (m, 2)) * np.asarray(size)
    local = np.column_stack([uv, np.zeros(m)])
    return _mirror(local) @ F.T + np.asarray(center, dtype=np.float64)


def sphere(
    center: NDArray[np.float64], radius: float, n: int, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Points on a sphere's surface."""
    v = rng.normal(size=(_count(n), 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return radius * _mirror(v) + np.asarray(center, dtype=np.float64)


def ring(
    center: NDArray[np.float64],
    normal: NDArray[np.float64],
    radius: float,
    n: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """Points on a circle (a rim, an opening) of ``radius`` about ``center`` in the plane of
    ``normal``."""
    F = frame_from_axis(normal)
    phi = rng.uniform(0.0, 2.0 * np.pi, _count(n))
    local = np.column_stack([radius * np.cos(phi), radius * np.sin(phi), np.zeros(len(phi))])
    return _mirror(local) @ F.T + np.asarray(center, dtype=np.float64)
