"""The handle of a vessel (a mug, a moka pot) carved from the object's own cloud: what stands
out of its body sideways.

The body is taken as upright and round about a vertical axis. Its axis is the centre of the
circle fitted to the object's base band (the lowest :data:`BASE_FRACTION` of its height, below
any handle; :func:`~geomanip.execution.grasp_pose.fit_circle`), else to its top band (a rim),
else the middle of the base's 2nd–98th percentile box in the plane. Each point's radial distance ``ρ`` to the axis is compared with the body's radius at
its height, the median ``ρ`` of the points within :data:`SLICE_M` in height; a handle point
stands out by more than :data:`HANDLE_OUT_M`. The handle is the largest group of such points
(linked within :data:`LINK_M`); with fewer than :data:`MIN_POINTS` the object shows no handle
(it may face away from the camera) and ``None`` is returned.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

SLICE_M = 0.01
"""Half-height of the slice the body's radius is measured in, metres."""
HANDLE_OUT_M = 0.012
"""A handle point stands at least this far out of the body's radius at its height, metres."""
LINK_M = 0.015
"""Points of one handle lie within this of each other, metres."""
MIN_POINTS = 12
"""Fewer handle points than this: no handle is seen."""
TOP_BAND_M = 0.012
"""The top band (rim, lid) is the points within this of the top, metres."""
BASE_FRACTION = 0.3
"""The base band is the lowest this fraction of the object's height (below a handle)."""


def body_axis(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """The (x, y) of the body's vertical axis (see the module docstring)."""
    from geomanip.execution.grasp_pose import fit_circle

    P = np.asarray(points, dtype=np.float64)
    z0, z1 = (float(v) for v in np.percentile(P[:, 2], [2, 98]))
    base = P[P[:, 2] <= z0 + BASE_FRACTION * (z1 - z0)]
    for band in (base, P[P[:, 2] >= z1 - TOP_BAND_M]):
        ring = fit_circle(band[:, :2], max_rms_m=0.004) if len(band) else None
        if ring is not None:
            return np.asarray(ring[0], dtype=np.float64)
    src = base if len(base) >= 10 else P
    lo, hi = np.percentile(src[:, :2], 2, axis=0), np.percentile(src[:, :2], 98, axis=0)
    return np.asarray((lo + hi) / 2.0, dtype=np.float64)


def handle_points(points: NDArray[np.float64]) -> NDArray[np.bool_] | None:
    """Which of ``points`` (N, 3) form the handle, or ``None`` when none is seen."""
    P = np.asarray(points, dtype=np.float64)
    if len(P) < 3 * MIN_POINTS:
        return None
    axis = body_axis(P)
    rho = np.linalg.norm(P[:, :2] - axis, axis=1)
    z = P[:, 2]
    order = np.argsort(z)
    zs, rs = z[order], rho[order]
    lo = np.searchsorted(zs, z - SLICE_M)
    hi = np.searchsorted(zs, z + SLICE_M)
    body = np.array([float(np.median(rs[a:b])) for a, b in zip(lo, hi, strict=True)])
    out = np.flatnonzero(rho > body + HANDLE_OUT_M)
    if len(out) < MIN_POINTS:
        return None
    group = largest_linked_group(P[out], LINK_M)
    if int(group.sum()) < MIN_POINTS:
        return None
    keep = np.zeros(len(P), dtype=bool)
    keep[out[group]] = True
    return keep


def largest_linked_group(points: NDArray[np.float64], link_m: float) -> NDArray[np.bool_]:
    """Which of ``points`` (N, 3) form the largest single-link group: points closer than
    ``link_m`` (metres) to a member join it. All ``False`` for no points."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    label = -np.ones(len(pts), dtype=np.int64)
    current = 0
    for i in range(len(pts)):
        if label[i] >= 0:
            continue
        label[i] = current
        stack = [i]
        while stack:
            j = stack.pop()
            near = np.flatnonzero((label < 0) & (np.linalg.norm(pts - pts[j], axis=1) < link_m))
            label[near] = current
            stack.extend(near.tolist())
        current += 1
    return np.asarray(label == int(np.argmax(np.bincount(label))), dtype=bool)
