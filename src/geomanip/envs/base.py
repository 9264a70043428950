"""The environment adapter interface shared by every environment (MetaWorld, own scenes, …).

Geometry of objects comes only from :meth:`EnvAdapter.observe` (RGB-D + segmentation); the
simulator's internal state is read only by :meth:`EnvAdapter.success` and, in tests, to check
perception. The robot's own pose and gripper state are proprioception and fair to use.

Camera convention: ``T_world_camera`` maps camera coordinates to world, with the *OpenCV*
camera frame (x right, y down, z forward along the optical axis); a pixel (u, v) with depth d
(metres along the optical axis) back-projects to ``((u − cx) d / fx, (v − cy) d / fy, d)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from geomanip.errors import PerceptionError
from geomanip.geometry.pose import Pose

BACKGROUND = -1
"""Segmentation value of pixels that belong to no candidate."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels for an image of ``width × height``."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    @property
    def K(self) -> NDArray[np.float64]:
        """The (3, 3) camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class CandidatePart:
    """A class-agnostic candidate mask's identity in the segmentation image.

    Attributes:
        segment_id: the value of this candidate's pixels in ``Observation.segmentation``.
        label: a human-readable label (in simulation, the body's name, e.g. ``"bsktball"``);
            the offline selector matches program words against it. A real segmenter gives
            ``""`` and the vision-language selector decides from pixels.
    """

    segment_id: int
    label: str


@dataclass(frozen=True)
class CarveSpec:
    """A part the segmentation does not give (a shelf's middle level), to be carved from a
    candidate's own mask and cloud by perception (:mod:`geomanip.perception.carve`) — after
    the camera's self-calibration, like every other geometry.

    Attributes:
        segment_id: the carved part's candidate id.
        label: its label.
        source_id: the candidate whose pixels it takes over (the whole shelf).
        region: ``(centre, half_size)`` of a box in the source's upright frame fitted from
            its points (origin: the bottom centre of its front face; x across, y from the
            front to the back, z up), metres.
        support_id: the candidate the source stands on (the table), whose median height near
            the source is the frame's bottom; ``None``: the source's lowest points.
    """

    segment_id: int
    label: str
    source_id: int
    region: tuple[tuple[float, float, float], tuple[float, float, float]]
    support_id: int | None = None


@dataclass(frozen=True)
class Observation:
    """One camera's view plus proprioception, at one instant.

    Attributes:
        camera: the camera's name.
        rgb: (H, W, 3) uint8, in the camera's natural orientation (not flipped for display);
            ``None`` when the colour image was not rendered (an adapter may skip it when only
            geometry is needed, e.g. ``MetaWorldEnv.observe(camera, rgb=False)``); consumers
            that need colour raise :class:`~geomanip.errors.PerceptionError` then.
        depth_m: (H, W) float32, metres along the optical axis; 0 or inf where nothing is hit.
        segmentation: (H, W) int32 candidate id per pixel, ``BACKGROUND`` where none.
        candidates: the candidate masks present in ``segmentation``.
        intrinsics: pinhole intrinsics of this image.
        T_world_camera: (4, 4) camera (OpenCV frame) → world.
        ee_pose: the gripper pose (see ``geomanip.geometry.pose`` for the gripper frame).
        gripper_opening: 0 (closed) … 1 (fully open).
        step: environment steps taken so far in the episode.
        robot_mask: (H, W) bool, the pixels showing the robot itself (a segmenter's "robot"
            class), or ``None`` when the adapter does not give it.
        robot_points: (N, 3) world points on the robot's surface at this instant, from its
            description (link shapes) and joint state — proprioception, not a measurement —
            or ``None``. With ``robot_mask`` it lets the camera be checked against the robot
            (:mod:`geomanip.perception.calibration`).
        robot_normals: (N, 3) unit surface normals at ``robot_points``, or ``None``.
        carves: parts to carve from candidates' clouds (:class:`CarveSpec`); their pixels are
            the source's in ``segmentation`` until perception carves them.
    """

    camera: str
    rgb: NDArray[np.uint8] | None
    depth_m: NDArray[np.float32]
    segmentation: NDArray[np.int32]
    candidates: tuple[CandidatePart, ...]
    intrinsics: CameraIntrinsics
    T_world_camera: NDArray[np.float64]
    ee_pose: Pose
    gripper_opening: float
    step: int = 0
    robot_mask: NDArray[np.bool_] | None = None
    robot_points: NDArray[np.float64] | None = None
    robot_normals: NDArray[np.float64] | None = None
    carves: tuple[CarveSpec, ...] = ()

    def require_rgb(self, who: str) -> NDArray[np.uint8]:
        """The colour image, for a consumer that cannot work without it.

        Raises:
            PerceptionError: the observation was rendered without RGB; names ``who`` (e.g.
                "the planner") and says how to get the image.
        """
        if self.rgb is None:
            raise PerceptionError(
                f"{who} needs the colour image, but the observation of camera {self.camera!r} "
                "has none; observe with RGB (e.g. MetaWorldEnv.observe(camera, rgb=True), the "
                "default)"
            )
        return self.rgb


@dataclass(frozen=True)
class ExecutionReport:
    """What happened while tracking a list of waypoints.

    Attributes:
        steps: environment steps used.
        final_error_m: distance from the last waypoint at the end, metres.
        max_error_m: the largest tracking error seen at a reached waypoint, metres.
        reached: whether the last waypoint was reached within tolerance.
        success_seen: whether the task's success flag was raised during these steps.
        truncated: whether the episode's step budget ran out.
        notes: remarks in words (a waypoint clipped to the reachable box, stalled, not
            reached, the task's success seen), in order.
    """

    steps: int
    final_error_m: float
    max_error_m: float
    reached: bool
    success_seen: bool = False
    truncated: bool = False
    notes: tuple[str, ...] = field(default_factory=tuple)


@runtime_checkable
class EnvAdapter(Protocol):
    """What the executor needs from an environment."""

    name: str
    cameras: tuple[str, ...]
    translation_only: bool

    def reset(self, seed: int) -> None:
        """Start a new episode with the layout of ``seed`` (reproducible)."""
        ...

    def observe(self, camera: str) -> Observation:
        """Render ``camera`` and read proprioception."""
        ...

    def execute(self, waypoints: Sequence[Pose], *, gripper_closed: bool) -> ExecutionReport:
        """Track ``waypoints`` in order through the environment's own controller."""
        ...

    def grasp(self) -> bool:
        """Close the gripper; True if the fingers stopped on something (not fully closed)."""
        ...

    def release(self) -> None:
        """Open the gripper."""
        ...

    def success(self) -> bool:
        """Whether the task's success flag has been raised at any step of this episode."""
        ...

    @property
    def steps(self) -> int:
        """Environment steps taken in this episode."""
        ...

    @property
    def max_steps(self) -> int:
        """The episode's step budget."""
        ...

    def close(self) -> None:
        """Free renderers and simulator resources."""
        ...
