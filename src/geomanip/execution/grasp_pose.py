"""Grasp poses for a 6-DoF parallel gripper, chosen from a part's point cloud.

The cloud is first completed by its mirror image behind the part (:func:`completed_cloud`)
for the widths; rim points are taken from the visible points only.
A top-down antipodal grasp closes the fingers along a horizontal unit vector ``b`` (the
binormal) with the approach ``a = −z``. Along ``b`` the part's visible points span

    w(b) = q98(P · b) − q2(P · b),

and the fingers can close on it when ``w(b) + 2 m ≤ W`` (``W`` the gripper's largest opening,
``m`` a margin). Among the yaw angles of ``b`` (every :data:`YAW_STEP_DEG`), the *body* grasp
takes the narrowest width through the part's completed centre
(:func:`~geomanip.execution.executor.grasp_point`'s rule), at a height
``z = max(z_top − d, z_bottom + h_min)``: ``d`` below the top, never lower than ``h_min``
above the part's bottom.

A part wider than the gripper in every direction (a bowl, a plate, a basket) is taken by its
*rim*: a point ``r`` of the part's top ring (visible points within :data:`RIM_BAND_M` of the
top; when they lie on a circle, :func:`fit_circle`, only those on it), with ``b`` the radial
direction from the ring's centre to ``r`` — the fingers straddle the wall —
``z = z_top − d_rim``. Rim points are ranked by their distance to the robot's shoulder in the
plane (the near side first: shorter reach, the wall is seen by a camera in front).

Each choice comes in both binormal signs; the one nearer the current binormal comes first
(less wrist travel). The executor keeps the first candidate that the robot's inverse
kinematics reaches (:meth:`~geomanip.envs.libero.LiberoEnv.reachable`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import GeometryError

YAW_STEP_DEG = 10.0
"""Resolution of the binormal's yaw search."""

RIM_BAND_M = 0.012
"""Points this close below a part's top form its rim."""

HAND_HALF_LENGTH_M = 0.09
"""The parallel gripper's hand (palm) reaches this far either side along the binormal ..."""

HAND_HALF_WIDTH_M = 0.035
"""... this far across it ..."""

HAND_BOTTOM_M = 0.035
"""... and starts this far above the grasp point (the Panda's palm: a jar's lid met it 3.4 cm above the pads' centre)."""


@dataclass(frozen=True)
class GraspCandidate:
    """One gripper pose to close the fingers at.

    Attributes:
        point: the gripper centre (between the pads), world, metres.
        rotation: (3, 3) gripper rotation (columns x, binormal, approach).
        width_m: the part's extent between the fingers.
        kind: ``"body"`` (across the narrowest width) or ``"rim"`` (across a wall).
    """

    point: NDArray[np.float64]
    rotation: NDArray[np.float64]
    width_m: float
    kind: str

    def to_json(self) -> dict[str, object]:
        return {"point_m": [round(float(v), 4) for v in self.point], "kind": self.kind,
                "width_m": round(self.width_m, 4),
                "binormal": [round(float(v), 4) for v in self.rotation[:, 1]]}


def top_down_rotation(binormal: NDArray[np.float64]) -> NDArray[np.float64]:
    """The gripper rotation with approach ``−z`` and the horizontal ``binormal``:
    columns ``(b × a, b, a)``."""
    b = np.array([binormal[0], binormal[1], 0.0], dtype=np.float64)
    n = float(np.linalg.norm(b))
    if n < 1e-9:
        raise GeometryError("a top-down grasp needs a horizontal binormal")
    b /= n
    a = np.array([0.0, 0.0, -1.0])
    return np.column_stack([np.cross(b, a), b, a])


def top_down_candidates(
    points: NDArray[np.float64],
    centre: NDArray[np.float64],
    *,
    current_binormal: NDArray[np.float64],
    shoulder: NDArray[np.float64],
    max_opening_m: float = 0.08,
    margin_m: float = 0.004,
    depth_m: float = 0.025,
    rim_depth_m: float = 0.025,
    min_height_m: float = 0.012,
    rim_points: int = 12,
    camera_position: NDArray[np.float64] | None = None,
) -> list[GraspCandidate]:
    """Grasp candidates for the part seen as ``points`` (N, 3) with completed centre
    ``centre``, best first (see the module docstring). Raises GeometryError for an empty cloud."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise GeometryError(f"cannot grasp a part with an empty or malformed cloud {P.shape}")
    c = np.asarray(centre, dtype=np.float64)
    seen = P  # rims are taken from what the camera sees (a bowl's far wall is seen inside it)
    if camera_position is not None:
        P = completed_cloud(P, c, camera_position)
    z_top = float(np.percentile(P[:, 2], 98))
    z_bot = float(np.percentile(P[:, 2], 2))
    b_now = np.array([current_binormal[0], current_binormal[1], 0.0])
    b_now = b_now / max(float(np.linalg.norm(b_now)), 1e-9)
    yaws = np.deg2rad(np.arange(0.0, 180.0, YAW_STEP_DEG))
    dirs = np.stack([np.cos(yaws), np.sin(yaws), np.zeros_like(yaws)], axis=1)
    proj = P @ dirs.T
    widths = np.percentile(proj, 98, axis=0) - np.percentile(proj, 2, axis=0)
    out: list[GraspCandidate] = []
    fits = widths + 2 * margin_m <= max_opening_m
    z_body = max(z_top - depth_m, z_bot + min(min_height_m, 0.5 * (z_top - z_bot)))
    order = np.argsort(widths)
    for i in order[: max(1, int(fits.sum()))] if fits.any() else []:
        b = dirs[i]
        for s in _signs(b, b_now):
            out.append(GraspCandidate(np.array([c[0], c[1], z_body]), top_down_rotation(s * b),
                                      float(widths[i]), "body"))
    rim = seen[seen[:, 2] >= z_top - RIM_BAND_M]
    if len(rim) >= 3:
        ring = fit_circle(rim[:, :2])
        if ring is not None:
            # an open container's rim is seen nearly whole from above: its circle's centre,
            # not the completed cloud's, is what the wall's normal points away from
            centre_xy, radius = ring
            on = np.abs(np.linalg.norm(rim[:, :2] - centre_xy, axis=1) - radius) <= 0.01
            rim = rim[on]
        else:
            centre_xy = c[:2]
        radial = rim[:, :2] - centre_xy
        r = np.linalg.norm(radial, axis=1)
        keep = r > 0.02
        rim, radial, r = rim[keep], radial[keep], r[keep]
        if len(rim):
            sh = np.asarray(shoulder, dtype=np.float64)
            rank = np.argsort(np.linalg.norm(rim[:, :2] - sh[:2], axis=1))
            picked: list[int] = []
            for k in rank:
                if all(np.linalg.norm(rim[k, :2] - rim[j, :2]) > 0.02 for j in picked):
                    picked.append(int(k))
                if len(picked) >= rim_points:
                    break
            for k in picked:
                b = np.array([radial[k, 0] / r[k], radial[k, 1] / r[k], 0.0])
                point = np.array([rim[k, 0], rim[k, 1], z_top - rim_depth_m])
                for s in _signs(b, b_now):
                    out.append(GraspCandidate(point, top_down_rotation(s * b), 0.01, "rim"))
    return out


def fingers_clear(cand: GraspCandidate, others: NDArray[np.float64], *,
                  pad_m: float = 0.012, half_width_m: float = 0.012,
                  below_m: float = 0.015, above_m: float = 0.12,
                  floor_z: float | None = None) -> bool:
    """Whether the two open fingers of ``cand`` descend into free space: no point of
    ``others`` (the scene without the part's object and the robot) lies in either finger's
    box — centred ``w/2 + pad`` either side of the grasp point along the binormal (``w`` the
    part's width between the fingers), ``±half_width_m`` across, from ``below_m`` under the
    grasp point to ``above_m`` over it, and never below ``floor_z + 5 mm`` (the part's own
    bottom: what it stands on is not in the fingers' way) — nor, for a body grasp (low, among
    the neighbours), in the hand's box above them (:data:`HAND_HALF_LENGTH_M`,
    :data:`HAND_HALF_WIDTH_M`, from :data:`HAND_BOTTOM_M` up).
    A rim grasp beside a drawer's wall, or a flat box's grasp whose palm would meet the jar
    beside it, fails it."""
    P = np.asarray(others, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return True
    R = np.asarray(cand.rotation, dtype=np.float64)
    b, x = R[:, 1], R[:, 0]
    d = P - np.asarray(cand.point, dtype=np.float64)
    along, across, up = d @ b, d @ x, d[:, 2]
    if floor_z is not None:
        below_m = min(below_m, float(cand.point[2]) - floor_z - 0.005)
    offset = 0.5 * cand.width_m + pad_m
    vertical = (up >= -below_m) & (up <= above_m) & (np.abs(across) <= half_width_m)
    if any(np.any(vertical & (np.abs(along - side) <= pad_m)) for side in (offset, -offset)):
        return False
    # the hand above the fingers: HAND_HALF_LENGTH_M along the binormal, from
    # HAND_BOTTOM_M over the grasp point up (a jar beside a flat box meets the palm)
    if cand.kind == "rim":
        return True  # a rim grasp holds the hand above the part's top, over its own opening
    palm = ((up >= HAND_BOTTOM_M) & (up <= above_m) & (np.abs(along) <= HAND_HALF_LENGTH_M)
            & (np.abs(across) <= HAND_HALF_WIDTH_M))
    return not bool(np.any(palm))


def fit_circle(xy: NDArray[np.float64], *, min_radius_m: float = 0.02,
               max_radius_m: float = 0.2, max_rms_m: float = 0.006
               ) -> tuple[NDArray[np.float64], float] | None:
    """The circle through the points ``xy`` (N, 2) by linear least squares (Kåsa:
    ``x² + y² = 2 a x + 2 b y + c``, centre ``(a, b)``, radius ``√(c + a² + b²)``), or ``None``
    when it is not a plausible rim: too few points, a radius outside the bounds, or an rms
    distance to the circle above ``max_rms_m``."""
    P = np.asarray(xy, dtype=np.float64)
    if len(P) < 8:
        return None
    A = np.column_stack([2.0 * P[:, 0], 2.0 * P[:, 1], np.ones(len(P))])
    rhs = (P ** 2).sum(axis=1)
    sol, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    a, b, c0 = (float(v) for v in sol)
    r2 = c0 + a * a + b * b
    if r2 <= 0.0:
        return None
    r = float(np.sqrt(r2))
    centre = np.array([a, b])
    rms = float(np.sqrt(np.mean((np.linalg.norm(P - centre, axis=1) - r) ** 2)))
    if not (min_radius_m <= r <= max_radius_m) or rms > max_rms_m:
        return None
    return centre, r


def completed_cloud(P: NDArray[np.float64], centre: NDArray[np.float64],
                    camera_position: NDArray[np.float64]) -> NDArray[np.float64]:
    """The visible points and their mirror images through the vertical plane through
    ``centre`` facing the camera: a camera sees only the near side of a part, so its extent
    along the horizontal viewing direction ``v`` is completed symmetrically,
    ``x' = x − 2 ((x − c) · v) v`` (the same symmetry :func:`~geomanip.execution.executor.
    grasp_point` assumes for the centre). Without it the narrowest width is the visible
    depth, an underestimate, and the fingers land on the part's top."""
    v = np.asarray(centre, dtype=np.float64) - np.asarray(camera_position, dtype=np.float64)
    v[2] = 0.0
    n = float(np.linalg.norm(v))
    if n < 1e-9:
        return P
    v /= n
    s = (P - centre) @ v
    mirror = P - 2.0 * s[:, None] * v[None, :]
    return np.concatenate([P, mirror[s < 0.0]])


def _signs(b: NDArray[np.float64], b_now: NDArray[np.float64]) -> tuple[float, float]:
    """Both binormal signs, the one nearer the current binormal first."""
    return (1.0, -1.0) if float(b @ b_now) >= 0.0 else (-1.0, 1.0)
