"""The stage executor: perceive → part clouds → compile → solve → path → track → check.

One :class:`StageExecutor` runs one episode of one program in one environment, seen through
one camera. It is the ``execute_stage`` callback of
:func:`geomanip.execution.stage_machine.run_program`, which follows the flow constraints.

Per stage kind (translation-only environments such as MetaWorld move the position only; the
gripper keeps its rotation, so rotation constraints are left to the solver's fixed ``R0``):

* **move** — the stage's sub-goal terms are compiled on the current part clouds and solved
  for the gripper pose (translation only), its path terms for the control points, and the
  dense waypoints are tracked with ``env.execute``. The scene is then re-perceived; a stage
  whose end was not reached, or that lost the grasped object, is re-perceived and re-solved
  from the current state (one replan each).
* **grasp** (with a target) — the grasp point ``g`` is the centre of the target part's cloud,
  completed for the side the camera cannot see (:func:`grasp_point`; z: the mean height).
  The gripper opens (if it was closed), rises to ``g_z + h`` if it is lower, moves in a
  straight line to ``g + h e_z`` (``h`` = :attr:`ExecutorConfig.approach_height_m`; from
  at or above that height the line never goes below it), descends to
  ``g``, closes, and lifts by :attr:`ExecutorConfig.verify_lift_m`. The grasp holds when the
  fingers stopped on something **and** the part's re-perceived cloud moved up with the hand
  (translation-only ICP against the pre-grasp cloud). A failed grasp is retried once, as a
  replan. A grasp stage's approach-direction constraints: an approach *parallel to the table
  normal* (the default) approaches from above; others are recorded and not applied (the
  gripper rotation is fixed).
* **grasp ""** — close the gripper on nothing (to press with the closed fingers): the gripper
  is commanded closed and the fingers close during the next motion, which keeps them closed.
* **release** — open, then move up by :attr:`ExecutorConfig.release_lift_m` (out along the
  face's normal after a front grasp of a drawer's handle).

A grasped object is occluded by the hand, so its parts are not re-perceived after the grasp:
each is kept as its last unoccluded cloud moved by the hand's displacement since the fingers
closed, i.e. rigidly attached to the hand, ``P(t) = P_before + (h(t) − h_close)`` — the
paper's moving-part transform with ``R = R0``. A drop (the environment's ``holding()``, or a
fully closed gripper) detaches it; the object is re-perceived and grasped again once still.

When perception happens: at the start of the episode and whenever a stage ends (or an object
moved), the next solve uses a view of the scene at that instant. The render is made lazily —
when the next stage (or a replan) asks for the parts it reads, before any further step, so it
is the same simulator instant and the same image as rendering at the stage end — and only the
parts that stage reads are parsed from it (:meth:`StageExecutor._stage_parts`: a move
stage's constraint parts; a grasp's target object). A stage that reads only the robot (e.g.
"the gripper moves forward by 9 cm") is solved from proprioception and needs no render; a
stage with a flow condition has the whole scene perceived at its end, for the condition.
A part that cannot be perceived (a name no object of the scene answers to) fails only the
stage that reads it, as a stage failure with the perception error as its message: a grasp
perceives its target and, where it can, the target object's parts later stages name, and a
flow stage's end perceives what it can.

Parts the camera does not see now (no visible pixel: the nail under the hammer, the peg inside
the ring) come from memory, as a robot would: every part's last seen cloud is remembered with
the step it was seen at (the first observation perceives every program part, so each has a
first view), and a remembered cloud is used while nothing can have moved it. The rule: a
part's memory is forgotten as soon as the gripper's body (its centre down to the fingertips,
fingers open or closed) passes within :attr:`ExecutorConfig.memory_clearance_m` of its
object's remembered points, or the held object's carried points pass within
:attr:`ExecutorConfig.memory_contact_m` of them, along any tracked motion (the polyline from
the measured hand position through the waypoints to the measured end) or where the fingers
close or open. Held objects are carried with the hand (above), and a released object is
remembered where it was put (its carried clouds at the release). A part that is tiny now
(fewer visible pixels than the parser's ``min_pixels``) uses a valid memory of a fuller view.
Reports list remembered parts (``remembered``: part and the step it was last seen). A part
that is unseen and not remembered is looked at again once after the arm moves out of the way
(one replan); still unseen, its forgotten last view is used if it has one, else the stage fails
cleanly with the reason.

**Occlusion by the robot** is read from the image alone (:mod:`geomanip.execution.occlusion`):
a part's mask bordered by robot pixels nearer than the part (≥ 4 within 2 px) is partly hidden,
its cloud incomplete. At the first look, when a part is partly hidden or unseen, the arm moves
to a look-away pose before any stage reads the clouds: the hand position in the reachable box
(a 5 × 5 grid at 0.25 and 0.35 m) whose arm capsule (shoulder → wrist column 0.3 m above the
hand → fingertips, radius 6 cm) projected into the camera covers fewest pixels of the parts'
region, 0.5 px per cm of travel breaking ties, on a path kept 5 cm clear of the seen scene; the
view with more pixels and no occlusion is kept. Later, a partly hidden part uses a fuller
unhidden remembered view — also a forgotten one (the hand passed near) when the image confirms
it (its visible points lie on it and the camera sees nowhere past it). A grasp the fingers
cannot feel whose part the hand hides after the lift is checked from a look-away pose (the
part seen near where the hand carries it, or its spot in view and empty).

Grasp verification is proprioception and vision only: the fingers stopped short of
empty-closed under the close command (``env.grasp()``), and the part's re-perceived cloud rose
with the hand. An object too thin for the fingers to feel (the shelf-place cube) is held when
vision alone shows it rising with the hand; its drops are then detected by vision too (its
re-perceived cloud is no longer where the hand carries it).

Geometry comes only from observations; the environment's success flag is read only to stop
the episode. The episode stops at the first success, when the step budget is spent, or when a
stage fails with no replan left.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from geomanip.envs.base import BACKGROUND, EnvAdapter, ExecutionReport, Observation
from geomanip.errors import (
    GeomanipError,
    GeometryError,
    PartUnseenError,
    PerceptionError,
    RelationError,
)
from geomanip.execution.occlusion import (
    Occlusion,
    hidden_region,
    look_away_pose,
    project,
    robot_occlusion,
    scene_points,
)
from geomanip.execution.replan import ReplanBudget, estimate_translation
from geomanip.execution.stage_machine import StageContext, StageOutcome
from geomanip.geometry.clouds import PartClouds
from geomanip.geometry.pose import Pose
from geomanip.program.ir import ROBOT_OBJECT, PartRef, Stage, StageKind, TaskProgram
from geomanip.solver.config import SolverConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Perception:
    """What perception made of one observation.

    Attributes:
        clouds: world-frame point clouds of the requested parts.
        report: a plain-JSON account (which candidate each part used, which fell back to the
            ground-truth mask, point counts, timings).
    """

    clouds: PartClouds
    report: Mapping[str, Any] = field(default_factory=dict)


class Perceiver(Protocol):
    """Turns an observation into part clouds for ``parts`` (never the robot's own parts)."""

    def __call__(self, obs: Observation, parts: Sequence[PartRef]) -> Perception: ...


CompileFn = Callable[..., Any]
"""``compile_stage(stage, clouds, start_pose, grasped) -> CompiledStage`` (``.subgoal``,
``.path``: sequences of cost terms)."""


@dataclass(frozen=True)
class ExecutorConfig:
    """Settings of the stage executor (lengths in metres).

    Attributes:
        camera: the one camera this episode perceives through.
        max_replans: replans allowed in the episode.
        approach_height_m: the pre-grasp point is this far above the grasp point.
        verify_lift_m: lift after closing, before the grasp is checked.
        verify_min_fraction: the part must rise by at least this fraction of the lift.
        release_lift_m: rise after opening the gripper.
        grasp_retries: extra grasp attempts (each one replan).
        reach_tolerance_m: a move stage's end counts as reached within this distance.
        via_tolerance_m: tracking tolerance at intermediate waypoints (loose, so the hand
            does not slow down at each).
        final_tolerance_m: tracking tolerance at a motion's last waypoint.
        min_grasp_z_m: lowest point the gripper centre is sent to when grasping.
        grasp_depth_m: the gripper centre (the pads' centre) goes this far below the grasp
            point (0: pads centred on the part; the environment stops the hand at its lowest
            reachable height, with the fingertips at the table, for parts lower than that).
        settle_passes: extra single-waypoint passes to a precise point (the pre-grasp and the
            grasp point) while the horizontal error exceeds ``final_tolerance_m`` (a vertical
            stop — the table, the reach limit — is accepted).
        empty_closed_opening: gripper opening at or below which a closed hand holds nothing
            (used only when the environment has no ``holding()``).
        contact_standoff_m: the gap the hand crosses before it touches a pushed part (the
            sense probe discounts it; the contact point's offset where no free spot is found).
        contact_clearance_m: a pushed part's contact point is the first spot behind it with
            no perceived point this close along the push line (:func:`contact_offset`).
        contact_reach_m: the gripper counts as touching a part within this distance (no
            approach then).
        contact_lateral_m: radius of the line through the pushed point along which its near
            face is measured.
        fingertip_depth_m: the fingertips are this far below the gripper centre.
        close_steps: steps the fingers are given to close before a push from where they are.
        anchored_reach_m: a part that cannot be lifted is held when the fingers closed on
            something and the part is within this distance of the gripper's body (the open
            fingers reach about this far from the centre).
        contact_probe_m: a pushed turn whose sense the text leaves open is first tracked for
            this far (beyond the standoff) along its path ...
        contact_probe_min_m: ... and turned the other way (one replan) when the part (its
            re-perceived cloud against the stage-start one) moved less than this (blocked: a
            closed door pushed inwards).
        anchored_turn_hook: a move stage that turns a held part that cannot be lifted (an
            anchored grasp) lets go of it and turns it as a pushed part, with the closed
            gripper against it (:meth:`StageExecutor._unclamp_anchored_turn`).
        contact_backoff_tries: a descent onto a contact point that stops more than
            ``contact_backoff_stall_m`` above it (on the part) is tried again this many times,
            each ``contact_backoff_m`` further back along the push line.
        contact_backoff_stall_m: see ``contact_backoff_tries``.
        contact_backoff_m: see ``contact_backoff_tries``.
        memory_clearance_m: a remembered part is forgotten when the gripper's body passes this
            close to its object's remembered points (it may have been pushed).
        memory_contact_m: ... or when the held object's carried points pass this close.
        unfelt_drop_m: an object held but not felt by the fingers (vision-verified grasp) is
            dropped when its re-perceived cloud's centre is farther than this from where the
            hand carries it.
        observe_rgb: render the colour image at each perception. Geometry needs only depth
            and segmentation; colour is for perceivers, planners or flow conditions that look
            at the image (a VLM selector, an image question). With False the executor asks
            the environment for no colour (``observe(camera, rgb=False)``, where it takes
            that argument) and ``Observation.rgb`` is ``None``.
        self_calibrate: correct every observation's extrinsics and depth scale by the robot
            seen in it (:class:`~geomanip.perception.calibration.SelfCalibrator`) before it is
            parsed; observations without the robot's mask and model pass unchanged.
        look_away: when a part the robot must rely on is partly hidden by the robot (robot
            pixels in front of it border its mask, :func:`~geomanip.execution.occlusion.
            robot_occlusion`) at the episode's first look, or unseen when a stage needs it, the
            arm moves to a look-away pose (:func:`~geomanip.execution.occlusion.
            look_away_pose`) and the camera looks again; a part partly hidden later is taken
            from memory when a fuller, unhidden view of it is remembered.
        reach_low_m, reach_high_m: the box the hand can be sent to (MetaWorld's mocap box),
            where look-away poses are chosen.
        robot_shoulder_m: the robot's fixed shoulder (world), one end of the arm's capsule.
        arm_radius_m: the radius of the arm's capsule (shoulder to fingertips).
        look_away_heights_m: the hand heights look-away poses are chosen among.
        solver: sub-goal / path solver settings (translation-only in MetaWorld).
    """

    camera: str
    max_replans: int = 5
    approach_height_m: float = 0.10
    verify_lift_m: float = 0.05
    verify_min_fraction: float = 0.5
    release_lift_m: float = 0.10
    grasp_retries: int = 1
    reach_tolerance_m: float = 0.02
    via_tolerance_m: float = 0.03
    final_tolerance_m: float = 0.01
    min_grasp_z_m: float = 0.0
    grasp_depth_m: float = 0.0
    settle_passes: int = 2
    empty_closed_opening: float = 0.3
    contact_standoff_m: float = 0.03
    contact_clearance_m: float = 0.02
    contact_reach_m: float = 0.02
    contact_lateral_m: float = 0.02
    fingertip_depth_m: float = 0.045
    close_steps: int = 15
    anchored_reach_m: float = 0.06
    contact_probe_m: float = 0.04
    contact_probe_min_m: float = 0.015
    anchored_turn_hook: bool = True
    contact_backoff_tries: int = 2
    contact_backoff_stall_m: float = 0.02
    contact_backoff_m: float = 0.015
    memory_clearance_m: float = 0.05
    memory_contact_m: float = 0.01
    unfelt_drop_m: float = 0.04
    observe_rgb: bool = True
    self_calibrate: bool = True
    look_away: bool = True
    reach_low_m: tuple[float, float, float] = (-0.5, 0.4, 0.05)
    reach_high_m: tuple[float, float, float] = (0.5, 1.0, 0.5)
    robot_shoulder_m: tuple[float, float, float] = (0.0, 0.0, 0.3)
    arm_radius_m: float = 0.06
    look_away_heights_m: tuple[float, ...] = (0.25, 0.35)
    solver: SolverConfig = field(default_factory=lambda: SolverConfig(translation_only=True))


@dataclass
class StageRecord:
    """What one execution of one stage did (plain values, for result.json).

    Attributes:
        stage: 1-based stage number.
        kind: grasp / release / move.
        name: the stage's name.
        attempts: solve-and-track attempts (1 + replans spent in this stage).
        steps: environment steps used.
        ok: whether the stage ended as intended.
        message: why not, or a remark.
        solves: per attempt, the sub-goal solve summary (pose, satisfied, per-term costs).
        tracking: per attempt, the tracking report summary.
        wall_s: wall time of the stage, seconds.
    """

    stage: int
    kind: str
    name: str
    attempts: int = 0
    steps: int = 0
    ok: bool = False
    message: str = ""
    solves: list[dict[str, Any]] = field(default_factory=list)
    tracking: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """Plain-JSON dict."""
        return {
            "stage": self.stage, "kind": self.kind, "name": self.name,
            "attempts": self.attempts, "steps": self.steps, "ok": self.ok,
            "message": self.message, "solves": self.solves, "tracking": self.tracking,
            "wall_s": round(self.wall_s, 4),
        }


@dataclass
class _Attachment:
    """A grasped object's parts, rigidly attached to the hand.

    Attributes:
        target: the grasped part.
        clouds: every part of the grasped object, world points at the moment ``hand_m``.
        hand_m: the hand (TCP) position when ``clouds`` were valid.
        anchored: the object cannot be lifted (hinged, sliding, fixed): the hand turns or
            pushes it; its move stages compile it as pushed (a contact attachment, with the
            arc of a turn) rather than carried.
        felt: the fingers felt the object (``env.grasp()``); False for an object too thin to
            feel whose grasp vision verified (drops are then detected by vision).
    """

    target: PartRef
    clouds: dict[PartRef, NDArray[np.float64]]
    hand_m: NDArray[np.float64]
    anchored: bool = False
    felt: bool = True

    def at(self, hand_now: NDArray[np.float64]) -> dict[PartRef, NDArray[np.float64]]:
        """The attached clouds moved with the hand to ``hand_now``."""
        d = np.asarray(hand_now) - self.hand_m
        return {k: v + d for k, v in self.clouds.items()}


class EpisodeOver(GeomanipError):
    """Internal: the episode ended (success or budget) in the middle of a stage."""


@dataclass(frozen=True)
class _Remembered:
    """A part's last seen cloud (world points), the step it was seen at and the visible
    pixels it came from (``tiny``: fewer than the parser's ``min_pixels``; ``occluded``: partly
    hidden by the robot then)."""

    cloud: NDArray[np.float64]
    step: int
    pixels: int
    tiny: bool = False
    occluded: bool = False


def _near_path(points: NDArray[np.float64], path: NDArray[np.float64], radius_m: float,
               offsets: NDArray[np.float64]) -> bool:
    """Whether any of ``points`` (N, 3) lies within ``radius_m`` of the polyline ``path``
    (M, 3) shifted by any of ``offsets`` (K, 3): ``p`` is within ``r`` of the path shifted by
    ``o`` exactly when ``p − o`` is within ``r`` of the path (one point-to-segment pass)."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    off = np.asarray(offsets, dtype=np.float64).reshape(-1, 3)
    path = np.asarray(path, dtype=np.float64).reshape(-1, 3)
    if not len(P) or not len(off) or not len(path):
        return False
    lo = path.min(axis=0) + off.min(axis=0) - radius_m
    hi = path.max(axis=0) + off.max(axis=0) + radius_m
    P = P[np.all((lo <= P) & (hi >= P), axis=1)]  # only points in the swept box can be near
    if not len(P):
        return False
    Q = (P[:, None, :] - off[None, :, :]).reshape(-1, 3)
    if len(path) == 1:
        return bool(float(np.min(np.linalg.norm(Q - path[0], axis=1))) <= radius_m)
    a, ab = path[:-1], np.diff(path, axis=0)
    L2 = np.maximum((ab**2).sum(axis=1), 1e-12)
    for k in range(len(a)):
        t = np.clip(((Q - a[k]) @ ab[k]) / L2[k], 0.0, 1.0)
        if float(np.min(np.linalg.norm(Q - a[k] - t[:, None] * ab[k], axis=1))) <= radius_m:
            return True
    return False


CONFIRM_MEDIAN_M = 0.005
"""A partial view confirms a remembered cloud when its points' median distance to it is at
most this ..."""
CONFIRM_MAX_M = 0.015
"""... and their 90th percentile at most this (metres) ..."""
CONFIRM_SEE_PAST_M = 0.02
"""... and at most :data:`CONFIRM_SEE_PAST_FRACTION` of the remembered cloud's pixels that
the robot does not cover show the scene farther than the cloud by more than this (metres):
the camera would see past where the part was (it moved)."""
CONFIRM_SEE_PAST_FRACTION = 0.1


def _confirms(obs: Observation, visible: NDArray[np.float64],
              remembered: NDArray[np.float64]) -> bool:
    """Whether what ``obs`` shows of a partly hidden part agrees with its ``remembered``
    cloud (M, 3), i.e. it has not moved since it was seen whole: its ``visible`` points
    (N ≥ 1, world) lie on the remembered cloud (nearest-neighbour distances with median ≤
    :data:`CONFIRM_MEDIAN_M` and 90th percentile ≤ :data:`CONFIRM_MAX_M`), and the camera
    does not see past the remembered cloud where the robot does not hide it (at most
    :data:`CONFIRM_SEE_PAST_FRACTION` of those pixels deeper by :data:`CONFIRM_SEE_PAST_M`)."""
    from scipy.spatial import cKDTree

    V = np.asarray(visible, dtype=np.float64).reshape(-1, 3)
    R = np.asarray(remembered, dtype=np.float64).reshape(-1, 3)
    if not len(V) or not len(R):
        return False
    d, _ = cKDTree(R).query(V)
    if not (np.median(d) <= CONFIRM_MEDIAN_M and np.percentile(d, 90) <= CONFIRM_MAX_M):
        return False
    rows, cols, z = project(obs, R)
    if obs.robot_mask is not None:
        free = ~np.asarray(obs.robot_mask, dtype=bool)[rows, cols]
        rows, cols, z = rows[free], cols[free], z[free]
    if not len(rows):
        return True
    depth = np.asarray(obs.depth_m, dtype=np.float64)[rows, cols]
    past = ~np.isfinite(depth) | (depth <= 0) | (depth > z + CONFIRM_SEE_PAST_M)
    return bool(past.mean() <= CONFIRM_SEE_PAST_FRACTION)


def _vec(a: Any) -> list[float]:
    return [round(float(v), 5) for v in np.asarray(a).ravel()]


def _tracking_json(rep: ExecutionReport, waypoints: int) -> dict[str, Any]:
    return {
        "waypoints": waypoints, "steps": rep.steps, "reached": rep.reached,
        "final_error_m": round(rep.final_error_m, 5), "max_error_m": round(rep.max_error_m, 5),
        "success_seen": rep.success_seen, "truncated": rep.truncated, "notes": list(rep.notes),
    }


GRASP_SNAP_RADIUS_M = 0.015
"""A grasp centre this far (horizontally) from every point of its part is off the part."""


def _split_at_distance(waypoints: Sequence[Pose], start: NDArray[np.float64],
                       distance_m: float) -> tuple[list[Pose], list[Pose]]:
    """``waypoints`` split after the first one at least ``distance_m`` from ``start``."""
    for k, w in enumerate(waypoints):
        if float(np.linalg.norm(np.asarray(w.translation) - start)) >= distance_m:
            return list(waypoints[:k + 1]), list(waypoints[k + 1:])
    return list(waypoints), []


def contact_offset(points: NDArray[np.float64], p: NDArray[np.float64], d: NDArray[np.float64],
                   clearance_m: float, lateral_m: float, *, fallback_m: float = 0.03,
                   step_m: float = 0.005, reach_m: float = 0.3) -> float:
    """Where to put the hand to push the part at ``p`` along ``d``: the offset ``s ≤ 0`` on the
    line ``p + s d`` nearest to ``p`` at which no point of ``points`` within ``lateral_m`` of
    the line lies closer than ``clearance_m`` along it (scanned from 0 in ``step_m`` steps).

    Behind a solid part that is just past its near face; inside a bar handle's gap (the
    centroid of a bar and its posts lies in the gap) it is the gap itself, so the hand hooks
    the bar rather than going through the door behind it. ``-fallback_m`` if nothing is free
    within ``reach_m``."""
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3) - np.asarray(p, dtype=np.float64)
    u = np.asarray(d, dtype=np.float64)
    along = q @ u
    lateral = np.linalg.norm(q - along[:, None] * u[None, :], axis=1)
    near = np.sort(along[lateral <= lateral_m])
    for k in range(int(reach_m / step_m) + 1):
        s = -k * step_m
        if not len(near) or float(np.min(np.abs(near - s))) >= clearance_m:
            return s
    return -fallback_m


def free_ahead(points: NDArray[np.float64], p: NDArray[np.float64], d: NDArray[np.float64],
               s: float, lateral_m: float, *, finger_m: float = 0.01,
               default_m: float = 0.03) -> float:
    """How far a hand at ``p + s d`` moves along ``d`` before it touches the part seen as
    ``points``: the nearest point ahead on the push line (within ``lateral_m``), less the
    fingers' half thickness ``finger_m``; ``default_m`` when nothing is ahead on the line."""
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3) - np.asarray(p, dtype=np.float64)
    u = np.asarray(d, dtype=np.float64)
    along = q @ u
    lateral = np.linalg.norm(q - along[:, None] * u[None, :], axis=1)
    ahead = along[(lateral <= lateral_m) & (along > s)]
    if not len(ahead):
        return default_m
    return max(0.0, float(ahead.min()) - s - finger_m)


def grasp_point(
    points: NDArray[np.float64], camera_position: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """The point to close the fingers at for a part seen as ``points`` (N, 3), metres.

    z is the mean height. Horizontally a camera sees only the near side of a part, so the
    mean is pulled toward the camera. Without ``camera_position``, xy is the middle of the
    2nd–98th percentile extent along the world axes. With it, the horizontal viewing direction
    ``v`` (camera → cloud) and the lateral direction ``l ⟂ v`` are used: along ``l`` the
    silhouette is complete, so its middle is the centre; along ``v`` the visible depth
    ``e_v`` may be only the near part, and the part is completed symmetrically,

        c_v = s_min + max(e_v, min(L, 2 e_v)) / 2,   L the lateral extent,

    i.e. a part at least as deep as it is wide where only its front is seen (a ball: the
    visible cap is shallower than the ball is wide) while a part seen in full depth (a
    handle lying along the view) keeps the middle of what is seen.

    A centre with no point of the part within :data:`GRASP_SNAP_RADIUS_M` horizontally (a
    bar handle's centre lies in the gap behind the bar) moves to the nearest point of the
    part, at the mean height around it, so the fingers close on the bar.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise GeometryError(f"cannot grasp a part with an empty or malformed cloud {P.shape}")
    return _on_the_part(P, _grasp_centre(P, camera_position))


def _on_the_part(P: NDArray[np.float64], g: NDArray[np.float64],
                 radius_m: float = GRASP_SNAP_RADIUS_M) -> NDArray[np.float64]:
    """``g`` moved onto the part when no point of ``P`` lies within ``radius_m`` of it
    horizontally (the centre of a bar handle and its posts lies in the empty gap between the
    bar and the door): to the horizontally nearest point, at the mean height of the points
    within ``radius_m`` of it. A solid part (a ball, a cube) has points over its centre and
    keeps ``g``."""
    dxy = np.linalg.norm(P[:, :2] - g[:2], axis=1)
    if float(dxy.min()) <= radius_m:
        return g
    k = int(np.argmin(dxy))
    around = np.linalg.norm(P[:, :2] - P[k, :2], axis=1) <= radius_m
    return np.array([P[k, 0], P[k, 1], float(P[around, 2].mean())])


def _grasp_centre(P: NDArray[np.float64],
                  camera_position: NDArray[np.float64] | None) -> NDArray[np.float64]:
    z = float(P[:, 2].mean())
    if camera_position is not None:
        v = P.mean(axis=0) - np.asarray(camera_position, dtype=np.float64)
        v[2] = 0.0
        n = float(np.linalg.norm(v))
        if n > 1e-9:
            v /= n
            lat = np.array([-v[1], v[0], 0.0])
            s_min, s_max = np.percentile(P @ v, [2, 98])
            l_min, l_max = np.percentile(P @ lat, [2, 98])
            e_v, width = s_max - s_min, l_max - l_min
            c_v = s_min + max(e_v, min(width, 2.0 * e_v)) / 2.0
            xy = v * c_v + lat * (l_min + l_max) / 2.0
            return np.array([xy[0], xy[1], z])
    lo = np.percentile(P[:, :2], 2, axis=0)
    hi = np.percentile(P[:, :2], 98, axis=0)
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, z])


class StageExecutor:
    """Runs the stages of ``program`` in ``env``; pass it to ``run_program`` as
    ``execute_stage``.

    Args:
        env: the environment (reset already).
        program: the program; never changed.
        perceive: observation + parts → part clouds.
        config: executor settings (camera, replans, heights).
        compile_fn: the constraint compiler (default
            :func:`geomanip.constraints.compile.compile_stage`); given ``home=`` (the
            gripper pose of the episode's first observation, :meth:`begin`) when it takes it.
        parts: the parts to perceive (default: every non-robot part the program names).
    """

    def __init__(
        self,
        env: EnvAdapter,
        program: TaskProgram,
        perceive: Perceiver,
        config: ExecutorConfig,
        *,
        compile_fn: CompileFn | None = None,
        parts: Sequence[PartRef] | None = None,
    ) -> None:
        if compile_fn is None:
            from geomanip.constraints.compile import compile_stage

            compile_fn = compile_stage
        self.env = env
        self.program = program
        self.perceive_fn = perceive
        self.config = config
        self.compile_fn = compile_fn
        self.budget = ReplanBudget(config.max_replans)
        self.records: list[StageRecord] = []
        self.perception_reports: list[dict[str, Any]] = []
        self.timings: dict[str, float] = {"perceive_s": 0.0, "compile_s": 0.0, "solve_s": 0.0,
                                          "path_s": 0.0, "track_s": 0.0}
        self.perceptions = 0
        self._parts = tuple(p for p in (program.parts if parts is None else parts)
                            if not p.is_robot)
        self._obs: Observation | None = None
        self._clouds: PartClouds | None = None
        self._stage_start_clouds: dict[PartRef, NDArray[np.float64]] = {}
        self._attached: _Attachment | None = None
        self._last_grasp_stage: int | None = None
        # outward normal of the face a front grasp (a drawer's handle) came in along: the
        # release backs out along it (rising would hook the bar with the lower finger)
        self._front_normal: NDArray[np.float64] | None = None
        self._lost_object = False
        self._execute_params: set[str] | None = None
        self._observe_takes_rgb: bool | None = None
        self._closed = False
        self._compile_takes_home: bool | None = None
        self._compile_takes_contact = False
        self._compile_takes_gap = False
        self._reverse_turns: set[int] = set()
        self._contact_ahead_m = 0.0
        self._memory: dict[PartRef, _Remembered] = {}
        self._stale: dict[PartRef, _Remembered] = {}  # forgotten: restored only if confirmed
        self._stale_ok: set[PartRef] = set()  # stale views usable (unseen after a look again)
        self._looked_again: set[int] = set()
        self._grasp_stage_now: Stage | None = None  # the grasp stage now running
        self.home: Pose | None = None
        self.calibrator: Any = None
        """The camera's :class:`~geomanip.perception.calibration.SelfCalibrator` (made at the
        first observation when ``config.self_calibrate``)."""

    # ----------------------------------------------------------------- properties
    @property
    def holding(self) -> PartRef | None:
        """The grasped part, if the hand holds one."""
        return self._attached.target if self._attached else None

    @property
    def held_unfelt(self) -> bool:
        """Whether the hand holds an object its fingers cannot feel (grasp verified by vision)."""
        return self._attached is not None and not self._attached.felt

    @property
    def done(self) -> bool:
        """The episode is over: success seen or step budget spent."""
        return bool(self.env.success()) or self.env.steps >= self.env.max_steps

    @property
    def gripper_closed(self) -> bool:
        """Whether the fingers were last commanded closed (proprioception; flow predicates)."""
        return self._closed

    def perceive_now(self, parts: Sequence[PartRef]) -> tuple[Observation, PartClouds]:
        """The current observation and the clouds of ``parts`` (rendered anew only if the world
        moved since the last render); for flow predicates."""
        return self._fresh(parts)

    # ----------------------------------------------------------------- perception
    def _hand(self) -> NDArray[np.float64]:
        if self._obs is not None and self._obs.step == self.env.steps:
            return np.asarray(self._obs.ee_pose.translation, dtype=np.float64)
        return np.asarray(self.observe_pose().translation, dtype=np.float64)

    def observe_pose(self) -> Pose:
        """The current gripper pose (proprioception; renders only if the env must)."""
        pose_fn = getattr(self.env, "ee_pose", None)
        if callable(pose_fn):
            pose = pose_fn()
            assert isinstance(pose, Pose)
            return pose
        return self._perceive(()).ee_pose

    def _perceive(self, parts: Sequence[PartRef]) -> Observation:
        """Render the episode's camera now and parse ``parts`` from it (the current clouds are
        the parsed parts plus the attached ones)."""
        t0 = time.perf_counter()
        obs = self._observe()
        self._obs = obs
        self._clouds = None
        self.perceptions += 1
        self.timings["perceive_s"] += time.perf_counter() - t0
        self._parse(parts)
        return obs

    def _parse(self, parts: Sequence[PartRef]) -> None:
        """Parse the ``parts`` not yet parsed from the current observation (the same simulator
        instant: no step since it was rendered), and refresh the attached ones."""
        assert self._obs is not None and self._obs.step == self.env.steps
        t0 = time.perf_counter()
        obs = self._obs
        hand = np.asarray(obs.ee_pose.translation, dtype=np.float64)
        attached_parts = set(self._attached.clouds) if self._attached else set()
        current: dict[PartRef, NDArray[np.float64]] = (
            {k: v for k, v in self._clouds.current.items() if k not in attached_parts}
            if self._clouds is not None else {})
        wanted = [p for p in dict.fromkeys(parts)
                  if p not in attached_parts and p not in current and not p.is_robot]
        missing: list[str] = []
        if wanted:
            perception = self.perceive_fn(obs, wanted)
            got = {p: np.asarray(perception.clouds.get(p)) for p in wanted
                   if p in perception.clouds}
            report = dict(perception.report)
            report["step"] = obs.step
            missing = self._recall(wanted, got, report)
            current.update(got)
            self.perception_reports.append(report)
        if self._attached is not None:
            current.update(self._attached.at(hand))
        self._clouds = PartClouds(current=current, initial=self._stage_start_clouds)
        self.timings["perceive_s"] += time.perf_counter() - t0
        if missing:
            raise PartUnseenError(
                f"{', '.join(missing)} not seen by camera {obs.camera!r} at step {obs.step} "
                "(hidden) and not remembered: never seen, or something may have moved it since "
                "it was last seen")

    def _recall(self, wanted: Sequence[PartRef], got: dict[PartRef, NDArray[np.float64]],
                report: dict[str, Any]) -> list[str]:
        """Remember the parts seen now, and fill in from memory the unseen ones and the tiny
        ones (fewer visible pixels than the parser's ``min_pixels``) that a fuller view is
        remembered of, while nothing can have moved them (:meth:`_forget_near`). Updates
        ``got`` and ``report`` (``remembered``: part, step last seen, pixels then;
        ``gt_mask_parts`` loses the tiny parts replaced by memory). Returns the keys of the
        unseen parts with no memory."""
        entries = {str(e.get("part")): e for e in report.get("parts") or ()}
        unseen = {str(u.get("part")) for u in report.get("unseen") or ()}
        remembered: list[dict[str, Any]] = []
        occluded: list[dict[str, Any]] = []
        missing: list[str] = []
        step = int(report.get("step", self.env.steps))
        gt_parts = list(report.get("gt_mask_parts") or ())
        for p in wanted:
            mem = self._memory.get(p)
            entry = entries.get(p.key, {})
            if p in got:
                pixels = int(entry.get("selected_pixels", len(got[p])))
                tiny = bool(entry.get("gt_mask_fallback", False))
                if tiny and mem is not None and mem.pixels > pixels:
                    got[p] = mem.cloud.copy()
                    remembered.append({"part": p.key, "last_seen_step": mem.step,
                                       "pixels_then": mem.pixels, "pixels_now": pixels,
                                       "why": "tiny now; a fuller view is remembered"})
                    if not mem.tiny and p.key in gt_parts:
                        gt_parts.remove(p.key)
                    continue
                occ = self._occlusion(got[p])
                if occ is not None and occ.occluded:
                    occluded.append({"part": p.key, "pixels": occ.pixels,
                                     "robot_front_px": occ.robot_front})
                    why = ("partly hidden by the robot now; a fuller unhidden view is "
                           "remembered and what is visible confirms it")
                    stale = self._stale.get(p)
                    if mem is None and stale is not None:
                        # forgotten because the hand passed near: used only if confirmed too
                        mem = stale
                        why += " (forgotten when the hand passed near)"
                    if (mem is not None and not mem.occluded and not mem.tiny
                            and mem.pixels > pixels and self._obs is not None
                            and _confirms(self._obs, np.asarray(got[p]), mem.cloud)):
                        # what is visible now lies where it was: it did not move
                        if self._stale.get(p) is mem:
                            self._memory[p] = self._stale.pop(p)
                        got[p] = mem.cloud.copy()
                        remembered.append({"part": p.key, "last_seen_step": mem.step,
                                           "pixels_then": mem.pixels, "pixels_now": pixels,
                                           "why": why})
                        if p.key in gt_parts:
                            gt_parts.remove(p.key)
                        continue
                self._memory[p] = _Remembered(np.asarray(got[p]).copy(), step, pixels, tiny,
                                              occ is not None and occ.occluded)
                self._stale.pop(p, None)
            elif p.key in unseen:
                why = "unseen now"
                if mem is None and p in self._stale_ok and p in self._stale:
                    # still unseen after the arm moved out of the way: its last view, taken
                    # before the hand passed near it, is the best estimate there is
                    mem = self._stale[p]
                    why = ("unseen after looking again; its last view (before the hand passed "
                           "near it) is used")
                if mem is None:
                    missing.append(p.key)
                    continue
                got[p] = mem.cloud.copy()
                remembered.append({"part": p.key, "last_seen_step": mem.step,
                                   "pixels_then": mem.pixels, "pixels_now": 0,
                                   "why": why})
                if mem.tiny and p.key not in gt_parts:
                    gt_parts.append(p.key)
        report["gt_mask_parts"] = gt_parts
        if remembered:
            report["remembered"] = remembered
        if occluded:
            report["occluded_by_robot"] = occluded
        return missing

    def _occlusion(self, cloud: NDArray[np.float64]) -> Occlusion | None:
        """How the robot hides the part seen as ``cloud`` in the current observation
        (:func:`~geomanip.execution.occlusion.robot_occlusion`); ``None`` when
        :attr:`ExecutorConfig.look_away` is off or the observation has no robot mask."""
        obs = self._obs
        if not self.config.look_away or obs is None or obs.robot_mask is None:
            return None
        return robot_occlusion(obs, np.asarray(cloud, dtype=np.float64))

    def _forget_near(self, path: Sequence[NDArray[np.float64]] | NDArray[np.float64]) -> None:
        """Forget the remembered parts of every object that the hand's motion along ``path``
        (hand positions, metres) may have moved: the gripper's body (centre to fingertips)
        within :attr:`ExecutorConfig.memory_clearance_m` of the object's remembered points, or
        the held object's carried points within :attr:`ExecutorConfig.memory_contact_m`.
        The held object's own parts are carried, not remembered."""
        if not self._memory:
            return
        cfg = self.config
        H = np.asarray(path, dtype=np.float64).reshape(-1, 3)
        body = np.linspace(0.0, cfg.fingertip_depth_m, 4)[:, None] * np.array([0.0, 0.0, -1.0])
        held_obj = self._attached.target.obj if self._attached is not None else None
        carried = None
        if self._attached is not None:
            pts = np.concatenate([np.asarray(v).reshape(-1, 3) for v in self._attached.clouds.values()])
            # offsets of the carried points from the hand, thinned to at most 150
            carried = (pts - self._attached.hand_m)[:: max(1, len(pts) // 150)]
        by_obj: dict[str, list[PartRef]] = {}
        for part in self._memory:
            by_obj.setdefault(part.obj, []).append(part)
        for obj, parts in by_obj.items():
            if obj == held_obj:
                continue
            pts = np.concatenate([self._memory[p].cloud.reshape(-1, 3) for p in parts])
            pts = pts[:: max(1, len(pts) // 300)]
            near = _near_path(pts, H, cfg.memory_clearance_m, body)
            if not near and carried is not None:
                near = _near_path(pts, H, cfg.memory_contact_m, carried)
            if near:
                for p in parts:
                    self._stale[p] = self._memory.pop(p)
                log.debug("forgot %s: the hand passed near it", ", ".join(p.key for p in parts))

    def _observe(self) -> Observation:
        """The episode camera's observation, corrected by the camera's self-calibration
        (:attr:`ExecutorConfig.self_calibrate`; its fits are in :attr:`calibration`)."""
        obs = self._observe_raw()
        if not self.config.self_calibrate:
            return obs
        from geomanip.perception.calibration import SelfCalibrator

        if self.calibrator is None:
            self.calibrator = SelfCalibrator()
        t0 = time.perf_counter()
        corrected = self.calibrator.correct(obs)
        self.timings["calibrate_s"] = self.timings.get("calibrate_s", 0.0) + time.perf_counter() - t0
        return corrected

    def _observe_raw(self) -> Observation:
        """The episode camera's observation, without colour when ``observe_rgb`` is off and the
        environment's ``observe`` takes ``rgb``."""
        if self.config.observe_rgb:
            return self.env.observe(self.config.camera)
        if self._observe_takes_rgb is None:
            import inspect

            try:
                self._observe_takes_rgb = "rgb" in inspect.signature(self.env.observe).parameters
            except (TypeError, ValueError):
                self._observe_takes_rgb = False
        if self._observe_takes_rgb:
            obs: Observation = self.env.observe(self.config.camera, rgb=False)  # type: ignore[call-arg]
            return obs
        return self.env.observe(self.config.camera)

    def _fresh(self, parts: Sequence[PartRef]) -> tuple[Observation, PartClouds]:
        """The current observation and the clouds of ``parts``: rendered anew only if the world
        has moved since the last render, else parsed (what is missing) from that render."""
        if self._obs is None or self._obs.step != self.env.steps:
            self._perceive(parts)
        else:
            self._parse(parts)
        assert self._obs is not None and self._clouds is not None
        return self._obs, self._clouds

    def _fresh_optional(self, required: Sequence[PartRef],
                        optional: Sequence[PartRef]) -> tuple[Observation, PartClouds]:
        """:meth:`_fresh` of ``required`` and, where they can be perceived, ``optional``: an
        optional part that cannot (a name no object of the scene answers to) is left out and
        recorded, so that only the stage that reads it fails."""
        try:
            return self._fresh([*required, *optional])
        except PerceptionError:
            if not optional:
                raise
        self._fresh(required)
        for p in optional:
            try:
                self._fresh([p])
            except PerceptionError as exc:
                log.info("%s is not perceived now (%s); the stage that reads it will fail", p.key, exc)
                self.perception_reports.append(
                    {"step": self.env.steps, "unresolved": [{"part": p.key, "error": str(exc)}]})
        assert self._obs is not None and self._clouds is not None
        return self._obs, self._clouds

    def _stage_parts(self, stage: Stage) -> tuple[PartRef, ...]:
        """The perceived parts ``stage`` reads: for a grasp, every part of the target's object
        (they are carried with the hand afterwards); for a move, the parts its constraints
        name. Robot parts come from proprioception."""
        if stage.kind is StageKind.GRASP:
            target = stage.grasp_target
            if target is None:
                return ()
            return tuple(dict.fromkeys([target, *(p for p in self._parts if p.obj == target.obj)]))
        if stage.kind is StageKind.MOVE:
            named = {r.part_ref for c in stage.constraints for r in c.refs}
            return tuple(p for p in self._parts if p in named)
        return ()

    # ----------------------------------------------------------------- motion
    def _track_kwargs(self, final_m: float | None) -> dict[str, float]:
        """Tolerances for ``env.execute`` when it takes them (intermediate waypoints loose, so
        the hand keeps moving; the last one tight)."""
        if self._execute_params is None:
            import inspect

            try:
                self._execute_params = set(inspect.signature(self.env.execute).parameters)
            except (TypeError, ValueError):
                self._execute_params = set()
        out: dict[str, float] = {}
        if "tolerance_m" in self._execute_params:
            out["tolerance_m"] = self.config.via_tolerance_m
        if "final_tolerance_m" in self._execute_params and final_m is not None:
            out["final_tolerance_m"] = final_m
        return out

    def _track(self, waypoints: Sequence[Pose], record: StageRecord, *, closed: bool,
               label: str, final: float | None = None) -> ExecutionReport:
        t0 = time.perf_counter()
        if self.done:
            raise EpisodeOver("episode over")
        before = self._hand()
        rep = self.env.execute(list(waypoints), gripper_closed=closed, **self._track_kwargs(
            self.config.final_tolerance_m if final is None else final))
        self._forget_near([before, *(np.asarray(w.translation) for w in waypoints), self._hand()])
        self.timings["track_s"] += time.perf_counter() - t0
        entry = _tracking_json(rep, len(waypoints))
        entry["motion"] = label
        record.tracking.append(entry)
        if self.done:
            raise EpisodeOver("episode over")
        return rep

    def _open(self) -> None:
        self.env.release()
        self._closed = False
        self._forget_near([self._hand()])

    def _goto(self, point: NDArray[np.float64], rot: NDArray[np.float64], record: StageRecord,
              *, closed: bool, label: str) -> ExecutionReport:
        """Move to one point precisely: one waypoint, then up to ``settle_passes`` more passes
        from (near) rest while the error exceeds ``final_tolerance_m``."""
        pose = Pose(rot, np.asarray(point, dtype=np.float64))
        rep = self._track([pose], record, closed=closed, label=label)
        for _ in range(self.config.settle_passes):
            err = float(np.linalg.norm((self._hand() - pose.translation)[:2]))
            if err <= self.config.final_tolerance_m:
                break
            rep = self._track([pose], record, closed=closed, label=label + " (settle)")
        return rep

    # ----------------------------------------------------------------- entry point
    def __call__(self, number: int, stage: Stage, context: StageContext) -> StageOutcome:
        """Run stage ``number`` (the stage machine's ``execute_stage``)."""
        record = StageRecord(stage=number, kind=stage.kind.value, name=stage.name)
        self.records.append(record)
        t0 = time.perf_counter()
        steps0 = self.env.steps
        try:
            if self.done:
                record.ok = True
                record.message = "skipped: the episode is over"
                return StageOutcome.done(message=record.message)
            ok, message = self._run_stage(number, stage, record)
        except (PerceptionError, RelationError) as exc:
            # a part this stage reads cannot be perceived or related: the stage fails cleanly
            ok, message = False, f"stage {number} cannot run: {exc}"
        except EpisodeOver:
            ok = bool(self.env.success())
            message = "task success observed" if ok else "the step budget ran out"
        finally:
            record.wall_s = time.perf_counter() - t0
            record.steps = self.env.steps - steps0
        record.ok, record.message = ok, message
        if self.env.success():
            return StageOutcome.done(steps=record.steps, message="task success observed")
        if not ok:
            return StageOutcome.fail(message, steps=record.steps)
        if stage.flow is not None:  # its condition may look at the scene: perceive it all now
            self._fresh_optional((), self._parts)
        return StageOutcome.done(steps=record.steps, message=message,
                                 observation=self._obs,
                                 state={"clouds": self._clouds} if self._clouds else {})

    def _run_stage(self, number: int, stage: Stage, record: StageRecord) -> tuple[bool, str]:
        if stage.kind is StageKind.GRASP:
            return self._grasp_stage(number, stage, record)
        if stage.kind is StageKind.RELEASE:
            return self._release_stage(record)
        return self._move_stage(number, stage, record)

    # ----------------------------------------------------------------- grasp
    def _grasp_stage(self, number: int, stage: Stage, record: StageRecord) -> tuple[bool, str]:
        if stage.grasp_target is None:
            # Closing on nothing holds nothing: the gripper is commanded closed and the
            # fingers close (~15 steps) while the next motion starts, which keeps them
            # commanded closed — as MetaWorld's scripted experts press with closed fingers.
            record.attempts = 1
            self._closed = True
            return True, "gripper commanded closed (the fingers close during the next motion)"
        self._last_grasp_stage = number
        self._grasp_stage_now = stage
        record.solves.append({
            "approach": ("from above (the gripper's approach is fixed, pointing down)"
                         if self.env.translation_only else
                         "chosen among antipodal candidates by the approach constraints, then IK"),
            "approach_constraints": [c.description for c in stage.subgoals],
        })
        tries = 1 + self.config.grasp_retries
        message = ""
        for attempt in range(tries):
            if attempt > 0 and not self.budget.take(f"stage {number}: grasp retry ({message})"):
                return False, f"grasp failed and no replan is left: {message}"
            record.attempts += 1
            try:
                ok, message = self._grasp_once(stage.grasp_target, record)
            except PartUnseenError as exc:
                if not self._look_again(number, record, str(exc)):
                    raise
                ok, message = False, str(exc)
                continue
            if ok:
                return True, message
        return False, f"grasp failed after {tries} attempts: {message}"

    def _grasp_once(self, target: PartRef, record: StageRecord) -> tuple[bool, str]:
        if self._attached is not None:
            self._open()
            self._attached = None
        obs, clouds = self._fresh_optional(
            [target], [p for p in self._parts if p.obj == target.obj and p != target])
        if target not in clouds:
            return False, f"{target.key} was not perceived"
        pre = np.asarray(clouds.get(target))
        pre_all = dict(clouds.current)
        g = grasp_point(pre, np.asarray(obs.T_world_camera)[:3, 3])
        g[2] = max(g[2] - self.config.grasp_depth_m, self.config.min_grasp_z_m)
        rot = np.asarray(obs.ee_pose.rotation)
        hand = np.asarray(obs.ee_pose.translation, dtype=np.float64)
        chosen: dict[str, Any] = {}
        front = self._front_grasp(target, pre, obs, chosen)  # a drawer's handle: from the front
        self._front_normal = None if front is None else np.asarray(front.normal, dtype=np.float64)
        if front is not None:
            g, rot = np.asarray(front.point, dtype=np.float64).copy(), front.rotation
        elif not self.env.translation_only:
            # a 6-DoF hand turns to an antipodal pose the arm can reach (IK-checked)
            pick = self._choose_grasp(pre, g, rot, chosen, np.asarray(obs.T_world_camera)[:3, 3],
                                      target)
            if pick is None:
                record.solves.append({"target": target.key, "points": int(len(pre)), **chosen})
                return False, (f"no grasp pose of {target.key} is reachable "
                               f"({chosen.get('rejected', 0)} candidates rejected by IK)")
            g = np.asarray(pick.point, dtype=np.float64).copy()
            g[2] = max(g[2], self.config.min_grasp_z_m)
            rot = np.asarray(pick.rotation, dtype=np.float64)
        above = g + np.array([0.0, 0.0, self.config.approach_height_m])
        if front is not None:
            above = np.asarray(front.pre, dtype=np.float64)
        safe_z = max(hand[2], above[2])
        record.solves.append({"grasp_point": _vec(g), "target": target.key,
                              "points": int(len(pre)), **chosen})
        if self._closed:  # an open hand needs no opening time; the approach keeps it open
            self._open()
        if hand[2] < safe_z - 1e-3:  # rise first, so the hand never sweeps low
            self._track([Pose(rot, np.array([hand[0], hand[1], safe_z]))],
                        record, closed=False, label="approach (rise)")
        # From at or above the pre-grasp height the straight line to it stays above it.
        self._goto(above, rot, record, closed=False, label="over the grasp point")
        self._goto(g, rot, record, closed=False, label="descend")
        fingers = bool(self.env.grasp())
        self._closed = True
        self._forget_near([self._hand()])
        if self.done:
            raise EpisodeOver("episode over")
        if self._part_lifts(target) is False:
            return self._grasp_anchored(target, fingers, pre, pre_all, record)
        h0 = self._hand()
        lift_goal = h0 + np.array([0.0, 0.0, self.config.verify_lift_m])
        self._track([Pose(rot, lift_goal)], record, closed=True, label="verify lift")
        try:
            obs2 = self._perceive([target])
        except PartUnseenError:  # hidden by the hand now: the fingers alone decide
            assert self._obs is not None
            obs2 = self._obs
        h1 = np.asarray(obs2.ee_pose.translation, dtype=np.float64)
        assert self._clouds is not None
        lifted = float(h1[2] - h0[2])
        moved: float | None = None
        # The part stood still until the fingers closed, then moved with the hand: attach it
        # by the hand's displacement since the close. The ICP estimate (well conditioned in
        # height, not along an elongated part seen in part) only checks that it rose.
        d = h1 - h0
        if target in self._clouds and len(self._clouds.get(target)) >= 10:
            d_icp, _rms = estimate_translation(pre, np.asarray(self._clouds.get(target)),
                                               initial=d)
            moved = float(d_icp[2])
        check: dict[str, Any] = {"fingers_closed_on_object": fingers,
                                 "hand_lift_m": round(lifted, 4),
                                 "part_lift_m": None if moved is None else round(moved, 4)}
        record.solves[-1]["verify"] = check
        need = self.config.verify_min_fraction * max(lifted, 1e-3)
        follows = moved is None or moved >= need
        seen_rising = False
        if not fingers and target in self._clouds and len(self._clouds.get(target)) >= 10:
            # Too thin for the fingers to feel (the opening is the empty one): held when the
            # part's visible points rose with the hand (median height, robust to the fingers
            # hiding some of it), by at least the fraction of a real lift.
            rise = float(np.median(np.asarray(self._clouds.get(target))[:, 2]) - np.median(pre[:, 2]))
            check["part_rise_median_m"] = round(rise, 4)
            seen_rising = (lifted >= 0.5 * self.config.verify_lift_m and rise >= need
                           and (moved is None or moved >= need))
            check["held_by_vision"] = seen_rising
        elif (not fingers and self.config.look_away and obs2.robot_mask is not None
              and lifted >= 0.5 * self.config.verify_lift_m):
            # Too thin to feel and hidden by the hand: look from out of the way (carrying it,
            # if held) whether it went with the hand or stayed where it was.
            held, h_now, seen = self._held_hidden(target, pre, h0, record)
            check["hidden_check"] = seen
            if held:
                seen_rising, h1, d = True, h_now, h_now - h0
            check["held_by_vision"] = seen_rising
        if (fingers and follows) or seen_rising:
            # Attach every part of the grasped object at its pre-grasp cloud moved by d.
            attached = {p: np.asarray(pts) + d for p, pts in pre_all.items()
                        if p.obj == target.obj}
            self._attached = _Attachment(target=target, clouds=attached, hand_m=h1,
                                         felt=fingers)
            self._stage_start_clouds = {k: v.copy() for k, v in attached.items()}
            self._perceive_refresh_attached()
            return True, f"holding {target.key}" + (
                "" if fingers else " (too thin for the fingers to feel: seen rising with the hand)")
        self._open()
        up = self._hand() + np.array([0.0, 0.0, self.config.release_lift_m])
        self._track([Pose(rot, up)], record, closed=False, label="back off")
        why = "the fingers closed on nothing" if not fingers else (
            f"{target.key} did not rise with the hand ({moved:.3f} m of {lifted:.3f} m)")
        return False, why

    def _front_grasp(self, target: PartRef, pre: NDArray[np.float64], obs: Observation,
                     info: dict[str, Any]) -> Any:
        """A reachable grasp from the front of a drawer's handle, a bar on a vertical face
        that a top-down hand cannot reach past the handle above it
        (:mod:`geomanip.execution.front_grasp`); ``None`` for other parts, a translation-only
        hand, or when the arm reaches neither binormal sign."""
        from geomanip.execution.front_grasp import front_grasps, wants_front_grasp

        if (self.env.translation_only or self._part_lifts(target) is not False
                or not wants_front_grasp(self._carve_of(target), f"{target.part} of {target.obj}")):
            return None
        for cand in front_grasps(pre, np.asarray(obs.T_world_camera)[:3, 3]):
            if self._reachable(Pose(cand.rotation, cand.point)) and self._reachable(
                    Pose(cand.rotation, cand.pre)):
                info["grasp_pose"] = cand.to_json()
                return cand
        return None

    def _reachable(self, pose: Pose) -> bool:
        """Whether the arm reaches ``pose`` (the adapter's inverse kinematics, joint limits
        included); True for an adapter without IK (MetaWorld's mocap hand)."""
        check = getattr(self.env, "reachable", None)
        if not callable(check):
            return True
        return bool(check(pose).reachable)

    def _choose_grasp(self, pre: NDArray[np.float64], centre: NDArray[np.float64],
                      rot: NDArray[np.float64], info: dict[str, Any],
                      camera_position: NDArray[np.float64] | None = None,
                      target: PartRef | None = None) -> Any:
        """The first top-down antipodal grasp of the part seen as ``pre`` whose grasp and
        pre-grasp poses the arm reaches (:mod:`geomanip.execution.grasp_pose`); ``None``
        when none is. ``info`` receives what was chosen and how many were rejected."""
        from geomanip.execution.grasp_pose import fingers_clear, top_down_candidates

        cands = top_down_candidates(
            pre, centre, current_binormal=rot[:, 1],
            shoulder=np.asarray(self.config.robot_shoulder_m, dtype=np.float64),
            camera_position=camera_position)
        cands, ranking = self._rank_by_approach(cands, target)
        if ranking:
            info["approach_ranking"] = ranking
        rejected = blocked = 0
        found: list[tuple[Any, ...]] = []
        others = self._scene_points(exclude=self._object_labels(target))
        for cand in cands[:40]:
            blocking = others
            if cand.kind == "rim":
                # the outer finger must also miss the part's own protrusions (a mug's handle):
                # its points beyond the wall on the outer side (away from the part's bulk; the
                # inner finger closes on the inside wall, which it may touch)
                along = (pre - np.asarray(cand.point)) @ np.asarray(cand.rotation)[:, 1]
                outward = -1.0 if float(np.mean(along)) > 0.0 else 1.0
                blocking = np.concatenate([others, pre[along * outward > 0.008]])
            if not fingers_clear(cand, blocking, floor_z=float(np.percentile(pre[:, 2], 2))):
                blocked += 1  # a finger would land on something else (a drawer's wall)
                continue
            point = np.asarray(cand.point, dtype=np.float64).copy()
            point[2] = max(point[2], self.config.min_grasp_z_m)
            above = point + np.array([0.0, 0.0, self.config.approach_height_m])
            margin = self._limit_margin(Pose(cand.rotation, point))
            if margin is not None and self._reachable(Pose(cand.rotation, above)):
                found.append((margin, cand))
                break  # the first reachable one (the near side, the least wrist travel)
            else:
                rejected += 1
        if not found:
            leaned = self._leaned_grasp(cands[:12], others, pre)
            if leaned is None:
                info.update({"rejected": rejected, "blocked": blocked, "candidates": len(cands)})
                return None
            found.append(leaned)
            info["leaned_deg"] = leaned[2]
        margin, best = max(found, key=lambda mc: mc[0])[:2]
        info.update({"grasp_pose": best.to_json(), "rejected": rejected, "blocked": blocked,
                     "candidates": len(cands),
                     "joint_limit_margin": None if margin is np.inf else round(float(margin), 3)})
        return best

    def _rank_by_approach(self, cands: list[Any], target: PartRef | None
                          ) -> tuple[list[Any], dict[str, Any]]:
        """``cands`` ordered by the grasp stage's own sub-goal constraints (the approach and
        binormal ones: "the approach of the gripper is parallel to the normal of the table",
        "the binormal is perpendicular to the axis of the handle"): those every constraint
        holds at (within one tolerance) come first, in their own order, then the rest by their
        violation in whole tolerances, ties in their own order. The reach term
        (the gripper at the target) is left out: every candidate is at the target. Constraints
        whose parts cannot be perceived or read leave the order as it is (recorded)."""
        stage = self._grasp_stage_now
        if stage is None or not stage.subgoals or not cands or target is None:
            return cands, {}
        from geomanip.solver.objective import decision_vector

        refs = tuple(dict.fromkeys(r.part_ref for c in stage.subgoals for r in c.refs
                                   if not r.part_ref.is_robot))
        try:
            _obs, clouds = self._fresh_optional([target], [p for p in refs if p != target])
            start = self.observe_pose()
            compiled = self.compile_fn(stage, clouds, start, None)
        except (GeomanipError, AssertionError) as exc:
            return cands, {"skipped": f"{type(exc).__name__}: {exc}"[:200]}
        terms = [t for t in compiled.subgoal if getattr(t, "constraint", None) is not None]
        if not terms:
            return cands, {}
        R0 = np.asarray(start.rotation, dtype=np.float64)
        tols = [max(float(getattr(t, "tolerance", 1e-3)), 1e-6) for t in terms]
        scored = []
        for i, cand in enumerate(cands):
            x = decision_vector(Pose(np.asarray(cand.rotation), np.asarray(cand.point)), R0, False)
            # violation in units of the tolerances, in whole steps: candidates the constraints
            # cannot tell apart (every top-down pose against "approach along the table's
            # normal") keep their own order (near side, least wrist travel first)
            excess = sum(max(0.0, float(t.value(x)) - tol) / tol
                         for t, tol in zip(terms, tols, strict=True))
            scored.append((int(np.floor(excess)), i, cand))
        scored.sort(key=lambda r: (r[0], r[1]))
        return [r[2] for r in scored], {
            "constraints": [t.name for t in terms],
            "satisfied_candidates": sum(1 for r in scored if r[0] == 0),
            "candidates": len(scored)}

    def _turned_about_held(self, start: Pose, goal: Pose) -> tuple[Pose, str] | None:
        """A reachable alternative to an unreachable ``goal``: the hand turned by a rotation
        ``Q`` (:meth:`_turns_to_try`) about the held object's centre ``c``, so that centre —
        what the stage's constraints placed — stays where it is, ``R' = Q R``,
        ``t' = c − Q (c − t)`` (an empty hand turns about its own centre, ``c = t``); ``None``
        for an anchored part or when no turn is reachable."""
        att = self._attached
        if att is not None and att.anchored:
            return None
        offset = np.zeros(3)  # an empty hand turns in place
        if att is not None:
            pts = att.at(np.asarray(start.translation, dtype=np.float64)).get(att.target)
            if pts is None or len(pts) == 0:
                return None
            offset = np.asarray(pts).mean(axis=0) - np.asarray(start.translation)
        R_rel = np.asarray(goal.rotation) @ np.asarray(start.rotation).T
        t = np.asarray(goal.translation, dtype=np.float64)
        c = t + R_rel @ offset
        for label, Rt in self._turns_to_try(t, holding=att is not None):
            cand = Pose(Rt @ np.asarray(goal.rotation), c - Rt @ (c - t))
            if self._reachable(cand):
                return cand, label
        return None

    def _turns_to_try(self, at: NDArray[np.float64], *, holding: bool
                      ) -> list[tuple[str, NDArray[np.float64]]]:
        """Rotations to turn an unreachable hand pose by, in order: yaws about the vertical
        (±30°, ±60°: the controller turns the wrist on the way, and a half turn runs it into
        its limits), then pitches that lean the fingertips away from the shoulder
        (about ``z × d``, ``d`` the horizontal direction from the shoulder to ``at``: 20° and
        35°, and 50° with an empty hand) — a vertical hand far from the base has its elbow
        straight; leaning it forward reaches further."""
        from scipy.spatial.transform import Rotation

        out: list[tuple[str, NDArray[np.float64]]] = []
        for deg in (30.0, -30.0, 60.0, -60.0):
            out.append((f"yaw {deg:+.0f}°", Rotation.from_euler("z", deg, degrees=True).as_matrix()))
        d = np.asarray(at, dtype=np.float64) - np.asarray(self.config.robot_shoulder_m)
        d[2] = 0.0
        if float(np.linalg.norm(d)) > 1e-6:
            d /= np.linalg.norm(d)
            axis = np.cross(np.array([0.0, 0.0, 1.0]), d)  # turning about it moves -z toward d
            for deg in ((20.0, 35.0) if holding else (20.0, 35.0, 50.0)):
                out.append((f"lean {deg:.0f}° forward",
                            Rotation.from_rotvec(np.deg2rad(deg) * axis).as_matrix()))
        return out

    def _leaned_grasp(self, cands: Sequence[Any], others: NDArray[np.float64],
                      pre: NDArray[np.float64]) -> tuple[float, Any, float] | None:
        """A grasp far from the base that no vertical hand reaches (the elbow straight): each
        candidate turned about its own binormal — the fingers still close across the same
        width — so that the approach leans away from the shoulder by 20°, 35° or 50°; the first
        the arm reaches at the grasp and at the pre-grasp above it, with free fingers, as
        (margin, candidate, degrees)."""
        from dataclasses import replace as dc_replace

        from scipy.spatial.transform import Rotation

        from geomanip.execution.grasp_pose import fingers_clear

        floor = float(np.percentile(pre[:, 2], 2))
        for deg in (20.0, 35.0, 50.0):
            for cand in cands:
                R = np.asarray(cand.rotation, dtype=np.float64)
                b = R[:, 1]
                d = np.asarray(cand.point) - np.asarray(self.config.robot_shoulder_m)
                d[2] = 0.0
                for sign in (1.0, -1.0):
                    Q = Rotation.from_rotvec(sign * np.deg2rad(deg) * b).as_matrix()
                    a = Q @ R[:, 2]
                    if float(a @ d) <= 0.0:
                        continue  # leans toward the robot: no further reach
                    leaned = dc_replace(cand, rotation=Q @ R)
                    point = np.asarray(cand.point, dtype=np.float64).copy()
                    point[2] = max(point[2], self.config.min_grasp_z_m)
                    above = point + np.array([0.0, 0.0, self.config.approach_height_m])
                    if not fingers_clear(leaned, others, floor_z=floor):
                        continue
                    margin = self._limit_margin(Pose(leaned.rotation, point))
                    if margin is not None and self._reachable(Pose(leaned.rotation, above)):
                        return margin, leaned, deg
        return None

    def _limit_margin(self, pose: Pose) -> float | None:
        """The IK solution's distance to the joint limits (fraction of the range) at ``pose``,
        ``inf`` for an adapter without IK, ``None`` when unreachable."""
        check = getattr(self.env, "reachable", None)
        if not callable(check):
            return np.inf
        res = check(pose)
        return float(getattr(res, "limit_margin", 0.0)) if res.reachable else None

    def _held_hidden(self, target: PartRef, pre: NDArray[np.float64], h0: NDArray[np.float64],
                     record: StageRecord) -> tuple[bool, NDArray[np.float64], dict[str, Any]]:
        """Whether a part the fingers cannot feel, hidden by the hand after the verify lift,
        is held: the arm moves to the look-away pose for the part's pre-grasp spot
        (:meth:`_look_away`, gripper closed) and looks again. Seen now, it is held when its
        centre is nearer where the hand would carry it (``pre`` moved by the hand's
        displacement since the close, ``h0``) than where it was, within
        :attr:`ExecutorConfig.unfelt_drop_m`. Still unseen, it is held when its pre-grasp
        spot is in view (at least half its pixels not the robot's) and shows, in at least
        80 % of them, something farther than the part was: it left its spot, and only the
        hand moved. Returns (held, the hand's position now, a plain account)."""
        obs = self._obs
        assert obs is not None
        entry = self._look_away(hidden_region(obs, pre), record,
                                f"is the hidden {target.key} in the hand?")
        self._stale_ok.discard(target)
        try:
            obs3 = self._perceive([target])
        except PartUnseenError:
            assert self._obs is not None
            obs3 = self._obs
        h_now = np.asarray(obs3.ee_pose.translation, dtype=np.float64)
        d = h_now - h0
        assert self._clouds is not None
        out: dict[str, Any] = {"look_away_pose_m": entry["look_away_pose_m"],
                               "look_away_steps": entry["look_away_steps"]}
        if target in self._clouds and len(self._clouds.get(target)) >= 10:
            c = np.asarray(self._clouds.get(target)).mean(axis=0)
            to_hand = float(np.linalg.norm(c - (pre.mean(axis=0) + d)))
            to_spot = float(np.linalg.norm(c - pre.mean(axis=0)))
            out.update({"seen": True, "to_carried_m": round(to_hand, 4),
                        "to_spot_m": round(to_spot, 4)})
            return to_hand < to_spot and to_hand <= self.config.unfelt_drop_m, h_now, out
        rows, cols, z = project(obs3, pre)
        if not len(rows) or obs3.robot_mask is None:
            out["seen"] = False
            return False, h_now, out
        free = ~np.asarray(obs3.robot_mask, dtype=bool)[rows, cols]
        depth = np.asarray(obs3.depth_m, dtype=np.float64)[rows, cols]
        beyond = ~np.isfinite(depth) | (depth <= 0) | (depth > z + 0.01)
        in_view = float(free.mean())
        gone = float(beyond[free].mean()) if free.any() else 0.0
        out.update({"seen": False, "spot_in_view": round(in_view, 3),
                    "spot_empty": round(gone, 3)})
        return in_view >= 0.5 and gone >= 0.8, h_now, out

    def _part_lifts(self, part: PartRef) -> bool | None:
        """Whether ``part`` can be lifted (the environment's ``part_lifts`` of the label its
        last perception used: a hinged, sliding or fixed object's part cannot); ``None`` when
        the environment or the perception report does not say."""
        lifts = getattr(self.env, "part_lifts", None)
        if not callable(lifts):
            return None
        for rep in reversed(self.perception_reports):
            for entry in rep.get("parts") or ():
                if entry.get("part") == part.key and entry.get("label"):
                    try:
                        return bool(lifts(str(entry["label"])))
                    except GeomanipError:
                        return None
        return None

    def _grasp_anchored(self, target: PartRef, fingers: bool, pre: NDArray[np.float64],
                        pre_all: Mapping[PartRef, NDArray[np.float64]],
                        record: StageRecord) -> tuple[bool, str]:
        """The grasp of a part that cannot be lifted (a door's handle, a faucet's lever): it
        holds when the fingers closed on something (the environment's grasp check: the opening
        stopped wider than empty-closed) with the part within
        :attr:`ExecutorConfig.anchored_reach_m` of the gripper's body — no lift. The object's
        parts are attached to the hand (they move with it as it turns the part). When the
        fingers closed on nothing, the gripper stays closed where it is, to hook or push the
        part: the next stage that moves the part pushes it (a contact attachment)."""
        hand = self._hand()
        body = (np.linspace(0.0, self.config.fingertip_depth_m, 6)[:, None]
                * np.array([0.0, 0.0, -1.0]) + hand)
        gap = float(np.min(np.linalg.norm(pre[None, :, :] - body[:, None, :], axis=2)))
        near = gap <= self.config.anchored_reach_m
        check: dict[str, Any] = {"fingers_closed_on_object": fingers, "part_lifts": False,
                                 "hand_to_part_m": round(gap, 4)}
        record.solves[-1]["verify"] = check
        if fingers and near:
            attached = {p: np.asarray(pts) for p, pts in pre_all.items() if p.obj == target.obj}
            self._attached = _Attachment(target=target, clouds=attached, hand_m=hand,
                                         anchored=True)
            self._stage_start_clouds = {k: v.copy() for k, v in attached.items()}
            self._perceive_refresh_attached()
            return True, f"holding {target.key} (a part that does not lift: no lift check)"
        check["fallback"] = "hook"
        return True, (f"the fingers closed on nothing at {target.key}, a part that does not lift: "
                      "the gripper stays closed there to hook or push it")

    def _perceive_refresh_attached(self) -> None:
        """Replace the attached parts in the current clouds by their attached copies."""
        assert self._attached is not None and self._clouds is not None
        current = dict(self._clouds.current)
        current.update(self._attached.at(self._hand()))
        self._clouds = PartClouds(current=current, initial=self._stage_start_clouds)

    # ----------------------------------------------------------------- release
    def _release_stage(self, record: StageRecord) -> tuple[bool, str]:
        record.attempts = 1
        self._open()
        self._attached = None
        if self.done:
            raise EpisodeOver("episode over")
        pose = self.observe_pose()
        away = np.array([0.0, 0.0, 1.0]) if self._front_normal is None else self._front_normal
        self._front_normal = None
        up = np.asarray(pose.translation) + self.config.release_lift_m * away
        self._track([Pose(np.asarray(pose.rotation), up)], record, closed=False, label="retreat")
        return True, "released"

    # ----------------------------------------------------------------- move
    def _move_stage(self, number: int, stage: Stage, record: StageRecord) -> tuple[bool, str]:
        """Solve and track the stage; on failure re-perceive and re-solve from the current
        state (one replan each). A dropped object is grasped again first (one replan per
        grasp attempt), once it has come to rest."""
        message = ""
        while True:
            record.attempts += 1
            try:
                ok, message = self._move_once(stage, record)
            except PartUnseenError as exc:
                if not self._look_again(number, record, str(exc)):
                    raise
                continue
            if ok:
                return True, message
            if self._lost_object and self._last_grasp_stage is not None:
                target = self.program.stage(self._last_grasp_stage).grasp_target
                assert target is not None
                while self._lost_object:
                    if not self.budget.take(f"stage {number}: re-grasp {target.key} ({message})"):
                        return False, f"{message}; no replan left"
                    try:
                        self._wait_until_still(target)
                        held, why = self._grasp_once(target, record)
                    except PartUnseenError as exc:
                        if not self._look_again(number, record, str(exc)):
                            raise
                        held, why = False, str(exc)
                    if held:
                        self._lost_object = False
                    else:
                        message = f"re-grasp failed: {why}"
                continue
            if not self.budget.take(f"stage {number}: {message}"):
                return False, f"{message}; no replan left"

    def _wait_until_still(self, part: PartRef, *, checks: int = 3, steps: int = 8,
                          still_m: float = 0.005) -> None:
        """Let a dropped part come to rest: perceive, idle ``steps`` steps, perceive again,
        until its cloud's centre moved less than ``still_m`` (at most ``checks`` times). Uses
        the environment's ``hold`` when it has one; otherwise returns at once."""
        hold = getattr(self.env, "hold", None)
        if not callable(hold):
            return
        _obs, clouds = self._fresh([part])
        before = np.asarray(clouds.get(part)).mean(axis=0) if part in clouds else None
        for _ in range(checks):
            if self.done:
                raise EpisodeOver("episode over")
            hold(steps, gripper_closed=self._closed)
            _obs, clouds = self._fresh([part])
            now = np.asarray(clouds.get(part)).mean(axis=0) if part in clouds else None
            if before is not None and now is not None and np.linalg.norm(now - before) < still_m:
                return
            before = now

    def _anchor_parts(self, stage: Stage, parts: Sequence[PartRef]) -> tuple[PartRef, ...]:
        """The hinge and base of each object whose part a move stage's angle-only sub-goal
        names, unless held or already read, and the body of the goal's object: perceived
        where the scene has them, so that ``compile_stage`` can turn the angle goal into a
        turn about them, towards the goal's object
        (:func:`~geomanip.constraints.compile.hinged_angle_turns`)."""
        from geomanip.constraints.relation_types import Angular
        from geomanip.constraints.relations import parse_relation

        self._init_compile_flags()
        if stage.kind is not StageKind.MOVE or not self._compile_takes_contact:
            return ()
        held_obj = self._attached.target.obj if self._attached else None
        out: list[PartRef] = []
        for c in stage.subgoals:
            try:
                rel = parse_relation(c)
            except GeomanipError:
                continue
            if not isinstance(rel, Angular) or rel.a.obj in (ROBOT_OBJECT, held_obj):
                continue
            out += [PartRef(w, rel.a.obj) for w in ("hinge", "base")]
            if rel.b is not None and rel.b.obj != ROBOT_OBJECT:
                out.append(PartRef("body", rel.b.obj))  # where B's object is (the sense)
        have = set(parts)
        return tuple(p for p in dict.fromkeys(out) if p not in have)

    def _clear_carry(self, start: Pose, goal: Pose, record: StageRecord) -> list[Pose]:
        """:func:`~geomanip.execution.clearance.carry_waypoints` for the held object, against
        every point of the stage's observation except the robot's and the held object's."""
        from geomanip.execution.clearance import carry_waypoints

        att = self._attached
        if att is None or self._obs is None:
            return [goal]
        scene = self._scene_points(exclude={self._label_of(p) for p in att.clouds})
        carried = att.at(np.asarray(start.translation, dtype=np.float64))
        held = np.concatenate([np.asarray(v) for v in carried.values()]) if carried else np.zeros((0, 3))
        waypoints, info = carry_waypoints(start, goal, held, scene)
        if info and record.solves:
            record.solves[-1]["clearance"] = info
        return waypoints

    def _object_labels(self, part: PartRef | None) -> set[str | None]:
        """The labels perception selected for ``part``'s object (any of its parts)."""
        if part is None:
            return set()
        return {self._label_of(p) for p in (*self._parts, part) if p.obj == part.obj}

    def _scene_points(self, exclude: set[str | None]) -> NDArray[np.float64]:
        """Every point of the last observation (1 cm voxels) except the robot's and those of
        candidates labelled in ``exclude`` — what a moving hand or held object must clear."""
        from geomanip.perception.backproject import backproject_observation, voxel_downsample

        obs = self._obs
        if obs is None:
            return np.zeros((0, 3))
        ids = [c.segment_id for c in obs.candidates if c.label in exclude]
        seg = np.asarray(obs.segmentation)
        mask = (seg != BACKGROUND) & ~np.isin(seg, ids)
        if obs.robot_mask is not None:
            mask &= ~np.asarray(obs.robot_mask, dtype=bool)
        return voxel_downsample(backproject_observation(obs, mask), 0.01)

    def _carve_of(self, part: PartRef) -> str | None:
        """The carve kind the last perception of ``part`` reported (its object's, as the
        scene's vocabulary declares), if any."""
        for rep in reversed(self.perception_reports):
            for entry in rep.get("parts") or ():
                if entry.get("part") == part.key:
                    return str(entry.get("carve") or "") or None
        return None

    def _label_of(self, part: PartRef) -> str | None:
        """The label the last perception of ``part`` selected, if any."""
        for rep in reversed(self.perception_reports):
            for entry in rep.get("parts") or ():
                if entry.get("part") == part.key and entry.get("label"):
                    return str(entry["label"])
        return None

    def _fallback_anchors(self, anchors: Sequence[PartRef], clouds: PartClouds) -> set[PartRef]:
        """The anchors perceived as some other part of their object (the same label: "the base
        of the door" is no part of a door and falls back to its panel)."""
        out: set[PartRef] = set()
        for p in anchors:
            if p not in clouds.current:
                continue
            label = self._label_of(p)
            others = {self._label_of(q) for q in clouds.current
                      if q.obj == p.obj and q not in anchors}
            if label is None or label in others:
                out.add(p)
        return out

    def _fresh_stage(self, parts: Sequence[PartRef],
                     anchors: Sequence[PartRef]) -> tuple[Observation, PartClouds]:
        """:meth:`_fresh` of a move stage's ``parts`` and, where perceived as themselves, its
        optional ``anchors`` (:meth:`_anchor_parts`, :meth:`_fallback_anchors`)."""
        if not anchors:
            return self._fresh(parts)
        obs, clouds = self._fresh_optional(parts, anchors)
        dropped = self._fallback_anchors(anchors, clouds)
        if dropped:
            clouds = PartClouds(current={k: v for k, v in clouds.current.items() if k not in dropped},
                                initial=clouds.initial)
        return obs, clouds

    def _move_once(self, stage: Stage, record: StageRecord) -> tuple[bool, str]:
        parts = self._stage_parts(stage)
        attached = set(self._attached.clouds) if self._attached else set()
        anchors = self._anchor_parts(stage, parts)
        if anchors:
            obs, clouds = self._fresh_stage(parts, anchors)
            start = obs.ee_pose
        elif any(p not in attached for p in parts):
            obs, clouds = self._fresh(parts)
            start = obs.ee_pose
        else:  # only the robot and carried parts: proprioception is the whole observation
            start = self.observe_pose()
            carried = self._attached.at(np.asarray(start.translation)) if self._attached else {}
            clouds = PartClouds(current=carried, initial=self._stage_start_clouds)
        self._stage_start_clouds = {k: np.asarray(v).copy() for k, v in clouds.current.items()}
        clouds = clouds.with_initial(self._stage_start_clouds)
        t0 = time.perf_counter()
        compiled = self._compile(stage, clouds, start)
        t1 = time.perf_counter()
        from geomanip.solver.path import solve_path
        from geomanip.solver.subgoal import solve_subgoal

        res = solve_subgoal(list(compiled.subgoal), start, self.config.solver)
        contact = getattr(compiled, "contact", None)
        if self._unclamp_anchored_turn(contact, record):
            # the hand let go and rose: perceive and solve again from where it is now, the
            # part as it is now (the grasp may have moved it) being its stage-start state
            obs, clouds = self._fresh_stage(parts, anchors)
            start = obs.ee_pose
            self._stage_start_clouds = {k: np.asarray(v).copy() for k, v in clouds.current.items()}
            clouds = clouds.with_initial(self._stage_start_clouds)
            compiled = self._compile(stage, clouds, start)
            res = solve_subgoal(list(compiled.subgoal), start, self.config.solver)
            contact = getattr(compiled, "contact", None)
        # A stage that pushes a part it does not hold: get in contact on the side opposite to
        # where the part must go, then solve again from there (the stage-start clouds,
        # "initial", stay those from before the approach).
        if contact is not None and self._approach_contact(contact, res, start, clouds, record):
            obs, clouds = self._fresh_stage(parts, anchors)
            start = obs.ee_pose
            clouds = clouds.with_initial(self._stage_start_clouds)
            compiled = self._compile(stage, clouds, start, contact_gap_m=self._contact_ahead_m)
            res = solve_subgoal(list(compiled.subgoal), start, self.config.solver)
        t2 = time.perf_counter()
        goal = Pose(np.asarray(start.rotation), np.asarray(res.pose.translation))
        if not self.env.translation_only:
            # 6-DoF: the solved rotation, unless the arm cannot reach it (IK) while it reaches
            # the solved position at the current rotation; a pose it cannot reach at all is
            # never sent: the stage fails and is replanned
            turned = Pose(np.asarray(res.pose.rotation), np.asarray(res.pose.translation))
            if self._reachable(turned):
                goal = turned
            elif self._reachable(goal):
                record.solves.append({"ik": "solved rotation unreachable: kept the current one"})
            else:
                other = self._turned_about_held(start, goal)
                if other is None:
                    record.solves.append({"goal_m": _vec(goal.translation), "ik": "unreachable"})
                    return False, ("the solved pose is out of the arm's reach (inverse "
                                   "kinematics); not sent")
                goal, how = other
                record.solves.append({"ik": f"unreachable as solved: the hand turned ({how}) "
                                            "about the held object's centre"})
        # Without path terms the path is the straight line to the goal: nothing to solve.
        path = solve_path(list(compiled.path), start, goal, self.config.solver) if compiled.path else None
        t3 = time.perf_counter()
        self.timings["compile_s"] += t1 - t0
        self.timings["solve_s"] += t2 - t1
        self.timings["path_s"] += t3 - t2
        record.solves.append({
            "goal_m": _vec(goal.translation), "start_m": _vec(start.translation),
            "satisfied": bool(res.satisfied),
            "costs": {k: round(float(v), 6) for k, v in res.costs.items()},
            "tolerances": {k: float(v) for k, v in res.tolerances.items()},
            "objective": round(float(res.objective), 6), "iterations": res.iterations,
            "restarts": res.restarts_used, "solve_s": round(res.wall_time_s, 4),
            "path_satisfied": True if path is None else bool(path.satisfied),
            "path_waypoints": 1 if path is None else len(path.waypoints),
        })
        if getattr(compiled, "hinged_angles", ()):
            record.solves[-1]["hinged_angles"] = list(compiled.hinged_angles)
        if getattr(compiled, "read_directly", ()):
            # a lone one-axis side relation was read as "directly" (compile_stage)
            record.solves[-1]["read_directly"] = list(compiled.read_directly)
        held = self.holding
        # Without path constraints the path is the straight line, which the environment's own
        # controller follows: send the goal alone (fewer slow-downs at via points).
        waypoints = (list(path.waypoints[1:]) or [goal]) if path is not None else [goal]
        if (path is None and held is not None and not self.env.translation_only
                and self._attached is not None and not self._attached.anchored):
            # 6-DoF: carry the held object clear of what the camera sees between (a drawer's
            # front, a cabinet's top): rise, traverse, descend when the straight line is not
            waypoints = self._clear_carry(start, goal, record)
        contact = getattr(compiled, "contact", None)
        if (contact is not None and contact.arc is not None and not contact.sense_given
                and id(stage) not in self._reverse_turns and contact.direction is not None):
            # The written turn has no sense (the axis sign is only the sign rule): probe it.
            # the hand first crosses the free gap to the part, then should move it
            gap = self._contact_ahead_m
            probe, rest = _split_at_distance(waypoints, np.asarray(start.translation),
                                             gap + self.config.contact_probe_m)
            if rest:
                h_before = self._hand()
                self._track(probe, record, closed=self._closed, label="move (probe the sense)")
                advance = float((self._hand() - h_before) @ np.asarray(contact.direction))
                moved = self._part_moved(contact.part)
                record.solves[-1]["sense_probe_m"] = None if moved is None else round(moved, 4)
                record.solves[-1]["sense_probe_hand_m"] = round(advance, 4)
                # blocked: the part did not move, or the hand got no further than the part
                # (a closed door pushed inwards: its cloud's ICP shift is noisy under the hand)
                blocked_hand = advance < gap + self.config.contact_probe_min_m
                if (moved is not None and moved < self.config.contact_probe_min_m) or blocked_hand:
                    self._reverse_turns.add(id(stage))
                    # back off upwards, so that the replan perceives the part without the
                    # hand in front of it (an occluded handle's centroid is off)
                    pose = self.observe_pose()
                    up = np.asarray(pose.translation) + np.array(
                        [0.0, 0.0, self.config.release_lift_m])
                    self._track([Pose(np.asarray(pose.rotation), up)], record,
                                closed=self._closed, label="back off (sense blocked)")
                    shift = "?" if moved is None else f"{moved * 100:.1f}"
                    return False, (f"{contact.part.key} did not turn that way (it moved "
                                   f"{shift} cm and the hand {advance * 100:.1f} cm of the "
                                   f"{(gap + self.config.contact_probe_m) * 100:.0f} cm asked "
                                   "along the arc); the replan turns it the other way")
                waypoints = rest
        rep = self._track(waypoints, record, closed=self._closed, label="move")
        # The stage-end observation is taken when the next stage (or this one's replan) asks
        # for its parts, before any further step: the same simulator instant as now.
        if held is not None and self._dropped():
            self._attached = None
            self._lost_object = True
            self._obs, self._clouds = None, None  # its parts must be perceived again
            return False, f"{held.key} slipped out of the gripper"
        err = float(np.linalg.norm(self._hand() - goal.translation))
        if err > self.config.reach_tolerance_m:
            return False, f"the sub-goal was not reached ({err * 100:.1f} cm off; " + (
                "; ".join(rep.notes[-2:]) or "blocked") + ")"
        return True, "sub-goal reached" + ("" if res.satisfied else " (solve not satisfied)")

    def _unclamp_anchored_turn(self, contact: Any, record: StageRecord) -> bool:
        """Let go of a held part that cannot be lifted (an anchored grasp: a door's handle, a
        faucet's lever) when the stage turns it about its hinge or base, so that the gripper
        turns it as a pushed part (the closed-gripper hook of :meth:`_approach_contact`).

        Fingers clamped on the part hold it at the gripper's fixed orientation while the part
        must turn (the hand is translation-only): the turn stalls or the part slips, and open
        fingers straddling it jam once it has turned far. So the fingers open, the hand rises
        :attr:`ExecutorConfig.release_lift_m` off the part, and the stage goes on as a contact
        push: the closed gripper is put against the part on the side opposite to its arc and
        follows the arc. Returns whether it let go."""
        att = self._attached
        if (not self.config.anchored_turn_hook or att is None or not att.anchored
                or contact is None or contact.arc is None or contact.part.obj != att.target.obj):
            return False
        self._open()
        self._attached = None
        pose = self.observe_pose()
        up = np.asarray(pose.translation) + np.array([0.0, 0.0, self.config.release_lift_m])
        self._track([Pose(np.asarray(pose.rotation), up)], record, closed=False,
                    label="let go of the anchored part")
        record.solves.append({"unclamp": (
            f"let go of {att.target.key} (a part that does not lift) to turn it about its axis "
            "by pushing: a clamped part cannot turn with a translation-only hand")})
        return True

    def _part_moved(self, part: PartRef) -> float | None:
        """How far ``part`` moved since the stage start, metres: the translation that takes
        its stage-start cloud onto a fresh one (ICP, :func:`estimate_translation`); ``None``
        when either cloud is missing or too small."""
        before = self._stage_start_clouds.get(part)
        try:
            obs, _ = self._fresh(())
            # perceived afresh even when held (a held part's cloud is carried with the hand)
            now = self.perceive_fn(obs, [part]).clouds
        except PerceptionError:
            return None
        if before is None or part not in now or len(now.get(part)) < 10 or len(before) < 10:
            return None
        d, _rms = estimate_translation(np.asarray(before), np.asarray(now.get(part)))
        return float(np.linalg.norm(d))

    def _approach_contact(self, contact: Any, res: Any, start: Pose, clouds: PartClouds,
                          record: StageRecord) -> bool:
        """Put the gripper against ``contact.part`` on the side opposite to the direction
        ``d`` the part must move: for a rotation the tangent of its arc at the start
        (``contact.direction``), else the solved displacement of the gripper (which carries
        the part). Returns whether the gripper moved (the stage is then solved again).

        The contact point is ``c = p + s d + f max(0, −d_z) e_z`` with ``p`` the subject's
        point, ``s`` from :func:`contact_offset` over every perceived cloud (the first free
        spot behind ``p``; ``f`` the fingertip depth: for a push down the fingertips, not the
        centre, go there). The gripper rises to ``c_z + h``, moves over ``c`` and descends (a push down
        goes straight to ``c``, which is above the part). No motion when the gripper's body
        (its centre down to the fingertips) is already within
        :attr:`ExecutorConfig.contact_reach_m` of the part and behind it along ``d``."""
        cfg = self.config
        hand = np.asarray(start.translation, dtype=np.float64)
        entry: dict[str, Any] = {"contact": contact.to_json()}
        record.solves.append(entry)
        d = None if contact.direction is None else np.asarray(contact.direction, dtype=np.float64)
        if d is None:
            disp = np.asarray(res.pose.translation, dtype=np.float64) - hand
            n = float(np.linalg.norm(disp))
            if n < 1e-3:
                entry["contact"]["approach"] = "none: the solve moves nothing"
                return False
            d = disp / n
        entry["contact"]["direction"] = _vec(d)
        if contact.part not in clouds:
            entry["contact"]["approach"] = "none: the part has no cloud"
            return False
        P = np.asarray(clouds.get(contact.part), dtype=np.float64)
        p = np.asarray(contact.point, dtype=np.float64)
        body = np.linspace(0.0, cfg.fingertip_depth_m, 6)[:, None] * np.array([0.0, 0.0, -1.0]) + hand
        gap = float(np.min(np.linalg.norm(P[None, :, :] - body[:, None, :], axis=2)))
        ahead = float((P.mean(axis=0) - hand) @ d)
        entry["contact"]["gap_m"] = round(gap, 4)
        self._contact_ahead_m = 0.0
        att = self._attached
        if att is not None and att.anchored and att.target.obj == contact.part.obj:
            entry["contact"]["approach"] = f"skipped: the hand holds {att.target.key}"
            return False
        if gap <= cfg.contact_reach_m and ahead > 0.0:
            entry["contact"]["approach"] = "skipped: the gripper already touches the part behind it"
            if self.holding is None and not self._closed:
                # push with closed fingers: close them here (open ones may straddle the part)
                self._closed = True
                hold = getattr(self.env, "hold", None)
                if callable(hold):
                    hold(self.config.close_steps, gripper_closed=True)
                    if self.done:
                        raise EpisodeOver("episode over")
                return True
            return False
        obstacles = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1, 3)
                                    for v in clouds.current.values()])
        s = contact_offset(obstacles, p, d, cfg.contact_clearance_m, cfg.contact_lateral_m,
                           fallback_m=cfg.contact_standoff_m)
        c = p + s * d + np.array([0.0, 0.0, cfg.fingertip_depth_m * max(0.0, -float(d[2]))])
        self._contact_ahead_m = free_ahead(P, p, d, s, cfg.contact_lateral_m,
                                           default_m=cfg.contact_standoff_m)
        entry["contact"]["free_ahead_m"] = round(self._contact_ahead_m, 4)
        c[2] = max(c[2], cfg.min_grasp_z_m)
        entry["contact"]["contact_point_m"] = _vec(c)
        rot = np.asarray(start.rotation)
        if self.holding is None and not self._closed:
            self._closed = True  # push with closed fingers (they close during the approach)
        closed = self._closed
        if float(d[2]) < -0.7:  # a push down: the contact point is above the part
            entry["contact"]["approach"] = "straight to the point above the part"
            if hand[2] < c[2]:
                self._track([Pose(rot, np.array([hand[0], hand[1], c[2]]))], record,
                            closed=closed, label="contact (rise)")
            self._goto(c, rot, record, closed=closed, label="contact")
            return True
        above = c + np.array([0.0, 0.0, cfg.approach_height_m])
        safe_z = max(hand[2], above[2])
        if hand[2] < safe_z - 1e-3:
            self._track([Pose(rot, np.array([hand[0], hand[1], safe_z]))], record,
                        closed=closed, label="contact (rise)")
        self._goto(np.array([above[0], above[1], safe_z]), rot, record, closed=closed,
                   label="over the contact point")
        self._goto(c, rot, record, closed=closed, label="contact (descend)")
        entry["contact"]["approach"] = "from above, then lowered"
        for k in range(cfg.contact_backoff_tries):
            hand_z = float(self._hand()[2])
            if hand_z <= c[2] + cfg.contact_backoff_stall_m:
                break
            # the descent stopped on the part (the fingers are wider than the free spot
            # measured along the push line): rise, step further back along −d, lower again
            c = c - cfg.contact_backoff_m * d
            c[2] = max(c[2], cfg.min_grasp_z_m)
            self._track([Pose(rot, np.array([*self._hand()[:2], safe_z]))], record,
                        closed=closed, label="contact (rise to step back)")
            self._goto(np.array([c[0], c[1], safe_z]), rot, record, closed=closed,
                       label="over the contact point (stepped back)")
            self._goto(c, rot, record, closed=closed, label="contact (descend again)")
            self._contact_ahead_m += cfg.contact_backoff_m
            entry["contact"]["contact_point_m"] = _vec(c)
            entry["contact"]["stepped_back"] = k + 1
        return True

    def _init_compile_flags(self) -> None:
        """Which keywords ``compile_fn`` takes (``home``, ``contact_pushes``, ``contact_gap_m``)."""
        if self._compile_takes_home is not None:
            return
        import inspect

        try:
            params = inspect.signature(self.compile_fn).parameters
        except (TypeError, ValueError):
            params = {}  # type: ignore[assignment]
        self._compile_takes_home = "home" in params or any(
            p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
        self._compile_takes_contact = "contact_pushes" in params or any(
            p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
        self._compile_takes_gap = "contact_gap_m" in params

    def _compile(self, stage: Stage, clouds: PartClouds, start: Pose,
                 contact_gap_m: float = 0.0) -> Any:
        """``compile_fn`` of the stage, given the episode's :attr:`home` pose when it takes
        ``home`` (``compile_stage`` and the code-mode compiler do), and for a move stage
        ``contact_pushes=True`` when it takes that (``compile_stage``: a part the stage moves
        but the hand does not hold is pushed, :meth:`_approach_contact`)."""
        self._init_compile_flags()
        kwargs: dict[str, Any] = {}
        if self._compile_takes_home and self.home is not None:
            kwargs["home"] = self.home
        if self._compile_takes_contact and stage.kind is StageKind.MOVE:
            kwargs["contact_pushes"] = True
            if id(stage) in self._reverse_turns:
                kwargs["reverse_open_turns"] = True
            if contact_gap_m > 0.0 and self._compile_takes_gap:
                kwargs["contact_gap_m"] = contact_gap_m  # the part lags the hand by the gap
        held = self.holding
        if self._attached is not None and self._attached.anchored and "contact_pushes" in kwargs:
            held = None  # an anchored part is pushed, turned about its axis, not carried
        return self.compile_fn(stage, clouds, start, held, **kwargs)

    def _held_offset(self, att: _Attachment) -> float | None:
        """How far the held object's re-perceived cloud's centre lies from where the hand
        carries it, metres; ``None`` when it is not seen now (fewer than 10 points, or hidden
        by the hand)."""
        obs, _ = self._fresh(())
        try:
            now = self.perceive_fn(obs, [att.target]).clouds
        except PerceptionError:
            return None
        if att.target not in now or len(now.get(att.target)) < 10:
            return None
        carried = att.at(np.asarray(obs.ee_pose.translation))[att.target]
        off = float(np.linalg.norm(np.asarray(now.get(att.target)).mean(axis=0) - carried.mean(axis=0)))
        log.debug("held %s: %.3f m from where the hand carries it", att.target.key, off)
        return off

    def _dropped_by_vision(self, att: _Attachment) -> bool:
        """An object the fingers cannot feel is dropped when its re-perceived cloud's centre
        is farther than :attr:`ExecutorConfig.unfelt_drop_m` from where the hand carries it;
        not seen now (hidden by the hand), it is taken as still held."""
        off = self._held_offset(att)
        return off is not None and off > self.config.unfelt_drop_m

    def _seen_in_hand(self, att: _Attachment) -> bool:
        """Whether the held object's re-perceived cloud (at least 10 points) lies where the
        hand carries it: centre within :attr:`ExecutorConfig.unfelt_drop_m`; not seen now,
        False."""
        off = self._held_offset(att)
        return off is not None and off <= self.config.unfelt_drop_m

    def _dropped(self) -> bool:
        """The hand no longer holds its object: by proprioception, the environment's
        ``holding()`` (the opening above empty-closed) when it has one — unless the camera
        sees the object where the hand carries it (:meth:`_seen_in_hand`; it is then tracked
        by vision, as one too thin to feel) — else a (nearly) fully closed gripper (opening
        below :attr:`ExecutorConfig.empty_closed_opening`); for an object too thin to feel,
        by vision (:meth:`_dropped_by_vision`)."""
        att = self._attached
        if att is not None and not att.felt:
            return self._dropped_by_vision(att)
        from_env = getattr(self.env, "holding", None)
        if callable(from_env):
            if bool(from_env()):
                return False
            if att is not None and not att.anchored and self._seen_in_hand(att):
                # the fingers settled at the empty opening but the camera sees the object
                # where the hand carries it: it is held, too thin to feel; track it by vision
                att.felt = False
                log.debug("%s: not felt, but seen with the hand; tracked by vision",
                          att.target.key)
                return False
            return True
        obs, _ = self._fresh(())
        return float(obs.gripper_opening) <= self.config.empty_closed_opening

    def _look_again(self, number: int, record: StageRecord, why: str) -> bool:
        """A part the stage reads is unseen and not remembered: move the arm out of the line
        of sight — to the look-away pose that covers least of where the part may be hidden
        (:meth:`_look_away`; back to :attr:`home` when ``look_away`` is off; a held object goes
        with the hand) — and let the stage look again, once per stage, for one replan. False
        (the stage fails) when it looked again already, no replan is left, or the hand holds a
        part that cannot be lifted (it would drag it)."""
        if number in self._looked_again or self.home is None:
            return False
        if self._attached is not None and self._attached.anchored:
            return False
        if not self.budget.take(f"stage {number}: look again ({why})"):
            return False
        self._looked_again.add(number)
        if self.config.look_away:
            obs, _ = self._fresh(())
            region = hidden_region(obs, None)
            for part, mem in [*self._memory.items(), *self._stale.items()]:
                # remembered parts (forgotten ones too): keep them in view
                if self._attached is None or part.obj != self._attached.target.obj:
                    region |= hidden_region(obs, mem.cloud)
            self._stale_ok = set(self._stale)
            entry = self._look_away(region, record, why)
            record.solves.append({"look_again": f"{why}; the arm moves out of the line of sight",
                                  **entry})
            return True
        record.solves.append({"look_again": f"{why}; the arm moves back to its home pose to look again"})
        self._track([Pose(np.asarray(self.home.rotation), np.asarray(self.home.translation))],
                    record, closed=self._closed, label="out of the line of sight (look again)")
        return True

    def _reach_box(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The box the hand can be sent to (:attr:`ExecutorConfig.reach_low_m` /
        ``reach_high_m``: robot knowledge, not a sensor)."""
        return (np.asarray(self.config.reach_low_m, dtype=np.float64),
                np.asarray(self.config.reach_high_m, dtype=np.float64))

    def _look_away(self, region: NDArray[np.bool_], record: StageRecord, why: str
                   ) -> dict[str, Any]:
        """Move the hand to the look-away pose for ``region`` (the pixels to be seen) in the
        current observation (:func:`~geomanip.execution.occlusion.look_away_pose`): rise
        first to the pose's height when it is higher (never sweep low), then across. Returns
        a plain account (pose, covered pixels before and after, steps)."""
        obs, _ = self._fresh(())
        low, high = self._reach_box()
        hand = np.asarray(obs.ee_pose.translation, dtype=np.float64)
        target, cover, now = look_away_pose(
            obs, region, np.asarray(self.config.robot_shoulder_m, dtype=np.float64), low, high,
            hand, radius_m=self.config.arm_radius_m, heights=self.config.look_away_heights_m,
            obstacles=scene_points(obs), fingertip_m=self.config.fingertip_depth_m)
        steps0 = self.env.steps
        rot = np.asarray(obs.ee_pose.rotation)
        waypoints = []
        if target[2] > hand[2] + 1e-3:
            waypoints.append(Pose(rot, np.array([hand[0], hand[1], target[2]])))
        waypoints.append(Pose(rot, target))
        if float(np.linalg.norm(target - hand)) > 1e-3:
            self._track(waypoints, record, closed=self._closed,
                        label="look away (out of the line of sight)", final=self.config.via_tolerance_m)
        log.debug("look away (%s): hand to %s, arm over %d px of the region (was %d)", why,
                  np.round(target, 3), cover, now)
        return {"look_away_pose_m": _vec(target), "region_px": int(region.sum()),
                "arm_cover_px_before": now, "arm_cover_px_predicted": cover,
                "look_away_steps": self.env.steps - steps0}

    def _first_look(self, obs: Observation) -> list[PartRef | None]:
        """Perceive every program part in the first observation and remember it (for parts
        hidden later: :meth:`_recall`); the clouds are not used until a stage reads a part
        that is unseen or tiny then. Parts that cannot be perceived are skipped. A view
        replaces a remembered one unless that was unhidden and this one is partly hidden by
        the robot, or it has fewer pixels at the same hiddenness. Returns the parts partly
        hidden by the robot (occluded), plus ``None`` when some part is unseen."""
        if not self._parts:
            return []
        hidden: list[PartRef | None] = []
        try:
            perception = self.perceive_fn(obs, list(self._parts))
            found = [perception]
        except PerceptionError:
            found = []
            for p in self._parts:
                try:
                    found.append(self.perceive_fn(obs, [p]))
                except PartUnseenError:
                    hidden.append(None)
                except PerceptionError:
                    continue
        occluded: list[dict[str, Any]] = []
        for perception in found:
            entries = {str(e.get("part")): e for e in perception.report.get("parts") or ()}
            if perception.report.get("unseen"):
                hidden.append(None)
            for p, cloud in perception.clouds.current.items():
                entry = entries.get(p.key, {})
                occ = self._occlusion(cloud)
                new = _Remembered(
                    np.asarray(cloud, dtype=np.float64).copy(), obs.step,
                    int(entry.get("selected_pixels", len(cloud))),
                    bool(entry.get("gt_mask_fallback", False)),
                    occ is not None and occ.occluded)
                if new.occluded:
                    hidden.append(p)
                    occluded.append({"part": p.key, "pixels": new.pixels,
                                     "robot_front_px": occ.robot_front if occ else 0})
                old = self._memory.get(p)
                if old is None or (old.occluded, -old.pixels) >= (new.occluded, -new.pixels):
                    self._memory[p] = new
            report = dict(perception.report)
            report["step"] = obs.step
            report["purpose"] = "first look: remembered, used only for parts hidden later"
            report["gt_mask_parts"] = []  # counted where a remembered tiny view is used
            if occluded:
                report["occluded_by_robot"] = occluded
            self.perception_reports.append(report)
        return hidden

    # ----------------------------------------------------------------- bookkeeping
    def begin(self) -> None:
        """Perceive the initial scene (call once after ``env.reset``): render it; the first
        stage parses the parts it needs from this render. The gripper pose of this first
        observation is the episode's :attr:`home`, where "the gripper returns to its initial
        position" goes."""
        obs = self._perceive(())
        self.home = obs.ee_pose
        hidden = self._first_look(obs)
        if not hidden or not self.config.look_away or obs.robot_mask is None:
            return
        # Some part is partly hidden by the robot (or unseen): move the arm out of the way and
        # look again before any stage relies on the clouds.
        region = np.zeros(obs.robot_mask.shape, dtype=bool)
        for part in hidden:
            mem = self._memory.get(part) if part is not None else None
            region |= hidden_region(obs, None if mem is None else mem.cloud)
        scratch = StageRecord(stage=0, kind="look", name="look away at the first look")
        why = ", ".join(sorted({"unseen part" if p is None else p.key for p in hidden}))
        entry = self._look_away(region, scratch, f"first look: {why} hidden by the robot")
        after = self._perceive(())
        still = self._first_look(after)
        self.perception_reports.append({
            "step": after.step, "look_away": f"first look: {why} hidden by the robot",
            **entry, "still_hidden": sorted({"unseen part" if p is None else p.key
                                             for p in still}),
            "tracking": scratch.tracking})
