"""A grasp from the front, for a bar that stands out of a vertical face (a drawer's handle).

A top-down hand cannot reach the middle drawer's handle: the top drawer's handle stands right
above it. The hand comes at the bar horizontally instead, along the face's inward normal,
with the fingers closing vertically across the bar.

From the bar's visible points ``P`` (world, metres): its long axis ``w`` is the horizontal
principal direction of ``P`` (the eigenvector of the 2 × 2 covariance of their x, y with the
largest eigenvalue); the face's outward normal is the horizontal ``n ⊥ w`` pointing to the
camera (the camera sees the bar, so it sees the face it stands out of): ``n · (c − p̄) > 0``
with ``c`` the camera centre. The grasp point is the median of ``P`` moved
:data:`BAR_HALF_DEPTH_M` into the bar (its seen front surface → its axis); the gripper's
approach is ``a = −n``, its binormal ``b = ±z`` (the fingers close along z), its x
``b × a``; the pre-grasp point is :data:`PRE_GRASP_M` out along ``n``. The bar must be
elongated (``λ₁ ≥ ELONGATION · λ₂``) and low (its height spread below :data:`MAX_BAR_HEIGHT_M`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

BAR_HALF_DEPTH_M = 0.005
"""From the bar's seen front surface to its axis, metres."""

PRE_GRASP_M = 0.09
"""The pre-grasp point stands this far out of the bar along the face normal, metres."""

ELONGATION = 4.0
"""The bar's long-axis variance is at least this many times its short one's."""

MAX_BAR_HEIGHT_M = 0.04
"""The bar's points span at most this height (2 %–98 % quantiles), metres."""


@dataclass(frozen=True)
class FrontGrasp:
    """A front grasp: the gripper centre ``point`` and ``rotation`` (columns x, binormal,
    approach) to close at, the ``pre`` point to come from, and the face's outward ``normal``."""

    point: NDArray[np.float64]
    rotation: NDArray[np.float64]
    pre: NDArray[np.float64]
    normal: NDArray[np.float64]

    def to_json(self) -> dict[str, object]:
        return {"kind": "front", "point_m": [round(float(v), 4) for v in self.point],
                "normal": [round(float(v), 4) for v in self.normal],
                "binormal": [round(float(v), 4) for v in self.rotation[:, 1]]}


def front_grasps(points: NDArray[np.float64], camera_m: NDArray[np.float64]) -> list[FrontGrasp]:
    """Both front grasps (binormal +z, −z) of the bar seen as ``points`` (N, 3); empty when the
    points are not a horizontal bar (module docstring)."""
    P = np.asarray(points, dtype=np.float64)
    if len(P) < 10:
        return []
    lo, hi = np.quantile(P[:, 2], [0.02, 0.98])
    if hi - lo > MAX_BAR_HEIGHT_M:
        return []
    xy = P[:, :2] - P[:, :2].mean(axis=0)
    vals, vecs = np.linalg.eigh(xy.T @ xy / len(P))
    if vals[1] < ELONGATION * max(vals[0], 1e-12):
        return []
    w = vecs[:, 1]
    n = np.array([-w[1], w[0], 0.0])
    centre = np.median(P, axis=0)
    if float(n @ (np.asarray(camera_m, dtype=np.float64) - centre)) < 0:
        n = -n
    point = centre - BAR_HALF_DEPTH_M * n
    a = -n
    out = []
    for sign in (1.0, -1.0):
        b = np.array([0.0, 0.0, sign])
        out.append(FrontGrasp(point=point, rotation=np.column_stack([np.cross(b, a), b, a]),
                              pre=point + PRE_GRASP_M * n, normal=n))
    return out


def wants_front_grasp(carve: str | None, part_text: str) -> bool:
    """Whether the part is a drawer's handle (:mod:`geomanip.perception.articulated_parts`):
    a bar on a vertical face, taken from the front. ``carve`` is the carve kind the scene's
    vocabulary declares for the part's object (the perception report's ``carve``)."""
    from geomanip.perception.articulated_parts import articulated_part

    if not carve:
        return False
    what = articulated_part(carve, part_text)
    return what is not None and what[0] == "handle"
