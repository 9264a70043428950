"""Rigid poses and the few SO(3) maps every module needs.

Conventions (everywhere in geomanip):

* World frame as the paper: +x right, +y front (away from the viewer), +z up; metres.
* Quaternions are ``wxyz`` (as MuJoCo); conversions happen only at the edges.
* ``Pose(rotation, translation)`` maps body coordinates to world: ``p_world = R p_body + t``.
* The gripper frame: column 2 of ``R`` (``z``) is the *approach* direction (where the fingers
  point), column 1 (``y``) the *binormal* (the direction the fingers open and close along),
  column 0 (``x``) completes the right-handed frame. The gripper *center* is ``t``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

APPROACH_AXIS = 2
"""Column of the gripper rotation that is the approach direction."""
BINORMAL_AXIS = 1
"""Column of the gripper rotation that is the binormal (finger closing) direction."""


def hat(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """The skew matrix ``[w]×`` with ``[w]× v = w × v``."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rodrigues: ``exp([w]×) = I + sinθ/θ [w]× + (1 − cosθ)/θ² [w]×²``, θ = ‖w‖ (radians)."""
    w = np.asarray(w, dtype=np.float64)
    theta2 = float(w @ w)
    K = hat(w)
    if theta2 < 1e-16:
        return np.eye(3) + K + 0.5 * K @ K
    theta = np.sqrt(theta2)
    return np.eye(3) + (np.sin(theta) / theta) * K + ((1.0 - np.cos(theta)) / theta2) * K @ K


def so3_log(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation vector ``w`` with ``exp([w]×) = R`` and ‖w‖ ≤ π."""
    R = np.asarray(R, dtype=np.float64)
    cos_t = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    theta = float(np.arccos(cos_t))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-8:
        return 0.5 * v
    if np.pi - theta < 1e-6:
        # Near π: axis from the symmetric part, R ≈ 2 a aᵀ − I.
        B = (R + np.eye(3)) / 2.0
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[:, k] / max(np.sqrt(B[k, k]), 1e-12)
        axis /= np.linalg.norm(axis)
        return theta * axis
    return (theta / (2.0 * np.sin(theta))) * v


def quat_wxyz_to_matrix(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of a unit quaternion ``(w, x, y, z)`` (normalised first)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_wxyz(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion ``(w, x, y, z)`` with ``w ≥ 0`` of a rotation matrix."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = np.empty(4)
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


@dataclass(frozen=True)
class Pose:
    """A rigid transform body → world.

    Attributes:
        rotation: (3, 3) rotation matrix.
        translation: (3,) metres.
    """

    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]

    def __post_init__(self) -> None:
        R = np.array(self.rotation, dtype=np.float64).reshape(3, 3)
        t = np.array(self.translation, dtype=np.float64).reshape(3)
        R.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)

    @staticmethod
    def identity() -> Pose:
        return Pose(np.eye(3), np.zeros(3))

    @staticmethod
    def from_quat_wxyz(translation: NDArray[np.float64], quat_wxyz: NDArray[np.float64]) -> Pose:
        return Pose(quat_wxyz_to_matrix(quat_wxyz), translation)

    @property
    def quat_wxyz(self) -> NDArray[np.float64]:
        return matrix_to_quat_wxyz(self.rotation)

    @property
    def matrix(self) -> NDArray[np.float64]:
        """The (4, 4) homogeneous matrix."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.translation
        return T

    def apply(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """``R p + t`` for points of shape (..., 3)."""
        return np.asarray(points) @ self.rotation.T + self.translation

    def inverse(self) -> Pose:
        return Pose(self.rotation.T, -self.rotation.T @ self.translation)

    def compose(self, other: Pose) -> Pose:
        """``self ∘ other``: apply ``other`` first."""
        return Pose(self.rotation @ other.rotation, self.rotation @ other.translation + self.translation)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Pose):
            return NotImplemented
        return bool(
            np.array_equal(self.rotation, other.rotation)
            and np.array_equal(self.translation, other.translation)
        )

    def __hash__(self) -> int:
        return hash((self.rotation.tobytes(), self.translation.tobytes()))


def pose_from_x(x: NDArray[np.float64], R0: NDArray[np.float64]) -> Pose:
    """The gripper pose of decision vector ``x = [t, w]``: ``(exp([w]×) R0, t)``."""
    x = np.asarray(x, dtype=np.float64)
    return Pose(so3_exp(x[3:6]) @ R0, x[:3])


def x_from_pose(pose: Pose, R0: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of :func:`pose_from_x`."""
    return np.concatenate([pose.translation, so3_log(pose.rotation @ np.asarray(R0).T)])
